"""The two ways to run the graph: every node in this process, or one process per node.

Both build the nodes of the graph table (:mod:`ispace_bringup.graph`) in table order, watch
the first robot with a :class:`~ispace_bringup.monitor.Monitor`, publish its goal and end
with :func:`~ispace_bringup.results.conclude`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import rclpy
import yaml
from ispace_common.processes import stop_processes
from ispace_common.rclpy_shim import share_time_source
from ispace_sim.world import World
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from ispace_bringup.config import RunConfig, RunError
from ispace_bringup.executors import CallbackTimer, OrderedExecutor
from ispace_bringup.graph import RUN_OUTPUTS, Placed, expand, place, topic_name
from ispace_bringup.monitor import Monitor, monitor_node
from ispace_bringup.results import Log, conclude, latency_figures
from ispace_bringup.run_state import RunState, finished

Params = dict[str, dict[str, Any]]


def _overrides(values: dict[str, Any]) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


def _watch(config: RunConfig, world: World, params: Params, node: Node, *,
           planner: Any = None, out: Path) -> Monitor:
    """The monitor of the world's first robot, on ``node``."""
    robot = world.robots[0]
    assert robot.goal is not None  # prepare_world refuses a robot without a goal
    camera = place('camera', robot=robot.id)
    resolution = world.width / params[camera.fqn]['width_px']
    state = RunState(goal=robot.goal, start=robot.start[:2], resolution=resolution)
    threshold = place('planner', robot=robot.id).value(params, 'occupied_threshold')
    return Monitor(node, state, robot=robot.id, stamped=config.stamped_commands,
                   occupied_threshold=threshold, planner=planner, out=out)


def _build(placed: Placed, values: dict[str, Any], context: Context) -> Node:
    """One node of the graph, in this process."""
    e = placed.entry
    args = (e.name,) if e.takes_name else ()
    kwargs: dict[str, Any] = {'context': context}
    if placed.namespace:
        kwargs['namespace'] = placed.namespace
    node: Node = e.load()(*args, **kwargs,
                          parameter_overrides=_overrides({**values, **e.in_process}))
    return node


def _recorder(config: RunConfig, context: Context) -> Node | None:
    """The ``--record`` node, or None."""
    if config.record is None:
        return None
    from ispace_bringup.bag import BagError
    from ispace_bringup.record import Recorder

    if Path(config.record).exists():
        raise RunError(f'--record {config.record}: exists; refusing to overwrite it')
    try:
        return Recorder(config.record, storage='mcap', context=context,
                        parameter_overrides=[Parameter('use_sim_time', value=config.realtime)])
    except BagError as exc:
        raise RunError(f'--record: {exc}') from exc


def _drive(config: RunConfig, sim: Any, timer: CallbackTimer, state: RunState) -> str:
    """Step (lockstep) or pace (realtime) the loop until the run ends; why it ended."""
    reason = None
    if config.realtime:
        while reason is None:
            timer.run_one(0.05)
            reason = finished(state, config, now=sim.sim.time)
    else:
        steps = sim.clock_every
        while reason is None:
            sim.advance(steps)
            timer.drain()
            reason = finished(state, config, now=sim.sim.time)
    return reason


def _figures(config: RunConfig, nodes: dict[str, Any], timer: CallbackTimer, *,
             stages: list[Placed], wall: float) -> dict[str, Any]:
    """The in-process runner's figures of the summary, from the driven robot's nodes."""
    u, d = nodes['uplink'].stats(), nodes['downlink'].stats()
    return {
        'dropped_uplink': int(u['dropped']),
        'dropped_downlink': int(d['dropped']),
        **latency_figures(timer.times, stages),
        'wall_time_s': round(wall, 3),
        'mode': 'realtime' if config.realtime else 'lockstep',
        # frames the NC's perception processed (fewer than `frames` when the uplink
        # lost some, or when a paced run fell behind the camera: the sensor-data queue
        # keeps the newest frames, so a backlog cannot grow)
        'frames_processed': nodes['perception'].frames_processed,
        'compensation': nodes['control'].get_parameter('compensation').value,
    }


def run_in_process(config: RunConfig, world: World, *, params: Params, out: Path,
                   log: Log) -> dict[str, Any]:
    """Every node on one OrderedExecutor of this process: lockstep, or paced (realtime)."""
    from ispace_common.params import ParameterError

    # One process, one Context: deaf to the network, so runs never hear each other.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    context = Context()
    rclpy.init(args=[], context=context)
    executor = OrderedExecutor(context=context)
    nodes: list[Node] = []
    recorder = None
    robot = world.robots[0].id

    def add(node: Node) -> Any:
        nodes.append(node)
        executor.add_node(node)
        return node

    try:
        placed = expand([r.id for r in world.robots])
        for p in placed:  # import every class first: no import between two constructions
            p.entry.load()
        # The monitor's node exists first (it joins the executor after the loop's nodes).
        watcher = monitor_node(robot, context=context)
        built: dict[str, Node] = {}
        try:
            for p in placed:
                node = add(_build(p, params[p.fqn], context))
                built[p.fqn] = node
                if not config.realtime and p.entry.name != 'sim':
                    # One /clock subscription for the whole process instead of one per node:
                    # each node's clock follows the monitor's time source (their use_sim_time
                    # stays off, their clocks run on sim time all the same), which halves the
                    # executor's work. Shared at once, so no timer runs a wall-clock period
                    # before its clock turns to sim time.
                    share_time_source(watcher, node.get_clock())
        except ParameterError as exc:
            watcher.destroy_node()
            raise RunError(str(exc)) from exc
        by_name = {p.entry.name: built[p.fqn] for p in placed if p.robot in (None, robot)}
        sim = by_name['sim']
        add(watcher)
        mon = _watch(config, world, params, watcher, planner=by_name['planner'], out=out)
        recorder = _recorder(config, context)
        if recorder is not None:
            add(recorder)
            if not config.realtime:
                share_time_source(watcher, recorder.get_clock())
        timer = CallbackTimer(executor)
        timer.drain()
        mon.publish_goal()
        timer.drain()
        wall0 = time.monotonic()
        reason = _drive(config, sim, timer, mon.state)
        stages = [p for p in placed if p.entry.work and p.robot in (None, robot)]
        extra = _figures(config, by_name, timer, stages=stages, wall=time.monotonic() - wall0)
        mon.state.frames = by_name['camera'].frames
        return conclude(config, mon.state, out=out, reason=reason, world=world.name,
                        extra=extra, log=log)
    finally:
        if recorder is not None:
            recorder.close()
        executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.shutdown(context=context)


