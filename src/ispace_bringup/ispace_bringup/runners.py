"""Running the graph in this process, and the pieces every run shares.

Every run places the nodes of the graph table (:mod:`ispace_bringup.placement`) and has the
run core (:class:`~ispace_bringup.core.RunCore`) start them, watches every robot with a
:class:`~ispace_bringup.monitor.Monitor` of its own (:func:`watch_robots`), publishes the
goals and ends with :func:`~ispace_bringup.results.conclude`; ``--record`` is a
:class:`~ispace_bringup.record.Recorder` beside the monitor (:func:`make_recorder`). This
module's run has every node here, on one executor (:func:`run_in_process`); the runs with
processes are :mod:`ispace_bringup.process_runner`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rclpy
from ispace_common.executors import CallbackTimer, OrderedExecutor, deliver_latched
from ispace_common.rclpy_shim import share_time_source
from ispace_evaluation.latency import (
    capture_to_command,
    frame_latency,
    frame_latency_figures,
    keep_up,
    latency_figures,
    planner_figures,
)
from ispace_sim.world import World
from numpy.typing import NDArray
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from ispace_bringup.camera_array import workspace_picture
from ispace_bringup.config import RunConfig, RunError
from ispace_bringup.core import Params, RunCore, bring_up
from ispace_bringup.entries import Placed
from ispace_bringup.graph import expand, place
from ispace_bringup.monitor import Monitor, monitor_node
from ispace_bringup.placement import placement
from ispace_bringup.results import Log, conclude
from ispace_bringup.run_parameters import grid_resolution
from ispace_bringup.run_state import RunState, finished_all

__all__ = ['Live', 'Params', 'StepHook', 'frame_times', 'make_recorder', 'robot_figures',
           'run_in_process', 'watch_robots']


@dataclass
class Live:
    """What an in-process run's ``on_step`` hook gets after every step.

    :param nodes: the first robot's nodes (and the site's) by stage name (``sim``,
        ``uplink``, ``control``, ...), to read or to set parameters on while it runs.
    :param state: what the monitor has seen of the first robot so far.
    :param states: what the monitors have seen of each robot, by id.
    :param fleet: every robot's nodes by id, then by stage name.
    """

    nodes: dict[str, Any]
    state: RunState
    states: dict[str, RunState]
    fleet: dict[str, dict[str, Any]]

    @property
    def sim_time(self) -> float:
        """The simulation's time [s]."""
        return float(self.nodes['sim'].sim.time)


StepHook = Callable[[Live], None]


def watch_robots(config: RunConfig, world: World, params: Params, node: Node, *,
                 planners: dict[str, Any] | None = None, out: Path,
                 processes: bool = False) -> dict[str, Monitor]:
    """A monitor of every robot of the world, by id, all on ``node``.

    The first robot's writes the run's ``overhead.png``.

    :param planners: the in-process planner node of each robot, whose field gives its ideal
        path (None: each monitor solves its robot's first edge map again).
    """
    calibration = place('perception', robot=world.robots[0].id).value(params, 'calibration')
    resolution = grid_resolution(world, params)
    picture = None
    if calibration:  # a calibrated camera or an array: the frame on the edge map's grid

        def picture(frame: NDArray[np.uint8]) -> NDArray[np.uint8]:
            return workspace_picture(frame, calibration, world, resolution)
    monitors = {}
    for k, robot in enumerate(world.robots):
        assert robot.goal is not None  # prepare_world refuses a robot without a goal
        planner_node = place('planner', robot=robot.id)
        control_node = place('control', robot=robot.id)
        state = RunState(goal=robot.goal, start=robot.start[:2], resolution=resolution,
                         max_speed=float(control_node.value(params, 'max_linear_speed')),
                         body_radius=robot.body_radius)
        threshold = planner_node.value(params, 'occupied_threshold')
        body = planner_node.value(params, 'body_radius')
        growth = body + planner_node.value(params, 'clearance_margin')
        monitors[robot.id] = Monitor(
            node, state, robot=robot.id, stamped=config.commands_stamped,
            occupied_threshold=threshold,
            planner=planners.get(robot.id) if planners is not None else None,
            out=out if k == 0 else None, configuration=(growth, body),
            stamps=processes, diagnostics=processes,
            transport='edges' if config.edge_at_site else config.transport,
            nc_image=config.uplink_delay > 0 or config.jitter > 0, picture=picture)
    return monitors


# [s] for the readers of a latched sample to acknowledge it before the run starts
LATCHED_TIMEOUT = 10.0


