r"""Closed-loop figures: lockstep runs of `ispace run`, one table row per condition.

Default: the targets table of the issue "The loop at camera rate" (item 5): the default,
cluttered and corridor worlds, 5 seeds each, at no delay, 0.3 s, 0.6 s, and 1.2 s with 0.2 s
jitter and 10 % loss on both links (0.3 and 0.6 s without either: the pure delay). Every run
has the camera noise on and its start moved by up to 2 cm, both from its seed, so the seeds
differ. ``--modes`` adds a table per compensation mode. Every run is a lockstep run, so the
figures do not depend on the machine; runs go two at a time (``--jobs``), each in its own
process.

    python bench/bench_closed_loop.py                 # targets table
    python bench/bench_closed_loop.py --worlds cluttered --seeds 2 --delays 0 1.2
    python bench/bench_closed_loop.py --modes none gsm predictor \
        --worlds default --seeds 2 --delays 0 0.3 0.6 1.2
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

# The hard condition: at and above this total delay, the links jitter and lose messages.
HARD_DELAY = 1.2  # [s]
HARD_JITTER = 0.2  # [s], uniform, on each link
HARD_LOSS = 0.1  # on each link
# The targets at the hard condition.
MAX_ERROR_CM = 5.0
TIME_RATIO = 1.25


def one_run(args: tuple[Any, ...]) -> dict[str, Any]:
    """One lockstep run of (world, delay, jitter, loss, seed, mode, options, out)."""
    from ispace_bringup.system import RunConfig, run

    world, delay, jitter, loss, seed, mode, opts, out = args
    config = RunConfig(world=world, uplink_delay=delay / 2, downlink_delay=delay / 2,
                       jitter=jitter, loss=loss, seed=seed, compensation=mode,
                       time_limit=opts['time_limit'], camera_noise=opts['camera_noise'],
                       start_jitter=opts['start_jitter'], out=Path(out), overwrite=True,
                       params_file=Path(opts['params']) if opts['params'] else None)
    s = run(config, log=lambda _: None)
    return {**s, 'world': world, 'delay': delay, 'mode': mode or 'default', 'seed': seed}


def _quiet() -> None:
    """A worker's standard error to /dev/null: the nodes' logs would bury the table."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)


def _conditions(delays: list[float]) -> list[tuple[float, float, float]]:
    return [(d, HARD_JITTER, HARD_LOSS) if d >= HARD_DELAY else (d, 0.0, 0.0) for d in delays]


def _spread(values: list[float], fmt: str = '.2f') -> str:
    """'mean / max (min-max)' of a list, '-' when empty."""
    if not values:
        return '-'
    return (f'{statistics.mean(values):{fmt}} / {max(values):{fmt}} '
            f'({min(values):{fmt}}-{max(values):{fmt}})')


def table(results: list[dict[str, Any]], worlds: list[str], delays: list[float]) -> list[str]:
    """The Markdown rows: per mode, world and delay, over the seeds."""
    base = {(r['mode'], r['world'], r['seed']): r['total_time_s'] for r in results
            if r['delay'] == 0.0 and r['reached']}
    rows = ['| mode | world | delay [s] | jitter, loss | arrived | max error [cm]: mean / max '
            '(min-max) | mean error [cm] | total time [s]: mean / max (min-max) | '
            'time / no-delay: mean / max (min-max) | collisions | min clearance [cm] |',
            '|---|---|---|---|---|---|---|---|---|---|---|']
    for mode in dict.fromkeys(r['mode'] for r in results):
        for world in worlds:
            for delay, jitter, loss in _conditions(delays):
                rs = [r for r in results if (r['mode'], r['world'], r['delay'])
                      == (mode, world, delay)]
                if not rs:
                    continue
                ok = [r for r in rs if r['reached']]
                mx = [r['max_error_cm'] for r in rs if r['max_error_cm'] is not None]
                mean = [r['mean_error_cm'] for r in rs if r['mean_error_cm'] is not None]
                tt = [r['total_time_s'] for r in ok]
                ratio = [r['total_time_s'] / base[(mode, world, r['seed'])] for r in ok
                         if (mode, world, r['seed']) in base]
                clear = [r['min_clearance_cm'] for r in rs if r['min_clearance_cm'] is not None]
                cells = [mode, world, f'{delay}', f'{jitter}, {loss:.0%}', f'{len(ok)}/{len(rs)}',
                         _spread(mx), f'{statistics.mean(mean):.2f}' if mean else '-',
                         _spread(tt, '.1f'), _spread(ratio), str(sum(r['collisions'] for r in rs)),
                         f'{min(clear):.1f}' if clear else '-']
                rows.append('| ' + ' | '.join(cells) + ' |')
    return rows


