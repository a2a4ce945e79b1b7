"""The results of a run with several robots (no ROS imports).

Each robot's trajectory.csv, ideal_path.csv and error.png go in ``out/<id>/``
(:func:`~ispace_bringup.results.robot_results`); the run's folder gets summary.json (each
robot's figures under ``robots`` and the fleet's: all arrived, makespan, contacts, stalls,
D_M), ``min_distance.csv`` and ``min_distance.png`` (D_M over time, paper Figs. 28, 29) and
``overlay.png`` with every robot's paths.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from ispace_common.image_codec import write_image_file
from ispace_evaluation.metrics import aligned_positions, min_pairwise_distance
from ispace_evaluation.overlay import draw_fleet, plot_min_distance
from ispace_sim.world import World

from ispace_bringup.config import RunConfig
from ispace_bringup.results import fleet_keys, robot_results, run_keys
from ispace_bringup.run_state import RunState, unreachable_held


def robot_reason(state: RunState, config: RunConfig, *, run_reason: str, now: float) -> str:
    """Why one robot's part of a run ended: 'arrived', 'unreachable' or the run's reason."""
    if state.arrived_at is not None:
        return 'arrived'
    return 'unreachable' if unreachable_held(state, config, now=now) else run_reason


def write_fleet_results(config: RunConfig, states: Mapping[str, RunState], *, out: Path,
                        reason: str, extra: Mapping[str, Any],
                        geometry: World) -> dict[str, Any]:
    """Every robot's folder, and the fleet's summary.json, D_M files and overlay.

    With several robots the top-level keys a one-robot run reports for its robot are the
    fleet's: ``reached`` (all arrived), ``total_time_s`` (the makespan), ``mean_error_cm``
    (the mean of the robots'), ``max_error_cm`` and ``collisions`` (every contact).
    """
    now = max((s.samples[-1].t for s in states.values() if s.samples), default=0.0)
    robots: dict[str, dict[str, Any]] = {}
    positions = {}
    for rid, state in states.items():
        folder = out / rid
        folder.mkdir(exist_ok=True)
        why = robot_reason(state, config, run_reason=reason, now=now)
        robots[rid], positions[rid] = robot_results(
            config, state, out=folder, reason=why, geometry=geometry,
            title=f'{rid}, {config.world}, delay '
            f'{config.uplink_delay + config.downlink_delay:.2f} s, {why}')
    times, aligned = aligned_positions({rid: s.samples.table() for rid, s in states.items()})
    d_m = min_pairwise_distance(aligned) if len(times) else np.zeros(0)
    np.savetxt(out / 'min_distance.csv', np.column_stack([times, d_m]), delimiter=',',
               header='t,d_m', comments='', fmt='%.5f')
    radii = sorted(s.body_radius for s in states.values())
    plot_min_distance(out / 'min_distance.png', times=times, distance_m=d_m,
                      contact_m=radii[0] + radii[1],
                      title=f'{config.world}: {len(states)} UGVs, {reason}')
    fleet = fleet_keys(robots, min_distance_cm=round(float(d_m.min()) * 100, 2)
                       if len(d_m) else None)
    means = [r['mean_error_cm'] for r in robots.values() if r['mean_error_cm'] is not None]
    maxes = [r['max_error_cm'] for r in robots.values() if r['max_error_cm'] is not None]
    clearances = [r['min_clearance_cm'] for r in robots.values()
                  if r['min_clearance_cm'] is not None]
    summary = {
        'reached': fleet['all_arrived'],
        'reason': reason,
        'unreachable': reason == 'unreachable',
        'total_time_s': fleet['makespan_s'],
        'mean_error_cm': round(float(np.mean(means)), 3) if means else None,
        'max_error_cm': max(maxes) if maxes else None,
        'collisions': fleet['robot_collisions'] + fleet['obstacle_collisions'],
        'min_clearance_cm': min(clearances) if clearances else None,
        'frames': next(iter(states.values())).frames,
        'commands': sum(r['commands'] for r in robots.values()),
        **run_keys(config),
        'sim_time_s': round(now, 3),
        'robots': robots,
        **fleet,
        **extra,
        'out': str(out),
    }
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    first = next(iter(states.values()))
    if first.last_frame is not None:
        img = draw_fleet(first.last_frame, first.resolution,
                         trajectories=[positions[rid] for rid in states],
                         ideal_paths=[s.ideal for s in states.values()],
                         goals=[s.goal for s in states.values()])
        write_image_file(out / 'overlay.png', img)
    return summary
