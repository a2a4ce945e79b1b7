"""The run graph table: classes, console scripts, parameters and wiring of every entry."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest
import yaml
from ispace_bringup.config import RunConfig, prepare_world
from ispace_bringup.entries import topic_name
from ispace_bringup.graph import (
    GRAPH,
    RUN_OUTPUTS,
    STAGES,
    TOPIC_TYPES,
    expand,
    graph,
    place,
    topic,
    topic_types,
)
from ispace_bringup.run_parameters import node_parameters
from ispace_sim.world import world_path
from rclpy.node import Node

SRC = Path(__file__).resolve().parents[2]

CONFIGS = {
    'lockstep': RunConfig(),
    'delayed_lossy': RunConfig(uplink_delay=0.6, downlink_delay=0.6, jitter=0.2, loss=0.1),
    'raw_realtime': RunConfig(transport='raw', realtime=True, stamped_commands=False,
                              compensation='gsm'),
    'processes': RunConfig(processes=True, command_latency=0.4, camera_rate=10.0),
}


def _two_robot_world(tmp_path: Path) -> Path:
    doc = yaml.safe_load(world_path('default').read_text())
    second = dict(doc['robots'][0], id='ugv1', marker_id=1, start=[3.5, 2.5, 3.14],
                  goal=[0.45, 0.45])
    doc['robots'].append(second)
    path = tmp_path / 'two.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_one_robot_gives_the_loop_in_executor_order() -> None:
    placed = expand(['ugv0'])
    assert [p.fqn for p in placed] == [
        '/sim', '/camera', '/ugv0/uplink', '/ugv0/perception', '/ugv0/control',
        '/ugv0/planner', '/ugv0/downlink', '/ugv0/lifecycle_manager']
    assert STAGES == ('camera', 'uplink', 'perception', 'control', 'planner', 'downlink')
    assert [p.fqn for p in expand(['a', 'b'])][2::6] == ['/a/uplink', '/b/uplink']
    # the managed nodes, and the manager that keeps them active
    assert [p.entry.name for p in placed if p.entry.managed] == [
        'uplink', 'control', 'planner', 'downlink']
    manager = placed[-1]
    assert manager.entry.manager and not manager.entry.managed


@pytest.mark.parametrize('entry', GRAPH, ids=lambda e: e.name)
def test_every_class_imports_and_its_console_script_runs_its_module(entry: object) -> None:
    cls = entry.load()
    assert issubclass(cls, Node)
    assert hasattr(importlib.import_module(entry.module), 'PARAMS')
    assert not set(entry.inputs) & set(entry.outputs), 'a role names one topic'
    package = entry.module.split('.')[0]
    setup = (SRC / package / 'setup.py').read_text()
    scripts = dict(re.findall(r"'([\w-]+) = ([\w.]+):main'", setup))
    assert scripts.get(entry.script) == entry.module, (entry.script, scripts)


@pytest.mark.parametrize('name', sorted(CONFIGS))
def test_every_parameter_is_declared_by_its_node_with_a_valid_value(
        tmp_path: Path, name: str) -> None:
    config = CONFIGS[name]
    _, world_file = prepare_world(config, tmp_path)
    params = node_parameters(config, world_file)
    assert list(params) == [p.fqn for p in expand(['ugv0'])]
    for p in expand(['ugv0']):
        specs = {s.name: s for s in importlib.import_module(p.entry.module).PARAMS}
        values = {**params[p.fqn], **p.entry.in_process}
        for key, value in values.items():
            if key == 'use_sim_time':  # rclpy's own parameter
                assert isinstance(value, bool)
                continue
            assert key in specs, f'{p.fqn}: {key} is not declared by {p.entry.cls}'
            spec = specs[key]
            # rclpy refuses a value whose type differs from the declared default's
            assert type(value) is type(spec.default), (p.fqn, key, value)
            spec.validate(value)


@pytest.mark.parametrize('transport', ['compressed', 'raw'])
def test_every_input_is_produced_by_some_node_or_the_run(transport: str) -> None:
    robots = ['ugv0', 'ugv1']
    placed = expand(robots)
    produced = {t for p in placed for t in p.topics('outputs', robots=robots,
                                                    transport=transport)}
    produced |= {topic_name(t, robot=r) for t in RUN_OUTPUTS.values() for r in robots}
    for p in placed:
        for name in p.topics('inputs', robots=robots, transport=transport):
            assert name in produced, f'{p.fqn} takes {name}, which nothing publishes'


def test_each_robot_has_its_own_links_between_site_and_nc(tmp_path: Path) -> None:
    world_file = _two_robot_world(tmp_path)
    params = node_parameters(RunConfig(uplink_delay=0.2), world_file)
    sim_inputs = place('sim', robot='ugv0').topics('inputs', robots=['ugv0', 'ugv1'],
                                                   transport='compressed')
    for rid, marker in (('ugv0', 0), ('ugv1', 1)):
        up, down = params[f'/{rid}/uplink'], params[f'/{rid}/downlink']
        assert up['input_topic'] == '/camera/image_raw/compressed'
        assert up['output_topic'] == f'/{rid}/nc/camera/image_raw/compressed'
        assert up['output_topic'] == topic('perception', 'image', robot=rid)
        assert up['delay'] == 0.2
        assert down['input_topic'] == topic('control', 'cmd_vel', robot=rid) == (
            f'/{rid}/nc/cmd_vel')
        assert down['output_topic'] == f'/{rid}/cmd_vel'
        assert down['output_topic'] in sim_inputs
        assert params[f'/{rid}/perception']['marker_id'] == marker
    assert sum(1 for fqn in params if fqn.endswith('/planner')) == 2


def test_raw_transport_relays_the_raw_image() -> None:
    assert topic('uplink', 'input', robot='ugv0', transport='raw') == '/camera/image_raw'
    assert topic('perception', 'image', robot='ugv0', transport='raw') == (
        '/ugv0/nc/camera/image_raw')


def test_the_table_names_what_the_nodes_really_subscribe_and_publish(tmp_path: Path) -> None:
    import rclpy
    from ispace_bringup.core import build_node
    from rclpy.context import Context

    config = RunConfig()
    _, world_file = prepare_world(config, tmp_path)
    params = node_parameters(config, world_file)
    types = topic_types('ugv0', stamped=config.commands_stamped)
    context = Context()
    rclpy.init(args=[], context=context)
    nodes = []
    try:
        for p in expand(['ugv0']):
            node = build_node(p, params[p.fqn], context)
            nodes.append(node)
            subs = {s.topic_name for s in node.subscriptions} - {'/clock', '/parameter_events'}
            pubs = {q.topic_name for q in node.publishers}
            inputs = set(p.topics('inputs', robots=['ugv0'], transport='compressed'))
            outputs = set(p.topics('outputs', robots=['ugv0'], transport='compressed'))
            assert subs <= inputs, (p.fqn, subs - inputs)
            assert outputs <= pubs, (p.fqn, outputs - pubs)
            if p.entry.name != 'camera':  # the camera takes ground truth once it sees robots
                assert inputs <= subs, (p.fqn, inputs - subs)
            for q in node.publishers:  # the types a bridge republishes the topics as
                if q.topic_name in types:
                    cls = q.msg_type
                    name = f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'
                    assert name == types[q.topic_name], (p.fqn, q.topic_name, name)
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.parametrize('edge_at_site', [False, True])
def test_every_topic_of_the_table_has_a_message_type(edge_at_site: bool) -> None:
    templates = {t for e in graph(edge_at_site=edge_at_site)
                 for t in (*e.inputs.values(), *e.outputs.values())} | set(RUN_OUTPUTS.values())
    assert templates <= set(TOPIC_TYPES), templates - set(TOPIC_TYPES)
    raw = topic_types('ugv1', transport='raw', stamped=True)
    assert raw['/ugv1/nc/camera/image_raw'] == 'sensor_msgs/msg/Image'
    assert raw['/ugv1/cmd_vel'] == 'geometry_msgs/msg/TwistStamped'
    assert topic_types('ugv1')['/ugv1/nc/camera/image_raw/compressed'] == \
        'sensor_msgs/msg/CompressedImage'


def test_goals_wait_for_every_manager_to_report_its_nodes_active() -> None:
    from ispace_bringup.process_runner import managed_active

    managers = ['/a/lifecycle_manager', '/b/lifecycle_manager']
    up = {'planner.state': 'active', 'planner.activations': '1', 'control.state': 'active'}
    assert managed_active({m: up for m in managers}, managers)
    assert not managed_active({managers[0]: up}, managers)  # b not heard yet
    late = {**up, 'planner.state': 'unknown'}  # b's planner still starting
    assert not managed_active({managers[0]: up, managers[1]: late}, managers)
    assert not managed_active({m: {'planner.activations': '0'} for m in managers}, managers)
    assert managed_active({}, [])
