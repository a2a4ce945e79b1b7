"""What the server's thread hands the bridge's executor: bounded, and never blocking.

The server calls its :class:`Listener` on its own thread; the bridge's,
:class:`ServerEvents`, only queues (client messages in an :class:`Inbox` that keeps the
newest, other events in order, the server's refusals counted per reason in a
:class:`Tally`) and wakes the executor, which does the ROS work.
"""

from __future__ import annotations

import threading
from collections import Counter, deque
from collections.abc import Callable
from typing import Any, Protocol

from ispace_foxglove import protocol as fp


class Listener(Protocol):
    """The owner's side: called on the server's thread, so it only queues and returns."""

    def pending(self) -> int:
        """Client requests queued and not yet taken (beyond a bound: the client is closed)."""

    def on_subscribe(self, client: int, topic: str) -> None:
        """A client subscribed the channel of ``topic``."""

    def on_unsubscribe(self, client: int, topic: str) -> None:
        """A client unsubscribed (or left) the channel of ``topic``."""

    def on_client_advertise(self, client: int, channel: fp.ClientChannel) -> None:
        """A client advertised a channel to publish on."""

    def on_message_data(self, client: int, channel: fp.ClientChannel, payload: bytes) -> None:
        """A client published ``payload`` on one of its channels."""

    def on_refused(self, client: int | None, reason: str, text: str) -> None:
        """The server refused a handshake or a client message (``client``: None before one)."""


class Inbox:
    """Client messages (and server refusals) for the executor: the newest ``size`` kept."""

    def __init__(self, size: int) -> None:
        self._size = size
        self._items: deque[tuple[Any, ...]] = deque()
        self._dropped = 0
        self._lock = threading.Lock()

    def put(self, item: tuple[Any, ...]) -> None:
        """Queue ``item``; beyond ``size`` the oldest is dropped (counted)."""
        with self._lock:
            if len(self._items) >= self._size:
                self._items.popleft()
                self._dropped += 1
            self._items.append(item)

    def take(self) -> tuple[list[tuple[Any, ...]], int]:
        """Everything queued, and how many were dropped since the last take."""
        with self._lock:
            items, self._items = list(self._items), deque()
            dropped, self._dropped = self._dropped, 0
        return items, dropped


class Tally:
    """The server's refusals, counted on its thread per reason (a fixed set): never lost."""

    def __init__(self) -> None:
        self._counts: Counter[str] = Counter()
        self._texts: dict[str, str] = {}  # the latest sentence of each reason
        self._lock = threading.Lock()

    def add(self, reason: str, text: str) -> None:
        """Count one refusal of ``reason``, ``text`` its sentence."""
        with self._lock:
            self._counts[reason] += 1
            self._texts[reason] = text

    def take(self) -> list[tuple[str, int, str]]:
        """(reason, count, latest sentence) of the refusals since the last take."""
        with self._lock:
            out = [(r, n, self._texts[r]) for r, n in self._counts.items()]
            self._counts.clear()
            self._texts.clear()
        return out


class ServerEvents:
    """The bridge's :class:`Listener` (the server's thread): each callback queues an event.

    :param post: queues ``(kind, client, ...)`` for the executor and wakes it.
    :param tally: counts one of the server's refusals.
    :param pending: how many events wait (beyond the server's bound a client is closed).
    """

    def __init__(self, post: Callable[[tuple[Any, ...]], None],
                 tally: Callable[[str, str], None], pending: Callable[[], int]) -> None:
        self._post, self._tally, self._pending = post, tally, pending

    def pending(self) -> int:
        """Events waiting for the executor."""
        return self._pending()

    def on_subscribe(self, client: int, topic: str) -> None:
        """A client subscribed the channel of ``topic``."""
        self._post(('subscribe', client, topic))

    def on_unsubscribe(self, client: int, topic: str) -> None:
        """A client unsubscribed (or left) the channel of ``topic``."""
        self._post(('unsubscribe', client, topic))

    def on_client_advertise(self, client: int, channel: fp.ClientChannel) -> None:
        """A client advertised a channel to publish on."""
        self._post(('advertise', client, channel))

    def on_message_data(self, client: int, channel: fp.ClientChannel, payload: bytes) -> None:
        """A client published ``payload`` (into the bounded inbox)."""
        self._post(('data', client, channel, payload))

    def on_refused(self, client: int | None, reason: str, text: str) -> None:
        """The server refused something (it told its client already): counted."""
        self._tally(reason, text)
