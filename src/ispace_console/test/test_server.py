"""The web server on a hub fed by hand (no ROS): newest items only, bad items skipped.

Whatever a client sends, it gets a refusal and its socket is kept, except a message over
the read bound (closed, 1009) and a text frame that is not UTF-8 (closed, 1007); the server
logs no error for either and serves the next client.
"""

from __future__ import annotations

import asyncio
import json
import logging
import socket
import struct
import threading
import time
from collections.abc import Iterator
from typing import Any

import aiohttp
import pytest
from ispace_console.hub import Hub, Requests
from ispace_console.protocol import GoalRequest, unpack_binary
from ispace_console.server import MAX_READ, ConsoleServer, ServerThread


def broken(_: Any) -> bytes:
    raise ValueError('a frame of the wrong size')


async def next_text(ws: Any) -> Any:
    """The next JSON text message; the newer frames sent meanwhile are skipped."""
    while True:
        msg = await ws.receive(timeout=5)
        if msg.type == aiohttp.WSMsgType.TEXT:
            return json.loads(msg.data)
        assert msg.type == aiohttp.WSMsgType.BINARY, msg


def test_a_frame_that_fails_to_convert_is_skipped_and_the_client_keeps_its_stream() -> None:
    hub, requests = Hub(), Requests()
    server = ConsoleServer(hub, requests, robots=['ugv0'], mode='attach', world=None,
                           limits={'delay': (0.0, 10.0)})
    thread = ServerThread(server.app())
    hub.put(('frame', 'ugv0'), b'raw', convert=broken)
    hub.put('state', {'type': 'state', 'stopped': True, 'robots': {}})

    async def client() -> tuple[list[Any], float]:
        got: list[Any] = []
        async with aiohttp.ClientSession() as s, \
                s.ws_connect(f'http://127.0.0.1:{thread.port}/ws') as ws:
            got.append(json.loads((await ws.receive(timeout=5)).data))  # hello
            got.append(json.loads((await ws.receive(timeout=5)).data))  # state
            for seq in range(2, 12):  # good frames after the broken one (version 1)
                hub.put(('frame', 'ugv0'), b'\xff\xd8' + bytes([seq]))
            header, payload = unpack_binary((await ws.receive(timeout=5)).data)
            got.append((header, payload))
            await ws.send_bytes(b'\x00')
            got.append(await next_text(ws))
            # a request the ROS side answers
            await ws.send_str(json.dumps({'type': 'goal', 'robot': 'ugv0', 'x': 1, 'y': 2}))
            for _ in range(100):
                pending = requests.drain()
                if pending:
                    [(req, fut)] = pending
                    assert req == GoalRequest('ugv0', 1.0, 2.0, False)
                    fut.set_result({'type': 'ack', 'request': 'goal', 'message': 'ok'})
                    break
                await asyncio.sleep(0.02)
            got.append(await next_text(ws))
            t0 = time.monotonic()
            await asyncio.get_running_loop().run_in_executor(None, thread.close)
            closed = await ws.receive(timeout=5)
            assert closed.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED)
            return got, time.monotonic() - t0

    try:
        got, close_s = asyncio.run(client())
    finally:
        thread.close()
    assert got[0]['type'] == 'hello' and got[0]['stopped'] is True
    assert got[1]['type'] == 'state'
    header, payload = got[2]
    assert header['kind'] == 'frame' and header['seq'] >= 2 and payload[:2] == b'\xff\xd8'
    assert got[3]['type'] == 'refused' and got[3]['request'] == 'message'
    assert got[4] == {'type': 'ack', 'request': 'goal', 'message': 'ok'}
    assert close_s < 5.0  # the open WebSocket does not hold the shutdown


class Answerer:
    """The ROS side's stand-in: acks every request submitted, on a thread of its own."""

    def __init__(self, requests: Requests) -> None:
        self.requests, self.taken = requests, list[Any]()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.01):
            for request, reply in self.requests.drain():
                self.taken.append(request)
                reply.set_result({'type': 'ack', 'request': 'goal', 'message': 'ok'})

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


@pytest.fixture
def served() -> Iterator[tuple[ServerThread, Answerer]]:
    """A console server on 127.0.0.1 whose requests are all acked."""
    hub, requests = Hub(), Requests()
    server = ConsoleServer(hub, requests, robots=['ugv0'], mode='attach', world=None,
                           limits={'delay': (0.0, 10.0)})
    thread = ServerThread(server.app())
    answerer = Answerer(requests)
    try:
        yield thread, answerer
    finally:
        answerer.close()
        thread.close()


GOAL = {'type': 'goal', 'robot': 'ugv0', 'x': 1.0, 'y': 2.0}
NASTY: list[tuple[str | bytes, str]] = [
    ('[' * 2040, 'nested too deep'),
    ('[' * 100_000, 'at most'),
    ('{"type": "goal", "robot": "ugv0", "x": 1' + '0' * 400 + ', "y": 1}', 'too large'),
    ('{"type": "goal", "robot": "ugv0", "x": NaN, "y": 1}', 'finite'),
    ('{"type": "goal", "robot": "ugv0", "x": Infinity, "y": 1}', 'finite'),
    ('{"type": "link", "robot": "ugv0", "delay": -Infinity}', 'finite'),
    ('{"type": "goal", "robot": "ugv0", "x": 1e999, "y": 1}', 'finite'),
    (b'\xff\xfe\x80{"type": "stop"}', 'binary'),
    (json.dumps(GOAL).encode(), 'binary'),
    ('x' * 1_000_000, 'at most'),
    ('\u00e9' * 500_000, 'at most'),
]


