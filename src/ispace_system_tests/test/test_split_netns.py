"""``ispace run --split netns`` arrives as the same run in one process paced to the wall clock.

The site and the NC run in two network namespaces, only Zenoh over TLS between them.

Skipped, with the reason, where network namespaces cannot be made (not root, no ``ip``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from ispace_bringup.config import RunConfig, RunError
from ispace_bringup.system import run
from ispace_netns.hosts import namespaces, unavailable_reason
from ispace_zenoh.split import bridge_parameters, typed
from ispace_zenoh.split_runner import evaluation_topics, split_bridges

pytestmark = pytest.mark.host

REASON = unavailable_reason()
needs_netns = pytest.mark.skipif(REASON is not None, reason=str(REASON))


def test_evaluation_traffic_comes_down_only_in_the_split_run() -> None:
    kw = dict(endpoint='tls/10.0.0.2:7447', site_tls='/certs/site', nc_tls='/certs/nc',
              transport='compressed', stamped=True)
    plain = split_bridges('ugv0', evaluation=False, **kw)
    assert plain == bridge_parameters('site', 'ugv0', endpoint=kw['endpoint'], stamped=True,
                                      site_tls='/certs/site', nc_tls='/certs/nc',
                                      nc_name='nc')
    both = split_bridges('ugv0', evaluation=True, **kw)
    extra = set(typed(evaluation_topics('ugv0'), 'ugv0', stamped=True).split(','))
    assert {'/ugv0/edge_map=nav_msgs/msg/OccupancyGrid',
            '/ugv0/guidance_field=sensor_msgs/msg/Image',
            '/ugv0/goal_reachable=std_msgs/msg/Bool'} <= extra
    assert set(both['nc']['outgoing'].split(',')) == (
        set(plain['nc']['outgoing'].split(',')) | extra)
    assert set(both['site']['incoming'].split(',')) == (
        set(plain['site']['incoming'].split(',')) | extra)
    assert both['nc']['incoming'] == plain['nc']['incoming']  # nothing more goes up
    assert both['site']['connect'] == both['nc']['listen'] == kw['endpoint']


def test_split_is_a_processes_run_not_an_in_process_one(tmp_path: Path) -> None:
    with pytest.raises(RunError, match='--realtime'):
        RunConfig(split='netns', realtime=True)
    with pytest.raises(RunError, match='--split'):
        RunConfig(split='docker')
    ispace = str(Path(sys.executable).parent / 'ispace')
    done = subprocess.run([ispace, 'run', '--split', 'netns', '--realtime', '--out',
                           str(tmp_path / 'x')], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and '--realtime' in done.stderr
    assert not (tmp_path / 'x').exists()


@needs_netns
def test_split_run_arrives_as_the_paced_run_in_one_process(tmp_path: Path) -> None:
    # a short route around the red block (~5 s of driving): both runs are paced by the clock
    kw = dict(world='default', goal=(2.0, 0.3), start=(0.45, 0.45, 0.0), uplink_delay=0.15,
              downlink_delay=0.15, time_limit=30.0)
    paced = run(RunConfig(out=tmp_path / 'paced', realtime=True, **kw), log=lambda s: None)
    split = run(RunConfig(out=tmp_path / 'split', split='netns', **kw), log=lambda s: None)
    assert paced['reached'] and split['reached'], (paced['reason'], split['reason'])
    assert split['collisions'] == 0
    assert split['mode'] == 'split'
    site, nc = split['split']['site'], split['split']['nc']
    assert site['namespace'] != nc['namespace'] and site['address'] != nc['address']
    assert split['split']['links'] == {'ugv0': f'tls/{nc["address"]}:7447'}
    assert abs(split['max_error_cm'] - paced['max_error_cm']) <= 1.0, (
        split['max_error_cm'], paced['max_error_cm'])
    assert split['frames_processed'] > 0 and split['latency_ms']['perception'] is not None
    assert not {site['namespace'], nc['namespace']} & set(namespaces())  # removed


@needs_netns
def test_split_run_drives_every_robot_with_perception_at_the_site(tmp_path: Path) -> None:
    # two UGVs, each with its pair of bridges; the uplink carries each one's encoded edge
    # map, pose and other robots, not frames; each robot's NC nodes in one process
    split = run(RunConfig(world='antipodal2', out=tmp_path / 'split', split='netns',
                          edge_at_site=True, grouping='robot', uplink_delay=0.1,
                          downlink_delay=0.1, time_limit=90.0), log=lambda s: None)
    assert split['mode'] == 'split' and set(split['split']['links']) == {'ugv0', 'ugv1'}
    assert split['reached'], {k: r.get('reason') for k, r in split['robots'].items()}
    assert split['collisions'] == 0
    # every robot's own figures, heard from its NC's nodes over the link, and the fleet's
    robots = split['robots']
    for r in robots.values():
        assert r['dropped_uplink'] == 0 and r['frames_processed'] > 0, r
        assert r['planner_skipped_maps'] is not None and r['frame_latency_ms']['n'] > 0, r
    assert split['dropped_uplink'] == sum(r['dropped_uplink'] for r in robots.values())
