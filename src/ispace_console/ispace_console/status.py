"""A robot's status for the operator, from what its NC publishes (no ROS imports).

In order of precedence: ``stopped`` (the stop-all holds its control), ``no_pose`` (no pose
from perception, or none for ``pose_timeout`` seconds), ``idle`` (no goal),
``unreachable`` (the planner says the goal is not reachable from the robot), ``arrived``
(the pose within ``arrive_radius`` of the goal), else ``driving``. The speed is the
perceived pose's over the newest stretch of at least ``SPEED_WINDOW`` seconds of stamps.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

STATUSES = ('idle', 'driving', 'arrived', 'unreachable', 'stopped', 'no_pose')
SPEED_WINDOW = 0.4  # [s] of pose stamps the speed is taken over


@dataclass(frozen=True)
class RobotFacts:
    """What is known of one robot when its status is derived.

    :param pose_age: [s] since the newest pose arrived (None: never).
    :param goal: the goal it was last sent [m] (None: none).
    :param reachable: the planner's newest ``goal_reachable`` (None: not said yet).
    :param hold: whether its control holds zero commands.
    :param pose: its newest (x, y) [m].
    """

    pose_age: float | None
    goal: tuple[float, float] | None
    reachable: bool | None
    hold: bool
    pose: tuple[float, float] | None


def derive_status(f: RobotFacts, *, arrive_radius: float, pose_timeout: float) -> str:
    """One of :data:`STATUSES` for the facts ``f``."""
    if f.hold:
        return 'stopped'
    if f.pose is None or f.pose_age is None or f.pose_age > pose_timeout:
        return 'no_pose'
    if f.goal is None:
        return 'idle'
    if f.reachable is False:
        return 'unreachable'
    if math.hypot(f.pose[0] - f.goal[0], f.pose[1] - f.goal[1]) <= arrive_radius:
        return 'arrived'
    return 'driving'


class SpeedMeter:
    """The speed [m/s] from stamped positions: distance over the newest stretch of stamps."""

    def __init__(self, window: float = SPEED_WINDOW) -> None:
        self.window = window
        self._samples: deque[tuple[float, float, float]] = deque()

    def add(self, stamp: float, x: float, y: float) -> None:
        """A position [m] at ``stamp`` [s]; an older or equal stamp restarts the meter."""
        if self._samples and stamp <= self._samples[-1][0]:
            self._samples.clear()
        self._samples.append((stamp, x, y))
        # keep one sample older than the window, so the stretch spans at least the window
        while len(self._samples) > 2 and stamp - self._samples[1][0] >= self.window:
            self._samples.popleft()

    @property
    def speed(self) -> float:
        """The mean speed over the stretch kept; 0 before two samples."""
        if len(self._samples) < 2:
            return 0.0
        (t0, x0, y0), (t1, x1, y1) = self._samples[0], self._samples[-1]
        return math.hypot(x1 - x0, y1 - y0) / (t1 - t0)
