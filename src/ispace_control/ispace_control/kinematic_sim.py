"""A closed-loop kinematic simulation of the controller (numpy, no ROS).

Used by the tests (the controller and its compensation in a loop that costs milliseconds).
It is not the project's closed-loop simulator (ispace_sim): the robot is an
ideal unicycle, the camera a noisy pose sampler, the network two fixed delays with
optional uniform jitter.

Loop: every 1 / camera_rate s the true pose (plus Gaussian noise) is captured; it reaches
the controller ``uplink_delay`` later (a frame older than one already processed is
dropped), the controller answers at once, and its command takes effect on the robot
``downlink_delay`` after that and holds until the next command arrives. Time advances in
``tick`` steps; motion within a tick is the exact unicycle arc.

Scenario field: the planner's harmonic potential field (``ispace_planner.harmonic.solve``,
eqs. 7, 9) on the obstacles inflated by the robot's clearance.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from ispace_common.geometry import cell_to_map, map_to_cell, nearest_cell
from ispace_planner.harmonic import solve
from numpy.typing import NDArray

from ispace_control.controller import Controller
from ispace_control.predictor import integrate_unicycle
from ispace_control.qcfpt import GuidanceField, field_direction


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A field, a start pose (x, y, yaw) [m, rad] and a goal (x, y) [m]."""

    field: GuidanceField
    start: tuple[float, float, float]
    goal: tuple[float, float]
    occupied: NDArray[np.bool_]


@dataclass(frozen=True, kw_only=True)
class LoopConfig:
    """The simulated camera and network.

    :param uplink_delay: capture -> controller [s].
    :param downlink_delay: controller -> robot [s].
    :param jitter: each message's delay is scaled by a uniform factor in [1 - j, 1 + j].
    :param pose_noise_xy: standard deviation of the measured position [m].
    :param pose_noise_yaw: standard deviation of the measured heading [rad].
    :param actuator_tau: first-order lag [s] of the robot's (v, omega) behind the command
        (0: ideal), a model error that the predictor does not know about.
    """

    uplink_delay: float = 0.0
    downlink_delay: float = 0.0
    jitter: float = 0.0
    camera_rate: float = 5.0
    pose_noise_xy: float = 0.0
    pose_noise_yaw: float = 0.0
    time_limit: float = 60.0
    tick: float = 0.01
    seed: int = 0
    actuator_tau: float = 0.0


@dataclass(frozen=True, kw_only=True)
class SimResult:
    """One run of the closed loop.

    :param total_time: first command effect -> arrival [s]; inf if it did not arrive.
    :param mean_error: mean distance [m] from the true position to the ideal path.
    :param max_error: the largest such distance [m].
    :param final_distance: distance [m] from the last position to the goal.
    :param trajectory: the true trajectory, rows (t, x, y, yaw).
    """

    arrived: bool
    total_time: float
    mean_error: float
    max_error: float
    final_distance: float
    trajectory: NDArray[np.float64]


@functools.lru_cache(maxsize=4)
def default_scenario(
    *, resolution: float = 0.0125, clearance: float = 0.2, reverse_start: bool = False
) -> Scenario:
    """A 4 m x 3 m workspace with two disc obstacles between start and goal.

    :param clearance: obstacle inflation [m] (body radius 0.12 m plus a margin).
    :param reverse_start: start facing away from the goal (the reversal manoeuvre).
    """
    w, h = round(4.0 / resolution), round(3.0 / resolution)
    rows, cols = np.mgrid[0:h, 0:w]
    x, y = cell_to_map(rows, cols, resolution)
    occupied = np.zeros((h, w), dtype=bool)
    for cx, cy, r in ((1.6, 1.45, 0.35), (2.6, 1.9, 0.3)):
        occupied |= np.hypot(x - cx, y - cy) <= r + clearance
    border = round(clearance / resolution)
    occupied[:border, :] = occupied[-border:, :] = True
    occupied[:, :border] = occupied[:, -border:] = True
    goal = (3.5, 1.5)
    hpf = solve(occupied, nearest_cell(goal[0], goal[1], resolution))
    field = GuidanceField(hpf.vx.astype(np.float32), hpf.vy.astype(np.float32), resolution)
    yaw = math.pi if reverse_start else 0.0
    return Scenario(field=field, start=(0.5, 1.4, yaw), goal=goal, occupied=occupied)


def follow_field(
    field: GuidanceField, start: tuple[float, float], *, goal: tuple[float, float],
    max_steps: int = 5000,
) -> NDArray[np.float64]:
    """The ideal path (N, 2) in map coordinates [m] from ``start`` by eq. (10) unit steps.

    The walk ends within one cell of ``goal``, where the field vanishes, or after
    ``max_steps``.
    """
    row, col = field.to_cell(*start)
    g_row, g_col = field.to_cell(*goal)
    points = [field.to_map(row, col)]
    for _ in range(max_steps):
        if math.hypot(row - g_row, col - g_col) < 1.0:
            points.append(goal)
            break
        d = field_direction(field, row, col)
        if d is None:
            break
        row, col = row + d[0], col + d[1]
        points.append(field.to_map(row, col))
    return np.asarray(points, dtype=float)