def _ros_args(name: str, namespace: str, params_file: Path) -> list[str]:
    """The ROS arguments that start a node as ``/namespace/name`` with a parameter file."""
    args = ['--ros-args', '-r', f'__node:={name}', '--params-file', str(params_file)]
    if namespace:
        args += ['-r', f'__ns:=/{namespace}']
    return args


def _start(placed: Placed, params: Params, *, tmp: Path, logs: Path,
           env: dict[str, str]) -> subprocess.Popen[bytes]:
    """One node of the graph in a process of its own (its console script)."""
    stem = placed.fqn.strip('/').replace('/', '.')
    file = tmp / f'{stem}.yaml'
    file.write_text(yaml.safe_dump({placed.fqn: {'ros__parameters': params[placed.fqn]}}))
    exe = Path(sys.executable).parent / placed.entry.script
    cmd = [str(exe), *_ros_args(placed.entry.name, placed.namespace, file)]
    with open(logs / f'{stem}.log', 'w') as fh:
        return subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT)


def _watch_processes(config: RunConfig, mon: Monitor, timer: CallbackTimer, *,
                     listeners: int) -> tuple[str, float]:
    """Publish the goal once ``listeners`` nodes take it, then watch until the run ends.

    :returns: why the run ended, and the wall time [s] from the goal to the end.
    """
    deadline = time.monotonic() + 30.0
    # The goal is volatile: publish it once planner and control listen.
    while mon.goal_pub.get_subscription_count() < listeners and time.monotonic() < deadline:
        timer.run_one(0.05)
    mon.publish_goal()
    wall0 = time.monotonic()
    state, reason = mon.state, None
    wall_limit = config.time_limit * 3 + 30
    while reason is None:
        timer.run_one(0.05)
        # Re-send the goal until the planner answers (a late subscriber misses it).
        if state.first_field is None and state.reachable is None:
            mon.publish_goal()
        t = state.samples[-1].t if state.samples else 0.0
        reason = finished(state, config, now=t)
        if reason is None and time.monotonic() - wall0 > wall_limit:
            reason = 'time_limit'
    return reason, time.monotonic() - wall0


def _domain(config: RunConfig) -> int:
    """The DDS domain of a processes run: the option, $ROS_DOMAIN_ID or one per process."""
    if config.domain_id is not None:
        return config.domain_id
    env_domain = os.environ.get('ROS_DOMAIN_ID', '')
    return int(env_domain) if env_domain.isdigit() else 100 + os.getpid() % 100


def run_processes(config: RunConfig, world: World, *, params: Params, out: Path,
                  log: Log) -> dict[str, Any]:
    """Every node in its own process, over DDS on a private domain; this one watches."""
    robot = world.robots[0].id
    domain = _domain(config)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    placed = expand([r.id for r in world.robots])
    goal = topic_name(RUN_OUTPUTS['goal_pose'], robot=robot)
    listeners = sum(goal in p.topics('inputs', robots=[robot], transport=config.transport)
                    for p in placed)
    procs: list[subprocess.Popen[bytes]] = []
    logs = out / 'logs'
    logs.mkdir(exist_ok=True)
    context = Context()
    rclpy.init(args=[], context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    watcher = monitor_node(robot, context=context)
    executor.add_node(watcher)
    try:
        mon = _watch(config, world, params, watcher, out=out)
        with tempfile.TemporaryDirectory() as tmp:
            for p in placed:
                procs.append(_start(p, params, tmp=Path(tmp), logs=logs, env=env))
            reason, wall = _watch_processes(config, mon, CallbackTimer(executor),
                                            listeners=listeners)
    finally:
        stop_processes(procs, sig=signal.SIGINT, timeout=10.0)
        executor.shutdown()
    try:
        extra = {'dropped_uplink': None, 'dropped_downlink': None, 'latency_ms': {},
                 'wall_time_s': round(wall, 3), 'mode': 'processes', 'domain_id': domain}
        return conclude(config, mon.state, out=out, reason=reason, world=world.name,
                        extra=extra, log=log, how=', one process per node')
    finally:
        watcher.destroy_node()
        rclpy.shutdown(context=context)
