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
from geometry_msgs.msg import PoseStamped, Twist
from ispace_common.qos import COMMAND_QOS
from ispace_common.testing import RosHarness
from ispace_zenoh.bridge_node import ZenohBridge
from ispace_zenoh.certs import make_deployment, write_deployment
from ispace_zenoh.router import router_config
from rclpy.parameter import Parameter

pytestmark = pytest.mark.host

WAIT = 15.0  # [s] bound of every wait (a busy machine)
QUIET = 1.0  # [s] without a sample that must not come, after the one that must
TWIST = 'geometry_msgs/msg/Twist'
POSE = 'geometry_msgs/msg/PoseStamped'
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

    def __init__(self, endpoint: str, *, site: str, outgoing: str, incoming: str,
                 **tls: str) -> None:
        self.ros = RosHarness()
        self.node = self.ros.node('probe', namespace='ugv0')
        params = dict(site=site, mode='client', connect=endpoint, outgoing=outgoing,
                      incoming=incoming, **tls)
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
    site = Graph(endpoint, site='lab', outgoing='twist', incoming=f'cmd_vel={TWIST}')
    nc = Graph(endpoint, site='lab', outgoing='cmd_vel', incoming=f'twist={TWIST}')
    other = Graph(endpoint, site='yard', outgoing='cmd_vel', incoming=f'twist={TWIST}')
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
    with pytest.raises(ValueError, match='loopback'):
        router_config(['tcp/0.0.0.0:7447'])


def test_serve_without_certificates_is_a_usage_error() -> None:
    done = subprocess.run([ROUTER, '--listen', 'tcp/127.0.0.1:1', '--serve', 'nc=lab/ugv0'],
                          capture_output=True, timeout=WAIT)
    assert done.returncode == 2 and b'--tls-dir' in done.stderr


def test_a_tls_router_forwards_only_the_routed_site_s_keys(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Site lab and its NC meet through the router; an end of the same CA under another
    # name, claiming lab's keys, neither reaches the NC nor hears its commands.
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    write_deployment(tmp_path, make_deployment(['lab', 'yard'], ['nc'], router='hub',
                                               hosts=['127.0.0.1']))
    endpoint = f'tls/127.0.0.1:{_free_port()}'
    proc = subprocess.Popen([ROUTER, '--listen', endpoint, '--tls-dir', str(tmp_path / 'hub'),
                             '--serve', 'nc=lab/ugv0'], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    goal = f'goal_pose={POSE}'
    graphs: list[Graph] = []
    try:
        assert _ready(proc).startswith('ready'), 'the router did not start'

        def end(name: str, outgoing: str, incoming: str) -> Graph:
            graphs.append(Graph(endpoint, site='lab', outgoing=outgoing, incoming=incoming,
                                tls_dir=str(tmp_path / name), peer_names='hub'))
            return graphs[-1]

        site = end('lab', 'goal_pose', f'cmd_vel={TWIST}')
        nc = end('nc', 'cmd_vel', goal)
        rogue = end('yard', 'goal_pose', f'cmd_vel={TWIST}')  # a site of the CA, not routed
        goals: list[PoseStamped] = []
        nc.node.create_subscription(PoseStamped, 'goal_pose', goals.append, COMMAND_QOS)
        site.listen('cmd_vel')
        rogue.listen('cmd_vel')
        fake = PoseStamped()
        fake.pose.position.x = 9.0
        fake_pub = rogue.node.create_publisher(PoseStamped, 'goal_pose', COMMAND_QOS)
        real = PoseStamped()
        real.pose.position.x = 1.0
        real_pub = site.node.create_publisher(PoseStamped, 'goal_pose', COMMAND_QOS)
        deadline = time.monotonic() + WAIT
        while not goals and time.monotonic() < deadline:
            fake_pub.publish(fake)  # first: were it let through, it would arrive first
            real_pub.publish(real)
            _spin(graphs, lambda: bool(goals), 0.1)
        assert goals, 'site -> router -> NC failed'
        down = nc.node.create_publisher(Twist, 'cmd_vel', COMMAND_QOS)
        assert _send_until(graphs, down, Twist(), site.heard), 'NC -> router -> site failed'
        for _ in range(int(QUIET / 0.1)):
            fake_pub.publish(fake)
            down.publish(Twist())
            _spin(graphs, lambda: False, 0.1)
        assert {g.pose.position.x for g in goals} == {1.0}
        assert not rogue.heard, 'the NC commands reached an end that is not the site'
    finally:
        for g in reversed(graphs):
            g.ros.close()
        proc.send_signal(signal.SIGINT)
        proc.wait(WAIT)
