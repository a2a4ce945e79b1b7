"""Helpers for in-process tests of rclpy nodes: spin until a condition, by a deadline."""

from __future__ import annotations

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
