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

from ispace_common.kinematics import body_velocity, clip_wheel_speeds, wheel_speeds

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


@dataclass(frozen=True, kw_only=True)
class Drive:
    """A differential drive whose wheels follow their commanded speeds at a bounded rate.

    :param wheel_radius: r [m] (eq. 1).
    :param track_width: W [m] (eq. 1).
    :param max_wheel_accel: the wheels' acceleration limit [rad/s^2]; 0: none (a command's
        wheel speeds at once).
    :param max_wheel_speed: the wheel speed limit [rad/s] (both scaled down together); 0:
        none.
    :param cmd_timeout: the robot's watchdog: this long [s] after the last command took
        effect with none after it, the wheels brake to zero; 0: no watchdog.
    :param time_step: the integration step [s].
    """

    wheel_radius: float
    track_width: float
    max_wheel_accel: float = 0.0
    max_wheel_speed: float = 0.0
    cmd_timeout: float = 0.0
    time_step: float = 0.005

    def wheels(self, v: float, omega: float) -> tuple[float, float]:
        """The wheel speeds (right, left) [rad/s] a command asks for, within the limit."""
        right, left = wheel_speeds(v, omega, wheel_radius=self.wheel_radius,
                                   track_width=self.track_width)
        if self.max_wheel_speed > 0.0:
            right, left = clip_wheel_speeds(right, left, self.max_wheel_speed)
        return right, left

    def settle_time(self) -> float:
        """How long [s] the wheels take at most to reach a commanded speed from any other."""
        if self.max_wheel_accel <= 0.0:
            return 0.0
        top = self.max_wheel_speed if self.max_wheel_speed > 0.0 else 50.0 / self.wheel_radius
        return 2.0 * top / self.max_wheel_accel

    def active(self, effects: Sequence[tuple[float, float, float]], times: list[float],
               t: float) -> tuple[float, float]:
        """The (v, omega) the robot is asked to drive at ``t``.

        The last entry at or before ``t``; a stop before the first entry, and once the
        watchdog has braked.
        """
        i = bisect.bisect_right(times, t) - 1
        if i < 0 or 0.0 < self.cmd_timeout < t - times[i]:
            return 0.0, 0.0
        return effects[i][1], effects[i][2]


def predict_pose_drive(
    pose: Pose,
    *,
    t_from: float,
    t_to: float,
    effects: Sequence[tuple[float, float, float]],
    drive: Drive,
) -> Pose:
    """As :func:`predict_pose`, with the robot's drive: rate-limited wheels and a watchdog.

    The wheels reach each command at a bounded rate, and the watchdog brakes them when
    commands stop coming (lost frames or commands).
    The wheel speeds at ``t_from`` are those the commands before it leave: the drive is
    run from ``drive.settle_time()`` earlier, where the wheels have settled at the command
    then in effect. Steps of ``drive.time_step`` with the mid-step heading.
    """
    x, y, yaw = pose
    if t_to <= t_from:
        return x, y, yaw
    times = [e[0] for e in effects]
    dt = drive.time_step
    t = t_from - drive.settle_time()
    right, left = drive.wheels(*drive.active(effects, times, t))
    while t < t_to - 1e-12:
        h = min(dt, t_to - t) if t >= t_from else min(dt, t_from - t)
        step = drive.max_wheel_accel * h if drive.max_wheel_accel > 0.0 else math.inf
        target_r, target_l = drive.wheels(*drive.active(effects, times, t))
        right += min(max(target_r - right, -step), step)
        left += min(max(target_l - left, -step), step)
        if t >= t_from:
            v, omega = body_velocity(right, left, wheel_radius=drive.wheel_radius,
                                     track_width=drive.track_width)
            mid = yaw + 0.5 * omega * h
            x += v * h * math.cos(mid)
            y += v * h * math.sin(mid)
            yaw += omega * h
        t += h
    return x, y, math.atan2(math.sin(yaw), math.cos(yaw))


def predict_pose(
    pose: Pose,
    *,
    t_from: float,
    t_to: float,
    effects: Sequence[tuple[float, float, float]],
    drive: Drive | None = None,
) -> Pose:
    """The pose at ``t_to`` [s] of a robot at ``pose`` (x, y, yaw) at ``t_from`` [s].

    :param effects: (t_effect [s], v, omega) sorted by t_effect: from t_effect on, the robot
        drives (v, omega) until the next entry. Before the first entry it stands still.
    :param drive: the robot's wheel acceleration limit and watchdog
        (:func:`predict_pose_drive`); None: each command acts at once and holds until the
        next (exact arcs).
    """
    if drive is not None:
        return predict_pose_drive(pose, t_from=t_from, t_to=t_to, effects=effects,
                                  drive=drive)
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

    def insert(self, t_effect: float, *, v: float, omega: float) -> None:
        """Record a command by the time it takes effect, in time order (a playout buffer).

        A command for an older frame than the newest (a reordering uplink) still acts at its
        own time, between its neighbours; one at a time already held replaces it.
        """
        times = [s[0] for s in self._sent]
        i = bisect.bisect_left(times, t_effect)
        if i < len(times) and times[i] == t_effect:
            self._sent[i] = (t_effect, v, omega)
            return
        if i == len(times):
            self.add(t_effect, v=v, omega=omega)
            return
        self._sent.insert(i, (t_effect, v, omega))

    def clear(self) -> None:
        """Forget every command (after a reset or a long gap)."""
        self._sent.clear()

    def effects(self, downlink_delay: float) -> list[tuple[float, float, float]]:
        """(t_effect, v, omega) of each command: sent time + ``downlink_delay`` [s]."""
        return [(t + downlink_delay, v, w) for t, v, w in self._sent]

    def active(self, t: float) -> tuple[float, float]:
        """The (v, omega) of the newest entry at or before ``t`` [s]; a stop before all."""
        i = bisect.bisect_right([s[0] for s in self._sent], t) - 1
        return (self._sent[i][1], self._sent[i][2]) if i >= 0 else (0.0, 0.0)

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
    drive: Drive | None = None,
) -> Pose:
    """The pose predicted for the time a command sent ``now`` takes effect.

    :param capture_time: the pose's capture stamp [s].
    :param now: the controller's clock [s] (same time base as the stamp).
    :param drive: see :func:`predict_pose`.
    """
    return predict_pose(pose, t_from=capture_time, t_to=now + downlink_delay,
                        effects=history.effects(downlink_delay), drive=drive)
