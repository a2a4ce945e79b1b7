"""The QCFPT in path-tracking mode on a stored path: the paper's baseline (Sec. V.C).

No ROS imports. At each pose every one of the N_p stored path points is checked for the
one closest to the robot (the paper's eq. (13) cost: N_p checks per step, against delta_L
additions in goal-seeking mode); the reference is d0 further along the path (arc length,
interpolated between the points; the path's end when less is left), and the steering law
of eq. (11b) runs on it as in goal seeking. d0 follows eq. (11a) under the tracker's own
look-ahead rule (``TrackerConfig.lookahead_rule``): from the previous step's |A|, from the
A of a probe d_max along the path (the floor of |A|; see :func:`path_lookahead`), or a fixed
count of path spacings. The
goal stop and the limits are those of ``qcfpt.track``. Points are map (x, y) [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ispace_control.qcfpt import (
    Pose,
    TrackerConfig,
    TrackerOutput,
    clip_to_limits,
    curve_coefficient,
    floored_lookahead_distance,
    lookahead_distance,
    quadratic_curve_command,
    robot_frame_error,
)


@dataclass(frozen=True)
class TrackPath:
    """A stored path: its N_p points (x, y) [m] and their arc length from the first [m].

    :param spacing: the points' typical spacing [m] (one grid cell for a planner's path):
        the look-ahead's unit step.
    """

    points: NDArray[np.float64]
    arc: NDArray[np.float64]
    spacing: float

    @classmethod
    def of(cls, points: NDArray[np.float64]) -> TrackPath:
        """The path through ``points`` (N, 2), N >= 1, finite.

        :raises ValueError: no point, or a point that is not finite.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not len(pts) or not np.isfinite(pts).all():
            raise ValueError('a path needs at least one point, all finite')
        seg = np.hypot(*np.diff(pts, axis=0).T) if len(pts) > 1 else np.zeros(0)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        moving = seg[seg > 0]
        return cls(pts, arc, float(np.median(moving)) if len(moving) else 0.0)

    @property
    def length(self) -> float:
        """Arc length from the first point to the last [m]."""
        return float(self.arc[-1])


@dataclass(frozen=True)
class PathReference:
    """Where the reference lies on the path.

    :param closest: index of the stored point closest to the robot (the foot point).
    :param checks: points checked to find it (all N_p).
    :param x: the reference point [m]; ``y`` likewise.
    :param at_end: the reference is the path's last point (less than d0 was left).
    """

    closest: int
    checks: int
    x: float
    y: float
    at_end: bool


def closest_point(path: TrackPath, x: float, y: float) -> tuple[int, int]:
    """(index of the stored point nearest (x, y), points checked): all N_p of them."""
    d2 = (path.points[:, 0] - x) ** 2 + (path.points[:, 1] - y) ** 2
    return int(np.argmin(d2)), len(d2)


def point_at(path: TrackPath, s: float) -> tuple[float, float, bool]:
    """The path's point at arc length ``s`` [m] (clamped to it), and whether it is the end."""
    if s >= path.length:
        return float(path.points[-1, 0]), float(path.points[-1, 1]), True
    s = max(s, 0.0)
    k = int(np.searchsorted(path.arc, s, side='right')) - 1
    span = path.arc[k + 1] - path.arc[k]
    f = (s - path.arc[k]) / span if span > 0 else 0.0
    p = path.points[k] + f * (path.points[k + 1] - path.points[k])
    return float(p[0]), float(p[1]), False


def path_reference(path: TrackPath, x: float, y: float, d0: float) -> PathReference:
    """The reference d0 [m] along the path ahead of the stored point closest to (x, y)."""
    k, checks = closest_point(path, x, y)
    rx, ry, end = point_at(path, float(path.arc[k]) + d0)
    return PathReference(k, checks, rx, ry, end)


def path_lookahead(pose: Pose, path: TrackPath, *, cfg: TrackerConfig,
                   prev_abs_a: float | None) -> float:
    """d0 [m] of eq. (11a) on a path, under ``cfg.lookahead_rule`` (see the module).

    One path spacing stands for the goal-seeking tracker's grid cell.
    """
    step = path.spacing if path.spacing > 0 else cfg.min_lookahead
    if cfg.fixed_lookahead_steps > 0:
        return cfg.fixed_lookahead_steps * step
    if cfg.lookahead_rule == 'probe':
        # the probe at d_max, not one spacing: one spacing past the foot point lies beside a
        # robot a little off the path, whose large A would lock eq. (11a) into a turn in place
        probe = path_reference(path, pose[0], pose[1], cfg.dmax)
        ex, ey = robot_frame_error(pose, (probe.x, probe.y))
        d0 = floored_lookahead_distance(abs(curve_coefficient(ex, ey)), dmax=cfg.dmax,
                                        beta=cfg.beta)
    elif prev_abs_a is None:
        d0 = cfg.min_lookahead_steps * step
    else:
        d0 = lookahead_distance(prev_abs_a, dmax=cfg.dmax, beta=cfg.beta)
    return max(d0, cfg.min_lookahead_steps * step, cfg.min_lookahead)


def track_path(pose: Pose, path: TrackPath, *, cfg: TrackerConfig,
               goal: tuple[float, float] | None = None,
               prev_abs_a: float | None = None) -> TrackerOutput:
    """One path-tracking step at ``pose`` (x [m], y [m], yaw [rad]).

    :param goal: the goal (x, y) [m] for the goal_tolerance stop (None: the path's end).
    :param prev_abs_a: the previous step's |A| [1/m] (the ``'previous'`` rule).
    :returns: the tracker's output; ``delta_l`` is d0 in path spacings (floored).
    """
    x, y = pose[0], pose[1]
    end = goal if goal is not None else (float(path.points[-1, 0]), float(path.points[-1, 1]))
    if math.hypot(end[0] - x, end[1] - y) <= cfg.goal_tolerance:
        return TrackerOutput('goal', 0.0, 0.0, x, y)
    d0 = path_lookahead(pose, path, cfg=cfg, prev_abs_a=prev_abs_a)
    ref = path_reference(path, x, y, d0)
    steps = math.floor(d0 / path.spacing + 1e-9) if path.spacing > 0 else 0
    ex, ey = robot_frame_error(pose, (ref.x, ref.y))
    if not (math.isfinite(ex) and math.isfinite(ey)) or (ex == 0.0 and ey == 0.0):
        return TrackerOutput('no_field', 0.0, 0.0, x, y, d0=d0, delta_l=steps)
    a = curve_coefficient(ex, ey)
    v, omega = quadratic_curve_command(ex, ey, alpha=cfg.alpha)
    v, omega = clip_to_limits(v, omega, cfg=cfg)
    return TrackerOutput('track', v, omega, ref.x, ref.y, ex=ex, ey=ey, a=a, d0=d0,
                         delta_l=steps)
