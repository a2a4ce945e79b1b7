"""The console page in a real browser: Debian's Chromium, headless, driven by Playwright.

The harness is in this folder's ``conftest.py``: one loop for the module (``live_loop`` on
an invented world, paced to the wall clock, 5 Hz camera) with the console's node and server
on a free port, and a probe node on the loop's Context that hears what the page causes
(``goal_pose``, the ground truth); the relay's and control's parameters are read back from
the nodes themselves. Each test opens its own page and keeps its screenshots in its
``tmp_path``. Without Chromium or Playwright the tests skip, naming what is missing.
"""

from __future__ import annotations

import http.server
import math
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.host

# The bounds.
FIRST_PAINT_S = 3.0
MIN_FPS = 4.0
GOAL_LATENCY_S = 0.5
# Bounded waits of this harness (not figures of the console).
ARRIVAL_S = 45.0
UI_S = 5.0
FPS_WINDOW_S = 4.0
CAMERA_RATE = 5.0  # [Hz], as conftest runs the loop
STATUS_TEXTS = ('idle', 'driving', 'arrived', 'unreachable', 'stopped', 'no pose')
# Console and Tab are conftest's fixtures' types (conftest is not importable here).
Console = Any
Tab = Any


def test_without_chromium_the_browser_tests_skip_naming_the_apt_line(
        browser_check: Any, tmp_path: Path) -> None:
    with pytest.raises(pytest.skip.Exception,
                       match='apt-get install -y chromium chromium-driver'):
        browser_check(tmp_path / 'chromium')


def open_console(console: Console, pg: Any) -> None:
    """Load the page and wait (bounded) for its first painted frame."""
    pg.goto(console.url)
    pg.wait_for_function('window.ispace && window.ispace.firstPaintMs !== null',
                         timeout=10_000)


def view_fractions(grid: Any, x: float, y: float) -> tuple[float, float]:
    """(u, v) of a map point in the view, which covers exactly the grid."""
    w = grid.width * grid.resolution
    h = grid.height * grid.resolution
    return ((x - grid.origin.position.x) / w, 1.0 - (y - grid.origin.position.y) / h)


def click_view(pg: Any, u: float, v: float) -> float:
    """Click the view at fractions (u, v); the monotonic time just before the click."""
    box = pg.locator('#view').bounding_box()
    t = time.monotonic()
    pg.mouse.click(box['x'] + u * box['width'], box['y'] + v * box['height'])
    return t


def robot_status(pg: Any, robot: str) -> str:
    return pg.locator(f'#status .robot[data-id="{robot}"] .status').inner_text().strip()


def test_first_frame_within_3_s_and_4_fps(console: Console, tab: Tab,
                                          tmp_path: Path) -> None:
    page = tab.page
    open_console(console, page)
    first = page.evaluate('window.ispace.firstPaintMs') / 1000.0
    page.screenshot(path=tmp_path / 'first_frame.png')
    assert first <= FIRST_PAINT_S, f'first frame painted {first:.2f} s after load'
    t0, f0 = page.evaluate('[performance.now(), window.ispace.framesPainted]')
    page.wait_for_timeout(FPS_WINDOW_S * 1000)  # the measuring window, not a sync
    t1, f1 = page.evaluate('[performance.now(), window.ispace.framesPainted]')
    fps = (f1 - f0) / ((t1 - t0) / 1000.0)
    page.screenshot(path=tmp_path / 'after_rate_window.png')
    paint_ms = page.evaluate('window.ispace.paintMs')
    print(f'first paint {first:.3f} s after load; {fps:.2f} frames/s painted '
          f'over {(t1 - t0) / 1000:.1f} s ({CAMERA_RATE:g} Hz camera); a paint takes '
          f'{paint_ms:.2f} ms of script')
    assert fps >= MIN_FPS, f'{fps:.2f} frames/s painted with a {CAMERA_RATE:g} Hz camera'
    assert page.evaluate('window.ispace.connected') is True
    assert robot_status(page, 'ugv0') in STATUS_TEXTS
    # every asset and the WebSocket from the console's own server, none from elsewhere
    origin = console.url.split('?')[0].rstrip('/')
    foreign = [u for u in tab.requests
               if not (u.startswith(origin) or u.startswith('data:'))]
    assert not foreign, f'the page fetched from elsewhere: {foreign}'
    assert (tmp_path / 'first_frame.png').stat().st_size > 0