async def reply_to(ws: Any, message: str | bytes) -> dict[str, Any]:
    """Send ``message``; the next text reply (frames sent meanwhile skipped)."""
    if isinstance(message, bytes):
        await ws.send_bytes(message)
    else:
        await ws.send_str(message)
    return dict(await next_text(ws))


def test_nasty_messages_are_refused_and_the_socket_kept(
        served: Any, caplog: pytest.LogCaptureFixture) -> None:
    thread, answerer = served
    caplog.set_level(logging.INFO)

    async def client() -> list[dict[str, Any]]:
        async with aiohttp.ClientSession() as s, \
                s.ws_connect(f'http://127.0.0.1:{thread.port}/ws') as ws:
            assert (await next_text(ws))['type'] == 'hello'
            replies = [await reply_to(ws, message) for message, _ in NASTY]
            replies.append(await reply_to(ws, json.dumps(GOAL)))  # then a good one
            return replies

    replies = asyncio.run(client())
    for (message, words), reply in zip(NASTY, replies[:-1], strict=True):
        assert reply['type'] == 'refused' and words in reply['message'], (message[:40], reply)
        assert len(reply['message']) < 200
    assert replies[-1] == {'type': 'ack', 'request': 'goal', 'message': 'ok'}
    assert answerer.taken == [GoalRequest('ugv0', 1.0, 2.0, False)]  # no refused one got by
    errors = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert not errors, [r.getMessage() for r in errors]


def raw_close_code(port: int, length: int, timeout: float = 10.0) -> int:
    """The code of the close frame the server sends after a text frame header of ``length``.

    A hand-made client: the upgrade, then only the frame's header and 4 bytes of it, so that
    the close frame is read rather than lost to a reset while a client still writes.
    """
    deadline = time.monotonic() + timeout
    with socket.create_connection(('127.0.0.1', port), timeout=timeout) as sock:
        sock.sendall(f'GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                     'Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n'
                     'Sec-WebSocket-Version: 13\r\n\r\n'.encode())
        got = b''
        while b'\r\n\r\n' not in got:
            assert time.monotonic() < deadline, 'no upgrade'
            chunk = sock.recv(4096)
            assert chunk, got
            got += chunk
        head, _, got = got.partition(b'\r\n\r\n')
        assert head.startswith(b'HTTP/1.1 101'), head
        mask = b'\x01\x02\x03\x04'
        sock.sendall(bytes([0x81, 0x80 | 127]) + struct.pack('>Q', length) + mask
                     + bytes(b ^ m for b, m in zip(b'xxxx', mask, strict=True)))
        def need(size: int) -> bytes:
            nonlocal got
            while len(got) < size:
                assert time.monotonic() < deadline, 'no close frame in time'
                chunk = sock.recv(65536)
                assert chunk, f'closed without a close frame (after {got[:20]!r})'
                got += chunk
            return got

        while True:  # the server's frames (unmasked) until its close
            opcode, n, at = need(2)[0] & 0x0F, got[1] & 0x7F, 2
            if n == 126:
                n, at = struct.unpack('>H', need(4)[2:4])[0], 4
            elif n == 127:
                n, at = struct.unpack('>Q', need(10)[2:10])[0], 10
            need(at + n)
            if opcode == 0x8:
                return int(struct.unpack('>H', got[at:at + 2])[0])
            got = got[at + n:]


def test_an_oversized_message_or_bad_utf8_text_closes_with_its_code(
        served: Any, caplog: pytest.LogCaptureFixture) -> None:
    thread, _ = served
    caplog.set_level(logging.INFO)
    url = f'http://127.0.0.1:{thread.port}/ws'

    # over the bound: the server closes as soon as the frame's header says so
    assert raw_close_code(thread.port, MAX_READ + 1) == aiohttp.WSCloseCode.MESSAGE_TOO_BIG

    async def not_utf8() -> int | None:
        async with aiohttp.ClientSession() as s, s.ws_connect(url) as ws:
            assert (await next_text(ws))['type'] == 'hello'
            await ws.send_frame(b'{"type": "stop", \xff}', aiohttp.WSMsgType.TEXT)
            while True:  # frames and states until the close
                msg = await ws.receive(timeout=10)
                if msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):
                    return ws.close_code
    assert asyncio.run(not_utf8()) == aiohttp.WSCloseCode.INVALID_TEXT

    async def still_serving() -> dict[str, Any]:
        async with aiohttp.ClientSession() as s, s.ws_connect(url) as ws:
            assert (await next_text(ws))['type'] == 'hello'
            return await reply_to(ws, json.dumps(GOAL))
    assert asyncio.run(still_serving())['type'] == 'ack'
    errors = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert not errors, [r.getMessage() for r in errors]
