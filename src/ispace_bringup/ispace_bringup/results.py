"""A run's results folder and summary, and the ending both runners share (no ROS imports).

The folder holds ``trajectory.csv`` (every ground-truth sample with the NC's estimate, the
delivered command and the distance to the ideal path), ``ideal_path.csv``,
``summary.json`` (see README.md), ``overlay.png`` and ``error.png``.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from ispace_common.image_codec import write_image_file
from ispace_sim.world import World
from numpy.typing import NDArray

from ispace_bringup.config import RunConfig
from ispace_bringup.evaluation import (
    arrival_index,
    clearance,
    discrete_curvature,
    distance_to_polyline,
)
from ispace_bringup.graph import Placed
from ispace_bringup.overlay import draw_overlay, plot_error
from ispace_bringup.run_state import RunState

Log = Callable[[str], None]
# (fully qualified node name, last part of the topic name or 'timer') -> durations [s]
CallbackTimes = Mapping[tuple[str, str], Sequence[float]]
# event -> capture stamp [ns] -> (sim time, wall time) [s] of its first arrival (the monitor)
Arrivals = Mapping[str, Mapping[int, tuple[float, float]]]


def _quantile_ms(values: Sequence[float], q: float) -> float:
    return round(float(np.quantile(values, q)) * 1e3, 3) if values else 0.0


def stage_latency(times: CallbackTimes, stages: Sequence[Placed], *,
                  q: float) -> dict[str, float]:
    """The ``q`` quantile [ms] of each stage's work, their total, by stage name.

    A stage's figure is the sum over its work callbacks (see the graph's ``work``).
    """
    out = {p.entry.name: round(sum(_quantile_ms(times.get((p.fqn, key), []), q)
                                   for key in p.entry.work), 3) for p in stages}
    out['total'] = round(sum(out.values()), 3)
    return out


def latency_figures(times: CallbackTimes, stages: Sequence[Placed],
                    frames: Sequence[float]) -> dict[str, Any]:
    """The summary's ``latency_ms`` (medians) and ``latency_p90_ms`` of one process.

    Each stage's figure is its work callbacks' time; ``stages`` their sum, ``command_path``
    that sum without the stages off the command's way; ``total`` the quantile of each
    frame's own capture-to-command time (``frames``, :func:`frame_latency`).
    """
    latency = stage_latency(times, stages, q=0.5)
    off_path = [latency[p.entry.name] for p in stages if not p.entry.command_path]
    latency['command_path'] = round(latency['total'] - sum(off_path), 3)
    # The tail: frames whose edge map changed make the planner re-solve.
    p90 = stage_latency(times, stages, q=0.9)
    out: dict[str, Any] = {}
    for key, figures, q in (('latency_ms', latency, 0.5), ('latency_p90_ms', p90, 0.9)):
        out[key] = {**figures, 'total': _quantile_ms(frames, q) if frames else None,
                    'stages': figures['total']}
    return out


def frame_latency(arrivals: Arrivals, ticks: Mapping[int, float], *, uplink_holds: bool,
                  downlink_holds: bool,
                  stepping: Mapping[int, float] | None = None) -> list[float]:
    """Each commanded frame's capture-to-command time [s] of wall clock, in stamp order.

    From the wall time its capture tick (the /clock tick of its stamp) was heard to the
    wall time its command was heard on the robot's ``cmd_vel``. A link that holds messages
    (a delay or a jitter) is left out: for the uplink the time from the frame's arrival at
    the relay (the site's stream) to the tick at which the relay released it (the tick of
    its arrival at the NC), for the downlink the time from ``nc/cmd_vel`` on. A frame not
    seen at every point it needs is not counted.

    :param ticks: sim time [ns] of each /clock tick -> wall time [s] it was heard.
    :param stepping: lockstep: sim time [ns] of each tick -> wall time [s] spent stepping
        the simulation up to it (with the executor's last look for ready callbacks before
        each step), left out too: each hop between nodes waits for the next tick there, and
        the steps are the simulated world's time, not the NC's.
    """
    out = []
    frame, image = arrivals.get('frame', {}), arrivals.get('image', {})
    sent, delivered = arrivals.get('sent', {}), arrivals.get('delivered', {})

    def span(a: tuple[int, float], b: tuple[int, float]) -> float | None:
        """Wall time from point a to point b, each (tick [ns], wall [s]), less the steps."""
        if stepping is None:
            return b[1] - a[1]
        if a[0] not in stepping or b[0] not in stepping:
            return None
        return b[1] - a[1] - (stepping[b[0]] - stepping[a[0]])

    def point(times: Mapping[int, tuple[float, float]], stamp: int) -> tuple[int, float]:
        sim, wall = times[stamp]
        return round(sim * 1e9), wall

    for stamp in sorted(delivered):
        if stamp not in ticks:
            continue
        start = (stamp, ticks[stamp])
        spans: list[float | None] = []
        if uplink_holds:
            if stamp not in frame or stamp not in image:
                continue
            released = point(image, stamp)[0]
            if released not in ticks:
                continue
            spans.append(span(start, point(frame, stamp)))
            start = (released, ticks[released])
        if downlink_holds:
            if stamp not in sent:
                continue
            spans.append(span(start, point(sent, stamp)))
        else:
            spans.append(span(start, point(delivered, stamp)))
        if all(d is not None for d in spans):
            out.append(sum(d for d in spans if d is not None))
    return out


def frame_latency_figures(frames: Sequence[float]) -> dict[str, Any]:
    """The summary's ``frame_latency_ms``: quantiles of :func:`frame_latency`'s times.

    ``halves``: the medians of the first and of the second half of the frames (a backlog
    that grows makes the second the larger).
    """
    if not frames:
        return {'p50': None, 'p90': None, 'max': None, 'n': 0, 'halves': None}
    half = len(frames) // 2
    halves = ([_quantile_ms(frames[:half], 0.5), _quantile_ms(frames[half:], 0.5)]
              if half else None)
    return {'p50': _quantile_ms(frames, 0.5), 'p90': _quantile_ms(frames, 0.9),
            'max': round(max(frames) * 1e3, 3), 'n': len(frames), 'halves': halves}


def planner_figures(stats: Mapping[str, object] | None) -> dict[str, Any]:
    """The summary's planner keys from its solve figures (``PlannerNode.solve_stats``).

    ``planner_incremental_share``: of the new edge maps solved, the share re-solved from the
    last field ('unchanged' or 'corrected'); ``planner_skipped_maps``: byte-identical maps
    not solved; ``planner_solves``: new maps solved by kind; ``planner_ms``: every solve's
    time, median and p90. None (or empty) without figures.
    """
    stats = stats or {}
    kinds = {key.removeprefix('maps_'): int(str(v)) for key, v in stats.items()
             if key.startswith('maps_') and key != 'maps_skipped'}
    solved = sum(kinds.values())
    incremental = kinds.get('unchanged', 0) + kinds.get('corrected', 0)

    def ms(key: str) -> float | None:
        value = str(stats.get(key, ''))
        return round(float(value), 3) if value else None

    skipped = stats.get('maps_skipped')
    return {'planner_incremental_share': round(incremental / solved, 4) if solved else None,
            'planner_skipped_maps': int(str(skipped)) if skipped is not None else None,
            'planner_solves': kinds,
            'planner_ms': {'p50': ms('solve_ms_p50'), 'p90': ms('solve_ms_p90')}}


def keep_up(frames: int | None, processed: int | None) -> float | None:
    """The summary's ``frames_keep_up``: frames the NC's perception processed per frame taken."""
    if processed is None or frames is None or frames <= 0:
        return None
    return round(processed / frames, 4)


def stamp_keep_up(stamps: Iterable[int], rate: float) -> float | None:
    """``frames_keep_up`` from the capture stamps [ns] of the frames perception processed.

    Their number over the frames a camera at ``rate`` [Hz] captures from the first of them to
    the last (None: fewer than two), so that frames before the perception process started
    or after the run ended do not count, nor frames of the site's best-effort stream the
    watching process missed.
    """
    seen = sorted(set(stamps))
    if len(seen) < 2:
        return None
    captured = round((seen[-1] - seen[0]) * 1e-9 * rate) + 1
    return round(len(seen) / captured, 4)


def _gaps(arrivals: Arrivals, first: str | None, then: str, *, clock: int,
          minus: float = 0.0) -> list[float]:
    """Per capture stamp: its arrival at ``then`` minus its arrival at ``first`` [s].

    :param first: None: the capture stamp itself (sim time).
    :param clock: 0 for sim time, 1 for wall time.
    :param minus: subtracted from each gap (a link's set delay).
    """
    later = arrivals.get(then, {})
    if first is None:
        return [t[0] - stamp * 1e-9 - minus for stamp, t in later.items()]
    earlier = arrivals.get(first, {})
    return [t[clock] - earlier[stamp][clock] - minus for stamp, t in later.items()
            if stamp in earlier]


def capture_to_command(arrivals: Arrivals) -> dict[str, float | int | None]:
    """The summary's ``capture_to_command_ms``: frame capture to its command at the robot.

    From each ``cmd_vel`` stamp (its pose's capture time) to its arrival, in sim time, so
    the links' delays are in it: median, p90, max and how many commands.
    """
    ages = _gaps(arrivals, None, 'delivered', clock=0)
    if not ages:
        return {'p50': None, 'p90': None, 'max': None, 'n': 0}
    return {'p50': _quantile_ms(ages, 0.5), 'p90': _quantile_ms(ages, 0.9),
            'max': round(max(ages) * 1e3, 3), 'n': len(ages)}


def stamp_latency(arrivals: Arrivals, *, uplink_delay: float, downlink_delay: float,
                  frames: Sequence[float]) -> dict[str, Any]:
    """``latency_ms`` and ``latency_p90_ms`` of a run with one process per node.

    Each stage's figure is what it adds to a frame's way beyond the link delays set, from
    the arrivals of one capture stamp at consecutive stages: ``uplink`` (render, relay and
    transport: capture to the NC's image, less the uplink delay; sim time, to the /clock
    period), ``perception`` (image to pose), ``planner`` (edge map to field), ``control``
    (pose to ``nc/cmd_vel``), ``downlink`` (``nc/cmd_vel`` to ``cmd_vel``, less the downlink
    delay), their sum ``stages`` and ``command_path`` (without the planner, which is off the
    command's way); ``total`` the quantile of each frame's own capture-to-command time
    (``frames``, :func:`frame_latency`). None: no stamp seen at both ends.
    """
    stages = {
        'uplink': _gaps(arrivals, None, 'image', clock=0, minus=uplink_delay),
        'perception': _gaps(arrivals, 'image', 'pose', clock=1),
        'planner': _gaps(arrivals, 'edges', 'field', clock=1),
        'control': _gaps(arrivals, 'pose', 'sent', clock=1),
        'downlink': _gaps(arrivals, 'sent', 'delivered', clock=0, minus=downlink_delay),
    }
    out: dict[str, Any] = {}
    for key, q in (('latency_ms', 0.5), ('latency_p90_ms', 0.9)):
        figures: dict[str, float | None] = {
            name: _quantile_ms(gaps, q) if gaps else None for name, gaps in stages.items()}
        total = round(sum(v for v in figures.values() if v is not None), 3)
        figures['total'] = _quantile_ms(frames, q) if frames else None
        figures['command_path'] = round(total - (figures['planner'] or 0.0), 3)
        figures['stages'] = total
        out[key] = figures
    return out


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


def min_clearance_cm(positions: NDArray[np.float64], geometry: World | None) -> float | None:
    """The summary's ``min_clearance_cm``: the least clearance of the first robot's body.

    Over every ground-truth sample, from the world's true obstacles and walls; None without
    the world or samples.
    """
    if geometry is None or not len(positions) or not geometry.robots:
        return None
    gap = clearance(positions, geometry, radius=geometry.robots[0].body_radius)
    return round(float(gap.min()) * 100, 2)


def write_results(config: RunConfig, state: RunState, *, out: Path, reason: str,
                  extra: Mapping[str, Any], geometry: World | None = None) -> dict[str, Any]:
    """trajectory.csv, ideal_path.csv, summary.json, overlay.png, error.png; the summary.

    :param extra: the runner's own figures, placed before ``out`` in the summary.
    :param geometry: the world as run, for ``min_clearance_cm`` (None: null).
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
    summary = {
        'reached': reason == 'arrived',
        'reason': reason,
        'unreachable': reason == 'unreachable',
        'total_time_s': (round(samples[arrive].t - t0, 3) if arrive is not None else None),
        'mean_error_cm': round(float(finite.mean()) * 100, 3) if len(finite) else None,
        'max_error_cm': round(float(finite.max()) * 100, 3) if len(finite) else None,
        'collisions': state.collisions,
        'min_clearance_cm': min_clearance_cm(pos, geometry),
        'frames': state.frames,
        'commands': state.commands,
        'moved_m': round(float(np.linalg.norm(pos - start_xy, axis=1).max()), 4)
        if len(pos) else 0.0,
        'mean_abs_curvature': round(float(np.abs(curvature).mean()), 4) if len(curvature)
        else 0.0,
        'world': config.world,
        'goal': list(state.goal),
        'delay_s': {'uplink': config.uplink_delay, 'downlink': config.downlink_delay},
        'jitter_s': config.jitter,
        'loss': config.loss,
        'nc': config.nc,
        'seed': config.seed,
        'camera_noise': config.camera_noise,
        'start_jitter_m': config.start_jitter,
        'start': ([round(float(v), 4) for v in geometry.robots[0].start]
                  if geometry is not None and geometry.robots else None),
        'sim_time_s': round(samples[-1].t, 3) if samples else 0.0,
        **({'plan_points': state.plan_points} if state.plan_points is not None else {}),
        **extra,
        'out': str(out),
    }
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    if state.last_frame is not None:
        img = draw_overlay(state.last_frame, state.resolution, edges=state.last_edges,
                           field=state.last_field, ideal_path=ideal, trajectory=pos,
                           goal=state.goal)
        write_image_file(out / 'overlay.png', img)
    times = table[:, 0] - t0
    plot_error(out / 'error.png', times=times[moving], error_cm=err[moving] * 100,
               title=f'{config.world}, delay {config.uplink_delay + config.downlink_delay:.2f}'
               f' s, {summary["reason"]}')
    return summary


def conclude(config: RunConfig, state: RunState, *, out: Path, reason: str, world: str,
             extra: Mapping[str, Any], log: Log, how: str = '',
             geometry: World | None = None) -> dict[str, Any]:
    """The end of every run: the results folder, one log line; the summary.

    :param extra: the runner's figures, with ``wall_time_s``.
    :param how: said after the wall time in the log line (how the nodes ran).
    :param geometry: the world as run (see :func:`write_results`).
    """
    summary = write_results(config, state, out=out, reason=reason, extra=extra,
                            geometry=geometry)
    log(f'{world}: {reason} after {summary["sim_time_s"]:.1f} s sim '
        f'({extra["wall_time_s"]:.1f} s wall{how}); results in {out}')
    return summary
