"""Compute the GSM gain table offline, and the kinematic-sim figures of README.md.

Usage (from the repository root)::

    .venv/bin/python -m ispace_control.gsm_tune            # writes data/gsm_table.yaml
    .venv/bin/python -m ispace_control.gsm_tune --figures  # prints the README table

Method. For each total loop delay tau (pose age + downlink; the loop is split half uplink,
half downlink) and each compensation mode with a gain (``gsm``, ``gsm+predictor``), the gain
is the family beta(tau, |A|) = clip(b0 / (1 + k |A|), 0.05, 1), and (b0, k) is the grid
point that minimises the cost

    J(b0, k) = mean over runs of [ e_mean + W_TIME * T + MISS_PENALTY * (not arrived) ]

with e_mean the mean distance [m] from the true position to the ideal path, T the total
time [s] (the time limit when the run does not arrive), W_TIME = 0.002 m/s (one second of
travel is worth 2 mm of mean error) and MISS_PENALTY = 1 m. The runs are the kinematic
closed loop of ``ispace_control.kinematic_sim`` (ideal unicycle, 5 Hz camera, pose noise
3 mm / 0.02 rad, delay jitter +-10 %) on its default two-obstacle scenario, from a start
facing the goal and one facing away, with two noise seeds each. The tracker parameters
are the node's defaults. The table stores beta on a (tau, |A|) grid; ties go to the
largest gain (the fastest robot).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ispace_control.controller import Controller, ControllerConfig
from ispace_control.gsm import DEFAULT_TABLE, GainTable
from ispace_control.kinematic_sim import LoopConfig, SimResult, default_scenario, simulate
from ispace_control.qcfpt import TrackerConfig

W_TIME = 0.002  # [m/s]
MISS_PENALTY = 1.0  # [m]
DELAYS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.6)  # total loop delay [s]
ABS_A = (0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)  # [1/m]
B0_GRID = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
K_GRID = (0.0, 0.05, 0.2, 0.5)  # [m]
MIN_GAIN = 0.05
TIME_LIMIT = 60.0  # [s]
SEEDS = (1, 2)


def gain_row(b0: float, k: float) -> list[float]:
    """Beta over ABS_A for one (b0, k)."""
    return [float(np.clip(b0 / (1.0 + k * a), MIN_GAIN, 1.0)) for a in ABS_A]


def run_loop(
    compensation: str, delay: float, *, table: GainTable | None, seed: int, reverse: bool,
    tracker: TrackerConfig | None = None,
) -> SimResult:
    """One kinematic closed-loop run at total delay ``delay`` [s] (half each way)."""
    cfg = ControllerConfig(tracker=tracker or TrackerConfig(), compensation=compensation,
                           downlink_delay=delay / 2.0)
    loop = LoopConfig(
        uplink_delay=delay / 2.0, downlink_delay=delay / 2.0, jitter=0.1,
        pose_noise_xy=0.003, pose_noise_yaw=0.02, time_limit=TIME_LIMIT, seed=seed,
    )
    return simulate(Controller(cfg, table), default_scenario(reverse_start=reverse), loop=loop)


def cost(results: Sequence[SimResult]) -> float:
    """J of the module docstring over ``results``."""
    total = 0.0
    for r in results:
        t = r.total_time if r.arrived else TIME_LIMIT
        total += r.mean_error + W_TIME * t + (0.0 if r.arrived else MISS_PENALTY)
    return total / len(results)


def constant_table(row: list[float]) -> GainTable:
    """A table with the same |A| row for every delay (for evaluating one candidate)."""
    return GainTable(delays=np.asarray([0.0, 100.0]), abs_a=np.asarray(ABS_A, dtype=float),
                     gain=np.asarray([row, row]))


def tune(mode: str, log: bool = True) -> tuple[list[list[float]], list[dict[str, float]]]:
    """The best gain row per delay for ``mode``, and the chosen (b0, k, J) per delay."""
    gains, chosen = [], []
    for delay in DELAYS:
        best = (math.inf, 0.0, 0.0)
        for b0, k in itertools.product(sorted(B0_GRID, reverse=True), K_GRID):
            table = constant_table(gain_row(b0, k))
            results = [
                run_loop(mode, delay, table=table, seed=seed, reverse=reverse)
                for seed in SEEDS for reverse in (False, True)
            ]
            j = cost(results)
            if j < best[0] - 1e-9:
                best = (j, b0, k)
        gains.append(gain_row(best[1], best[2]))
        chosen.append({'delay': delay, 'b0': best[1], 'k': best[2], 'cost': round(best[0], 5)})
        if log:
            print(f'{mode} delay {delay:.1f} s: b0 {best[1]} k {best[2]} J {best[0]:.4f}',
                  file=sys.stderr, flush=True)
    return gains, chosen


def write_table(path: Path) -> None:
    """Tune both GSM modes and write the YAML table."""
    doc: dict[str, Any] = {
        'description': (
            'GSM gain beta(delay, |A|) for ispace_control; rows: delays [s] (pose age + '
            'expected downlink delay), columns: abs_a [1/m]. Computed by '
            'python -m ispace_control.gsm_tune (see its docstring for the cost).'
        ),
        'cost': f'mean over runs of e_mean [m] + {W_TIME} * T [s] + {MISS_PENALTY} * missed',
        'delays': list(DELAYS),
        'abs_a': list(ABS_A),
        'modes': {},
    }
    for mode in ('gsm', 'gsm+predictor'):
        gains, chosen = tune(mode)
        doc['modes'][mode] = {'gain': gains, 'chosen': chosen}
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w') as f:
        yaml.safe_dump(doc, f, sort_keys=False, default_flow_style=None)
    print(f'wrote {path}', file=sys.stderr)


def figures(delays: Sequence[float] = (0.0, 0.3, 0.6, 1.2)) -> str:
    """The README table: per mode and delay, mean/max error, time, arrivals (4 runs)."""
    from ispace_control.gsm import load_gain_table

    lines = [
        '| compensation | delay [s] | mean error [mm] | max error [mm] | time [s] | arrived |',
        '|---|---|---|---|---|---|',
    ]
    for mode in ('none', 'gsm', 'predictor', 'gsm+predictor'):
        table = load_gain_table(None, mode) if 'gsm' in mode else None
        for delay in delays:
            rs = [run_loop(mode, delay, table=table, seed=s, reverse=rev)
                  for s in SEEDS for rev in (False, True)]
            ok = [r for r in rs if r.arrived]
            t = f'{np.mean([r.total_time for r in ok]):.1f}' if ok else '-'
            lines.append(
                f'| {mode} | {delay:.1f} | {1000 * np.mean([r.mean_error for r in rs]):.1f} | '
                f'{1000 * max(r.max_error for r in rs):.1f} | {t} | {len(ok)}/{len(rs)} |'
            )
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Write the table, or print the figures with ``--figures``; the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', type=Path, default=DEFAULT_TABLE, help='table to write')
    parser.add_argument('--figures', action='store_true', help='print the README table only')
    args = parser.parse_args(argv)
    start = time.monotonic()
    if args.figures:
        print(figures())
    else:
        write_table(args.out)
    print(f'{time.monotonic() - start:.0f} s', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