def misses(results: list[dict[str, Any]]) -> list[str]:
    """The runs at the hard condition that miss a target, one line each."""
    base = {(r['mode'], r['world'], r['seed']): r['total_time_s'] for r in results
            if r['delay'] == 0.0 and r['reached']}
    out = []
    for r in results:
        if r['delay'] < HARD_DELAY:
            continue
        b = base.get((r['mode'], r['world'], r['seed']))
        ratio = r['total_time_s'] / b if r['reached'] and b else None
        why = []
        if not r['reached']:
            why.append(f"not arrived ({r['reason']})")
        if r['max_error_cm'] is not None and r['max_error_cm'] > MAX_ERROR_CM:
            why.append(f"max error {r['max_error_cm']:.2f} cm")
        if ratio is not None and ratio > TIME_RATIO:
            why.append(f'time {ratio:.2f} x no-delay')
        if r['collisions']:
            why.append(f"{r['collisions']} collisions")
        if why:
            out.append(f"{r['mode']} {r['world']} seed {r['seed']}: {', '.join(why)}")
    return out


def main() -> None:
    """Run every condition and print the Markdown table and the command."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--worlds', nargs='+', default=['default', 'cluttered', 'corridor'])
    ap.add_argument('--seeds', type=int, default=5)
    ap.add_argument('--delays', nargs='+', type=float, default=[0.0, 0.3, 0.6, 1.2])
    ap.add_argument('--modes', nargs='+', default=[None])
    ap.add_argument('--camera-noise', type=float, default=4.0,
                    help='camera noise std [grey levels] (the Case 5 noise)')
    ap.add_argument('--start-jitter', type=float, default=0.02, help='[m]')
    ap.add_argument('--time-limit', type=float, default=60.0, help="[s] (ispace run's)")
    ap.add_argument('--params', help='a ROS 2 parameter YAML for the nodes (as ispace run)')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--out', default=None, help='keep the run folders here')
    args = ap.parse_args()
    root = Path(args.out or tempfile.mkdtemp(prefix='ispace_bench_'))
    opts = {'time_limit': args.time_limit, 'camera_noise': args.camera_noise,
            'start_jitter': args.start_jitter, 'params': args.params}
    jobs = []
    for mode in args.modes:
        for world in args.worlds:
            for delay, jitter, loss in _conditions(args.delays):
                for seed in range(args.seeds):
                    name = f'{mode or "default"}_{world}_{delay}_{seed}'.replace('+', 'p')
                    jobs.append((world, delay, jitter, loss, seed, mode, opts,
                                 str(root / name)))
    with ProcessPoolExecutor(max_workers=args.jobs, initializer=_quiet) as pool:
        results = list(pool.map(one_run, jobs))
    print('`' + ' '.join(['python', 'bench/bench_closed_loop.py', *sys.argv[1:]]) + '`\n')
    print('\n'.join(table(results, args.worlds, args.delays)))
    bad = misses(results)
    print(f'\nAt {HARD_DELAY} s: {len(bad)} run(s) miss a target (arrival within '
          f'{args.time_limit:g} s, max error <= {MAX_ERROR_CM} cm, time <= {TIME_RATIO} x '
          'the same seed without delay, no collision)' + (':' if bad else '.'))
    for line in bad:
        print(f'- {line}')
    print(f'\n(run folders in {root})')


if __name__ == '__main__':
    main()