def distance_to_path(
    points: NDArray[np.float64], path: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance [m] from each point (N, 2) to the polyline ``path`` (M, 2)."""
    if len(path) == 1:
        offset = points - path[0]
        single: NDArray[np.float64] = np.hypot(offset[:, 0], offset[:, 1])
        return single
    a, b = path[:-1], path[1:]
    ab = b - a
    len2 = np.maximum((ab**2).sum(axis=1), 1e-18)
    out = np.empty(len(points))
    for start in range(0, len(points), 256):
        p = points[start : start + 256, None, :]
        t = np.clip(((p - a) * ab).sum(axis=2) / len2, 0.0, 1.0)
        d = p - (a + t[..., None] * ab)
        out[start : start + 256] = np.sqrt((d**2).sum(axis=2)).min(axis=1)
    return out


def simulate(controller: Controller, scenario: Scenario, *, loop: LoopConfig) -> SimResult:
    """Run the closed loop until arrival or ``loop.time_limit``.

    Arrival: the true position within the controller's goal_tolerance of the goal.
    """
    rng = np.random.default_rng(loop.seed)
    tol = controller.cfg.tracker.goal_tolerance
    controller.reset()

    def delayed(d: float) -> float:
        if loop.jitter > 0.0 and d > 0.0:
            return d * (1.0 + rng.uniform(-loop.jitter, loop.jitter))
        return d

    x, y, yaw = scenario.start
    v = omega = 0.0  # commanded
    v_act = w_act = 0.0  # actual (after the actuator lag)
    lag = 1.0 - math.exp(-loop.tick / loop.actuator_tau) if loop.actuator_tau > 0 else 1.0
    frames: list[tuple[float, float, tuple[float, float, float]]] = []  # (arrive, capture, pose)
    commands: list[tuple[float, float, float]] = []  # (arrive, v, omega)
    next_capture = 0.0
    last_capture = -math.inf
    first_effect: float | None = None
    arrived_at: float | None = None
    traj: list[tuple[float, float, float, float]] = []
    n_ticks = math.ceil(loop.time_limit / loop.tick)
    for k in range(n_ticks + 1):
        t = k * loop.tick
        traj.append((t, x, y, yaw))
        if math.hypot(x - scenario.goal[0], y - scenario.goal[1]) <= tol:
            arrived_at = t
            break
        if t + 1e-9 >= next_capture:
            meas = _measure((x, y, yaw), loop, rng)
            frames.append((t + delayed(loop.uplink_delay), t, meas))
            next_capture += 1.0 / loop.camera_rate
        due = [f for f in frames if f[0] <= t + 1e-9]
        if due:
            frames = [f for f in frames if f[0] > t + 1e-9]
            for _, capture, meas in sorted(due, key=lambda f: f[1]):
                if capture <= last_capture:
                    continue  # out of order: older than a frame already used
                last_capture = capture
                step = controller.step(meas, capture, now=t, guidance=scenario.field,
                                       goal=scenario.goal)
                commands.append((t + delayed(loop.downlink_delay), step.v, step.omega))
        due_c = [c for c in commands if c[0] <= t + 1e-9]
        if due_c:
            commands = [c for c in commands if c[0] > t + 1e-9]
            _, v, omega = max(due_c, key=lambda c: c[0])
            if first_effect is None:
                first_effect = t
        v_act += lag * (v - v_act)
        w_act += lag * (omega - w_act)
        x, y, yaw = integrate_unicycle((x, y, yaw), v=v_act, omega=w_act, dt=loop.tick)
    return _result(scenario, traj, arrived_at, first_effect)


def _measure(pose: tuple[float, float, float], loop: LoopConfig,
             rng: np.random.Generator) -> tuple[float, float, float]:
    """The camera's pose: the true one plus the loop's Gaussian noise (x, y, then yaw)."""
    x, y, yaw = pose
    return (
        x + rng.normal(0.0, loop.pose_noise_xy) if loop.pose_noise_xy else x,
        y + rng.normal(0.0, loop.pose_noise_xy) if loop.pose_noise_xy else y,
        yaw + rng.normal(0.0, loop.pose_noise_yaw) if loop.pose_noise_yaw else yaw,
    )


def _result(scenario: Scenario, traj: list[tuple[float, float, float, float]],
            arrived_at: float | None, first_effect: float | None) -> SimResult:
    """The figures of a run from its trajectory rows (t, x, y, yaw)."""
    traj_arr = np.asarray(traj, dtype=float)
    path = follow_field(scenario.field, scenario.start[:2], goal=scenario.goal)
    err = distance_to_path(traj_arr[:, 1:3], path)
    final = math.hypot(traj_arr[-1, 1] - scenario.goal[0], traj_arr[-1, 2] - scenario.goal[1])
    total = (arrived_at - (first_effect or 0.0)) if arrived_at is not None else math.inf
    return SimResult(arrived=arrived_at is not None, total_time=total,
                     mean_error=float(err.mean()), max_error=float(err.max()),
                     final_distance=final, trajectory=traj_arr)


def collided(scenario: Scenario, trajectory: NDArray[np.float64]) -> bool:
    """Whether the trajectory's centre left the map or entered an inflated obstacle cell.

    The obstacles are inflated by the clearance, so this is a body contact with a margin.
    """
    f = scenario.field
    sub_rows, sub_cols = map_to_cell(trajectory[:, 1], trajectory[:, 2], f.resolution,
                                     origin=f.origin)
    rows, cols = np.rint(sub_rows).astype(int), np.rint(sub_cols).astype(int)
    h, w = scenario.occupied.shape
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    if not inside.all():
        return True
    return bool(scenario.occupied[rows, cols].any())
