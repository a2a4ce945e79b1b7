"""A safety filter on the tracker's command among other robots: barrier functions (no ROS).

The tracker's (v, omega) is changed as little as possible so that two robots' bodies keep
their radii plus ``margin`` apart. The unicycle is steered through a point ``offset`` ahead
of its centre, which moves as a single integrator, p' = u = R(yaw) [v, offset omega] (the
Robotarium's barrier certificates: Wang, Ames and Egerstedt, IEEE T-RO 2017). For each other
robot j within ``sensing_range``, at q_j with radius r_j, the barrier

    h_j = |p - q_j|^2 - D_j^2,    D_j = r + r_j + margin + offset

(p is within ``offset`` of the centre, so the centres stay r + r_j + margin apart) gives
the linear constraint on u

    2 (p - q_j) . u >= -gamma h_j / 2

which is robot i's half of dh/dt >= -gamma h: when j runs the same filter the pair's barrier
holds, and when j stands still i's half alone keeps it. The command closest to the nominal
one (in u, a 2-D quadratic programme) is found exactly by enumerating its active sets. With
no command that keeps every barrier (already too close), the one that worsens the worst
barrier least is taken. Robots meeting head-on, or a group meeting in one place, would stop
nose to nose: each near robot adds a sideways part to the nominal u, to the right of the
line towards it (``keep_right``), so a pair passes on the right and a group circulates.

The sideways parts must not push a robot into the static workspace: with a
:class:`Clearance` (the distance d from each cell to the cells the robot's centre may not
take, the guidance field's blocked cells) the barrier h_s = d(p) - offset - margin adds

    grad d(p) . u >= min(grad d(p) . u_0, -gamma h_s)

whenever another robot is in range, u_0 the tracker's own: the filter may not take the
robot towards the obstacles faster than the tracker does (the field leads it through
passages narrower than the margin) nor than the barrier allows. The margin keeps a pushed
robot's body apart from the obstacles' as from another robot's: a body that touches a dark
obstacle in the image merges with it and its marker is lost. Near obstacles the sideways
part loses its push towards them.

Positions are where the robots will be when the command acts: the caller predicts its own
pose, and ``predict`` moves the others along their estimated velocities over the same time
(the link's delay). Units: metres, seconds, radians; map frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from ispace_common.geometry import bilinear, map_to_cell
from ispace_common.other_robots import STANDING_SPEED
from numpy.typing import NDArray

FEASIBLE_EPS = 1e-9
# [m] beyond margin + offset: how near the blocked cells the sideways part loses its push
WALL_RANGE = 0.1  # slack a candidate u may lack and still count as keeping a barrier


@dataclass(frozen=True, kw_only=True)
class SafetyConfig:
    """The filter's settings.

    :param body_radius: this robot's radius [m].
    :param margin: kept between two bodies beyond their radii [m].
    :param offset: how far ahead of the centre the steered point is [m].
    :param gamma: the barrier's rate [1/s]: how fast a robot may close in on another.
    :param sensing_range: robots whose centre is farther than this are left out [m].
    :param keep_right: the sideways speed added to the right of a robot at ``margin``, as a
        fraction of the nominal speed [-].
    :param keep_right_range: the sideways part grows from 0 at this distance between the
        two bodies' rims (beyond ``margin``) to ``keep_right`` at ``margin`` [m].
    """

    body_radius: float = 0.12
    margin: float = 0.06
    offset: float = 0.15
    gamma: float = 4.0
    sensing_range: float = 1.5
    keep_right: float = 3.0
    keep_right_range: float = 1.0

    def __post_init__(self) -> None:
        for name in ('body_radius', 'offset', 'gamma', 'sensing_range'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)}')
        for name in ('margin', 'keep_right', 'keep_right_range'):
            if not getattr(self, name) >= 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)}')


@dataclass(frozen=True)
class Neighbour:
    """Another robot: centre (x, y) [m], body radius [m], velocity (vx, vy) [m/s]."""

    x: float
    y: float
    radius: float
    vx: float = 0.0
    vy: float = 0.0


@dataclass(frozen=True)
class Filtered:
    """The filter's answer: the command and whether it differs from the nominal one.

    :param active: the nominal command was changed (a barrier or keeping right).
    :param worst: the least distance between this body's rim and another's, as predicted,
        minus ``margin`` [m]; inf with no robot in range.
    """

    v: float
    omega: float
    active: bool
    worst: float


@dataclass(frozen=True)
class Clearance:
    """The distance [m] from each cell's centre to the nearest blocked cell, bottom row first.

    Cells beyond the grid count as blocked (the walls, the edge of the camera's view).

    :param resolution: metres per cell; ``origin`` the map (x, y) of the grid's corner [m].
    """

    distance: NDArray[np.float32]
    resolution: float
    origin: tuple[float, float]

    @classmethod
    def of(cls, blocked: NDArray[np.bool_], *, resolution: float,
           origin: tuple[float, float]) -> Clearance:
        """The clearance of a grid whose ``blocked`` cells (row, col) the centre may not take."""
        free = np.zeros((blocked.shape[0] + 2, blocked.shape[1] + 2), np.uint8)
        free[1:-1, 1:-1] = ~blocked
        dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
        return cls(np.ascontiguousarray(dist * np.float32(resolution)), resolution, origin)

    def at(self, x: float, y: float) -> tuple[float, float, float]:
        """The distance [m] at map point (x, y) and its gradient (d/dx, d/dy) [-]."""
        row, col = map_to_cell(x, y, self.resolution, origin=self.origin)
        r, c = float(row), float(col)
        d = bilinear(self.distance, r, c)
        gx = (bilinear(self.distance, r, c + 0.5) - bilinear(self.distance, r, c - 0.5))
        gy = (bilinear(self.distance, r + 0.5, c) - bilinear(self.distance, r - 0.5, c))
        return d, gx / self.resolution, gy / self.resolution  # differences one cell apart


def predict(others: Sequence[Neighbour], horizon: float) -> list[Neighbour]:
    """The others moved along their velocities for ``horizon`` [s] (clamped at 0)."""
    t = max(0.0, horizon)
    return [Neighbour(o.x + o.vx * t, o.y + o.vy * t, o.radius, o.vx, o.vy) for o in others]


def _constraints(pose: tuple[float, float, float], others: Sequence[Neighbour],
                 cfg: SafetyConfig) -> tuple[list[tuple[float, float, float]], float]:
    """The barriers' half-planes a . u >= c (rows (a_x, a_y, c)) and the worst rim gap [m]."""
    x, y, yaw = pose
    px, py = x + cfg.offset * math.cos(yaw), y + cfg.offset * math.sin(yaw)
    rows: list[tuple[float, float, float]] = []
    worst = math.inf
    for o in others:
        centre_gap = math.hypot(x - o.x, y - o.y)
        if centre_gap > cfg.sensing_range:
            continue
        worst = min(worst, centre_gap - cfg.body_radius - o.radius - cfg.margin)
        dx, dy = px - o.x, py - o.y
        reach = cfg.body_radius + o.radius + cfg.margin + cfg.offset
        h = dx * dx + dy * dy - reach * reach
        rows.append((2 * dx, 2 * dy, -cfg.gamma * h / 2))
    return rows, worst


def _static_row(pose: tuple[float, float, float], clearance: Clearance, cfg: SafetyConfig,
                tracker: tuple[float, float]) -> tuple[float, float, float] | None:
    """The static workspace's half-plane for the steered point, None when it is far.

    Where the point is deep in the blocked cells (no gradient there) the centre's gradient
    gives the way out.

    :param tracker: the tracker's own u, which always keeps it.
    """
    x, y, yaw = pose
    px, py = x + cfg.offset * math.cos(yaw), y + cfg.offset * math.sin(yaw)
    d, gx, gy = clearance.at(px, py)
    if d > cfg.keep_right_range + cfg.offset + cfg.margin:
        return None
    if gx == 0.0 and gy == 0.0:
        _, gx, gy = clearance.at(x, y)
        if gx == 0.0 and gy == 0.0:
            return None
    barrier = -cfg.gamma * (d - cfg.offset - cfg.margin)
    return gx, gy, min(gx * tracker[0] + gy * tracker[1], barrier)


def _off_the_walls(side: tuple[float, float], pose: tuple[float, float, float],
                   clearance: Clearance | None, cfg: SafetyConfig) -> tuple[float, float]:
    """The sideways part without its push towards the obstacles, when they are near.

    Near: within ``WALL_RANGE`` beyond what the workspace barrier keeps.
    """
    if clearance is None or side == (0.0, 0.0):
        return side
    d, gx, gy = clearance.at(pose[0], pose[1])
    norm = math.hypot(gx, gy)
    if d > WALL_RANGE + cfg.margin + cfg.offset or norm == 0.0:
        return side
    towards = (side[0] * gx + side[1] * gy) / norm
    if towards >= 0:
        return side
    return side[0] - towards * gx / norm, side[1] - towards * gy / norm


def _keeps(rows: Sequence[tuple[float, float, float]], u: tuple[float, float]) -> bool:
    return all(a * u[0] + b * u[1] >= c - FEASIBLE_EPS for a, b, c in rows)


def _least_change(rows: Sequence[tuple[float, float, float]],
                  nominal: tuple[float, float]) -> tuple[float, float] | None:
    """Argmin |u - nominal| over the half-planes ``rows``; None when they have no point.

    The minimiser lies on 0, 1 or 2 of the constraint lines: every such candidate that keeps
    all of them is tried and the nearest one taken.
    """
    if _keeps(rows, nominal):
        return nominal
    best: tuple[float, float] | None = None
    best_cost = math.inf

    def take(u: tuple[float, float]) -> None:
        nonlocal best, best_cost
        cost = (u[0] - nominal[0]) ** 2 + (u[1] - nominal[1]) ** 2
        if cost < best_cost and _keeps(rows, u):
            best, best_cost = u, cost

    for a, b, c in rows:  # projection onto one line
        n2 = a * a + b * b
        if n2 > 0:
            s = (c - a * nominal[0] - b * nominal[1]) / n2
            take((nominal[0] + s * a, nominal[1] + s * b))
    for i, (a1, b1, c1) in enumerate(rows):  # a vertex of two lines
        for a2, b2, c2 in rows[i + 1:]:
            det = a1 * b2 - a2 * b1
            if abs(det) > 1e-12:
                take(((c1 * b2 - c2 * b1) / det, (a1 * c2 - a2 * c1) / det))
    return best


def _least_harm(rows: Sequence[tuple[float, float, float]], speed: float) -> tuple[float, float]:
    """With no u keeping every barrier: the one that raises the worst slack most.

    Sixteen directions at ``speed`` are tried against standing still.
    """
    best, best_slack = (0.0, 0.0), min(-c for _, _, c in rows)
    for k in range(16):
        a = 2 * math.pi * k / 16
        u = (speed * math.cos(a), speed * math.sin(a))
        slack = min(p * u[0] + q * u[1] - c for p, q, c in rows)
        if slack > best_slack:
            best, best_slack = u, slack
    return best


def _keep_right(pose: tuple[float, float, float], others: Sequence[Neighbour],
                cfg: SafetyConfig, *, nominal: tuple[float, float]) -> tuple[float, float]:
    """The sideways velocity [m/s] to the right of each robot ahead, as seen from this one.

    Each other robot whose rim is within ``keep_right_range`` of this one's adds the nominal
    speed times ``keep_right`` times its nearness (0 at the range, 1 at ``margin``) times how
    much the nominal velocity heads at it (the cosine, 0 when it points away), at right
    angles to the line towards it, to its right. Every robot of a group turns the same way,
    so the group circulates like a roundabout instead of stopping nose to nose. A robot this
    one moves away from adds nothing, nor does one that stands (slower than
    ``STANDING_SPEED``: parked at its goal, or stopped): the planner's field leads round it.
    """
    speed = math.hypot(*nominal)
    if cfg.keep_right <= 0 or cfg.keep_right_range <= 0 or speed <= 0:
        return 0.0, 0.0
    x, y, _ = pose
    sx = sy = 0.0
    for o in others:
        dx, dy = o.x - x, o.y - y
        gap = math.hypot(dx, dy)
        rim = gap - cfg.body_radius - o.radius - cfg.margin
        heading = (dx * nominal[0] + dy * nominal[1]) / (gap * speed) if gap > 0 else 0.0
        if heading <= 0 or rim >= cfg.keep_right_range or math.hypot(
                o.vx, o.vy) < STANDING_SPEED:
            continue
        weight = min(1.0, 1.0 - rim / cfg.keep_right_range) * heading
        sx += weight * dy / gap  # the right of (dx, dy) is (dy, -dx)
        sy -= weight * dx / gap
    k = speed * cfg.keep_right
    return k * sx, k * sy


def filter_command(pose: tuple[float, float, float], v: float, omega: float,
                   others: Sequence[Neighbour], *, cfg: SafetyConfig,
                   clearance: Clearance | None = None) -> Filtered:
    """The command nearest (v, omega) [m/s, rad/s] that keeps every barrier (module text).

    :param pose: this robot's (x, y, yaw) when the command acts [m, m, rad].
    :param others: the other robots at that time (see :func:`predict`).
    :param clearance: the static workspace's barrier; None: none.
    """
    rows, worst = _constraints(pose, others, cfg)
    if not rows:
        return Filtered(v, omega, False, math.inf)
    yaw = pose[2]
    cos, sin = math.cos(yaw), math.sin(yaw)
    lateral = cfg.offset * omega
    nominal = (cos * v - sin * lateral, sin * v + cos * lateral)
    static = _static_row(pose, clearance, cfg, nominal) if clearance is not None else None
    if static is not None:
        rows.append(static)
    side = _off_the_walls(_keep_right(pose, others, cfg, nominal=nominal), pose, clearance, cfg)
    nominal = (nominal[0] + side[0], nominal[1] + side[1])
    u = _least_change(rows, nominal)
    if u is None:
        u = _least_harm(rows, math.hypot(v, lateral))
    changed = side != (0.0, 0.0) or u != nominal
    if not changed:
        return Filtered(v, omega, False, worst)
    v_out = cos * u[0] + sin * u[1]
    omega_out = (-sin * u[0] + cos * u[1]) / cfg.offset
    return Filtered(v_out, omega_out, True, worst)


__all__ = ['Filtered', 'Neighbour', 'SafetyConfig', 'filter_command', 'predict']
