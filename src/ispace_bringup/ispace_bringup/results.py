"""A run's results folder and summary, and the ending both runners share (no ROS imports).

The folder holds ``trajectory.csv`` (every ground-truth sample with the NC's estimate, the
delivered command and the distance to the ideal path), ``ideal_path.csv``,
``summary.json`` (see README.md), ``overlay.png`` and ``error.png``; with several robots
:mod:`ispace_bringup.fleet_results` writes them. The latency figures are
:mod:`ispace_evaluation.latency`'s.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from ispace_common.image_codec import write_image_file
from ispace_evaluation.metrics import (
    arrival_index,
    clearance,
    discrete_curvature,
    distance_to_polyline,
    stall_spans,
)
from ispace_evaluation.overlay import draw_overlay, plot_error
from ispace_sim.world import World
from numpy.typing import NDArray

from ispace_bringup.config import RunConfig
from ispace_bringup.run_state import RunState

Log = Callable[[str], None]


def _write_trajectory(path: Path, state: RunState, err: NDArray[np.float64]) -> None:
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['t', 'x', 'y', 'theta', 'est_x', 'est_y', 'est_theta', 'cmd_v', 'cmd_omega',
                    'error_m'])
        for s, e in zip(state.samples, err, strict=True):
            est = s.est if s.est is not None else (math.nan,) * 3
            w.writerow([f'{s.t:.4f}', f'{s.x:.5f}', f'{s.y:.5f}', f'{s.theta:.5f}',
                        *(f'{v:.5f}' for v in est), f'{s.cmd[0]:.4f}', f'{s.cmd[1]:.4f}',
                        f'{e:.5f}'])


def min_clearance_cm(positions: NDArray[np.float64], geometry: World | None, *,
                     radius: float | None = None) -> float | None:
    """The summary's ``min_clearance_cm``: the least clearance of a robot's body.

    Over every ground-truth sample, from the world's true obstacles and walls; None without
    the world or samples.

    :param radius: the body's radius [m]; None: the first robot's.
    """
    if geometry is None or not len(positions) or not geometry.robots:
        return None
    body = geometry.robots[0].body_radius if radius is None else radius
    gap = clearance(positions, geometry, radius=body)
    return round(float(gap.min()) * 100, 2)


# The stall rule: slower than STALL_FRACTION of the top speed for STALL_HOLD [s].
STALL_FRACTION = 0.2
STALL_HOLD = 3.0  # [s]


def robot_results(config: RunConfig, state: RunState, *, out: Path, reason: str,
                  geometry: World | None, title: str) -> tuple[dict[str, Any],
                                                                NDArray[np.float64]]:
    """One robot's trajectory.csv, ideal_path.csv and error.png in ``out``; its figures.

    :param reason: why this robot's part of the run ended.
    :returns: its summary figures, and its positions [m] (one row per sample).
    """
    ideal = state.ideal if state.ideal is not None else np.zeros((0, 2))
    t0 = state.first_command_t if state.first_command_t is not None else 0.0
    samples = state.samples
    table = samples.table()
    pos = table[:, 1:3]
    err = distance_to_polyline(pos, ideal) if len(ideal) else np.full(len(pos), np.nan)
    # The error of the run: from the first command to the end (arrival or the limit).
    arrive = arrival_index(pos, state.goal, tolerance=config.goal_tolerance) if len(pos) else None
    moving = table[:, 0] >= t0
    if arrive is not None:
        moving[arrive + 1:] = False
    run_err = err[moving] if len(err) else err
    start_xy = pos[0] if len(pos) else np.zeros(2)
    _write_trajectory(out / 'trajectory.csv', state, err)
    np.savetxt(out / 'ideal_path.csv', ideal, delimiter=',', header='x,y', comments='',
               fmt='%.5f')
    curvature = discrete_curvature(pos)
    finite = run_err[np.isfinite(run_err)] if len(run_err) else run_err
    stalls = (stall_spans(table[:, 0], pos, goal=state.goal, tolerance=config.goal_tolerance,
                          max_speed=state.max_speed, after=t0, fraction=STALL_FRACTION,
                          hold=STALL_HOLD) if state.first_command_t is not None else [])
    figures = {
        'reached': reason == 'arrived',
        'reason': reason,
        'unreachable': reason == 'unreachable',
        'total_time_s': (round(samples[arrive].t - t0, 3) if arrive is not None else None),
        'mean_error_cm': round(float(finite.mean()) * 100, 3) if len(finite) else None,
        'max_error_cm': round(float(finite.max()) * 100, 3) if len(finite) else None,
        'collisions': state.collisions,
        'robot_collisions': state.robot_collisions,
        'obstacle_collisions': state.collisions - state.robot_collisions,
        'min_clearance_cm': min_clearance_cm(pos, geometry, radius=state.body_radius),
        'stalls': len(stalls),
        'stalled_s': round(sum(end - begin for begin, end in stalls), 3),
        'commands': state.commands,
        'moved_m': round(float(np.linalg.norm(pos - start_xy, axis=1).max()), 4)
        if len(pos) else 0.0,
        'mean_abs_curvature': round(float(np.abs(curvature).mean()), 4) if len(curvature)
        else 0.0,
        'goal': list(state.goal),
        'start': [round(float(v), 4) for v in table[0, 1:4]] if len(table) else None,
        'arrival_s': round(samples[arrive].t, 3) if arrive is not None else None,
        'first_command_s': (round(state.first_command_t, 3)
                            if state.first_command_t is not None else None),
        **({'plan_points': state.plan_points} if state.plan_points is not None else {}),
        **state.figures,
    }
    times = table[:, 0] - t0
    plot_error(out / 'error.png', times=times[moving], error_cm=err[moving] * 100, title=title)
    return figures, pos


def run_keys(config: RunConfig) -> dict[str, Any]:
    """The summary's description of the run's options."""
    return {
        'world': config.world,
        'delay_s': {'uplink': config.uplink_delay, 'downlink': config.downlink_delay},
        'jitter_s': config.jitter,
        'loss': config.loss,
        'nc': config.nc,
        'seed': config.seed,
        'camera_noise': config.camera_noise_std,
        'start_jitter_m': config.start_jitter,
        'sensing_radius_m': config.sensing_radius, 'traffic': config.traffic,
        'cameras': config.cameras,
        'calibration': None if config.calibration is None else str(config.calibration),
    }


def fleet_keys(robots: Mapping[str, Mapping[str, Any]], *,
               min_distance_cm: float | None) -> dict[str, Any]:
    """The summary's fleet keys from each robot's figures (:func:`robot_results`).

    :param min_distance_cm: D_M over the run (None with one robot).
    """
    all_arrived = all(r['reached'] for r in robots.values())
    starts = [r['first_command_s'] for r in robots.values() if r['first_command_s'] is not None]
    makespan = (round(max(r['arrival_s'] for r in robots.values()) - min(starts), 3)
                if all_arrived and starts else None)
    return {
        'all_arrived': all_arrived,
        'arrived': sum(bool(r['reached']) for r in robots.values()),
        'makespan_s': makespan,
        'min_robot_distance_cm': min_distance_cm,
        # a contact of two robots is counted by both
        'robot_collisions': sum(r['robot_collisions'] for r in robots.values()) // 2,
        'obstacle_collisions': sum(r['obstacle_collisions'] for r in robots.values()),
        'stalls': sum(r['stalls'] for r in robots.values()),
    }


def write_results(config: RunConfig, state: RunState, *, out: Path, reason: str,
                  extra: Mapping[str, Any], geometry: World | None = None) -> dict[str, Any]:
    """trajectory.csv, ideal_path.csv, summary.json, overlay.png, error.png; the summary.

    :param extra: the runner's own figures, placed before ``out`` in the summary.
    :param geometry: the world as run, for ``min_clearance_cm`` (None: null).
    """
    title = f'{config.world}, delay {config.uplink_delay + config.downlink_delay:.2f} s, {reason}'
    figures, pos = robot_results(config, state, out=out, reason=reason, geometry=geometry,
                                 title=title)
    rid = geometry.robots[0].id if geometry is not None and geometry.robots else 'ugv0'
    own = {k: figures[k] for k in ('reached', 'reason', 'unreachable', 'total_time_s',
                                   'mean_error_cm', 'max_error_cm', 'collisions',
                                   'min_clearance_cm')}
    summary = {
        **own,
        'frames': state.frames,
        'commands': state.commands,
        'moved_m': figures['moved_m'],
        'mean_abs_curvature': figures['mean_abs_curvature'],
        **run_keys(config),
        'goal': list(state.goal),
        'start': ([round(float(v), 4) for v in geometry.robots[0].start]
                  if geometry is not None and geometry.robots else None),
        'sim_time_s': round(state.samples[-1].t, 3) if state.samples else 0.0,
        **({'plan_points': state.plan_points} if state.plan_points is not None else {}),
        'robots': {rid: figures},
        **fleet_keys({rid: figures}, min_distance_cm=None),
        **extra,
        'out': str(out),
    }
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    if state.last_frame is not None:
        ideal = state.ideal if state.ideal is not None else np.zeros((0, 2))
        img = draw_overlay(state.last_frame, state.resolution, edges=state.last_edges,
                           field=state.last_field, ideal_path=ideal, trajectory=pos,
                           goal=state.goal)
        write_image_file(out / 'overlay.png', img)
    return summary


def conclude(config: RunConfig, state: RunState | Mapping[str, RunState], *, out: Path,
             reason: str, world: str, extra: Mapping[str, Any], log: Log, how: str = '',
             geometry: World | None = None) -> dict[str, Any]:
    """The end of every run: the results folder, one log line; the summary.

    :param state: the robot's state, or each robot's by id (several robots:
        :func:`~ispace_bringup.fleet_results.write_fleet_results`, which needs ``geometry``).
    :param extra: the runner's figures, with ``wall_time_s``.
    :param how: said after the wall time in the log line (how the nodes ran).
    :param geometry: the world as run (see :func:`write_results`).
    """
    if isinstance(state, Mapping) and len(state) > 1:
        from ispace_bringup.fleet_results import write_fleet_results

        if geometry is None:
            raise ValueError('the results of several robots need the world')
        summary = write_fleet_results(config, state, out=out, reason=reason, extra=extra,
                                      geometry=geometry)
        arrived = f' ({summary["arrived"]} of {len(state)} arrived)'
    else:
        one = next(iter(state.values())) if isinstance(state, Mapping) else state
        summary = write_results(config, one, out=out, reason=reason, extra=extra,
                                geometry=geometry)
        arrived = ''
    log(f'{world}: {reason}{arrived} after {summary["sim_time_s"]:.1f} s sim '
        f'({extra["wall_time_s"]:.1f} s wall{how}); results in {out}')
    return summary
