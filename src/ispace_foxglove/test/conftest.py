"""A plain WebSocket client of the Foxglove protocol, for the bridge's tests.

It speaks the protocol of https://github.com/foxglove/ws-protocol (docs/spec.md) with the
``websockets`` package only: JSON ``serverInfo``/``advertise``/``status`` from the server,
binary message data (opcode 1, uint32 subscription id, uint64 timestamp, payload; little
endian); JSON ``subscribe``/``advertise``/``unadvertise`` and binary client message data
(opcode 1, uint32 channel id, payload) from the client. It offers the subprotocol
``foxglove.websocket.v1``, as the Foxglove app does.
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from typing import Any

import pytest
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ['foxglove.websocket.v1']


class FoxgloveClient:
    """One connection; :meth:`wait` reads messages until a condition holds."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}  # advertised, by id
        self.removed: list[int] = []
        self.statuses: list[dict[str, Any]] = []
        self.received: dict[int, list[tuple[int, bytes]]] = {}  # sub id -> (stamp, payload)
        self.text: list[dict[str, Any]] = []  # every JSON message
        self._next = 1

    def pump(self, timeout: float) -> bool:
        """Read one message within ``timeout`` [s]; whether one came."""
        try:
            raw = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return False
        if isinstance(raw, bytes):
            assert raw[0] == 1, f'unexpected binary opcode {raw[0]}'
            sub, stamp = struct.unpack_from('<IQ', raw, 1)
            self.received.setdefault(sub, []).append((stamp, raw[13:]))
            return True
        msg = json.loads(raw)
        self.text.append(msg)
        if msg['op'] == 'serverInfo':
            self.server_info = msg
        elif msg['op'] == 'advertise':
            self.channels.update({c['id']: c for c in msg['channels']})
        elif msg['op'] == 'unadvertise':
            for cid in msg['channelIds']:
                self.channels.pop(cid, None)
                self.removed.append(cid)
        elif msg['op'] == 'status':
            self.statuses.append(msg)
        return True

    def wait(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Read messages until ``condition()`` holds or ``timeout`` [s] of wall time passes."""
        deadline = time.monotonic() + timeout
        while not condition():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self.pump(min(left, 0.1))
        return True

    def channel(self, topic: str) -> dict[str, Any] | None:
        """The advertised channel of ``topic``, or None."""
        return next((c for c in self.channels.values() if c['topic'] == topic), None)

    def subscribe(self, topic: str) -> int:
        """Subscribe the advertised channel of ``topic``; the subscription id."""
        chan = self.channel(topic)
        assert chan is not None, f'{topic} is not advertised: {sorted(self.topics())}'
        sub = self._next
        self._next += 1
        self.send({'op': 'subscribe', 'subscriptions': [{'id': sub, 'channelId': chan['id']}]})
        return sub

    def topics(self) -> list[str]:
        return [c['topic'] for c in self.channels.values()]

    def messages(self, sub: int) -> list[bytes]:
        return [payload for _, payload in self.received.get(sub, [])]

    def advertise(self, topic: str, schema_name: str, encoding: str) -> int:
        """Advertise a client channel; its id."""
        cid = self._next
        self._next += 1
        self.send({'op': 'advertise', 'channels': [
            {'id': cid, 'topic': topic, 'encoding': encoding, 'schemaName': schema_name}]})
        return cid

    def publish(self, channel: int, payload: bytes) -> None:
        self.ws.send(b'\x01' + struct.pack('<I', channel) + payload)

    def send(self, msg: dict[str, Any]) -> None:
        self.ws.send(json.dumps(msg))

    def refusals(self) -> list[str]:
        return [s['message'] for s in self.statuses if s['message'].startswith('refused')]


@pytest.fixture
def foxglove_client() -> Iterator[Callable[..., FoxgloveClient]]:
    """A factory of clients of ``ws://127.0.0.1:<port>``, closed at teardown.

    Keyword arguments go to ``websockets``' ``connect`` (``origin=``, ``subprotocols=``...).
    """
    with ExitStack() as stack:

        def make(port: int, **kwargs: Any) -> FoxgloveClient:
            options: dict[str, Any] = {'subprotocols': SUBPROTOCOLS, 'max_size': None,
                                       'open_timeout': 10, **kwargs}
            return FoxgloveClient(stack.enter_context(connect(f'ws://127.0.0.1:{port}',
                                                              **options)))

        yield make


def handshake(port: int, *, host: str | None = None, origin: str | None = None,
              protocols: tuple[str, ...] = ('foxglove.websocket.v1',),
              timeout: float = 10.0) -> tuple[int, bytes]:
    """The HTTP status and what follows the headers of one raw WebSocket upgrade request.

    ``host`` is sent as the ``Host`` header (default ``127.0.0.1:<port>``), ``origin`` as
    ``Origin`` when given. On a 101 the bytes after the headers are the first frames (read
    until ``timeout`` or the first frame); on a refusal, the response body.
    """
    key = base64.b64encode(os.urandom(16)).decode()
    lines = ['GET / HTTP/1.1', f'Host: {host if host is not None else f"127.0.0.1:{port}"}',
             'Upgrade: websocket', 'Connection: Upgrade', f'Sec-WebSocket-Key: {key}',
             'Sec-WebSocket-Version: 13']
    if protocols:
        lines.append('Sec-WebSocket-Protocol: ' + ', '.join(protocols))
    if origin is not None:
        lines.append(f'Origin: {origin}')
    deadline = time.monotonic() + timeout
    with socket.create_connection(('127.0.0.1', port), timeout=timeout) as sock:
        sock.sendall(('\r\n'.join(lines) + '\r\n\r\n').encode())
        data = b''
        while b'\r\n\r\n' not in data or len(data.partition(b'\r\n\r\n')[2]) < 2:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            sock.settimeout(left)
            try:
                chunk = sock.recv(65536)
            except TimeoutError:
                break
            if not chunk:
                break
            data += chunk
    head, _, rest = data.partition(b'\r\n\r\n')
    status = int(head.split(b' ', 2)[1]) if head.startswith(b'HTTP/1.1 ') else 0
    return status, rest


@pytest.fixture
def raw_handshake() -> Callable[..., tuple[int, bytes]]:
    """:func:`handshake`, for tests (their modules cannot import this one)."""
    return handshake
