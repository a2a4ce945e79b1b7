"""SIGINT and SIGTERM as a request to stop, which the long loops poll (no ROS imports).

A handler that raises (Python's default for SIGINT) can interrupt a bag write half way and
leave a corrupt bag; SIGTERM's default kills the process before anything is closed. Inside
:func:`stop_on_signals` both only set a flag: ``ispace record`` and ``ispace run`` see it
between two steps, stop, and close their bags and results in order.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_stop = threading.Event()
_received: list[int] = []


def stop_requested() -> bool:
    """Whether SIGINT or SIGTERM arrived inside :func:`stop_on_signals`."""
    return _stop.is_set()


def received_signal() -> int | None:
    """The first stop signal received, or None."""
    return _received[0] if _received else None


@contextmanager
def stop_on_signals() -> Iterator[Callable[[], bool]]:
    """Catch SIGINT and SIGTERM into the stop flag; yields :func:`stop_requested`.

    Only in the main thread (Python's rule for handlers); the previous handlers and a clear
    flag are restored on exit.
    """

    def handler(signum: int, frame: FrameType | None) -> None:
        _received.append(signum)
        _stop.set()

    old = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield stop_requested
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _stop.clear()
        _received.clear()


def exit_status(signum: int) -> int:
    """The shell's exit status of a command ended by signal ``signum`` (128 + signum)."""
    return 128 + int(signum)