def test_click_sets_the_goal_and_the_robot_arrives(console: Console, tab: Tab,
                                                   tmp_path: Path) -> None:
    page = tab.page
    open_console(console, page)
    grid = console.probe.grid
    gx, gy = console.world['click']
    u, v = view_fractions(grid, gx, gy)
    t_click = click_view(page, u, v)
    assert console.until(lambda: bool(console.probe.goals_after(t_click)), UI_S), \
        f'no goal_pose within {UI_S:g} s of the click'
    t_goal, x, y = console.probe.goals_after(t_click)[0]
    latency = t_goal - t_click
    page.screenshot(path=tmp_path / 'goal_set.png')
    err = math.hypot(x - gx, y - gy)
    print(f'goal_pose {latency * 1000:.0f} ms after the click, {err * 1000:.1f} mm from the '
          f'clicked point (cell {grid.resolution * 1000:.1f} mm)')
    assert latency <= GOAL_LATENCY_S, f'goal_pose {latency:.3f} s after the click'
    assert err <= grid.resolution, f'goal ({x:.3f}, {y:.3f}) is {err:.4f} m from the click'
    page.wait_for_selector('#message.ok', timeout=UI_S * 1000)
    tolerance = console.loop.config.goal_tolerance

    def arrived() -> bool:
        truth = console.probe.truth
        return truth is not None and math.hypot(truth[0] - x, truth[1] - y) <= tolerance

    t0 = time.monotonic()
    assert console.until(arrived, ARRIVAL_S), \
        f'ugv0 at {console.probe.truth} is not within {tolerance} m of ({x:.2f}, {y:.2f})'
    print(f'arrived {time.monotonic() - t0:.1f} s after the goal')
    page.wait_for_function(
        'document.querySelector(\'#status .robot[data-id="ugv0"] .status\')'
        '.textContent.trim() === "arrived"', timeout=UI_S * 1000)
    page.screenshot(path=tmp_path / 'arrived.png')


def test_click_on_the_obstacle_is_refused(console: Console, tab: Tab,
                                          tmp_path: Path) -> None:
    page = tab.page
    open_console(console, page)
    bx, by = console.world['block']
    u, v = view_fractions(console.probe.grid, bx, by)
    t_click = click_view(page, u, v)
    page.wait_for_selector('#message.refused', timeout=UI_S * 1000)
    text = page.locator('#message').inner_text().strip()
    page.screenshot(path=tmp_path / 'refused.png')
    assert text, 'the refusal shows no text'
    assert page.evaluate('window.ispace.lastMessage') == text
    assert page.locator('#message').is_visible()
    assert not console.probe.goals_after(t_click), 'a refused goal was published'


def test_delay_set_in_the_page_reaches_the_relay(console: Console, tab: Tab,
                                                 tmp_path: Path) -> None:
    page = tab.page
    open_console(console, page)
    uplink = console.loop.node('uplink', 'ugv0')
    downlink = console.loop.node('downlink', 'ugv0')
    before = downlink.get_parameter('delay').value
    delay = round(float(np.random.default_rng(5).uniform(0.05, 0.3)), 3)
    page.select_option('#link', 'uplink')
    page.fill('#delay', str(delay))
    page.click('#apply-link')
    assert console.until(lambda: uplink.get_parameter('delay').value == pytest.approx(delay),
                    UI_S), f'uplink delay is {uplink.get_parameter("delay").value}, not {delay}'
    assert downlink.get_parameter('delay').value == before
    page.wait_for_selector('#message.ok', timeout=UI_S * 1000)
    shown = f'{delay * 1000:.0f}'
    page.wait_for_function(
        'document.querySelector(\'#status .robot[data-id="ugv0"] tr[data-link="uplink"] '
        f'.set\').textContent.startsWith("{shown}")', timeout=UI_S * 1000)
    page.screenshot(path=tmp_path / 'link_set.png')


