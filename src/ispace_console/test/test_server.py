"""The web server on a hub fed by hand (no ROS): newest items only, bad items skipped."""

from __future__ import annotations

import asyncio
import json
import time
from typing import Any

import aiohttp
from ispace_console.hub import Hub, Requests
from ispace_console.protocol import GoalRequest, unpack_binary
from ispace_console.server import ConsoleServer, ServerThread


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
