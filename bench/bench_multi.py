r"""Several UGVs in one workspace: makespan, lockstep speed, real time (the fleet targets).

1. Makespan: each scenario world (``ispace worlds``) run with every NC aware of every other
   UGV, then with each NC keeping only the others within a sensing radius (the radius at
   which, over the full-awareness run, a UGV most often has exactly one other within it:
   ``experiments.multi.nearest_only_radius``; ``--sensing-radius`` fixes it), against the
   longest single-robot run of the same robots (each robot alone in the world, its
   obstacles kept, written to the output folder), for each ``--traffic`` scheme (default:
   rules and filter, side by side; the single-robot runs are the same for both). Targets:
   <= 2.0x and <= 3.0x.
2. Lockstep speed: the 5-UGV worlds, one run at a time, sim seconds per wall second, for
   each ``--traffic`` scheme. Target: >= 2.
3. ``--realtime`` with 5 UGVs at 5 Hz: frames processed per frame taken
   (``frames_keep_up``) and the capture-to-command times, the medians of the run's first
   and second half (a growing backlog shows as a later half slower than the first).

Every run has the experiments' camera noise (4) and start jitter (2 cm) from its seed.

    python bench/bench_multi.py                           # all three tables
    python bench/bench_multi.py --parts makespan --worlds antipodal5 crossing --seeds 2
    python bench/bench_multi.py --parts makespan --traffic filter
    python bench/bench_multi.py --parts lockstep realtime
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml

MAKESPAN_RATIO = 2.0  # full awareness, target
MAKESPAN_RATIO_NEAREST = 3.0  # nearest-neighbour awareness, target
LOCKSTEP_SPEED = 2.0  # sim s per wall s, target
KEEP_UP = 0.99  # frames processed per frame taken
HALF_GROWTH = 1.5  # the later half's median latency over the first's: no growing backlog
FIVE = ('antipodal5', 'fig28')  # the 5-UGV worlds


def _config(world: str | Path, out: Path, seed: int, args: argparse.Namespace,
            **options: Any) -> Any:
    from ispace_bringup.config import RunConfig

    return RunConfig(world=str(world), out=out, seed=seed, overwrite=True,
                     camera_noise=args.noise, start_jitter=args.jitter,
                     time_limit=args.time_limit, **options)


def _alone(world: str, robot_id: str, folder: Path) -> Path:
    """The world file of ``world`` with only ``robot_id`` (its obstacles kept)."""
    from ispace_sim.world import world_path

    doc = yaml.safe_load(world_path(world).read_text())
    doc['robots'] = [r for r in doc['robots'] if r['id'] == robot_id]
    doc['name'] = f'{world}_{robot_id}'
    path = folder / f'{world}_{robot_id}.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _runs(configs: list[Any], jobs: int) -> list[dict[str, Any]]:
    from ispace_experiments.run_pool import run_many

    def progress(done: int, total: int, s: dict[str, Any]) -> None:
        print(f'  run {done}/{total} {Path(s["out"]).name}: {s["reason"]}', file=sys.stderr,
              flush=True)

    return run_many(configs, workers=jobs, progress=progress)


def _fmt(v: Any, digits: int = 1) -> str:
    return '-' if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        f'{v:.{digits}f}'


def _mean(values: list[Any]) -> float:
    v = [float(x) for x in values if isinstance(x, (int, float)) and not isinstance(x, bool)]
    return statistics.fmean(v) if v else math.nan


def _count(pairs: list[Any], key: str) -> int:
    """The sum of a count of the summaries in (config, summary) pairs."""
    return sum(int(s.get(key) or 0) for _, s in pairs)


def _radius(world: str, summaries: list[dict[str, Any]], configs: list[Any]) -> float:
    """The nearest-only sensing radius [m] of a world from its full-awareness runs."""
    from ispace_experiments.common import Run
    from ispace_experiments.multi import nearest_only_radius, robot_paths

    runs = [Run({'world': world}, c.seed, c, s) for c, s in zip(configs, summaries, strict=True)]
    return nearest_only_radius([robot_paths(r)[1] for r in runs])


def makespan(args: argparse.Namespace, out: Path) -> list[dict[str, Any]]:
    """Part 1: the makespan table's rows."""
    from ispace_sim.world import load_world

    alone_dir = out / 'worlds'
    alone_dir.mkdir(parents=True, exist_ok=True)
    full, single = [], []
    for w in args.worlds:
        for seed in range(args.seeds):
            full += [_config(w, out / f'{w}_{traffic}_all_s{seed}', seed, args,
                             sensing_radius=0.0, traffic=traffic) for traffic in args.traffic]
            for r in load_world(w).robots:
                single.append((w, _config(_alone(w, r.id, alone_dir), out / f'{w}_{r.id}_s{seed}',
                                          seed, args)))
    done = _runs(full + [c for _, c in single], args.jobs)
    full_s, single_s = done[:len(full)], done[len(full):]
    nearest = []
    for w in args.worlds:
        for traffic in args.traffic:
            mine = [(c, s) for c, s in zip(full, full_s, strict=True)
                    if c.world == w and c.traffic == traffic]
            radius = args.sensing_radius or _radius(w, [s for _, s in mine],
                                                    [c for c, _ in mine])
            nearest += [replace(c, sensing_radius=radius,
                                out=Path(str(c.out).replace('_all_', '_near_')))
                        for c, _ in mine]
    near_s = _runs(nearest, args.jobs)
    rows = []
    for w in args.worlds:
        longest = [max((s.get('makespan_s') or math.nan) for (sw, c), s
                       in zip(single, single_s, strict=True) if sw == w and c.seed == seed)
                   for seed in range(args.seeds)]
        for traffic, (label, configs, sums, target) in itertools.product(
                args.traffic, (('all', full, full_s, MAKESPAN_RATIO),
                               ('nearest', nearest, near_s, MAKESPAN_RATIO_NEAREST))):
            mine = [(c, s) for c, s in zip(configs, sums, strict=True)
                    if c.world == w and c.traffic == traffic]
            ratios = [(s.get('makespan_s') or math.nan) / longest[c.seed] for c, s in mine]
            met = all(math.isfinite(x) and x <= target for x in ratios)
            rows.append({
                'world': w, 'UGVs': len(load_world(w).robots), 'traffic': traffic,
                'awareness': 'all' if label == 'all' else f'{mine[0][0].sensing_radius:g} m',
                'all arrived': f'{sum(bool(s.get("all_arrived")) for _, s in mine)}/{len(mine)}',
                'makespan [s]': _fmt(_mean([s.get('makespan_s') for _, s in mine])),
                'longest alone [s]': _fmt(_mean(longest)),
                'ratio': _fmt(_mean(ratios), 2), 'target': f'<= {target:g}',
                'met': 'yes' if met else 'no',
                'D_M [cm]': _fmt(min((s.get('min_robot_distance_cm') or math.inf)
                                     for _, s in mine)),
                'contacts r-r / r-o': f'{_count(mine, "robot_collisions")} / '
                                      f'{_count(mine, "obstacle_collisions")}',
                'stalls': sum(int(s.get('stalls') or 0) for _, s in mine),
                'reasons': ', '.join(sorted({str(s.get('reason')) for _, s in mine}))})
    return rows


