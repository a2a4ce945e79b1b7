"""The loop's one timing rule: every timing parameter that follows from the links.

Given each robot's two links (its relays' delay, jitter and loss, as a run or a live change
left them) and how the run commands (stamped commands with a playout buffer, an explicit
playout, the camera's rate), :func:`derived_parameters` gives the simulator's playout and
command age and each control's downlink delay, pose and field timeouts, playout and copies.
The runs (after any parameter file) and the live loop's link changes use it, so a link's own
delay reaches everything that follows from it, however it was set. No ROS imports.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

# Slack of the playout buffer beyond the links' worst delay [s]: a clock tick and the
# processing time of a paced run.
PLAYOUT_MARGIN = 0.05
# The robot's max_command_age beyond a command's due time [s] (diff_drive_controller's
# cmd_vel_timeout).
MAX_COMMAND_AGE = 0.5
# Control's pose and field timeouts: the uplink's worst age plus this many camera frames
# (lost frames tolerated in a row, minus one) plus a processing margin [s].
STALE_FRAMES = 3
STALE_MARGIN = 0.25
# Copies of each command sent over a lossy downlink (the robot keeps one per stamp): at 10 %
# loss one command in a thousand is lost, which the predictor takes as having acted.
COMMAND_COPIES = 3


@dataclass(frozen=True)
class Link:
    """One relay's impairment: ``delay`` and ``jitter`` [s], ``loss`` (0 to 1)."""

    delay: float
    jitter: float = 0.0
    loss: float = 0.0

    @property
    def worst(self) -> float:
        """Its longest hold [s]."""
        return self.delay + self.jitter


@dataclass(frozen=True)
class Links:
    """A robot's uplink (camera -> NC) and downlink (NC -> robot)."""

    uplink: Link
    downlink: Link

    @property
    def loop(self) -> float:
        """The worst round trip [s]: both links' delays and jitters."""
        return self.uplink.delay + self.downlink.delay + (self.uplink.jitter
                                                          + self.downlink.jitter)

    @property
    def lossy(self) -> bool:
        """Whether either link loses messages."""
        return max(self.uplink.loss, self.downlink.loss) > 0


@dataclass(frozen=True)
class Commanding:
    """How a run commands its robots.

    :param stamped: TwistStamped commands played out by the robot (else applied on arrival).
    :param camera_rate: frames per second [Hz], above 0.
    :param command_latency: an explicit playout [s]; None: from the links.
    """

    stamped: bool
    camera_rate: float
    command_latency: float | None = None


def playout(links: Iterable[Links], how: Commanding) -> float:
    """The command latency [s] of the robots' playout: the worst loop of all plus a margin.

    One simulator applies every robot's commands, so the worst robot's loop sets it; 0 with
    plain commands or links without delay.
    """
    if how.command_latency is not None:
        return how.command_latency
    worst = max((ls.loop for ls in links), default=0.0)
    return worst + PLAYOUT_MARGIN if worst > 0 and how.stamped else 0.0


def max_command_age(links: Iterable[Links], how: Commanding) -> float:
    """The robot's ``max_command_age`` [s]: lateness past the due time it tolerates.

    With a playout buffer a command is due at stamp + playout, so one later than
    :data:`MAX_COMMAND_AGE` after that is dropped; without one it is due at its stamp, so the
    worst loop is added.
    """
    links = list(links)
    if playout(links, how) > 0 or not links:
        return MAX_COMMAND_AGE
    worst = max(links, key=lambda ls: ls.loop)
    return (MAX_COMMAND_AGE + worst.uplink.delay + worst.downlink.delay
            + (worst.uplink.jitter + worst.downlink.jitter))


def pose_timeout(links: Links, how: Commanding) -> float:
    """Control's ``pose_timeout`` [s]: the uplink's worst age plus a few frames.

    :raises ValueError: a camera rate that is not above 0.
    """
    if not how.camera_rate > 0:
        raise ValueError(f'the camera rate must be above 0, got {how.camera_rate}')
    return links.uplink.worst + STALE_FRAMES / how.camera_rate + STALE_MARGIN


def field_timeout(links: Links, how: Commanding) -> float:
    """Control's ``field_timeout`` [s]: a pose's timeout plus the planner's margin."""
    return pose_timeout(links, how) + STALE_MARGIN


def derived_parameters(links: Mapping[str, Links], how: Commanding,
                       *, sim: str = '/sim') -> dict[str, dict[str, Any]]:
    """Every timing parameter of a run by fully qualified node name.

    :param links: each robot's links, by robot id (its NC runs in namespace ``/<id>``).
    :param sim: the simulator's (or robot driver's) node name.
    :returns: ``{'/<id>/control': {...}, sim: {...}}``: control's ``downlink_delay``,
        ``pose_timeout``, ``field_timeout`` and, with stamped commands, ``command_latency``
        and ``command_copies``; the simulator's ``command_latency`` and ``max_command_age``.
    """
    shared = playout(links.values(), how)
    out: dict[str, dict[str, Any]] = {}
    for rid, ls in links.items():
        control: dict[str, Any] = {
            'downlink_delay': float(ls.downlink.delay),
            'pose_timeout': round(pose_timeout(ls, how), 3),
            'field_timeout': round(field_timeout(ls, how), 3)}
        if how.stamped:
            control['command_latency'] = shared
            control['command_copies'] = COMMAND_COPIES if ls.lossy else 1
        out[f'/{rid}/control'] = control
    out[sim] = {'command_latency': shared,
                'max_command_age': max_command_age(links.values(), how)}
    return out