def test_stop_all_holds_and_release_resumes(console: Console, tab: Tab,
                                            tmp_path: Path) -> None:
    page = tab.page
    open_console(console, page)
    control = console.loop.node('control', 'ugv0')
    page.click('#stop')
    assert console.until(lambda: control.get_parameter('hold').value is True, UI_S)
    page.wait_for_function('document.querySelector("#stop").textContent === "Release"',
                           timeout=UI_S * 1000)
    page.wait_for_function(
        'document.querySelector(\'#status .robot[data-id="ugv0"] .status\')'
        '.textContent.trim() === "stopped"', timeout=UI_S * 1000)
    page.screenshot(path=tmp_path / 'stopped.png')
    page.click('#stop')
    assert console.until(lambda: control.get_parameter('hold').value is False, UI_S)
    page.wait_for_function('document.querySelector("#stop").textContent === "Stop all"',
                           timeout=UI_S * 1000)


def test_the_page_shows_a_lost_server_and_reconnects(console: Console, tab: Tab,
                                                   tmp_path: Path) -> None:
    page = tab.page
    open_console(console, page)
    port = console.web.port
    console.web.close()
    page.wait_for_function('window.ispace.connected === false', timeout=UI_S * 1000)
    assert page.locator('#offline').is_visible()
    assert page.locator('#conn').inner_text().strip() == 'disconnected'
    page.screenshot(path=tmp_path / 'disconnected.png')
    painted = page.evaluate('window.ispace.framesPainted')
    console.restart(port)
    # the page retries at most 5 s apart: it is back within one retry and paints again
    page.wait_for_function(f'window.ispace.connected && window.ispace.framesPainted > {painted}',
                           timeout=2 * UI_S * 1000)
    assert not page.locator('#offline').is_visible()
    assert page.locator('#conn').inner_text().strip() == 'connected'


def test_the_page_passes_its_token_on_to_the_websocket(console: Console, tab: Tab) -> None:
    page = tab.page
    web = console.with_token('t0k3n-17')
    assert '?token=t0k3n-17' in web.url
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(web.url.split('?')[0], timeout=UI_S)
    assert refused.value.code == 403
    page.goto(web.url)
    page.wait_for_function('window.ispace.connected && window.ispace.firstPaintMs !== null',
                           timeout=10_000)
    assert robot_status(page, 'ugv0') in STATUS_TEXTS


class _Elsewhere(http.server.BaseHTTPRequestHandler):
    """Another site's page: any path, one empty document."""

    def do_GET(self) -> None:
        body = b'<!doctype html><title>elsewhere</title>'
        self.send_response(200)
        self.send_header('Content-Type', 'text/html')
        self.send_header('Content-Length', str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: Any) -> None:
        pass


def test_only_the_consoles_own_origin_opens_its_websocket(console: Console, tab: Tab) -> None:
    page = tab.page
    port = console.web.port
    # the page by its other loopback name is the console's own origin too
    page.goto(console.url.replace('127.0.0.1', 'localhost'))
    page.wait_for_function('window.ispace.connected === true', timeout=10_000)
    # a page of another site (another web server on this machine) cannot open it
    elsewhere = http.server.ThreadingHTTPServer(('127.0.0.1', 0), _Elsewhere)
    thread = threading.Thread(target=elsewhere.serve_forever, daemon=True)
    thread.start()
    try:
        page.goto(f'http://localhost:{elsewhere.server_address[1]}/')
        outcome = page.evaluate("""(url) => new Promise((done) => {
            const ws = new WebSocket(url);
            ws.onopen = () => done('open');
            ws.onerror = () => done('refused');
            setTimeout(() => done('no answer'), 10000);
        })""", f'ws://127.0.0.1:{port}/ws')
    finally:
        elsewhere.shutdown()
        elsewhere.server_close()
        thread.join(timeout=5.0)
    assert outcome == 'refused'