def make_recorder(config: RunConfig, context: Context, *, sim_time: bool) -> Any:
    """The ``--record`` node, or None.

    :param sim_time: the recorder follows /clock itself (else its owner shares a clock).
    """
    if config.record is None:
        return None
    from ispace_bag.bag import BagError
    from ispace_bag.record import Recorder

    try:
        return Recorder(config.record, storage='mcap', context=context,
                        parameter_overrides=[Parameter('use_sim_time', value=sim_time)])
    except BagError as exc:
        raise RunError(f'--record: {exc}') from exc


def _drive(config: RunConfig, live: Live, timer: CallbackTimer,
           on_step: StepHook | None, mon: Monitor) -> str:
    """Step (lockstep) or pace (realtime) the loop until the run ends; why it ended.

    In lockstep the monitor is told the wall time each step of the simulation took, with
    the executor's last look for ready callbacks before it (both are lockstep's own) and
    the background callbacks of the drain before (they would run beside the loop).
    """
    reason = None
    sim, states = live.nodes['sim'], live.states
    if config.realtime:
        while reason is None:
            timer.run_one(0.05)
            if on_step is not None:
                on_step(live)
            reason = finished_all(states, config, now=sim.sim.time)
    else:
        steps = sim.clock_every
        while reason is None:
            sim.advance(steps)
            # the background's callbacks of the last drain (the planner, beside the loop in
            # a deployment) are left out with the step
            took = time.monotonic() - timer.last_end + timer.background_seconds
            timer.background_seconds = 0.0
            timer.drain()
            mon.stepped(took)
            if on_step is not None:
                on_step(live)
                timer.drain()
            reason = finished_all(states, config, now=sim.sim.time)
    return reason


def frame_times(config: RunConfig, mon: Monitor) -> list[float]:
    """Each commanded frame's capture-to-command time [s] (``latency.frame_latency``)."""
    lockstep = not (config.realtime or config.processes)
    return frame_latency(mon.arrivals, mon.ticks,
                         uplink_holds=config.uplink_delay > 0 or config.jitter > 0,
                         downlink_holds=config.downlink_delay > 0 or config.jitter > 0,
                         stepping=mon.stepping if lockstep else None)


def robot_figures(nodes: dict[str, Any], frames: list[float]) -> dict[str, Any]:
    """One robot's own figures of an in-process run, from its nodes (its summary entry).

    :param frames: its commanded frames' capture-to-command times (:func:`frame_times`).
    """
    return {
        'dropped_uplink': int(nodes['uplink'].stats()['dropped']),
        'dropped_downlink': int(nodes['downlink'].stats()['dropped']),
        'frame_latency_ms': frame_latency_figures(frames),
        'frames_processed': nodes['perception'].frames_processed,
        **planner_figures(nodes['planner'].solve_stats()),
        'watchdog_stops': nodes['control'].watchdog_stops,
    }


def _figures(config: RunConfig, nodes: dict[str, Any], timer: CallbackTimer, *,
             stages: list[Placed], frames: list[float], wall: float, own: dict[str, Any],
             fleet: list[dict[str, Any]]) -> dict[str, Any]:
    """The in-process runner's figures of the summary.

    The drops are the fleet's; the rest the driven robot's (each robot's own figures are in
    its entry of the summary, :func:`robot_figures`).

    :param frames: the driven robot's frame times (:func:`frame_times`).
    :param own: the driven robot's :func:`robot_figures`.
    :param fleet: every robot's :func:`robot_figures`.
    """
    return {
        'dropped_uplink': sum(f['dropped_uplink'] for f in fleet),
        'dropped_downlink': sum(f['dropped_downlink'] for f in fleet),
        **latency_figures(timer.times, [p.stage() for p in stages], frames),
        'frame_latency_ms': own['frame_latency_ms'],
        'wall_time_s': round(wall, 3),
        'mode': 'realtime' if config.realtime else 'lockstep',
        # frames the NC's perception processed (fewer than `frames` when the uplink
        # lost some, or when a paced run fell behind the camera: only the newest frame
        # waits for perception, so a backlog cannot grow)
        'frames_processed': own['frames_processed'],
        'frames_keep_up': keep_up(nodes['camera'].frames, own['frames_processed']),
        **{k: v for k, v in own.items() if k.startswith('planner_')},
        'compensation': nodes['control'].get_parameter('compensation').value,
        # commands the robot dropped as max_command_age late, and the zero commands
        # control sent for want of a pose
        'expired_commands': nodes['sim'].expired_commands,
        'watchdog_stops': own['watchdog_stops'],
    }