def lockstep(args: argparse.Namespace, out: Path) -> list[dict[str, Any]]:
    """Part 2: the 5-UGV worlds in lockstep, one run at a time."""
    rows = []
    for w, traffic in itertools.product(FIVE, args.traffic):
        t0 = time.monotonic()
        s = _runs([_config(w, out / f'speed_{w}_{traffic}', 0, args, traffic=traffic)], 1)[0]
        outer = time.monotonic() - t0
        sim, wall = s.get('sim_time_s'), s.get('wall_time_s')
        speed = sim / wall if sim and wall else math.nan
        # where the wall time goes: every NC's perception and planner at their medians
        lat = s.get('latency_ms') or {}
        per_frame = (lat.get('perception') or 0.0) + (lat.get('planner') or 0.0)  # [ms]
        nc_share = (per_frame * len(s.get('robots') or {}) * (s.get('frames') or 0) / 1e3
                    / wall if wall else math.nan)
        rows.append({'world': w, 'traffic': traffic, 'reason': s.get('reason'),
                     'sim [s]': _fmt(sim),
                     'wall in run [s]': _fmt(wall), 'wall with start-up [s]': _fmt(outer),
                     'sim s per wall s': _fmt(speed, 2), 'target': f'>= {LOCKSTEP_SPEED:g}',
                     'met': 'yes' if speed >= LOCKSTEP_SPEED else 'no',
                     'perception + planner p50 per NC frame [ms]': _fmt(per_frame),
                     'their share of the wall': _fmt(nc_share, 2)})
    return rows


