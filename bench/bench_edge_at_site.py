"""Edge-only uplink in the loop (Sec. VII): bytes per second and accuracy, frames or edges.

Each ``ispace run`` (lockstep) of the worlds, delays and seeds is made three ways: raw
``bgr8`` frames on the uplink (``--transport raw``), the camera's JPEG (the default), and
the edge map and pose (``--edge-at-site``: perception at the site on the raw frames). The
uplink's bytes are measured in the loop: the relays' ``bytes_out`` counters (serialised CDR
bytes released at the NC) of every uplink relay of the robot (the frames', or the edge
map's, the pose's and the other robots'), over the run's sim time.
Camera noise 4 (the Case 5 noise) and a start jitter make the seeds differ.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import tempfile
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from ispace_bringup.system import RunConfig
from ispace_experiments.run_pool import default_workers

MODES = {'raw': {'transport': 'raw'}, 'jpeg': {}, 'edges': {'edge_at_site': True}}
NOISE = 4.0  # [grey levels] the camera's sensor noise
START_JITTER = 0.1  # [m]


def measured_run(config: RunConfig) -> tuple[dict[str, Any], int]:
    """One run, quietly (its log to ``<out>.log``); its summary and its uplink bytes."""
    from ispace_bringup.system import run

    relays: list[Any] = []

    def hook(live: Any) -> None:
        if not relays:  # the first robot's uplink relays, read when the run is over
            relays.extend(n for k, n in live.nodes.items() if k.startswith('uplink'))

    with Path(f'{config.out}.log').open('ab') as log_file:
        os.dup2(log_file.fileno(), 2)
        summary = run(config, log=lambda _: None, on_step=hook)
    return summary, sum(int(r.bytes_out) for r in relays)


def main() -> None:
    """Run the grid of runs and print the two tables (bytes, then accuracy)."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--worlds', nargs='+', default=['default', 'cluttered'])
    ap.add_argument('--delays', nargs='+', type=float, default=[0.0, 0.3])
    ap.add_argument('--seeds', type=int, default=3)
    ap.add_argument('--workers', type=int)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix='bench_edge_') as tmp:
        keys, configs = [], []
        for world in args.worlds:
            for delay in args.delays:
                for seed in range(args.seeds):
                    for mode, extra in MODES.items():
                        name = f'{world}-{delay}-{seed}-{mode}'
                        keys.append((world, delay, seed, mode))
                        configs.append(RunConfig(
                            world=world, uplink_delay=delay / 2, downlink_delay=delay / 2,
                            seed=seed, camera_noise=NOISE, start_jitter=START_JITTER,
                            out=Path(tmp) / name, **extra))
        ctx = multiprocessing.get_context('spawn')
        with ProcessPoolExecutor(args.workers or default_workers(), mp_context=ctx) as pool:
            results = list(pool.map(measured_run, configs))
        rows: dict[tuple[str, float, str], list[dict[str, float]]] = defaultdict(list)
        rates: dict[str, list[float]] = defaultdict(list)
        for (world, delay, _, mode), (s, sent) in zip(keys, results, strict=True):
            rate = sent / float(s['sim_time_s'])
            rates[mode].append(rate)
            rows[(world, delay, mode)].append({
                'reached': float(bool(s['reached'])), 'collisions': float(s['collisions']),
                'mean': float(s['mean_error_cm']), 'max': float(s['max_error_cm']),
                'time': float(s['total_time_s']), 'rate': rate})
    print('| uplink | measured [KB/s] (min to max over runs) | runs |')
    print('|---|---|---|')
    for mode, values in rates.items():
        print(f'| {mode} | {statistics.mean(values) / 1e3:.2f} ({min(values) / 1e3:.2f} to '
              f'{max(values) / 1e3:.2f}) | {len(values)} |')
    print()
    print('| world | delay [s] | uplink | arrived | collisions | mean error [cm] | '
          'max error [cm] | total time [s] |')
    print('|---|---|---|---|---|---|---|---|')
    for (world, delay, mode), runs in rows.items():
        def avg(k: str, runs: list[dict[str, float]] = runs) -> float:
            return statistics.mean(r[k] for r in runs)
        print(f'| {world} | {delay:g} | {mode} | {int(sum(r["reached"] for r in runs))}/'
              f'{len(runs)} | {int(sum(r["collisions"] for r in runs))} | {avg("mean"):.3f} | '
              f'{avg("max"):.3f} (worst {max(r["max"] for r in runs):.3f}) | '
              f'{avg("time"):.2f} |')


if __name__ == '__main__':
    main()
