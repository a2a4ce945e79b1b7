"""One Foxglove client's connection: its state and what waits to be sent to it, bounded.

What one client may cost is :class:`Limits`. Outgoing messages wait in two queues: control
messages (JSON: statuses, advertisements) go first, message data after; message data beyond
its bound drops the oldest, statuses beyond theirs are dropped, and other control messages
beyond theirs mean the client reads too slowly (:meth:`Connection.queue_text` says so, the
server closes it). All of it goes with the connection.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections import deque
from dataclasses import dataclass, field

from aiohttp import web

from ispace_foxglove import protocol as fp

CLOSE_TIMEOUT = 3.0  # [s] for a client to answer our close frame before the socket is cut

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Limits:
    """What one client may cost the server."""

    max_clients: int = 32  # connected at once; more are closed at once (1013)
    max_client_channels: int = 64  # advertised by one client at once; more refused
    max_data_bytes: int = 1 << 20  # payload of one client message data; more closes (1009)
    max_text_bytes: int = 1 << 16  # one JSON message; more closes (1009)
    max_queued_data: int = 256  # message data waiting for one client (oldest dropped)
    max_queued_bytes: int = 16 << 20  # their bytes
    max_queued_statuses: int = 64  # statuses waiting for one client (newer dropped)
    max_queued_control: int = 4096  # other JSON waiting for one client (more: too slow)
    max_pending_events: int = 4096  # client requests the owner has not taken yet (busy)


@dataclass
class Connection:
    """One connection's state; all of it goes when the connection does."""

    id: int
    ws: web.WebSocketResponse
    request: web.BaseRequest
    limits: Limits
    subscriptions: dict[int, int] = field(default_factory=dict)  # sub id -> channel id
    channels: dict[int, fp.ClientChannel] = field(default_factory=dict)  # advertised by it
    control: deque[tuple[str, bool]] = field(default_factory=deque)  # (JSON, is a status)
    statuses: int = 0  # of control
    data: deque[tuple[int, bytes]] = field(default_factory=deque)  # (channel id, frame)
    data_bytes: int = 0
    dropped: int = 0  # message data dropped for a full queue
    dropped_statuses: int = 0
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sending: bool = False  # the writer is inside a send (a stuck one: cut at the end)
    closing: bool = False

    def queue_text(self, text: str, *, is_status: bool = False) -> bool:
        """Queue a control message (a status beyond its bound is dropped, counted).

        :returns: False when the control messages piled up beyond their bound: the client
            reads too slowly (the message is not queued).
        """
        if self.closing:
            return True
        if is_status:
            if self.statuses >= self.limits.max_queued_statuses:
                self.dropped_statuses += 1
                return True
            self.statuses += 1
        elif len(self.control) - self.statuses >= self.limits.max_queued_control:
            return False
        self.control.append((text, is_status))
        self.wake.set()
        return True

    def queue_data(self, chan: int, frame: bytes) -> None:
        """Queue a message data frame of channel ``chan``, dropping the oldest beyond bound."""
        if self.closing:
            return
        self.data.append((chan, frame))
        self.data_bytes += len(frame)
        while len(self.data) > 1 and (len(self.data) > self.limits.max_queued_data
                                      or self.data_bytes > self.limits.max_queued_bytes):
            _, old = self.data.popleft()
            self.data_bytes -= len(old)
            self.dropped += 1
        self.wake.set()

    def purge(self, chan: int) -> None:
        """Drop the message data of channel ``chan`` still waiting."""
        kept = deque(item for item in self.data if item[0] != chan)
        self.data_bytes = sum(len(frame) for _, frame in kept)
        self.data = kept

    async def write(self) -> None:
        """Send the queues: control messages first, then message data."""
        ws = self.ws
        try:
            while not ws.closed:
                if self.control:
                    text, is_status = self.control.popleft()
                    self.statuses -= is_status
                    self.sending = True
                    await ws.send_str(text)
                elif self.data:
                    _, frame = self.data.popleft()
                    self.data_bytes -= len(frame)
                    self.sending = True
                    await ws.send_bytes(frame)
                else:
                    self.wake.clear()
                    await self.wake.wait()
                self.sending = False
        except (ConnectionError, RuntimeError) as exc:  # the connection went meanwhile
            _log.debug('client %d: sending stopped: %r', self.id, exc)

    async def close(self, code: int, reason: str) -> None:
        """Close with ``code`` and ``reason``; cut the socket if the client does not answer."""
        self.closing = True
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self.ws.close(code=code, message=reason.encode()[:123]),
                                   CLOSE_TIMEOUT)
        if not self.ws.closed and self.request.transport is not None:
            self.request.transport.abort()

    def state(self) -> dict[str, int]:
        """What it holds now (ids, counts, queue sizes), for tests and diagnostics."""
        return {'id': self.id, 'subscriptions': len(self.subscriptions),
                'channels': len(self.channels), 'queued_data': len(self.data),
                'queued_bytes': self.data_bytes, 'queued_control': len(self.control),
                'dropped': self.dropped, 'dropped_statuses': self.dropped_statuses}
