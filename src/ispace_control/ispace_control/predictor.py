"""Pose prediction over the loop delay: the GSM paper's feedback preprocessor (no ROS).

A camera pose is ``age = now - capture stamp`` old when the controller sees it, and the
command computed now acts on the robot ``downlink_delay`` later. The predictor integrates
the unicycle model from the capture time to ``now + downlink_delay`` with the commands
already sent, each assumed to take effect ``downlink_delay`` after it was sent and to hold
until the next one takes effect (the robot keeps its last command).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

Pose = tuple[float, float, float]  # x [m], y [m], yaw [rad]


def integrate_unicycle(pose: Pose, *, v: float, omega: float, dt: float) -> Pose:
    """The pose after ``dt`` [s] of exact unicycle motion at constant (v [m/s], omega [rad/s]).

    The path is a circular arc of radius v / omega (a straight line when omega is ~0).
    """
    x, y, yaw = pose
    if dt <= 0.0:
        return x, y, yaw
    dth = omega * dt
    if abs(dth) < 1e-9:
        return x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw
    r = v / omega
    yaw1 = yaw + dth
    return (
        x + r * (math.sin(yaw1) - math.sin(yaw)),
        y - r * (math.cos(yaw1) - math.cos(yaw)),
        math.atan2(math.sin(yaw1), math.cos(yaw1)),
    )


def predict_pose(
    pose: Pose,
    *,
    t_from: float,
    t_to: float,
    effects: Sequence[tuple[float, float, float]],
) -> Pose:
    """The pose at ``t_to`` [s] of a robot at ``pose`` (x, y, yaw) at ``t_from`` [s].

    :param effects: (t_effect [s], v, omega) sorted by t_effect: from t_effect on, the robot
        drives (v, omega) until the next entry. Before the first entry it stands still.
    """
    x, y, yaw = pose
    if t_to <= t_from:
        return x, y, yaw
    times = [e[0] for e in effects]
    # The command active at t_from is the last one that took effect at or before it.
    i = bisect.bisect_right(times, t_from) - 1
    t = t_from
    while t < t_to:
        v, omega = (effects[i][1], effects[i][2]) if i >= 0 else (0.0, 0.0)
        t_next = effects[i + 1][0] if i + 1 < len(effects) else math.inf
        t_end = min(t_next, t_to)
        x, y, yaw = integrate_unicycle((x, y, yaw), v=v, omega=omega, dt=t_end - t)
        t = t_end
        i += 1
    return x, y, yaw


@dataclass
class CommandHistory:
    """The commands sent, with their send times, for the predictor.

    :param horizon: how long [s] entries are kept beyond the newest (longer than any
        expected loop delay).
    """

    horizon: float = 5.0
    _sent: list[tuple[float, float, float]] = field(default_factory=list)

    def add(self, t_sent: float, *, v: float, omega: float) -> None:
        """Record a command sent at ``t_sent`` [s] (times must not go backwards)."""
        if self._sent and t_sent < self._sent[-1][0]:
            self._sent.clear()  # time jumped back (sim restart): the history is void
        self._sent.append((t_sent, v, omega))
        cutoff = t_sent - self.horizon
        # Keep the newest entry older than the cutoff: it is still active at the cutoff.
        drop = bisect.bisect_left([s[0] for s in self._sent], cutoff) - 1
        if drop > 0:
            del self._sent[:drop]

    def clear(self) -> None:
        """Forget every command (after a reset or a long gap)."""
        self._sent.clear()

    def effects(self, downlink_delay: float) -> list[tuple[float, float, float]]:
        """(t_effect, v, omega) of each command: sent time + ``downlink_delay`` [s]."""
        return [(t + downlink_delay, v, w) for t, v, w in self._sent]

    def last_time(self) -> float:
        """The time [s] of the newest entry (an empty history has none)."""
        return self._sent[-1][0]

    def __len__(self) -> int:
        return len(self._sent)


def predict_with_history(
    pose: Pose,
    *,
    capture_time: float,
    now: float,
    history: CommandHistory,
    downlink_delay: float,
) -> Pose:
    """The pose predicted for the time a command sent ``now`` takes effect.

    :param capture_time: the pose's capture stamp [s].
    :param now: the controller's clock [s] (same time base as the stamp).
    """
    return predict_pose(pose, t_from=capture_time, t_to=now + downlink_delay,
                        effects=history.effects(downlink_delay))
