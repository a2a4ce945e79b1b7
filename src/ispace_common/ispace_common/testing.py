"""Helpers for in-process tests of rclpy nodes: spin until a condition, by a deadline."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rclpy.executors import Executor


def spin_until(
    executor: Executor, condition: Callable[[], bool], timeout: float, step: float = 0.01
) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` [s] of wall time passes.

    :returns: whether the condition held.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=step)
    return True


def spin_for(executor: Executor, duration: float, step: float = 0.01) -> None:
    """Spin ``executor`` for ``duration`` [s] of wall time."""
    deadline = time.monotonic() + duration
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=step)


class StallMonitor:
    """Record the intervals in which this process did not get to run, for timing tests.

    A shared or loaded machine now and then stops a process for tens of milliseconds; a test
    of a timer's punctuality cannot tell that from a late timer unless it knows when the stalls
    were. A daemon thread sleeps ``tick`` [s] in a loop; a wake-up later than ``tick`` +
    ``threshold`` [s] is recorded as a stall. The threshold sits above the interpreter's GIL
    switch interval (5 ms): a thread busy in Python hands the GIL over within that interval,
    so code that is merely slow in Python is not excused; a stall means the OS, or one C call
    that kept the GIL, stopped every thread. Times are ``time.time_ns()``, which is ROS time
    when ``use_sim_time`` is false.

    Use as a context manager: ``with StallMonitor() as monitor: ...``, then
    ``monitor.overlaps(start_ns, end_ns)``.
    """

    def __init__(self, tick: float = 0.001, threshold: float = 0.008) -> None:
        self._tick = tick  # [s]
        self._late_ns = round((tick + threshold) * 1e9)
        self._stalls: list[tuple[int, int]] = []  # (start, end) [ns], time.time_ns()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name='stall-monitor', daemon=True)

    def __enter__(self) -> StallMonitor:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _watch(self) -> None:
        last = time.time_ns()
        while not self._stop.is_set():
            time.sleep(self._tick)
            now = time.time_ns()
            if now - last > self._late_ns:
                self._stalls.append((last, now))
            last = now

    @property
    def stalls(self) -> list[tuple[int, int]]:
        """The stalls seen so far, as (start, end) [ns] of ``time.time_ns()``."""
        return list(self._stalls)

    def overlaps(self, start_ns: int, end_ns: int) -> bool:
        """Whether a stall seen so far overlaps [``start_ns``, ``end_ns``] [ns]."""
        return any(a < end_ns and b > start_ns for a, b in self._stalls)
