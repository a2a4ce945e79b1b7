"""A plain WebSocket client of the Foxglove protocol, for the bridge's tests.

It speaks the protocol of https://github.com/foxglove/ws-protocol (docs/spec.md) with the
``websockets`` package only: JSON ``serverInfo``/``advertise``/``status`` from the server,
binary message data (opcode 1, uint32 subscription id, uint64 timestamp, payload; little
endian); JSON ``subscribe``/``advertise``/``unadvertise`` and binary client message data
(opcode 1, uint32 channel id, payload) from the client. foxglove-sdk 0.30 accepts only the
subprotocol name ``foxglove.sdk.v1`` (the same protocol as ``foxglove.websocket.v1``).
"""

from __future__ import annotations

import json
import struct
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from typing import Any

import pytest
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']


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
def foxglove_client() -> Iterator[Callable[[int], FoxgloveClient]]:
    """A factory of clients of ``ws://127.0.0.1:<port>``, closed at teardown."""
    with ExitStack() as stack:

        def make(port: int) -> FoxgloveClient:
            return FoxgloveClient(stack.enter_context(connect(
                f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS, max_size=None,
                open_timeout=10)))

        yield make
