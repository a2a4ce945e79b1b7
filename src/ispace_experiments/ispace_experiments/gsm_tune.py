"""Tune the GSM gain table beta(delay, |A|) on the whole loop (``ispace gsm-tune``).

The table is ``ispace_control/data/gsm_table.yaml``, read by the control node when
``compensation`` is ``gsm`` (the paper's NC, ``--nc paper``). Every candidate is measured
with lockstep runs of ``ispace run --nc paper`` (sim, camera with the Case 5 sensor noise,
relays, perception, planner, control), so the gain answers the loop the NC really has:
camera sampling, pose noise, the robot's drive and the delays.

Method, per table row (a total loop delay tau, split evenly between uplink and downlink):
the gain family is beta(|A|) = clip(b0 / (1 + k |A|), MIN_GAIN, 1); b0 is found with k = 0
by a climb along its grid from the previous row's b0 (steps while the cost falls), then k
by a climb at that b0 (a full grid would cost the product, and most of it far from the
best).
A candidate's cost is the mean over runs (worlds x seeds, each start jittered) of

    J = e_mean + W_MAX * e_max + W_TIME * T + MISS * (not arrived) + HIT * collisions

with e_mean, e_max the mean and max distance to the ideal path [m], T the total time [s]
(the time limit when it did not arrive). Ties (within TIE [m]) go to the larger gain, the
faster robot. Lockstep runs are deterministic per seed, so the table is reproducible.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml
from ispace_bringup.config import RunConfig
from ispace_control.gsm import DEFAULT_TABLE

Summary = dict[str, Any]
Runner = Callable[[Sequence[RunConfig]], list[Summary]]

W_MAX = 0.25  # weight of the max error beside the mean error
W_TIME = 0.002  # [m/s]: 10 s of travel count as 2 cm of mean error
MISS = 0.5  # [m] for a run that does not arrive within its time limit
HIT = 0.5  # [m] per collision
TIE = 1e-4  # [m]: costs closer than this are equal
MIN_GAIN = 0.05
ABS_A = (0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)  # table columns [1/m]


@dataclass(frozen=True)
class TuneSpec:
    """What is tuned and on which runs.

    :param delays: table rows, total loop delays [s].
    :param b0: gains tried at |A| = 0, largest first.
    :param k: |A| slopes tried [m] at the best b0 (0 is the first stage).
    :param worlds: packaged worlds each candidate runs on.
    :param seeds: run seeds (camera noise, start jitter) each candidate runs with.
    :param camera_noise: camera sensor noise std [grey levels].
    :param start_jitter: start moved by up to this [m], per seed.
    """

    delays: tuple[float, ...] = (0.0, 0.3, 0.6, 0.9, 1.2)
    b0: tuple[float, ...] = (1.0, 0.8, 0.6, 0.4, 0.25)
    k: tuple[float, ...] = (0.02, 0.1, 0.5)
    worlds: tuple[str, ...] = ('default', 'corridor')
    seeds: tuple[int, ...] = (1, 2)
    camera_noise: float = 4.0
    start_jitter: float = 0.02

    def time_limit(self, delay: float) -> float:
        """A run's limit [s of sim time]: a slower robot at a longer delay may still arrive."""
        return 60.0 + 80.0 * delay


FULL = TuneSpec()
QUICK = TuneSpec(delays=(0.0, 0.6, 1.2), b0=(1.0, 0.6, 0.3), k=(0.1,), worlds=('default',),
                 seeds=(1,))


def gain_row(b0: float, k: float) -> list[float]:
    """The gains over ABS_A of the family clip(b0 / (1 + k |A|), MIN_GAIN, 1)."""
    return [round(min(1.0, max(MIN_GAIN, b0 / (1.0 + k * a))), 4) for a in ABS_A]


