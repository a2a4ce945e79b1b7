"""Placements: where each node of a run goes, for every way of starting it; process groups."""

from __future__ import annotations

import pytest
from ispace_bringup.graph import expand
from ispace_bringup.group import SpecError, build_group, load_spec, spec_text
from ispace_bringup.placement import HERE, MODES, Where, placement
from ispace_common.testing import RosHarness, spin_until
from rosgraph_msgs.msg import Clock

ROBOTS = ['ugv0', 'ugv1']


def test_one_process_modes_hold_every_node_but_the_managers_here() -> None:
    placed = expand(ROBOTS)
    for mode in ('lockstep', 'realtime', 'live'):
        where = placement(placed, mode=mode)
        assert where.here() == tuple(p for p in placed if not p.entry.manager)
        assert where.processes() == {}
    with pytest.raises(ValueError, match='grouping'):
        placement(placed, mode='lockstep', grouping='robot')
    with pytest.raises(ValueError, match='not a way'):
        placement(placed, mode='teleport')


def test_processes_place_a_node_a_process_or_groups_by_robot_and_by_host() -> None:
    placed = expand(ROBOTS)
    own = placement(placed, mode='processes')
    assert own.here() == ()
    procs = own.processes()
    assert len(procs) == len(placed)  # the managers too: a process each
    assert procs['sim'] == (placed[0],) and '/ugv1/planner' in {
        p.fqn for p in procs['ugv1.planner']}
    assert not any(w.grouped for _, w in own.slots)

    by_robot = placement(placed, mode='processes', grouping='robot').processes()
    assert set(by_robot) == {'site', 'ugv0.nc', 'ugv1.nc'}
    assert {p.entry.name for p in by_robot['site']} == {'sim', 'camera'}
    assert all(p.robot == 'ugv1' for p in by_robot['ugv1.nc'])
    assert sum(len(v) for v in by_robot.values()) == len(placed)

    by_host = placement(placed, mode='split', grouping='host')
    assert set(by_host.processes()) == {'site', 'nc'}
    assert by_host.where('/ugv0/control') == Where('nc', 'nc', grouped=True)
    # a robot's node at the site (perception, of the edge-only uplink) joins the site's group
    edge = placement(expand(ROBOTS, edge_at_site=True), mode='processes', grouping='robot')
    site = {p.fqn for p in edge.processes()['site']}
    assert {'/sim', '/camera', '/ugv0/perception', '/ugv1/perception'} <= site


def test_a_host_s_part_keeps_its_nodes_and_robots() -> None:
    placed = expand(ROBOTS)
    site = placement(placed, mode='site', hosts=['site'])
    assert {p.fqn for p in site.placed} == {'/sim', '/camera'}
    nc = placement(placed, mode='nc', hosts=['nc']).on(['nc'], robots=['ugv1'])
    assert {p.robot for p in nc.placed} == {'ugv1'}
    with pytest.raises(KeyError):
        nc.where('/sim')
    rows = placement(placed, mode='lockstep').rows()
    assert rows[0] == ('/sim', 'site', 'here') and HERE == ''
    assert {m[0] for m in MODES} >= {'lockstep', 'processes', 'split', 'site', 'nc', 'live',
                                     'many sites'}


def test_a_group_spec_names_graph_nodes_only() -> None:
    placed = expand(['ugv0'])
    params = {p.fqn: {'use_sim_time': True} for p in placed}
    nodes = [p for p in placed if p.robot == 'ugv0'][:3]
    text = spec_text(nodes, params, {nodes[0].fqn: {'/clock': '/ugv0/clock'}},
                     edge_at_site=False)
    loaded = load_spec(text)
    assert [p for p, _, _ in loaded] == nodes
    assert loaded[0][2] == {'/clock': '/ugv0/clock'} and loaded[1][1] == {'use_sim_time': True}
    for bad, match in (
            ('nodes: [{name: os, robot: ugv0}]', 'not a node of the graph'),
            ('nodes: [{name: sim, robot: ugv0}]', 'does not fit its scope'),
            ('nodes: [{name: planner, robot: "a/b"}]', 'does not fit its scope'),
            ('nodes: [{name: planner, robot: u}, {name: planner, robot: u}]', 'twice'),
            ('nodes: [{name: planner, robot: u, remaps: {"/clock": 3}}]', 'strings'),
            ('nodes: []', 'no nodes'), ('[1, 2]', 'mapping'), (':', 'not YAML')):
        with pytest.raises(SpecError, match=match):
            load_spec(bad)
    # the decoder is a node of the edge-at-site graph only
    assert load_spec('edge_at_site: true\nnodes: [{name: edge_decoder, robot: u}]')
    with pytest.raises(SpecError):
        load_spec('nodes: [{name: edge_decoder, robot: u}]')


def test_a_group_takes_each_clock_once_and_every_node_runs_on_it(ros: RosHarness) -> None:
    placed = {p.entry.name: p for p in expand(['ugv0'])}
    spec = [(placed[name], {'use_sim_time': True}, {}) for name in ('uplink', 'downlink')]
    spec.append((placed['control'], {'use_sim_time': True}, {'/clock': '/ugv0/clock'}))
    nodes = [ros.add(node) for node in build_group(spec, ros.context)]
    subs = {n.get_name(): [s.topic_name for s in n.subscriptions
                           if s.topic_name.endswith('clock')] for n in nodes}
    # the downlink follows the uplink's time source; control its own, remapped, clock
    assert subs == {'uplink': ['/clock'], 'downlink': [], 'control': ['/ugv0/clock']}
    pub = ros.node('clock_source').create_publisher(Clock, '/clock', 10)
    msg = Clock()
    msg.clock.sec = 7

    def ticked() -> bool:
        pub.publish(msg)
        return bool(nodes[1].get_clock().now().nanoseconds == 7_000_000_000)

    assert spin_until(ros.executor, ticked, timeout=10.0)
    assert nodes[0].get_clock().now().nanoseconds == 7_000_000_000


def test_a_shared_entry_is_once_per_site_at_the_nc() -> None:
    from dataclasses import replace

    from ispace_bringup.entries import Placed
    from ispace_bringup.graph import place

    perception = place('perception', robot='ugv0').entry
    shared = Placed(replace(perception, name='site_perception', scope='shared'), None)
    assert shared.fqn == '/site_perception' and not shared.entry.at_site
    assert not shared.entry.per_robot and perception.per_robot
    nodes = (*expand(ROBOTS), shared)
    by_robot = placement(nodes, mode='processes', grouping='robot')
    assert by_robot.where('/site_perception') == Where('nc', 'nc', grouped=True)
    assert placement(nodes, mode='processes').where('/site_perception').process == \
        'site_perception'
    assert shared not in placement(nodes, mode='site', hosts=['site']).placed
    # its topics are every robot's of the site
    assert shared.topics('outputs', robots=ROBOTS, transport='raw')[:2] == [
        '/ugv0/edge_map', '/ugv1/edge_map']
