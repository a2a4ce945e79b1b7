"""Deadlocks among robots under the safety filter: detected, and resolved by priority (no ROS).

With ``traffic: filter`` the barriers keep robots apart but cannot make one give way: two
robots facing each other in a gap one robot wide stand nose to nose for ever. A robot is
deadlocked when it has come no closer to its goal by ``progress`` for ``patience`` seconds
while farther than ``arrived`` from it. The lower marker id goes first: a deadlocked robot
with a lower-id robot within ``blocker_range`` yields, to the nearest free cell off that
robot's way (the line from it through this robot, on beyond by ``clear_ahead``, as wide as
both bodies and ``margin``), and keeps that waypoint until the blocker is ``released`` away
or ``hold`` seconds have passed; then it heads for its goal again, its patience restarted.
Arrays are (row, col) grid cells; positions in cells; configuration in metres and seconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ispace_planner.kernels import grid_ops
from ispace_planner.right_of_way import OtherRobot, capsule


@dataclass(frozen=True, kw_only=True)
class DeadlockConfig:
    """When a robot is deadlocked and how it yields (metres, seconds)."""

    patience: float = 5.0
    progress: float = 0.05
    arrived: float = 0.15
    blocker_range: float = 0.8
    clear_ahead: float = 1.0
    margin: float = 0.25  # beyond both radii: the barrier's reach and the blocker's swerves
    released: float = 0.9
    hold: float = 10.0


@dataclass
class Deadlock:
    """One robot's progress toward its goal and its yield, if it yields.

    :param config: the rules above.
    """

    config: DeadlockConfig
    best: float = math.inf  # the least distance to the goal so far [m]
    since: float = -math.inf  # when it was last bettered by ``progress`` [s]
    goal: tuple[int, int] | None = None  # the goal it is tracked for
    waypoint: tuple[int, int] | None = None  # where it yields to, while it yields
    blocker: int | None = None  # the marker id it yields to
    yielded_at: float = 0.0  # when the yield began [s]

    def update(self, t: float, distance: float, goal: tuple[int, int]) -> bool:
        """Take the distance [m] to ``goal`` at time ``t`` [s]; whether it is deadlocked."""
        c = self.config
        if goal != self.goal or t < self.since:  # a new goal, or time went back
            self.goal, self.best, self.since, self.waypoint = goal, distance, t, None
        if distance < self.best - c.progress:
            self.best, self.since = distance, t
        return distance > c.arrived and t - self.since > c.patience

    def restart(self, t: float, distance: float) -> None:
        """Patience from now (after a yield): the distance now is the one to better."""
        self.best, self.since, self.waypoint, self.blocker = distance, t, None, None

    def release(self, t: float, own: tuple[float, float], others: Sequence[OtherRobot],
                resolution: float) -> bool:
        """Whether a yield ends now: its blocker gone ``released`` away, or ``hold`` over."""
        c = self.config
        blocker = next((o for o in others if o.marker_id == self.blocker), None)
        gone = blocker is None or math.hypot(blocker.row - own[0], blocker.col - own[1]) * (
            resolution) > c.released
        return gone or t - self.yielded_at > c.hold


def blocker_of(own: tuple[float, float], own_id: int, others: Sequence[OtherRobot], *,
               resolution: float, reach: float) -> OtherRobot | None:
    """The nearest robot of a lower marker id within ``reach`` [m], or None."""
    near = [o for o in others if o.marker_id < own_id
            and math.hypot(o.row - own[0], o.col - own[1]) * resolution <= reach]
    return min(near, key=lambda o: math.hypot(o.row - own[0], o.col - own[1]), default=None)


def yield_cell(free: NDArray[np.bool_], own: tuple[float, float], blocker: OtherRobot, *,
               own_radius: float, margin: float, ahead: float) -> tuple[int, int] | None:
    """The nearest cell of ``free`` (by steps through it) off ``blocker``'s way, or None.

    The steps start from the free cells under this robot's body, so a robot pressed
    against an obstacle (its centre among the grown edges) still finds its way out, and
    never into the obstacle's inside.

    :param free: the cells a robot's centre may take (the grown edges blocked, no
        footprint freed).
    :param own_radius: this robot's radius [cells]; ``margin`` and ``ahead`` likewise.
    """
    dr, dc = own[0] - blocker.row, own[1] - blocker.col
    n = math.hypot(dr, dc)
    if n < 1e-9:
        return None
    end = (own[0] + dr / n * ahead, own[1] + dc / n * ahead)
    way = np.zeros_like(free)
    capsule(way, (blocker.row, blocker.col), end, blocker.radius + own_radius + margin)
    start = np.zeros_like(free)
    capsule(start, own, own, own_radius)
    start &= free
    if not start.any():
        return None
    steps = grid_ops.steps_from(np.ascontiguousarray(free), start)
    off = (steps >= 0) & ~way
    if not off.any():
        return None
    flat = int(np.argmin(np.where(off, steps, np.iinfo(np.int32).max)))
    row, col = divmod(flat, int(free.shape[1]))
    return row, col