def run_cost(s: Summary) -> float:
    """J of one run (module docstring) from its summary [m]."""
    reached = bool(s.get('reached'))
    t = float(s['total_time_s']) if reached and s.get('total_time_s') is not None else float(
        s.get('sim_time_s') or 0.0)
    return (float(s.get('mean_error_cm') or 0.0) / 100 + W_MAX * float(
        s.get('max_error_cm') or 0.0) / 100 + W_TIME * t + (0.0 if reached else MISS)
            + HIT * int(s.get('collisions') or 0))


def write_table(path: Path, rows: Sequence[Sequence[float]], delays: Sequence[float],
                chosen: Sequence[dict[str, Any]], note: str) -> None:
    """The gain table YAML the control node reads (``ispace_control.gsm``)."""
    doc: dict[str, Any] = {
        'description': (
            'GSM gain beta(delay, |A|) of the paper NC (--nc paper); rows: total loop delays '
            '[s] (pose age + expected downlink delay), columns: abs_a [1/m] of the tracked '
            f'reference. Computed by ispace gsm-tune ({note}); see '
            'ispace_experiments/gsm_tune.py.'
        ),
        'cost': (f'mean over runs of e_mean + {W_MAX} e_max [m] + {W_TIME} T [s] + {MISS} '
                 f'missed + {HIT} collisions'),
        'delays': [float(d) for d in delays],
        'abs_a': list(ABS_A),
        'modes': {'gsm': {'gain': [list(r) for r in rows], 'chosen': list(chosen)}},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w') as f:
        yaml.safe_dump(doc, f, sort_keys=False, default_flow_style=None)


def _candidate(work: Path, spec: TuneSpec, delay: float, b0: float, k: float) -> list[RunConfig]:
    """The runs of one candidate: a one-row table, a parameter file, one config per run."""
    name = f'd{delay:.2f}_b{b0:.2f}_k{k:.2f}'
    folder = work / name
    folder.mkdir(parents=True, exist_ok=True)
    table = folder / 'table.yaml'
    write_table(table, [gain_row(b0, k)] * 2, (0.0, 100.0), [], 'candidate')
    params = folder / 'params.yaml'
    params.write_text(yaml.safe_dump(
        {'/**/control': {'ros__parameters': {'gsm_table': str(table.resolve())}}}))
    base = RunConfig(nc='paper', uplink_delay=delay / 2, downlink_delay=delay / 2,
                     camera_noise=spec.camera_noise, start_jitter=spec.start_jitter,
                     params_file=params, time_limit=spec.time_limit(delay), overwrite=True)
    return [replace(base, world=w, seed=s, out=folder / f'{w}_{s}')
            for w in spec.worlds for s in spec.seeds]


def _evaluate(work: Path, spec: TuneSpec, delay: float, b0: float, k: float,
              runner: Runner) -> float:
    """The mean J of one (b0, k) candidate over its runs, run in one batch."""
    runs = runner(_candidate(work, spec, delay, b0, k))
    return sum(run_cost(s) for s in runs) / len(runs)


def _climb(values: Sequence[float], start: int, cost: Callable[[float], float]) -> int:
    """The index of a local least cost along ``values`` (ordered from the largest gain).

    From ``start`` it steps towards smaller gains while that lowers the cost by more than
    TIE; when the first such step does not, it steps towards larger gains while they cost
    no more than TIE above (ties go to the larger gain, the faster robot). Each value is
    run at most once (``cost`` caches).
    """
    best = start
    for step in (1, -1):
        j = best + step
        moved = False
        while 0 <= j < len(values):
            better = (cost(values[j]) < cost(values[best]) - TIE if step > 0
                      else cost(values[j]) <= cost(values[best]) + TIE)
            if not better:
                break
            best, moved, j = j, True, j + step
        if moved:
            break
    return best


def _tune_row(spec: TuneSpec, work: Path, runner: Runner, log: Callable[[str], None],
              delay: float, start: int) -> tuple[int, float, dict[tuple[float, float], float]]:
    """One delay's (index of b0 in ``spec.b0``, k, J of every (b0, k) tried)."""
    costs: dict[tuple[float, float], float] = {}

    def cost(b0: float, k: float) -> float:
        if (b0, k) not in costs:
            costs[b0, k] = _evaluate(work, spec, delay, b0, k, runner)
            log(f'delay {delay:.2f} s: b0 {b0:.2f} k {k:.2f} J {100 * costs[b0, k]:.2f} cm')
        return costs[b0, k]

    i = _climb(spec.b0, start, lambda b: cost(b, 0.0))
    ks = (0.0, *sorted(k for k in spec.k if k > 0.0))
    k = ks[_climb(ks, 0, lambda kk: cost(spec.b0[i], kk))]
    return i, k, costs


def tune(spec: TuneSpec, work: Path, runner: Runner,
         log: Callable[[str], None] = print) -> tuple[list[list[float]], list[dict[str, Any]]]:
    """The gain row of each delay of ``spec`` and what was chosen (b0, k, J, what was tried).

    Per delay: a climb over ``spec.b0`` with k = 0, from the previous delay's b0 (the first
    delay from the largest), then a climb over k = 0 and ``spec.k`` at that b0.
    """
    rows, chosen = [], []
    start = 0
    for delay in spec.delays:
        start, k, costs = _tune_row(spec, work, runner, log, delay, start)
        b0 = spec.b0[start]
        log(f'delay {delay:.2f} s: chose b0 {b0:.2f} k {k:.2f}')
        rows.append(gain_row(b0, k))
        chosen.append({'delay': float(delay), 'b0': float(b0), 'k': float(k),
                       'cost_cm': round(100 * costs[b0, k], 3),
                       'tried': [{'b0': float(b), 'k': float(kk), 'cost_cm': round(100 * j, 3)}
                                 for (b, kk), j in costs.items()]})
    return rows, chosen


def main(argv: Sequence[str] | None = None) -> int:
    """``ispace gsm-tune [--quick] [--out FILE] [--work DIR] [--workers N]``; exit status."""
    parser = argparse.ArgumentParser(prog='ispace gsm-tune', description=__doc__.split('\n')[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``ispace gsm-tune``."""
    parser.add_argument('--quick', action='store_true',
                        help='3 delays, 4 candidates, 1 world, 1 seed (a smoke run)')
    parser.add_argument('--out', type=Path, default=DEFAULT_TABLE,
                        help='table to write (default: the packaged one)')
    parser.add_argument('--work', type=Path, default=Path('results/gsm_tune'),
                        help='folder of the candidate runs')
    parser.add_argument('--workers', type=int, default=2, help='runs at once')


def add_command(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``gsm-tune`` on the ``ispace`` CLI's subparsers (group ``ispace.commands``)."""
    tune = subparsers.add_parser('gsm-tune', help="tune the GSM gain table on the paper NC's loop")
    add_arguments(tune)
    tune.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Tune with the parsed options and write the table; the exit status."""
    from ispace_experiments.run_pool import run_many

    if args.workers < 1:
        print(f'error: --workers must be at least 1, got {args.workers}', file=sys.stderr)
        return 2
    spec = QUICK if args.quick else FULL
    start = time.monotonic()

    def runner(configs: Sequence[RunConfig]) -> list[Summary]:
        return run_many(configs, workers=args.workers)

    rows, chosen = tune(spec, args.work, runner,
                        log=lambda s: print(s, file=sys.stderr, flush=True))
    wall = time.monotonic() - start
    n = len(spec.worlds) * len(spec.seeds)
    note = (f'{"--quick, " if args.quick else ""}worlds {", ".join(spec.worlds)}, seeds '
            f'{", ".join(map(str, spec.seeds))}, {n} runs per candidate, {wall:.0f} s wall')
    write_table(args.out, rows, spec.delays, chosen, note)
    print(f'wrote {args.out} ({wall:.0f} s)', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
