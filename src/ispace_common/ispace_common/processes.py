"""Stopping child processes: a signal to each, a bounded wait, then SIGKILL (no ROS)."""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Sequence
from typing import Any


def stop_processes(
    procs: Sequence[subprocess.Popen[Any]], *, sig: int = signal.SIGINT, timeout: float = 10.0
) -> None:
    """Send ``sig`` to every process still running, then wait; kill the ones that linger.

    Every process gets the signal before the first wait, so they shut down side by side;
    ``timeout`` [s] bounds each process's wait.
    """
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(sig)
    for proc in procs:
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
