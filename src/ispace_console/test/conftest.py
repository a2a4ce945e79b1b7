"""The browser tests' harness: the loop, the console serving it, Chromium and a probe node.

Fixture ``console`` (one per test module that asks for it) runs ``live_loop`` on an
invented world (one block at a seeded random place, a 5 Hz camera) in this process with the
console's node and server on a free port, launches Debian's Chromium headless through
Playwright (``executable_path``: never a downloaded browser) and puts a probe node on the
loop's Context that hears ``goal_pose``, the ground truth and the edge map. Fixture ``tab``
is a fresh page whose script errors fail the test. Without Chromium or Playwright the
fixtures skip, saying which is missing and how to get it.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

CHROMIUM = Path(os.environ.get('ISPACE_CHROMIUM', '/usr/bin/chromium'))
APT_LINE = 'apt-get install -y chromium chromium-driver'
CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
                 '--no-first-run', '--disable-background-networking',
                 '--disable-component-update', '--disable-sync']
VIEWPORT = {'width': 1280, 'height': 800}
CAMERA_RATE = 5.0  # [Hz]
LOOP_READY_S = 30.0  # [s] for the loop's first edge map and ground truth
# What Chromium logs for each refused reconnection while a server is away: not a page error.
WS_RETRY = 'WebSocket connection to'


def playwright_or_skip(chromium: Path) -> Any:
    """Playwright's ``sync_playwright``; skips, saying what is missing, without it or Chromium."""
    if not (chromium.is_file() and os.access(chromium, os.X_OK)):
        pytest.skip(f'no Chromium at {chromium}: as root, {APT_LINE} (make test runs '
                    'tools/ensure_chromium.sh), or set ISPACE_CHROMIUM to its path')
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        pytest.skip(f'Playwright cannot be imported ({exc}): pip install -r requirements.txt '
                    '(playwright==1.66.0)')
    return sync_playwright


@pytest.fixture
def browser_check() -> Callable[[Path], Any]:
    """The check that makes the browser tests skip without Chromium or Playwright."""
    return playwright_or_skip


