"""The console's server over a real WebSocket against a real live loop (default world).

One loop for the module (paced to the wall clock, as ``ispace console`` runs it), one
aiohttp client per test. The command line itself is run once as a process: it serves the
page by its names and its ``--allowed-host`` only, and ends cleanly on SIGTERM.
"""

from __future__ import annotations

import asyncio
import json
import os
import select
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import aiohttp
import cv2
import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from ispace_bringup.config import RunConfig
from ispace_bringup.live import live_loop
from ispace_common.geometry import cell_to_map
from ispace_common.qos import COMMAND_QOS, EVENT_QOS
from ispace_console.cli import attach_console, url_token
from ispace_console.goals import free_space, reachable_from
from ispace_console.protocol import unpack_binary
from ispace_console.server import ConsoleServer, ServerThread
from rclpy.node import Node

pytestmark = pytest.mark.host

WAIT = 20.0  # [s] bound on any wait for the loop (a busy machine)


class Loop:
    """The live loop, the console on it, its server, and an observer node."""

    def __init__(self) -> None:
        self.graph = live_loop(RunConfig(world='default'))
        self.console = attach_console(self.graph)
        self.observer = Node('observer', context=self.graph.context)
        self.goals: list[PoseStamped] = []
        self.commands: list[tuple[float, float]] = []  # (linear x, angular z)
        stamped = self.graph.node('control').get_parameter('use_stamped_cmd_vel').value
        self.observer.create_subscription(PoseStamped, '/ugv0/goal_pose', self.goals.append,
                                          EVENT_QOS)
        self.observer.create_subscription(TwistStamped if stamped else Twist,
                                          '/ugv0/nc/cmd_vel', self._command, COMMAND_QOS)
        self.graph.add(self.observer)
        self.graph.start()
        self.server = ServerThread(self.console.server.app())
        self.ws_url = f'http://127.0.0.1:{self.server.port}/ws'

    def _command(self, msg: Any) -> None:
        twist = msg.twist if hasattr(msg, 'twist') else msg
        self.commands.append((twist.linear.x, twist.angular.z))

    def close(self) -> None:
        self.server.close()
        self.graph.close()


@pytest.fixture(scope='module')
def loop() -> Iterator[Loop]:
    lp = Loop()
    try:
        yield lp
    finally:
        lp.close()


def until(condition: Callable[[], bool], timeout: float = WAIT) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _holds(condition: Callable[[], bool]) -> bool:
    try:
        return bool(condition())
    except LookupError:
        return False


class Client:
    """An aiohttp WebSocket client that files what it receives by type."""

    def __init__(self, ws: aiohttp.ClientWebSocketResponse) -> None:
        self.ws = ws
        self.texts: list[dict[str, Any]] = []
        self.binaries: list[tuple[dict[str, Any], bytes]] = []

    async def until(self, condition: Callable[[], bool], timeout: float = WAIT) -> bool:
        """Read messages until ``condition`` holds or ``timeout`` [s] passes.

        A condition on a message not received yet (``c.of('state')[-1]``) does not hold.
        """
        deadline = time.monotonic() + timeout
        while not _holds(condition):
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                msg = await self.ws.receive(timeout=left)
            except asyncio.TimeoutError:
                return False
            if msg.type == aiohttp.WSMsgType.TEXT:
                self.texts.append(json.loads(msg.data))
            elif msg.type == aiohttp.WSMsgType.BINARY:
                self.binaries.append(unpack_binary(msg.data))
            else:
                return False
        return True

    def of(self, kind: str) -> list[dict[str, Any]]:
        return [t for t in self.texts if t['type'] == kind]

    async def ask(self, message: dict[str, Any] | str) -> dict[str, Any]:
        """Send a request; its reply (the next ack or refused)."""
        n = len(self.of('ack')) + len(self.of('refused'))
        await self.ws.send_str(message if isinstance(message, str) else json.dumps(message))
        replies = lambda: [t for t in self.texts if t['type'] in ('ack', 'refused')]  # noqa: E731
        assert await self.until(lambda: len(replies()) > n, 10.0)
        return replies()[n]


