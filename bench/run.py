"""Run every benchmark under bench/ in turn and print their tables (`make bench`).

Each ``bench_<area>.py`` is a standalone script that prints a Markdown table. They run one
after another, never in parallel, so that they do not compete for the two cores. The
10-minute soak (``soak.py``) runs only when asked for: ``python bench/run.py soak``.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path


def main() -> int:
    """Run the selected benchmarks (all without arguments); 1 if any failed to run."""
    here = Path(__file__).resolve().parent
    only = set(sys.argv[1:])
    scripts = sorted(here.glob('bench_*.py')) + ([here / 'soak.py'] if 'soak' in only else [])
    failed = []
    for script in scripts:
        if only and script.stem.removeprefix('bench_') not in only:
            continue
        t0 = time.monotonic()
        print(f'\n## {script.stem}\n', flush=True)
        rc = subprocess.call([sys.executable, str(script)], cwd=here.parent)
        print(f'\n({script.name}: {time.monotonic() - t0:.1f} s, exit {rc})', flush=True)
        if rc != 0:
            failed.append(script.name)
    if failed:
        print(f'\nbenchmarks that failed to run: {", ".join(failed)}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
