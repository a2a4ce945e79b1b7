"""The meeting point of the ROS thread and the web server's thread (no ROS imports).

:class:`Hub` holds the newest value of each item (a robot's frame, edges, map, field; the
state) with a version that grows on each put. The ROS side puts raw data and, optionally,
how to turn it into what is sent (a JPEG encode, a PNG); the conversion runs once per
version, in whichever thread first asks for it (the server's), so the loop's executor does
no encoding for a page that is not open. Each client remembers the versions it sent and
sends only newer ones: a slow client skips frames instead of queueing them. Listeners (one
per client) are called after each put, from the putting thread.

:class:`Requests` carries the clients' requests the other way: a queue the ROS side drains
on its own thread, each request with a ``concurrent.futures.Future`` for its reply.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Hashable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any


@dataclass
class _Item:
    version: int
    raw: Any
    convert: Callable[[Any], Any] | None
    value: Any = None
    done: bool = False


class Hub:
    """The newest value of each key, versioned; thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: dict[Hashable, _Item] = {}
        self._listeners: list[Callable[[], None]] = []
        self._convert_locks: dict[Hashable, threading.Lock] = {}

    def put(self, key: Hashable, raw: Any,
            convert: Callable[[Any], Any] | None = None) -> int:
        """Store a new value of ``key`` (made from ``raw`` by ``convert`` when asked for).

        :returns: its version (1 for the first).
        """
        with self._lock:
            old = self._items.get(key)
            version = old.version + 1 if old is not None else 1
            self._items[key] = _Item(version, raw, convert)
            self._convert_locks.setdefault(key, threading.Lock())
            listeners = list(self._listeners)
        for notify in listeners:
            notify()
        return version

    def versions(self) -> dict[Hashable, int]:
        """The version of every key held."""
        with self._lock:
            return {k: item.version for k, item in self._items.items()}

    def get(self, key: Hashable) -> tuple[int, Any] | None:
        """(version, value) of ``key``, converted now if not yet; None: never put.

        A conversion that raises propagates (and is tried again on the next get).
        """
        with self._lock:
            item = self._items.get(key)
            lock = self._convert_locks.get(key)
        if item is None or lock is None:
            return None
        if item.convert is None:
            return item.version, item.raw
        with lock:  # one conversion per version, however many clients ask
            if not item.done:
                item.value = item.convert(item.raw)
                item.done = True
                item.raw = None
        return item.version, item.value

    def listen(self, notify: Callable[[], None]) -> Callable[[], None]:
        """Call ``notify()`` after every put, until the returned function is called."""
        with self._lock:
            self._listeners.append(notify)

        def remove() -> None:
            with self._lock:
                if notify in self._listeners:
                    self._listeners.remove(notify)
        return remove


class Requests:
    """Requests from the web side, answered by the ROS side through futures."""

    def __init__(self, wake: Callable[[], None] | None = None) -> None:
        self._queue: queue.SimpleQueue[tuple[Any, Future[dict[str, Any]]]] = queue.SimpleQueue()
        self.wake = wake  # called after each submit: makes the ROS side drain the queue

    def submit(self, request: Any) -> Future[dict[str, Any]]:
        """Queue ``request``; the future gets the reply message (``ack`` or ``refused``)."""
        fut: Future[dict[str, Any]] = Future()
        self._queue.put((request, fut))
        if self.wake is not None:
            self.wake()
        return fut

    def drain(self) -> list[tuple[Any, Future[dict[str, Any]]]]:
        """Every request queued now, oldest first."""
        out = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                return out
