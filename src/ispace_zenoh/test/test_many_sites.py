"""One NC host, two sites, one router: both UGVs get commands; the layout's parameters."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml
from ispace_sim.world import load_world
from ispace_zenoh.many_sites import (
    Fleet,
    Site,
    cpu_seconds,
    domains,
    quantiles_ms,
    site_parameters,
    site_world,
)
from ispace_zenoh.many_sites_probe import measure

pytestmark = pytest.mark.host

START_TIMEOUT = 120.0  # [s]: 19 processes start on two busy cores


def test_each_site_s_clock_and_camera_are_taken_in_its_ugv_s_namespace_at_the_nc(
        tmp_path: Path) -> None:
    site = Site(3, 140)
    world = site_world('default', site.robot, tmp_path)
    assert [(r.id, r.marker_id) for r in load_world(world).robots] == [('ugv3', 0)]
    params = site_parameters(site, world, 'tls/127.0.0.1:7447', 5.0, tmp_path / 'certs')
    up, down = params['/ugv3/bridge_site'], params['/ugv3/bridge_nc']
    assert up['outgoing'].split(',') == [
        '/clock=rosgraph_msgs/msg/Clock',
        '/camera/image_raw/compressed=sensor_msgs/msg/CompressedImage',
        '/ugv3/goal_pose=geometry_msgs/msg/PoseStamped']
    # relative at the NC: /ugv3/clock and /ugv3/camera/..., the same keys as the site's
    assert down['incoming'].split(',') == [
        'clock=rosgraph_msgs/msg/Clock',
        'camera/image_raw/compressed=sensor_msgs/msg/CompressedImage',
        '/ugv3/goal_pose=geometry_msgs/msg/PoseStamped']
    assert up['incoming'] == down['outgoing'] == '/ugv3/cmd_vel=geometry_msgs/msg/TwistStamped'
    for side in (up, down):
        assert (side['site'], side['ugv'], side['mode']) == ('site3', 'ugv3', 'client')
        assert (side['connect'], side['listen']) == ('tls/127.0.0.1:7447', '')
    # each bridge its own folder, taking the router's and its far end's names only
    assert (up['tls_dir'], up['peer_names']) == (str(tmp_path / 'certs' / 'site3'), 'nc,router')
    assert (down['tls_dir'], down['peer_names']) == (str(tmp_path / 'certs' / 'nc'),
                                                     'site3,router')
    assert params['/ugv3/uplink']['input_topic'] == '/ugv3/camera/image_raw/compressed'
    assert params['/camera']['rate'] == 5.0
    assert params['/sim']['real_time_factor'] == 1.0
    assert params['/ugv3/control']['use_stamped_cmd_vel'] is True


def test_domains_are_consecutive_and_within_ros_s_range() -> None:
    assert domains(3, base=10) == ([10, 11, 12], 13)
    sites, nc = domains(8)
    assert sites == list(range(sites[0], sites[0] + 8)) and nc == sites[-1] + 1 <= 232
    with pytest.raises(ValueError):
        domains(5, base=230)


def test_cpu_seconds_and_quantiles() -> None:
    assert cpu_seconds(os.getpid()) > 0.0
    assert cpu_seconds(2 ** 30) == 0.0
    q = quantiles_ms([0.01 * i for i in range(1, 101)])
    assert q['p50'] == pytest.approx(505.0) and q['max'] == pytest.approx(1000.0)
    assert quantiles_ms([])['p99'] is None


def test_two_sites_through_one_router_both_get_commands(tmp_path: Path) -> None:
    goal = load_world('default').robots[0].goal
    assert goal is not None
    with Fleet(2, tmp_path, clock_period=0.05) as fleet:  # 50 ms ticks: less CPU
        r = measure(fleet, goal, window=1.0, settle=0.0, start_timeout=START_TIMEOUT)
    logs = {p.name: p.read_text()[-400:] for p in tmp_path.rglob('*.log')}
    assert r['ok'], f'{r.get("reason")}; logs: {yaml.safe_dump(logs)}'
    assert [s['site'] for s in r['sites']] == ['site0', 'site1']
    for s in r['sites']:
        assert s['frames'] > 0 and s['commanded'] > 0, s
        # ages on the site's clock: within the start-up (a frame of the first seconds may be
        # answered once the NC is up: 18.6 s seen on a loaded machine), never a clock apart
        # (a wall-clock stamp against sim time would be decades)
        assert s['max'] is not None and 0.0 <= s['max'] < 1000 * START_TIMEOUT, s