def _latency(figs: Any) -> tuple[str, str, bool]:
    """'p50 / p90 / max' and 'first / second half' of frame_latency_ms; no backlog."""
    if not isinstance(figs, dict) or figs.get('p50') is None:
        return '-', '-', False
    halves = figs.get('halves') or [math.nan, math.nan]
    steady = halves[1] <= HALF_GROWTH * halves[0] + 5.0
    return (f'{_fmt(figs["p50"])} / {_fmt(figs["p90"])} / {_fmt(figs["max"])}',
            f'{_fmt(halves[0])} / {_fmt(halves[1])}', bool(steady))


def realtime(args: argparse.Namespace, out: Path) -> list[dict[str, Any]]:
    """Part 3: the 5-UGV worlds with --realtime at 5 Hz, one at a time."""
    rows = []
    for w in FIVE:
        s = _runs([_config(w, out / f'realtime_{w}', 0, args, realtime=True,
                           camera_rate=5.0)], 1)[0]
        entries = [('all', s), *sorted((s.get('robots') or {}).items())]
        for who, figs in entries:
            if who != 'all' and 'frame_latency_ms' not in figs and 'frames_keep_up' not in figs:
                continue
            lat, halves, steady = _latency(figs.get('frame_latency_ms'))
            keep = figs.get('frames_keep_up')
            ok = steady and isinstance(keep, (int, float)) and keep >= KEEP_UP
            rows.append({'world': w, 'robot': who, 'reason': s.get('reason'),
                         'sim / wall [s]': f'{_fmt(s.get("sim_time_s"))} / '
                                           f'{_fmt(s.get("wall_time_s"))}',
                         'frames_keep_up': _fmt(keep, 3),
                         'capture-to-command p50 / p90 / max [ms]': lat,
                         'median 1st / 2nd half [ms]': halves,
                         'no growing backlog': 'yes' if ok else 'no'})
    return rows


def _table(title: str, rows: list[dict[str, Any]]) -> None:
    print(f'\n### {title}\n')
    if not rows:
        print('(no rows)')
        return
    keys = list(rows[0])
    print('| ' + ' | '.join(keys) + ' |')
    print('|' + '---|' * len(keys))
    for r in rows:
        print('| ' + ' | '.join(str(r[k]) for k in keys) + ' |')
    sys.stdout.flush()


def main() -> int:
    """Run the parts asked for and print their tables."""
    from ispace_sim.world import SCENARIO_NAMES

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--parts', nargs='+', default=['makespan', 'lockstep', 'realtime'],
                   choices=['makespan', 'lockstep', 'realtime'])
    p.add_argument('--worlds', nargs='+', default=list(SCENARIO_NAMES))
    p.add_argument('--seeds', type=int, default=1)
    p.add_argument('--traffic', nargs='+', default=['rules', 'filter'],
                   choices=['rules', 'filter', 'none'],
                   help='the traffic schemes of the makespan runs, side by side')
    p.add_argument('--jobs', type=int, default=2, help='makespan runs at once')
    p.add_argument('--time-limit', type=float, default=60.0, help='[s] of sim time')
    p.add_argument('--sensing-radius', type=float, default=0.0,
                   help='[m] of the nearest-neighbour runs (0: chosen per world)')
    p.add_argument('--noise', type=float, default=4.0, help='camera noise [grey levels]')
    p.add_argument('--jitter', type=float, default=0.02, help='start jitter [m]')
    p.add_argument('--out', type=Path, help='runs folder (default: a new temporary one)')
    args = p.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix='bench_multi_'))
    print(f'runs in {out}', file=sys.stderr)
    if 'makespan' in args.parts:
        _table('Makespan against the longest single-robot run', makespan(args, out))
    if 'lockstep' in args.parts:
        _table('5 UGVs in lockstep, one run at a time', lockstep(args, out))
    if 'realtime' in args.parts:
        _table('5 UGVs with --realtime at 5 Hz', realtime(args, out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