def invented_world(path: Path, seed: int) -> dict[str, Any]:
    """A 4 m x 3 m floor with one block at a random place, a UGV and a free point 1 m away.

    :returns: ``doc`` (the world, written to ``path``), ``block`` (the block's centre) and
        ``click`` (the free point).
    """
    rng = np.random.default_rng(seed)
    start = [round(float(rng.uniform(0.45, 0.8)), 3), round(float(rng.uniform(0.45, 0.8)), 3)]
    block = [round(float(rng.uniform(2.5, 3.1)), 3), round(float(rng.uniform(1.7, 2.2)), 3)]
    doc = {
        'name': f'console_test_{seed}',
        'workspace': {'width': 4.0, 'height': 3.0},
        'floor': {'color': [196, 190, 178], 'texture': 0.04},
        'obstacles': [{'type': 'rectangle', 'center': block, 'size': [0.5, 0.45],
                       'yaw': round(float(rng.uniform(0.0, 0.6)), 3), 'color': 'teal'}],
        # the file's goal is never sent (the page sets the goals)
        'robots': [{'id': 'ugv0', 'marker_id': 0, 'start': [*start, 0.0], 'goal': [3.4, 0.5],
                    'body_radius': 0.12, 'wheel_radius': 0.03, 'track_width': 0.2,
                    'max_wheel_speed': 15.0, 'max_wheel_accel': 40.0}],
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    angle = float(rng.uniform(0.0, 0.5))
    return {'doc': doc, 'block': block,
            'click': (start[0] + math.cos(angle), start[1] + math.sin(angle))}


def wait_for(condition: Callable[[], bool], timeout: float, step: float = 0.02) -> bool:
    """Poll ``condition`` until it holds or ``timeout`` [s] of wall time passes."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(step)
    return True


@dataclass
class Probe:
    """What the page caused, heard on the loop's Context (monotonic receive times)."""

    goals: list[tuple[float, float, float]] = field(default_factory=list)  # (t, x, y)
    truth: tuple[float, float] | None = None
    grid: Any = None  # nav_msgs/MapMetaData of the edge map
    lock: threading.Lock = field(default_factory=threading.Lock)

    def attach(self, node: Any, robot: str) -> None:
        from geometry_msgs.msg import PoseStamped
        from ispace_common.qos import EVENT_QOS, LATCHED_QOS
        from nav_msgs.msg import OccupancyGrid, Odometry

        def on_goal(msg: PoseStamped) -> None:
            with self.lock:
                self.goals.append((time.monotonic(), msg.pose.position.x,
                                   msg.pose.position.y))

        def on_truth(msg: Odometry) -> None:
            self.truth = (msg.pose.pose.position.x, msg.pose.pose.position.y)

        def on_grid(msg: OccupancyGrid) -> None:
            self.grid = msg.info

        node.create_subscription(PoseStamped, f'/{robot}/goal_pose', on_goal, EVENT_QOS)
        # reliable, depth 10: as the simulator publishes it
        node.create_subscription(Odometry, f'/{robot}/ground_truth', on_truth, 10)
        node.create_subscription(OccupancyGrid, f'/{robot}/edge_map', on_grid, LATCHED_QOS)

    def goals_after(self, t: float) -> list[tuple[float, float, float]]:
        with self.lock:
            return [g for g in self.goals if g[0] >= t]


def serve(server: Any, port: int = 0, token: str | None = None) -> Any:
    """A thread serving the console's page on 127.0.0.1 (port 0: a free one)."""
    from ispace_console.server import ServerThread

    return ServerThread(server.app(), host='127.0.0.1', port=port, token=token)


@dataclass
class Console:
    """The loop, the console serving it and a browser, for every test of a module.

    :ivar server: the console's :class:`~ispace_console.server.ConsoleServer`;
    :ivar web: the thread serving it.
    """

    loop: Any
    probe: Probe
    world: dict[str, Any]
    browser: Any
    server: Any
    web: Any
    extra: list[Any] = field(default_factory=list)  # other server threads, closed at the end

    @property
    def url(self) -> str:
        return str(self.web.url)

    until = staticmethod(wait_for)

    def restart(self, port: int) -> None:
        """Serve the same console again on ``port`` (after ``web.close()``)."""
        self.web = serve(self.server, port)

    def with_token(self, token: str) -> Any:
        """A second server of the same console that needs ``?token=`` (a non-loopback one's)."""
        from ispace_console.server import ConsoleServer

        s = self.server
        web = serve(ConsoleServer(s.hub, s.requests, robots=s.robots, mode=s.mode,
                                  world=s.world, limits=s.limits, token=token), token=token)
        self.extra.append(web)
        return web


@pytest.fixture(scope='module')
def console(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Console]:
    sync_playwright = playwright_or_skip(CHROMIUM)
    from ispace_bringup.config import RunConfig
    from ispace_bringup.live import live_loop
    from ispace_console.cli import attach_console
    from rclpy.node import Node

    folder = tmp_path_factory.mktemp('console')
    world = invented_world(folder / 'world.yaml', seed=17)
    pw = sync_playwright().start()
    try:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS,
                                     headless=True)
    except Exception as exc:  # a Chromium that cannot start here: say why, then skip
        pw.stop()
        pytest.skip(f'Chromium at {CHROMIUM} does not start headless: '
                    f'{str(exc).splitlines()[0]} (reinstall: {APT_LINE})')
    loop = live_loop(RunConfig(world=str(folder / 'world.yaml'), camera_rate=CAMERA_RATE,
                               out=folder / 'run'))
    console = None
    try:
        probe = Probe()
        probe_node = Node('browser_probe', context=loop.context)
        probe.attach(probe_node, 'ugv0')
        loop.add(probe_node)
        server = attach_console(loop).server  # its node joins the loop before start()
        console = Console(loop=loop, probe=probe, world=world, browser=browser,
                          server=server, web=serve(server))
        loop.start()
        assert wait_for(lambda: probe.grid is not None and probe.truth is not None,
                        LOOP_READY_S), 'the loop published no edge map or ground truth'
        yield console
    finally:
        if console is not None:
            for web in [console.web, *console.extra]:
                web.close()
        loop.close()
        browser.close()
        pw.stop()


@dataclass
class Tab:
    """A page of its own browser context, with what it logged and fetched."""

    page: Any
    errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)


@pytest.fixture
def tab(console: Console) -> Iterator[Tab]:
    """A fresh page; a script error on it fails the test."""
    context = console.browser.new_context(viewport=VIEWPORT)
    t = Tab(context.new_page())
    t.page.on('pageerror', lambda exc: t.errors.append(str(exc)))
    t.page.on('console', lambda m: t.errors.append(m.text)
              if m.type == 'error' and not m.text.startswith(WS_RETRY) else None)
    t.page.on('request', lambda r: t.requests.append(r.url))
    try:
        yield t
    finally:
        context.close()
    assert not t.errors, f'script errors on the page: {t.errors}'
