"""Many runs of the loop at once, one worker process per core (experiments, GSM tuning).

Each run is :func:`ispace_bringup.system.run` on its own :class:`RunConfig` (its own
``out`` folder), in a worker process started fresh (``spawn``: no rclpy state crosses a
fork). An in-process run is deaf to the network (``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``),
so the workers never hear each other; in lockstep a run's figures do not depend on how
busy the machine is, so running them side by side changes only the wall time.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from ispace_bringup.config import RunConfig

Summary = dict[str, Any]


def default_workers() -> int:
    """One worker per core this process may use."""
    return max(1, len(os.sched_getaffinity(0)))


def run_one(config: RunConfig) -> Summary:
    """One run, quietly; its summary (as ``ispace run --json`` prints it).

    The nodes' log lines (standard error, written by rcutils) go to ``<out>.log`` beside
    the results folder (the folder itself must be new or empty for the run to start).
    """
    from ispace_bringup.system import run

    out = Path(config.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with out.with_name(out.name + '.log').open('ab') as log_file:
            os.dup2(log_file.fileno(), 2)
            return run(config, log=lambda _line: None)
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)


def run_many(configs: Sequence[RunConfig], *, workers: int | None = None,
             progress: Callable[[int, int, Summary], None] | None = None) -> list[Summary]:
    """The summaries of ``configs``, in their order, run ``workers`` at a time.

    :param workers: processes at once (None: one per core); 1 runs them here, in order.
    :param progress: called with (runs done, runs in all, the summary just finished).
    :raises ValueError: two configs write to one ``out`` folder.
    """
    outs = [str(c.out) for c in configs]
    if len(set(outs)) != len(outs):
        raise ValueError('every run of a batch needs its own out folder')
    n = workers if workers is not None else default_workers()
    results: list[Summary | None] = [None] * len(configs)
    if n <= 1 or len(configs) <= 1:
        for i, config in enumerate(configs):
            summary = results[i] = run_one(config)
            if progress is not None:
                progress(i + 1, len(configs), summary)
        return [r for r in results if r is not None]
    ctx = multiprocessing.get_context('spawn')
    with ProcessPoolExecutor(max_workers=min(n, len(configs)), mp_context=ctx) as pool:
        futures = {pool.submit(run_one, config): i for i, config in enumerate(configs)}
        for done, future in enumerate(as_completed(futures), start=1):
            i = futures[future]
            summary = results[i] = future.result()
            if progress is not None:
                progress(done, len(configs), summary)
    return [r for r in results if r is not None]
