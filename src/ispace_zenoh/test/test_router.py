"""``ispace-zenoh-router``: two client bridges, each on its own graph, meet through it.

Loopback only; automatic discovery off, so what crosses went through the router.
"""

from __future__ import annotations

import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from geometry_msgs.msg import Twist
from ispace_common.qos import COMMAND_QOS
from ispace_common.testing import RosHarness
from ispace_zenoh.bridge_node import ZenohBridge
from ispace_zenoh.router import router_config
from rclpy.parameter import Parameter

WAIT = 15.0  # [s] bound of every wait (a busy machine)
ROUTER = str(Path(sys.executable).parent / 'ispace-zenoh-router')


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def _ready(proc: subprocess.Popen[bytes]) -> str:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], WAIT)
    return proc.stdout.readline().decode() if ready else ''


@pytest.fixture
def router() -> Iterator[tuple[str, subprocess.Popen[bytes]]]:
    endpoint = f'tcp/127.0.0.1:{_free_port()}'
    proc = subprocess.Popen([ROUTER, '--listen', endpoint], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    try:
        assert _ready(proc).startswith('ready'), 'the router did not start'
        yield endpoint, proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(5)


class Graph:
    """One ROS graph (a Context) with a probe node and a client bridge in ``ugv0``."""

    def __init__(self, endpoint: str, *, site: str, outgoing: str, incoming: str) -> None:
        self.ros = RosHarness()
        self.node = self.ros.node('probe', namespace='ugv0')
        params = dict(site=site, mode='client', connect=endpoint, outgoing=outgoing,
                      incoming=incoming)
        self.bridge = self.ros.add(ZenohBridge(
            context=self.ros.context, namespace='ugv0',
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
        self.heard: list[Twist] = []

    def listen(self, topic: str) -> None:
        self.node.create_subscription(Twist, topic, self.heard.append, COMMAND_QOS)


def _spin(graphs: list[Graph], condition: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        for g in graphs:
            g.ros.executor.spin_once(timeout_sec=0.005)
    return True


def _send_until(graphs: list[Graph], pub: Any, msg: Twist, heard: list[Twist]) -> bool:
    deadline = time.monotonic() + WAIT
    while not heard:
        if time.monotonic() > deadline:
            return False
        pub.publish(msg)
        _spin(graphs, lambda: bool(heard), 0.1)
    return True


def test_two_client_bridges_meet_through_the_router_and_other_sites_stay_apart(
        router: tuple[str, subprocess.Popen[bytes]], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    endpoint, _ = router
    site = Graph(endpoint, site='lab', outgoing='twist', incoming='cmd_vel')
    nc = Graph(endpoint, site='lab', outgoing='cmd_vel', incoming='twist')
    other = Graph(endpoint, site='yard', outgoing='cmd_vel', incoming='twist')
    graphs = [site, nc, other]
    try:
        nc.listen('twist')
        other.listen('twist')
        site.listen('cmd_vel')
        up = site.node.create_publisher(Twist, 'twist', COMMAND_QOS)
        down = nc.node.create_publisher(Twist, 'cmd_vel', COMMAND_QOS)
        assert _send_until(graphs, up, Twist(), nc.heard), 'site -> router -> NC failed'
        command = Twist()
        command.linear.x = 0.25
        assert _send_until(graphs, down, command, site.heard), 'NC -> router -> site failed'
        assert site.heard[-1].linear.x == 0.25
        _spin(graphs, lambda: False, 0.3)
        assert not other.heard, 'a sample of site lab reached site yard'
    finally:
        for g in reversed(graphs):
            g.ros.close()


def test_the_router_exits_0_on_sigterm(router: tuple[str, subprocess.Popen[bytes]]) -> None:
    _, proc = router
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(WAIT) == 0


def test_a_bad_endpoint_is_a_usage_error() -> None:
    done = subprocess.run([ROUTER, '--listen', 'nonsense'], capture_output=True, timeout=WAIT)
    assert done.returncode == 2 and b'proto/address' in done.stderr


def test_router_config_needs_an_endpoint_and_tls_endpoints_with_certificates() -> None:
    with pytest.raises(ValueError, match='at least one'):
        router_config([])
    with pytest.raises(ValueError, match='no certificates'):
        router_config(['tls/127.0.0.1:7447'])
