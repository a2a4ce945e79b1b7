r"""Closed-loop figures: lockstep runs of `ispace run`, one table row per condition.

Default: the targets table: the default and cluttered worlds, 5 seeds, at no delay, 0.3 s,
and 1.2 s with 0.2 s jitter and 10 % loss on both links. ``--modes`` adds a table per
compensation mode. Every run is a lockstep run, so the figures do not depend on the
machine; runs go two at a time (``--jobs``), each in its own process.

    python bench/bench_closed_loop.py                 # targets table
    python bench/bench_closed_loop.py --modes none gsm predictor gsm+predictor \
        --worlds default --seeds 2 --delays 0 0.3 0.6 1.2
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path


def one_run(args: tuple) -> dict:
    """One lockstep run of (world, delay, jitter, loss, seed, mode, out): its summary."""
    from ispace_bringup.system import RunConfig, run

    world, delay, jitter, loss, seed, mode, out = args
    config = RunConfig(world=world, uplink_delay=delay / 2, downlink_delay=delay / 2,
                       jitter=jitter, loss=loss, seed=seed, compensation=mode,
                       time_limit=120.0, out=Path(out), overwrite=True)
    s = run(config, log=lambda _: None)
    return {**s, 'world': world, 'delay': delay, 'mode': mode or 'default'}


def _conditions(delays: list[float]) -> list[tuple[float, float, float]]:
    # The hard condition: 1.2 s with jitter and loss on both links.
    return [(d, 0.2, 0.1) if d >= 1.2 else (d, 0.0, 0.0) for d in delays]


def main() -> None:
    """Run every condition and print the Markdown tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--worlds', nargs='+', default=['default', 'cluttered'])
    ap.add_argument('--seeds', type=int, default=5)
    ap.add_argument('--delays', nargs='+', type=float, default=[0.0, 0.3, 1.2])
    ap.add_argument('--modes', nargs='+', default=[None])
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--out', default=None, help='keep the run folders here')
    args = ap.parse_args()
    root = Path(args.out or tempfile.mkdtemp(prefix='ispace_bench_'))
    jobs = []
    for mode in args.modes:
        for world in args.worlds:
            for delay, jitter, loss in _conditions(args.delays):
                for seed in range(args.seeds):
                    name = f'{mode or "default"}_{world}_{delay}_{seed}'.replace('+', 'p')
                    jobs.append((world, delay, jitter, loss, seed, mode, str(root / name)))
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(one_run, jobs))
    baseline = {}
    for r in results:
        if r['delay'] == 0.0 and r['reached']:
            baseline.setdefault((r['mode'], r['world']), []).append(r['total_time_s'])
    print('| mode | world | delay [s] | jitter, loss | arrived | mean error [cm] | '
          'max error [cm] | total time [s] | time / no-delay | collisions | '
          'capture-to-command [ms]: all stages / command path |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    for mode in dict.fromkeys(r['mode'] for r in results):
        for world in args.worlds:
            for delay, jitter, loss in _conditions(args.delays):
                rs = [r for r in results if (r['mode'], r['world'], r['delay'])
                      == (mode, world, delay)]
                ok = [r for r in rs if r['reached']]
                mean = [r['mean_error_cm'] for r in ok if r['mean_error_cm'] is not None]
                mx = [r['max_error_cm'] for r in ok if r['max_error_cm'] is not None]
                tt = [r['total_time_s'] for r in ok]
                base = baseline.get((mode, world))
                ratio = (statistics.mean(tt) / statistics.mean(base)) if tt and base else None
                lat = [r['latency_ms']['total'] for r in rs if r.get('latency_ms')]
                path = [r['latency_ms']['command_path'] for r in rs if r.get('latency_ms')]
                cells = [
                    mode, world, f'{delay}', f'{jitter}, {loss:.0%}', f'{len(ok)}/{len(rs)}',
                    f'{statistics.mean(mean):.2f} (worst {max(mean):.2f})' if mean else '-',
                    f'{max(mx):.2f}' if mx else '-',
                    f'{statistics.mean(tt):.1f}' if tt else '-',
                    f'{ratio:.2f}' if ratio else '-',
                    str(sum(r['collisions'] for r in rs)),
                    f'{statistics.median(lat):.1f} / {statistics.median(path):.1f}' if lat
                    else '-',
                ]
                print('| ' + ' | '.join(cells) + ' |')
    print(f'\n(run folders in {root})')


if __name__ == '__main__':
    main()
