"""Run a command several times with busy loops beside it, to see the suite hold on a load.

``python tools/under_load.py`` runs ``make test`` 5 times, one after another, each with two
``python3 -c 'while True: pass'`` processes competing for the cores, and writes a Markdown
and a JSON report (``results/under_load/``). Exit status 0 when every run passed.

Usage::

    python tools/under_load.py [--runs 5] [--busy 2] [--out DIR] [-- CMD ...]
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path

BUSY_LOOP = 'while True: pass'
# pytest's last line, e.g. '=== 415 passed, 2 skipped in 128.21s (0:02:08) ==='
SUMMARY = re.compile(r'(\d+ (?:passed|failed|error).*? in [0-9.]+s(?: \([0-9:]+\))?)')


def start_busy_loops(count: int) -> list[subprocess.Popen[bytes]]:
    """``count`` processes that spin a core each until killed."""
    return [subprocess.Popen([sys.executable, '-c', BUSY_LOOP]) for _ in range(count)]


def stop(procs: list[subprocess.Popen[bytes]]) -> None:
    """Kill and reap ``procs``."""
    for p in procs:
        p.kill()
    for p in procs:
        p.wait()


def run_once(cmd: list[str], log: Path) -> dict[str, object]:
    """Run ``cmd`` to its end with its output in ``log``: exit status, wall time, summary."""
    t0 = time.monotonic()
    with log.open('wb') as fh:
        rc = subprocess.call(cmd, stdout=fh, stderr=subprocess.STDOUT)
    wall = time.monotonic() - t0
    lines = log.read_text(errors='replace').splitlines()
    summaries = [m.group(1) for line in lines if (m := SUMMARY.search(line))]
    failed = [line for line in lines if line.startswith(('FAILED', 'ERROR'))]
    return {'exit': rc, 'wall_s': round(wall, 1),
            'summary': summaries[-1] if summaries else '', 'failed': failed,
            'log': str(log)}


def report(runs: list[dict[str, object]], *, cmd: list[str], busy: int) -> str:
    """A Markdown table of the runs."""
    ok = sum(r['exit'] == 0 for r in runs)
    lines = [f'`{" ".join(cmd)}` with {busy} busy loop(s) beside it: '
             f'{ok} of {len(runs)} runs passed', '',
             '| run | exit | wall [s] | pytest |', '|---|---|---|---|']
    for i, r in enumerate(runs, 1):
        lines.append(f'| {i} | {r["exit"]} | {r["wall_s"]} | {r["summary"]} |')
    for i, r in enumerate(runs, 1):
        for f in r['failed']:  # type: ignore[attr-defined]
            lines.append(f'- run {i}: {f}')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Parse the options, run the command ``--runs`` times under load, write the report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5, help='how many times to run it')
    parser.add_argument('--busy', type=int, default=2, help='busy loops beside each run')
    parser.add_argument('--out', default='results/under_load', help='report folder')
    parser.add_argument('cmd', nargs='*', help='the command (default: make test)')
    args = parser.parse_args(argv)
    if args.runs < 1 or args.busy < 0:
        parser.error('--runs must be at least 1 and --busy at least 0')
    cmd = args.cmd or ['make', 'test']
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for i in range(1, args.runs + 1):
        loops = start_busy_loops(args.busy)
        try:
            r = run_once(cmd, out / f'run{i}.log')
        finally:
            stop(loops)
        runs.append(r)
        print(f'run {i}/{args.runs}: exit {r["exit"]}, {r["wall_s"]} s, {r["summary"]}',
              flush=True)
    text = report(runs, cmd=cmd, busy=args.busy)
    (out / 'report.md').write_text(text)
    (out / 'report.json').write_text(json.dumps({'cmd': cmd, 'busy': args.busy, 'runs': runs},
                                                indent=2))
    print(text)
    return 0 if all(r['exit'] == 0 for r in runs) else 1


if __name__ == '__main__':
    sys.exit(main())
