"""The live loop a console attaches to: paced, parameters settable, joinable from outside."""

from __future__ import annotations

import math
import os
import time

import pytest
from ispace_bringup.config import RunConfig, RunError, prepare_world
from ispace_bringup.live import attached, live_loop
from ispace_bringup.live_cli import add_loop_arguments, open_graph
from ispace_bringup.run_parameters import node_parameters
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

pytestmark = pytest.mark.host

# a domain of this test process only (processes runs use 100-199)
DOMAIN = 200 + os.getpid() % 15


def _wait(predicate, timeout: float, step: float = 0.05) -> bool:
    """Poll ``predicate`` (set by the loop's own thread) until true or the deadline."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())


def test_link_followups_are_the_parameters_a_run_of_those_delays_gets(tmp_path) -> None:
    live = live_loop(RunConfig(world='default'))
    try:
        live.link_followups('ugv0', 'uplink', {'delay': 0.3, 'jitter': 0.02})
        got = live.link_followups('ugv0', 'downlink', {'delay': 0.2, 'jitter': 0.02,
                                                       'loss': 0.1})
        same = RunConfig(world='default', uplink_delay=0.3, downlink_delay=0.2, jitter=0.02,
                         loss=0.1)
        _, world_file = prepare_world(same, tmp_path)
        want = node_parameters(same, world_file)
        for fqn, values in got.items():
            for name, value in values.items():
                assert value == pytest.approx(want[fqn][name]), (fqn, name)
        assert got['/sim']['command_latency'] == pytest.approx(0.3 + 0.2 + 0.04 + 0.05)
        assert got['/ugv0/control']['command_copies'] == 3  # a lossy link
        assert live.link_followups('nobody', 'uplink', {'delay': 1.0}) == {}
    finally:
        live.close()


def test_hold_through_the_parameter_service_stops_the_robot_and_release_resumes() -> None:
    # the live loop of the --edge-at-site graph (the console's and Foxglove's tests take the
    # other)
    live = live_loop(RunConfig(world='default', edge_at_site=True), world_goals=True)
    track: list[tuple[float, float]] = []
    probe = Node('live_probe', context=live.context)
    probe.create_subscription(Odometry, '/ugv0/ground_truth', lambda m: track.append(
        (m.pose.pose.position.x, m.pose.pose.position.y)), 10)
    live.add(probe)
    live.start()
    try:
        assert '/ugv0/edge_decoder' in live.nodes
        start = live.world.robots[0].start[:2]
        assert _wait(lambda: bool(track) and math.dist(track[-1], start) > 0.15, 30.0), \
            'the robot did not leave its start for its world goal'
        client = AsyncParameterClient(probe, '/ugv0/control')
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters([Parameter('hold', value=True)])
        assert _wait(future.done, 10.0)
        assert future.result().results[0].successful
        # the wheels brake within the robot's acceleration; then it stands
        time.sleep(1.5)
        held = track[-1]
        assert _wait(lambda: False, 1.0) is False
        assert math.dist(track[-1], held) < 0.01, 'the robot moved while held'
        future = client.set_parameters([Parameter('hold', value=False)])
        assert _wait(future.done, 10.0) and future.result().results[0].successful
        assert _wait(lambda: math.dist(track[-1], held) > 0.05, 15.0), 'no move on release'
    finally:
        live.close()
    assert not live.running


def test_a_visible_loop_is_found_by_an_attached_graph() -> None:
    live = live_loop(RunConfig(world='crossing'), visible=True, domain_id=DOMAIN)
    live.start()
    try:
        joined = attached(DOMAIN, wait=20.0)
        try:
            assert joined.robots == ['ugv0', 'ugv1'] and joined.world_name is None
            assert joined.link_followups('ugv0', 'uplink', {'delay': 1.0}) == {}
        finally:
            joined.close()
    finally:
        live.close()


def test_attaching_to_an_empty_domain_says_so() -> None:
    t0 = time.monotonic()
    with pytest.raises(RunError, match='no robot found on ROS domain'):
        attached(DOMAIN + 15, wait=0.5)
    assert time.monotonic() - t0 < 20.0
    with pytest.raises(RunError, match='domain id must be in 0-232'):
        attached(233, wait=0.5)


def test_attach_refuses_loop_options() -> None:
    import argparse

    parser = argparse.ArgumentParser()
    add_loop_arguments(parser, live=True)
    args = parser.parse_args(['--attach', '--delay', '0.3', '--seed', '2'])
    with pytest.raises(RunError, match='--delay, --seed cannot apply'):
        open_graph(args, parser)
    with pytest.raises(SystemExit):  # --world and --attach exclude each other
        parser.parse_args(['--attach', '--world', 'default'])


def test_a_command_that_cannot_load_says_why_and_the_others_work(monkeypatch, capsys) -> None:
    import argparse
    from types import SimpleNamespace

    from ispace_bringup import live_cli

    def missing() -> None:
        raise ImportError('No module named aiohttp')

    def fine(sub) -> None:
        sub.add_parser('fine').set_defaults(func=lambda args: 0)

    eps = [SimpleNamespace(name='broken', value='pkg.cli:add_command', load=missing),
           SimpleNamespace(name='fine', value='ok.cli:add_command', load=lambda: fine)]
    monkeypatch.setattr(live_cli, 'entry_points', lambda group: eps)
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest='command', required=True)
    live_cli.add_plugin_commands(sub)
    assert parser.parse_args(['fine']).func(None) == 0
    args = parser.parse_args(['broken', '--port', '1'])
    assert args.func(args) == 2
    assert 'ispace broken is installed (pkg.cli:add_command) but cannot load' in \
        capsys.readouterr().err


@pytest.mark.parametrize('host, loopback', [
    ('127.0.0.1', True), ('127.8.0.2', True), ('::1', True), ('localhost', True),
    ('LOCALHOST', True), ('0.0.0.0', False), ('10.1.2.3', False), ('::', False),
    ('robot-lab', False), ('', False)])
def test_loopback_hosts(host: str, loopback: bool) -> None:
    from ispace_common.network import is_loopback

    assert is_loopback(host) is loopback
