"""The quadratic-curve path tracker (QCFPT) in goal-seeking mode on a guidance field.

Paper Section IV, eqs. (9) to (11b) (Yoshizawa et al. 1996 for the tracker). No ROS imports.

At each pose the reference point is found by walking the guidance field ``delta_L`` unit
steps (eq. 10, one grid cell per step, bilinear reads); the error vector (ex, ey) is the
reference in the robot frame; a parabola y = A x^2 through it gives

    A = sign(ex) ey / ex^2                      [1/m]
    d0 = dmax / (1 + beta |A|),  delta_L = floor(d0 / G_D)      (11a)
    K_n = sign(ex) alpha / (1 + |A|),  v = K_n,  omega = 2 A K_n  (11b)

so ``v`` has the sign of ex (a reference behind the robot makes it back up, Fig. 24) and
``omega`` always has the sign of ey (the robot turns towards the reference whichever way it
drives: the paper's reversal manoeuvre). As ex -> 0 the limit is v -> 0 and
|omega| -> 2 alpha, a turn in place, which ``quadratic_curve_command`` returns explicitly.

Two look-ahead rules (``TrackerConfig.lookahead_rule``):

- ``'previous'``: d0 from the PREVIOUS step's |A| (the caller keeps it; the first step uses
  delta_L = 1 as the paper does, when no |A| is known yet), d0 = dmax / (1 + beta |A|).
  See README.md for why.
- ``'probe'``: the paper's, in one step: the reference one cell ahead (delta_L = 1) gives A,
  d0 = dmax / (1 + beta floor(|A|)) (eq. 11a as printed, the floor of |A|), delta_L =
  floor(d0 / G_D), and eq. (11b) runs on the reference delta_L cells ahead.

``fixed_lookahead_steps`` > 0 replaces both by a constant delta_L (the paper's Figs. 11-13).

Field arrays ``vx``, ``vy`` are (H, W), bottom row first like the grid they were solved on,
indexed [row, col] as ``ispace_common.geometry.map_to_cell`` gives them; ``vx`` is the unit
component along map x (+col), ``vy`` along map y (+row); zero where undefined (obstacles,
unreachable cells).
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass
from typing import Any

import numpy as np
from ispace_common.geometry import bilinear, cell_to_map, map_to_cell
from ispace_common.kinematics import wheel_speeds
from numpy.typing import NDArray

Pose = tuple[float, float, float]  # x [m], y [m], yaw [rad]

# A bilinear read whose vector is shorter than this counts as "no guidance here".
MIN_FIELD_NORM = 0.05
# |ex| below this [m] is treated as ex = 0: the turn-in-place limit of eq. (11b).
EX_EPSILON = 1e-6
# How d0 is found: from the previous step's |A|, or from the paper's one-cell probe.
LOOKAHEAD_RULES = ('previous', 'probe')


@dataclass(frozen=True, kw_only=True)
class TrackerConfig:
    """Parameters of the tracker and the robot's limits.

    :param dmax: maximum look-ahead distance d_max [m] (eq. 11a).
    :param beta: look-ahead shrink rate with |A| [m] (eq. 11a; A is in 1/m).
    :param alpha: tracker speed gain alpha [m/s]: |v| <= alpha, |omega| <= 2 alpha [rad/s].
    :param max_linear_speed: |v| limit [m/s].
    :param max_angular_speed: |omega| limit [rad/s].
    :param wheel_radius: r [m] for the wheel-speed limit through eq. (1).
    :param track_width: W [m] for the wheel-speed limit through eq. (1).
    :param max_wheel_speed: wheel speed limit [rad/s]; 0 disables the wheel limit.
    :param goal_tolerance: stop when the robot is this close to the goal [m].
    :param min_lookahead_steps: lower bound on delta_L [cells] (the paper's minimum is 1).
    :param min_lookahead: lower bound on d0 [m] (0: none). With a look-ahead of one cell a
        pose error of a few millimetres turns the reference's bearing round, so eq. (11a)
        can lock into a turn in place (a large |A| keeps d0 short); a floor of a few pose
        errors keeps the bearing true.
    :param lookahead_rule: one of LOOKAHEAD_RULES: ``'previous'`` (d0 from the previous
        step's |A|, unfloored) or ``'probe'`` (the paper's: A from the reference one cell
        ahead in the same step, the floor of |A| in eq. 11a).
    :param fixed_lookahead_steps: delta_L [cells] held constant whatever A is (the paper's
        fixed look-ahead experiment); 0: the dynamic look-ahead of ``lookahead_rule``.
    """

    dmax: float = 0.3
    beta: float = 0.5
    alpha: float = 0.3
    max_linear_speed: float = 0.45
    max_angular_speed: float = 3.0
    wheel_radius: float = 0.03
    track_width: float = 0.2
    max_wheel_speed: float = 15.0
    goal_tolerance: float = 0.05
    min_lookahead_steps: int = 1
    min_lookahead: float = 0.0
    lookahead_rule: str = 'previous'
    fixed_lookahead_steps: int = 0

    def __post_init__(self) -> None:
        if self.lookahead_rule not in LOOKAHEAD_RULES:
            raise ValueError(f'lookahead_rule {self.lookahead_rule!r} not in {LOOKAHEAD_RULES}')
        if self.fixed_lookahead_steps < 0:
            raise ValueError(f'fixed_lookahead_steps must be >= 0, got '
                             f'{self.fixed_lookahead_steps}')


@dataclass(frozen=True)
class GuidanceField:
    """A guidance field on a grid: unit vectors of -grad(phi), bottom row first.

    :param resolution: G_D [m/cell].
    :param origin: map (x, y) of the grid's bottom-left corner [m].
    """

    vx: NDArray[np.floating[Any]]
    vy: NDArray[np.floating[Any]]
    resolution: float
    _: KW_ONLY
    origin: tuple[float, float] = (0.0, 0.0)

    def to_cell(self, x: float, y: float) -> tuple[float, float]:
        """Sub-cell (row, col) of map point (x, y) [m]."""
        row, col = map_to_cell(x, y, self.resolution, origin=self.origin)
        return float(row), float(col)

    def to_map(self, row: float, col: float) -> tuple[float, float]:
        """Map point (x, y) [m] of sub-cell (row, col)."""
        x, y = cell_to_map(row, col, self.resolution, origin=self.origin)
        return float(x), float(y)


@dataclass(frozen=True)
class TrackerOutput:
    """One step of the tracker.

    :param status: ``'track'`` (normal), ``'goal'`` (within goal_tolerance: stopped),
        ``'no_field'`` (zero or no guidance at the robot: held still).
    :param v: linear speed [m/s], clipped.
    :param omega: angular speed [rad/s], clipped.
    :param ref_x: reference point x [m] (the robot's own position when not tracking).
    :param ref_y: reference point y [m].
    :param ex: reference along the robot's heading [m].
    :param ey: reference to the robot's left [m].
    :param a: curve coefficient A [1/m] of the parabola through the reference.
    :param d0: look-ahead distance used [m].
    :param delta_l: look-ahead steps used [cells].
    """

    status: str
    v: float
    omega: float
    ref_x: float
    ref_y: float
    _: KW_ONLY
    ex: float = 0.0
    ey: float = 0.0
    a: float = 0.0
    d0: float = 0.0
    delta_l: int = 0


def field_direction(field: GuidanceField, row: float, col: float) -> tuple[float, float] | None:
    """The unit guidance direction (d_row, d_col) at sub-cell (row, col), or None.

    The bilinear read is renormalised to unit length (interpolating between unit vectors
    of different directions, or next to a zero obstacle cell, shortens it); a read shorter
    than MIN_FIELD_NORM, or NaN, is no guidance.
    """
    gx = bilinear(field.vx, row, col)
    gy = bilinear(field.vy, row, col)
    norm = math.hypot(gx, gy)
    if not norm >= MIN_FIELD_NORM:  # also catches NaN
        return None
    return gy / norm, gx / norm


def reference_point(
    field: GuidanceField, row: float, col: float, *, steps: int
) -> tuple[float, float, int]:
    """Eq. (10) iterated ``steps`` times from sub-cell (row, col): one cell per step.

    :returns: (row, col, steps actually taken); the walk stops early where the field
        vanishes (at the goal, or in a region cut off from it).
    """
    taken = 0
    for _ in range(steps):
        d = field_direction(field, row, col)
        if d is None:
            break
        row += d[0]
        col += d[1]
        taken += 1
    return row, col, taken


def robot_frame_error(pose: Pose, ref: tuple[float, float]) -> tuple[float, float]:
    """(ex, ey) [m]: the reference (x, y) in the frame of the robot at ``pose`` (ex ahead)."""
    x, y, yaw = pose
    dx, dy = ref[0] - x, ref[1] - y
    c, s = math.cos(yaw), math.sin(yaw)
    return c * dx + s * dy, -s * dx + c * dy


def curve_coefficient(ex: float, ey: float) -> float:
    """A = sign(ex) ey / ex^2 [1/m] (eq. 11a); +-inf for ex = 0 and ey != 0, 0 if both 0."""
    if abs(ex) < EX_EPSILON:
        return 0.0 if ey == 0.0 else math.copysign(math.inf, ey)
    return math.copysign(1.0, ex) * ey / (ex * ex)


def lookahead_distance(abs_a: float, *, dmax: float, beta: float) -> float:
    """d0 = dmax / (1 + beta |A|) [m] (eq. 11a; the paper's floor(A) read as |A|).

    beta = 0 is no shrink at all (d0 = dmax, also for |A| = inf, the turn in place).
    """
    if beta == 0.0:
        return dmax
    return dmax / (1.0 + beta * abs_a)


def floored_lookahead_distance(abs_a: float, *, dmax: float, beta: float) -> float:
    """d0 = dmax / (1 + beta floor(|A|)) [m]: eq. (11a) as printed, the floor of |A|.

    So d0 = dmax for |A| < 1 [1/m] and drops in steps at each whole |A|. |A| = inf (a probe
    beside the robot: ex = 0) or NaN gives 0, the shortest look-ahead; beta = 0 is dmax.
    """
    if beta == 0.0:
        return dmax
    if not abs_a < math.inf:  # also catches NaN
        return 0.0
    return dmax / (1.0 + beta * math.floor(abs_a))


def probe_curve_coefficient(
    pose: Pose, field: GuidanceField, row: float, col: float
) -> float | None:
    """A [1/m] of the reference one cell ahead of the robot (eq. 10 once, then eq. 11a).

    :param row: the robot's sub-cell row on ``field`` (``field.to_cell`` of the pose).
    :param col: the robot's sub-cell column.
    :returns: A, or None where the field gives no guidance at the robot (or the reference
        is not a finite point).
    """
    r1, c1, taken = reference_point(field, row, col, steps=1)
    if taken == 0:
        return None
    ex, ey = robot_frame_error(pose, field.to_map(r1, c1))
    if not (math.isfinite(ex) and math.isfinite(ey)):
        return None
    return curve_coefficient(ex, ey)


def lookahead_steps(
    d0: float, resolution: float, *, minimum: int = 1, maximum: int | None = None
) -> int:
    """delta_L = floor(d0 / G_D) [cells], in [``minimum``, ``maximum``] (eq. 11a).

    A ratio that is not finite (NaN |A|, a degenerate resolution) gives ``minimum``.
    """
    ratio = d0 / resolution if resolution > 0.0 else math.nan
    steps = math.floor(ratio + 1e-9) if math.isfinite(ratio) else int(minimum)
    steps = max(int(minimum), steps)
    return steps if maximum is None else min(steps, max(int(minimum), int(maximum)))


def quadratic_curve_command(ex: float, ey: float, *, alpha: float) -> tuple[float, float]:
    """(v [m/s], omega [rad/s]) of eq. (11b) for a reference at (ex, ey) in the robot frame.

    ex -> 0 (reference beside the robot) is the turn in place v = 0,
    omega = 2 alpha sign(ey), the continuous limit of eq. (11b); a reference at the robot
    itself gives (0, 0).
    """
    if abs(ex) < EX_EPSILON:
        if ey == 0.0:
            return 0.0, 0.0
        return 0.0, math.copysign(2.0 * alpha, ey)
    a = curve_coefficient(ex, ey)
    k_n = math.copysign(1.0, ex) * alpha / (1.0 + abs(a))
    return k_n, 2.0 * a * k_n


def speed_scale(v: float, omega: float, *, max_linear_speed: float,
                max_angular_speed: float) -> float:
    """The factor in (0, 1] that brings |v| and |omega| within their limits together."""
    scale = 1.0
    if abs(v) > max_linear_speed:
        scale = min(scale, max_linear_speed / abs(v))
    if abs(omega) > max_angular_speed:
        scale = min(scale, max_angular_speed / abs(omega))
    return scale


def outgoing_command(v: float, omega: float, *, max_linear_speed: float,
                     max_angular_speed: float) -> tuple[float, float, tuple[str, str] | None]:
    """The last check of a command: finite and within the speed limits.

    :returns: (v, omega) to send, zero when not finite and scaled down together when over a
        limit, and (reason, message) of the refusal, or None when it passed unchanged.
    """
    if not (math.isfinite(v) and math.isfinite(omega)):
        return 0.0, 0.0, ('non_finite_command',
                          f'command ({v}, {omega}) is not finite: sending zero')
    scale = speed_scale(v, omega, max_linear_speed=max_linear_speed,
                        max_angular_speed=max_angular_speed)
    if scale >= 1.0:
        return v, omega, None
    refusal = ('over_limit_command',
               f'command ({v:.4g}, {omega:.4g}) exceeds the limits: scaled down')
    return (math.copysign(min(abs(v) * scale, max_linear_speed), v),
            math.copysign(min(abs(omega) * scale, max_angular_speed), omega), refusal)


def clip_to_limits(v: float, omega: float, *, cfg: TrackerConfig) -> tuple[float, float]:
    """Scale (v, omega) by one factor in (0, 1] so every limit holds, keeping omega / v.

    The curvature and the turning direction are kept. Limits: |v| <= max_linear_speed,
    |omega| <= max_angular_speed and, when max_wheel_speed > 0, both wheel speeds of eq. (1)
    within +-max_wheel_speed. A command that is not finite is (0, 0).
    """
    if not (math.isfinite(v) and math.isfinite(omega)):
        return 0.0, 0.0
    scale = speed_scale(v, omega, max_linear_speed=cfg.max_linear_speed,
                        max_angular_speed=cfg.max_angular_speed)
    if cfg.max_wheel_speed > 0.0:
        wr, wl = wheel_speeds(v, omega, wheel_radius=cfg.wheel_radius,
                              track_width=cfg.track_width)
        fastest = max(abs(wr), abs(wl))
        if fastest > cfg.max_wheel_speed:
            scale = min(scale, cfg.max_wheel_speed / fastest)
    return v * scale, omega * scale


def track(
    pose: Pose,
    field: GuidanceField,
    *,
    cfg: TrackerConfig,
    goal: tuple[float, float] | None = None,
    prev_abs_a: float | None = None,
) -> TrackerOutput:
    """One tracker step at ``pose`` (x [m], y [m], yaw [rad]).

    :param goal: the goal (x, y) [m] for the goal_tolerance stop (None: no goal stop).
    :param prev_abs_a: the previous step's |A| [1/m] for d0 under the ``'previous'`` rule;
        None uses delta_L = ``cfg.min_lookahead_steps`` (the paper's start, delta_L = 1).
        The ``'probe'`` rule and a fixed delta_L do not use it.

    The walk is at most twice the grid's height plus width (a longer one can only circle in
    a malformed field); a reference that is not a finite point is no guidance.
    """
    x, y = pose[0], pose[1]
    if goal is not None and math.hypot(goal[0] - x, goal[1] - y) <= cfg.goal_tolerance:
        return TrackerOutput('goal', 0.0, 0.0, x, y)
    row, col = field.to_cell(x, y)
    longest = 2 * (field.vx.shape[0] + field.vx.shape[1])
    if cfg.fixed_lookahead_steps > 0:
        steps = min(cfg.fixed_lookahead_steps, longest)
        d0 = steps * field.resolution
    elif cfg.lookahead_rule == 'probe':
        a1 = probe_curve_coefficient(pose, field, row, col)
        if a1 is None:
            return TrackerOutput('no_field', 0.0, 0.0, x, y, d0=field.resolution, delta_l=1)
        d0 = max(floored_lookahead_distance(abs(a1), dmax=cfg.dmax, beta=cfg.beta),
                 cfg.min_lookahead)
        steps = lookahead_steps(d0, field.resolution, minimum=cfg.min_lookahead_steps,
                                maximum=longest)
    elif prev_abs_a is None:
        d0 = max(cfg.min_lookahead_steps * field.resolution, cfg.min_lookahead)
        steps = max(cfg.min_lookahead_steps, math.floor(cfg.min_lookahead / field.resolution))
    else:
        d0 = max(lookahead_distance(prev_abs_a, dmax=cfg.dmax, beta=cfg.beta),
                 cfg.min_lookahead)
        steps = lookahead_steps(d0, field.resolution, minimum=cfg.min_lookahead_steps,
                                maximum=longest)
    r_ref, c_ref, taken = reference_point(field, row, col, steps=steps)
    if taken == 0:
        return TrackerOutput('no_field', 0.0, 0.0, x, y, d0=d0, delta_l=steps)
    x_ref, y_ref = field.to_map(r_ref, c_ref)
    ex, ey = robot_frame_error(pose, (x_ref, y_ref))
    if not (math.isfinite(ex) and math.isfinite(ey)):
        return TrackerOutput('no_field', 0.0, 0.0, x, y, d0=d0, delta_l=steps)
    a = curve_coefficient(ex, ey)
    v, omega = quadratic_curve_command(ex, ey, alpha=cfg.alpha)
    v, omega = clip_to_limits(v, omega, cfg=cfg)
    return TrackerOutput('track', v, omega, x_ref, y_ref, ex=ex, ey=ey, a=a, d0=d0, delta_l=steps)