def run_in_process(config: RunConfig, world: World, *, params: Params, out: Path,
                   log: Log, on_step: StepHook | None = None) -> dict[str, Any]:
    """Every node on one OrderedExecutor of this process: lockstep, or paced (realtime).

    :param on_step: called after every step (lockstep) or callback (realtime) with the
        :class:`Live` run: a test's fault schedule.
    """
    from ispace_common.params import ParameterError
    from ispace_perception.perception_node import OPENCV_THREADS

    # One process, one Context: deaf to the network, so runs never hear each other.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    # OpenCV as in the perception process (every node's images are small), restored after.
    threads = cv2.getNumThreads()
    cv2.setNumThreads(OPENCV_THREADS)
    context = Context()
    rclpy.init(args=[], context=context)
    executor = OrderedExecutor(context=context, quiet_events=True)
    # the stages off the command's path (the planner) take their turn when nothing else is
    # ready, as their own processes would beside the others
    background = OrderedExecutor(context=context, quiet_events=True)
    nodes: list[Node] = []
    recorder = None
    robot = world.robots[0].id

    def add(node: Node, *, on_path: bool = True) -> Any:
        nodes.append(node)
        (executor if on_path else background).add_node(node)
        return node

    try:
        where = placement(expand([r.id for r in world.robots], edge_at_site=config.edge_at_site),
                          mode='realtime' if config.realtime else 'lockstep')
        placed = where.here()
        # The monitor's node exists first (it joins the executor after the loop's nodes).
        watcher = monitor_node(robot, context=context, start_parameter_services=False,
                               quiet=True)

        def built_one(p: Placed, node: Node) -> None:
            add(node, on_path=p.entry.command_path)
            if not config.realtime and p.entry.name != 'sim':
                # One /clock subscription for the whole process instead of one per node:
                # each node's clock follows the monitor's time source (their use_sim_time
                # stays off, their clocks run on sim time all the same), which halves the
                # executor's work. Shared at once, so no timer runs a wall-clock period
                # before its clock turns to sim time.
                share_time_source(watcher, node.get_clock())

        core = RunCore(where, params, tmp=out, logs=out, env=os.environ)
        try:
            built = core.build_here(context, built=built_one)
        except ParameterError as exc:
            watcher.destroy_node()
            raise RunError(str(exc)) from exc
        # no lifecycle manager in one process: it drives the transitions itself, before sim
        # time 0, so no manager's calls interleave with the loop's callbacks
        bring_up(nodes)
        fleet = {r.id: {p.entry.name: built[p.fqn] for p in placed if p.robot in (None, r.id)}
                 for r in world.robots}
        by_name = fleet[robot]
        add(watcher)
        monitors = watch_robots(config, world, params, watcher, out=out,
                                planners={rid: nodes['planner'] for rid, nodes in fleet.items()})
        mon = monitors[robot]
        recorder = make_recorder(config, context, sim_time=config.realtime)
        if recorder is not None:
            add(recorder)
            if not config.realtime:
                share_time_source(watcher, recorder.get_clock())
        # the latched samples published while the nodes were built (the world's markers)
        # are in their readers' queues before the first step, on a busy machine too
        late = deliver_latched(nodes, LATCHED_TIMEOUT)
        if late:
            raise RunError(f'latched samples not delivered in {LATCHED_TIMEOUT} s on {late}')
        timer = CallbackTimer(executor, background=background)
        timer.drain()
        for m in monitors.values():
            m.publish_goal()
        timer.drain()
        wall0 = time.monotonic()
        states = {rid: m.state for rid, m in monitors.items()}
        reason = _drive(config, Live(by_name, mon.state, states, fleet), timer, on_step, mon)
        stages = [p for p in placed if p.entry.work and p.robot in (None, robot)]
        wall = time.monotonic() - wall0
        frames = {rid: frame_times(config, m) for rid, m in monitors.items()}
        for rid, m in monitors.items():  # each NC's own, in its robot's entry
            m.state.figures.update(robot_figures(fleet[rid], frames[rid]))
            m.state.figures['capture_to_command_ms'] = capture_to_command(m.arrivals)
        extra = _figures(config, by_name, timer, stages=stages, frames=frames[robot], wall=wall,
                         own=mon.state.figures,
                         fleet=[m.state.figures for m in monitors.values()])
        extra['capture_to_command_ms'] = mon.state.figures['capture_to_command_ms']
        if recorder is not None:
            recorder.drain(executor)
        for m in monitors.values():
            m.state.frames = by_name['camera'].frames
            m.settle()
        return conclude(config, states, out=out, reason=reason, world=world.name,
                        extra=extra, log=log, geometry=world)
    finally:
        if recorder is not None:
            recorder.close()
        executor.shutdown()
        background.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.shutdown(context=context)
        cv2.setNumThreads(threads)
