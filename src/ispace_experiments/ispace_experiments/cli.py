"""``ispace experiment``: regenerate the paper's comparisons (:mod:`ispace_experiments`).

``ispace experiment NAME [NAME ...] [--seeds N] [--quick] [--out DIR]`` runs experiments
into ``DIR/NAME/`` (CSV, PNG, README.md, result.json) and writes ``DIR/REPORT.md`` from
every experiment found there; ``all`` runs every one; ``--list`` lists them.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from ispace_bringup.outputs import OutputExistsError, check_output_folder

DEFAULT_SEEDS = 3  # seeds of each condition in a full experiment
QUICK_SEEDS = 1


def _prepare(folder: Path) -> None:
    """An experiment's folder, emptied of an earlier result of the same experiment.

    :raises OutputExistsError: a non-empty folder that holds no earlier result.
    """
    if folder.is_dir() and any(folder.iterdir()):
        if not (folder / 'result.json').exists():
            raise OutputExistsError(f'--out: {folder} exists and holds no earlier experiment '
                                    'result: not replacing it')
        shutil.rmtree(folder)
    check_output_folder(folder, overwrite=False)
    folder.mkdir(parents=True)


def _experiment(args: argparse.Namespace) -> int:
    """Run the experiments named; write their folders and the report."""
    from ispace_experiments import NAMES, experiment
    from ispace_experiments.base import Context
    from ispace_experiments.report import write_experiment, write_report
    from ispace_experiments.run_pool import default_workers

    if args.list or not args.names:
        for name in NAMES:
            exp = experiment(name)
            print(f'{name:12s} {exp.figures:14s} {exp.title}')
        return 0
    names = list(NAMES) if args.names == ['all'] else args.names
    try:
        chosen = [experiment(n) for n in names]
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    seeds = args.seeds if args.seeds is not None else (QUICK_SEEDS if args.quick
                                                       else DEFAULT_SEEDS)
    if seeds < 1:
        print(f'error: --seeds must be at least 1, got {seeds}', file=sys.stderr)
        return 2
    workers = args.workers if args.workers is not None else default_workers()
    root = Path(args.out)
    try:
        check_output_folder(root, overwrite=True)
        for exp in chosen:
            _prepare(root / exp.name)
    except OutputExistsError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    for exp in chosen:
        ctx = Context(name=exp.name, out=root / exp.name, seeds=tuple(range(seeds)),
                      quick=args.quick, workers=workers,
                      log=lambda s: print(s, file=sys.stderr, flush=True))
        result = exp.run(ctx)
        wall = time.monotonic() - ctx.started
        command = (f'ispace experiment {exp.name}' + (' --quick' if args.quick else '')
                   + (f' --seeds {seeds}' if args.seeds is not None else ''))
        write_experiment(ctx.out, exp, result, meta={
            'runs': ctx.runs_done, 'seeds': seeds, 'quick': args.quick, 'wall_s': wall,
            'workers': workers, 'command': command})
        print(f'{exp.name}: {result.verdict}: {result.summary} ({wall:.0f} s, '
              f'{ctx.out}/README.md)')
    print(f'report: {write_report(root, NAMES)}')
    return 0


def add_experiment_command(
        subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``experiment`` on the ``ispace`` CLI's subparsers."""
    p = subparsers.add_parser('experiment', help="regenerate the paper's comparisons",
                              description=__doc__.splitlines()[0])
    p.add_argument('names', nargs='*', metavar='NAME', help="experiments to run ('all': each)")
    p.add_argument('--list', action='store_true', help='list the experiments')
    p.add_argument('--seeds', type=int, help=f'seeds per condition (default {DEFAULT_SEEDS}, '
                   f'--quick {QUICK_SEEDS})')
    p.add_argument('--quick', action='store_true',
                   help='the short version of each (few conditions): within 2 minutes')
    p.add_argument('--out', default='results/experiments',
                   help='folder of the experiments and REPORT.md')
    p.add_argument('--workers', type=int, help='runs at once (default: one per core)')
    p.set_defaults(func=_experiment)