def far_goal(loop: Loop) -> tuple[float, float, float, float]:
    """(u, v, x, y) of a free cell the robot reaches, far from it: a goal to click on."""
    state = loop.console.node.states['ugv0']
    assert until(lambda: state.model is not None and state.pose is not None)
    model, pose = state.model, state.pose
    free = free_space(state.edges, model, state.clearance, pose[:2])
    reach = reachable_from(free, model.cell(*pose[:2]))
    reach[:5], reach[-5:], reach[:, :5], reach[:, -5:] = False, False, False, False
    # the farthest cell that keeps 2 cells to the configuration space's border
    reach = cv2.erode(reach.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    rows, cols = np.nonzero(reach)
    x, y = cell_to_map(rows, cols, model.resolution, origin=model.origin)
    i = int(np.argmax(np.hypot(x - pose[0], y - pose[1])))
    u, v = model.map_to_view(float(x[i]), float(y[i]))
    return u, v, float(x[i]), float(y[i])


def session(loop: Loop, body: Callable[[Client], Any]) -> None:
    async def run() -> None:
        async with aiohttp.ClientSession() as s, s.ws_connect(loop.ws_url) as ws:
            await body(Client(ws))
    asyncio.run(run())


def test_hello_map_frames_and_state_arrive(loop: Loop) -> None:
    async def body(c: Client) -> None:
        frames = lambda: [h for h, _ in c.binaries if h['kind'] == 'frame']  # noqa: E731
        assert await c.until(lambda: len(frames()) >= 3 and len(c.of('state')) >= 2
                             and any(h['kind'] == 'edges' for h, _ in c.binaries))
        assert c.texts[0] == {'type': 'hello', 'robots': ['ugv0'], 'mode': 'world',
                              'world': 'default', 'stopped': False}
        [grid] = c.of('map')
        assert (grid['width'], grid['height']) == (320, 240)
        assert grid['resolution'] == pytest.approx(4.0 / 320)
        header, jpeg = next((h, p) for h, p in c.binaries if h['kind'] == 'frame')
        assert jpeg[:2] == b'\xff\xd8' and header['mime'] == 'image/jpeg'
        assert [h['seq'] for h in frames()] == sorted({h['seq'] for h in frames()})
        _, png = next((h, p) for h, p in c.binaries if h['kind'] == 'edges')
        assert png[:4] == b'\x89PNG'
        robot = c.of('state')[-1]['robots']['ugv0']
        assert robot['pose'] is not None and robot['links']['uplink']['delay'] == 0.0
    session(loop, body)


def test_a_goal_by_a_click_reaches_the_planner_and_bad_ones_are_refused(loop: Loop) -> None:
    async def body(c: Client) -> None:
        assert await c.until(lambda: bool(c.of('state')))
        state = loop.console.node.states['ugv0']
        for bad, words in (('{"type": "goal"', 'not JSON'),
                           ({'type': 'goal', 'robot': 'ugv0', 'u': 'left', 'v': 0.5}, 'number'),
                           ({'type': 'goal', 'robot': 'ugv0', 'u': 1.5, 'v': 0.5}, 'off the map'),
                           ({'type': 'goal', 'robot': 'ugv7', 'u': 0.5, 'v': 0.5}, 'unknown'),
                           ({'type': 'link', 'robot': 'ugv0', 'delay': '0.3'}, 'number'),
                           ({'type': 'ping'}, 'unknown message type')):
            reply = await c.ask(bad)
            assert reply['type'] == 'refused' and words in reply['message'], reply
        # an edge cell of the map the console holds: inside an obstacle
        rows, cols = np.nonzero(state.edges[5:-5, 5:-5])
        r, c0 = int(rows[len(rows) // 2]) + 5, int(cols[len(cols) // 2]) + 5
        model = state.model
        u, v = (c0 + 0.5) / model.width, 1.0 - (r + 0.5) / model.height
        reply = await c.ask({'type': 'goal', 'robot': 'ugv0', 'u': u, 'v': v})
        assert reply['type'] == 'refused' and 'obstacle' in reply['message'], reply
        # the server still serves: a good click is sent and the planner takes it
        sent = time.monotonic()
        u, v, x, y = far_goal(loop)
        reply = await c.ask({'type': 'goal', 'robot': 'ugv0', 'u': u, 'v': v})
        assert reply['type'] == 'ack', reply
        assert (reply['x'], reply['y']) == pytest.approx((x, y), abs=1e-3)
        assert until(lambda: bool(loop.goals), 5.0)
        assert time.monotonic() - sent < 5.0
        goal = loop.goals[-1]
        assert goal.header.frame_id == 'map'
        assert (goal.pose.position.x, goal.pose.position.y) == pytest.approx((x, y))
        planner = loop.graph.node('planner')
        assert until(lambda: planner.goal_xy == pytest.approx((x, y)), 5.0)
        assert await c.until(lambda: c.of('state')[-1]['robots']['ugv0']['status']
                             == 'driving')
        assert await c.until(lambda: bool(c.of('state')[-1]['robots']['ugv0']['path']))
    session(loop, body)


def test_a_link_change_sets_the_relay_and_what_follows_from_it(loop: Loop) -> None:
    uplink, downlink = loop.graph.node('uplink'), loop.graph.node('downlink')
    control = loop.graph.node('control')

    async def body(c: Client) -> None:
        reply = await c.ask({'type': 'link', 'robot': 'ugv0', 'link': 'uplink', 'delay': 0.3,
                             'loss': 0.05})
        assert reply['type'] == 'ack', reply
        assert uplink.get_parameter('delay').value == 0.3
        assert uplink.get_parameter('loss').value == 0.05
        assert downlink.get_parameter('delay').value == 0.0
        reply = await c.ask({'type': 'link', 'robot': 'all', 'link': 'downlink',
                             'delay': 0.2, 'jitter': 0.01})
        assert reply['type'] == 'ack', reply
        assert downlink.get_parameter('jitter').value == 0.01
        assert control.get_parameter('downlink_delay').value == 0.2  # a follow-up
        assert (await c.ask({'type': 'link', 'robot': 'ugv0', 'loss': 2.0}))['type'] == \
            'refused'
        assert await c.until(lambda: c.of('state')[-1]['robots']['ugv0']['links']['uplink']
                             ['delay'] == 0.3)
        # the relay's recent delay (its diagnostics) follows the new uplink delay
        assert await c.until(lambda: (c.of('state')[-1]['robots']['ugv0']['links']['uplink']
                                      ['measured_delay_ms'] or 0) > 250)
        reply = await c.ask({'type': 'link', 'robot': 'all', 'delay': 0.0, 'jitter': 0.0,
                             'loss': 0.0})
        assert reply['type'] == 'ack'
        assert uplink.get_parameter('delay').value == 0.0
    session(loop, body)


def test_stop_holds_zero_commands_and_release_resumes(loop: Loop) -> None:
    control = loop.graph.node('control')

    async def body(c: Client) -> None:
        _, _, x, y = far_goal(loop)
        reply = await c.ask({'type': 'goal', 'robot': 'ugv0', 'x': x, 'y': y})
        assert reply['type'] == 'ack', reply
        assert until(lambda: any(abs(v) > 0.01 for v, _ in loop.commands[-3:]))
        reply = await c.ask({'type': 'stop', 'hold': True})
        assert reply['type'] == 'ack' and control.get_parameter('hold').value is True
        n = len(loop.commands)
        assert until(lambda: len(loop.commands) >= n + 6)
        # a command or two sent before the hold may still reach the observer; then only zeros
        first = next(i for i in range(n, len(loop.commands)) if loop.commands[i] == (0.0, 0.0))
        assert first <= n + 2 and all(cmd == (0.0, 0.0) for cmd in loop.commands[first:])
        assert await c.until(lambda: c.of('state')[-1]['stopped']
                             and c.of('state')[-1]['robots']['ugv0']['status'] == 'stopped')
        reply = await c.ask({'type': 'stop', 'hold': False})
        assert reply['type'] == 'ack' and control.get_parameter('hold').value is False
        m = len(loop.commands)
        assert until(lambda: any(abs(v) > 0.01 for v, _ in loop.commands[m:]))
    session(loop, body)


def test_a_token_is_needed_when_asked_and_off_loopback() -> None:
    assert url_token('127.0.0.1', None) is None and url_token('::1', None) is None
    assert url_token('localhost', None) is None
    made = url_token('0.0.0.0', None)
    assert made and len(made) >= 16 and url_token('0.0.0.0', None) != made
    assert url_token('192.168.1.5', 'abc') == 'abc'
    from ispace_console.hub import Hub, Requests

    server = ConsoleServer(Hub(), Requests(), robots=['ugv0'], mode='attach', world=None,
                           limits={}, token='s3cret')
    thread = ServerThread(server.app(), token='s3cret')
    try:
        base = f'http://127.0.0.1:{thread.port}'
        for path in ('/', '/ws', '/?token=wrong'):
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(base + path, timeout=5)
            assert err.value.code == 403
        with urllib.request.urlopen(thread.url, timeout=5) as page:
            assert page.status == 200 and b'<canvas' in page.read()

        async def hello() -> dict[str, Any]:
            async with aiohttp.ClientSession() as s, \
                    s.ws_connect(f'{base}/ws?token=s3cret') as ws:
                return json.loads((await ws.receive(timeout=5)).data)
        assert asyncio.run(hello())['mode'] == 'attach'
    finally:
        thread.close()


def http_status(url: str, host: str) -> int:
    """The status of GET ``url`` with the header ``Host: host``."""
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers={'Host': host}),
                                    timeout=10) as reply:
            return int(reply.status)
    except urllib.error.HTTPError as exc:
        return int(exc.code)


def test_the_command_serves_and_ends_cleanly_on_sigterm() -> None:
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    ispace = str(Path(sys.executable).parent / 'ispace')  # the console script of the venv
    proc = subprocess.Popen([ispace, 'console', '--world', 'default', '--port', '0',
                             '--allowed-host', 'console.lan'],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            env=env)
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 60.0)  # bounded: no hang
        line = proc.stdout.readline() if ready else ''
        assert 'http://127.0.0.1:' in line, line
        url = line.split()[-1]
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        port = int(url.rstrip('/').rsplit(':', 1)[1])
        for host, code in ((f'localhost:{port}', 200), (f'console.lan:{port}', 200),
                           (f'evil.example:{port}', 403), (f'console.lan:{port + 1}', 403)):
            assert http_status(url, host) == code, host
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 128 + signal.SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
