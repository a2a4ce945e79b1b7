"""The whole loop of one UGV (sim, camera, uplink, perception, planner, control, downlink).

``run(config)`` builds the graph, drives it until the UGV arrives, the time limit passes
or the planner reports the goal unreachable, and writes the results folder. Three ways to
drive it:

- lockstep (the default): every node in this process on one executor; the simulation is
  stepped once, then every callback that became ready is run before the next step. Rclpy
  delivers a message between nodes of one Context inside ``publish``, so the order of
  callbacks and the sim time of every message are the same on a slow or a busy machine:
  processing time does not leak into sim time (it counts as zero sim time), and the same
  seed gives the same figures.
- ``realtime``: the same nodes, the sim paced to the wall clock (real_time_factor 1).
- ``processes``: every node in its own process (``ispace-sim``, ...), talking over DDS on a
  private domain with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; the sim paces to the wall
  clock, and this process only watches and publishes the goal.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from ispace_common.conversions import (
    array_to_image,
    image_to_field,
    make_pose_stamped,
    occupancy_grid_to_array,
    pose_to_xyyaw,
    stamp_to_sec,
)
from ispace_common.geometry import cell_to_map, map_to_cell
from ispace_common.qos import COMMAND_QOS, EVENT_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_sim.world import World, WorldError, load_world, world_path
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Bool, Header, UInt32

from ispace_bringup.evaluation import arrival_index, discrete_curvature, distance_to_polyline
from ispace_bringup.overlay import draw_overlay, plot_error
from ispace_bringup.params_file import load_params_file, params_for

STAGES = ('camera', 'uplink', 'perception', 'planner', 'control', 'downlink')
# /clock every 10 ms of sim time: timers and link releases are exact to 10 ms, and the
# executor has half the clock callbacks to run as with one every 5 ms physics step.
CLOCK_PERIOD = 0.01  # [s]
# Slack of the playout buffer beyond the links' worst delay [s]: a clock tick and the
# processing time of a paced run.
PLAYOUT_MARGIN = 0.05
# Copies of each command sent over a lossy downlink (the robot keeps one per stamp).
COMMAND_COPIES = 2
# Parameters the run itself must set: a parameter file cannot change them.
_RUN_OWNED = ('world', 'lockstep', 'real_time_factor', 'use_sim_time', 'clock_period',
              'input_topic', 'output_topic', 'message_type', 'use_stamped_cmd_vel',
              'command_latency')
# The callbacks that do each stage's work, by (node, topic or 'timer'): a relay's work is
# taking a message in and releasing it; the others' is their main input.
_STAGE_WORK = {
    'camera': ('timer',), 'uplink': ('compressed', 'image_raw', 'timer'),
    'perception': ('compressed', 'image_raw'), 'planner': ('edge_map',),
    'control': ('ugv_pose',), 'downlink': ('cmd_vel', 'timer'),
}


class RunError(ValueError):
    """A run that cannot start (bad option, world or parameter); exit status 2."""


@dataclass(frozen=True)
class RunConfig:
    """What ``ispace run`` was asked to do; see ``ispace run --help`` for each option.

    :param goal_tolerance: arrival radius of the evaluation [m]; the controller is told to
        stop within half of it, so a UGV that stops where it was told counts as arrived.
    """

    world: str = 'default'
    goal: tuple[float, float] | None = None
    start: tuple[float, float, float] | None = None
    uplink_delay: float = 0.0  # [s]
    downlink_delay: float = 0.0  # [s]
    jitter: float = 0.0  # [s], on each link
    loss: float = 0.0  # probability, on each link
    compensation: str | None = None  # None: the controller's default
    params_file: Path | None = None
    realtime: bool = False
    processes: bool = False
    time_limit: float = 60.0  # [s] of sim time
    seed: int = 0
    out: Path = Path('results/run')
    camera_rate: float = 5.0  # [Hz]
    goal_tolerance: float = 0.10  # [m]
    robot_id: str = 'ugv0'
    transport: str = 'compressed'  # what the uplink carries: 'raw' or 'compressed'
    record: Path | None = None
    domain_id: int | None = None  # processes mode; None: from the process id
    unreachable_hold: float = 3.0  # [s] of sim time watched after 'unreachable'
    # Commands as TwistStamped (stamp = the pose's capture time): the robot drops one that
    # a jittery downlink delivers after a newer one.
    stamped_commands: bool = True
    # The robot's playout buffer [s]: each command acts at its pose's capture time + this.
    # None: the links' worst delay (delays + jitters) + PLAYOUT_MARGIN when there is any
    # delay, else 0 (on arrival).
    command_latency: float | None = None

    def playout(self) -> float:
        """The command latency the run uses [s]."""
        if self.command_latency is not None:
            return self.command_latency
        worst = self.uplink_delay + self.downlink_delay + 2 * self.jitter
        return worst + PLAYOUT_MARGIN if worst > 0 and self.stamped_commands else 0.0


@dataclass
class Sample:
    """One ground-truth sample of the run (sim time [s], poses [m, rad], command)."""

    t: float
    x: float
    y: float
    theta: float
    est: tuple[float, float, float] | None
    cmd: tuple[float, float]


@dataclass
class Monitor:
    """What the run watches: the evaluation side of the graph (never part of the NC)."""

    node: Node
    goal: tuple[float, float]
    samples: list[Sample] = field(default_factory=list)
    estimate: tuple[float, float, float] | None = None
    delivered: tuple[float, float] = (0.0, 0.0)
    first_command_t: float | None = None
    commands: int = 0
    frames: int = 0
    collisions: int = 0
    reachable: bool | None = None
    unreachable_since: float | None = None
    first_field: tuple[np.ndarray, np.ndarray] | None = None
    first_edges: np.ndarray | None = None
    last_edges: np.ndarray | None = None
    last_field: tuple[np.ndarray, np.ndarray] | None = None
    last_frame: np.ndarray | None = None
    overlay_pub: Any = None
    ideal: np.ndarray | None = None  # [m], the ideal path, once the first field is in
    planner: Any = None  # the in-process planner node, whose solve gives the ideal path
    start: tuple[float, float] = (0.0, 0.0)  # [m]
    resolution: float = 0.0125  # [m/px]
    out: Path | None = None  # the results folder


def _world_for_run(config: RunConfig, out: Path) -> tuple[World, Path]:
    """The world with the run's start and goal, written to ``out/world.yaml``."""
    try:
        src = world_path(config.world)
        doc = yaml.safe_load(src.read_text())
        robots = doc.get('robots') or []
        robot = next((r for r in robots if r.get('id') == config.robot_id), None)
        if robot is None:
            raise RunError(f'world {src}: no robot {config.robot_id!r}')
        if config.start is not None:
            robot['start'] = [float(v) for v in config.start]
        if config.goal is not None:
            robot['goal'] = [float(v) for v in config.goal]
        path = out / 'world.yaml'
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        world = load_world(path)
    except (WorldError, OSError, yaml.YAMLError) as exc:
        raise RunError(str(exc)) from exc
    spec = world.robot(config.robot_id)
    if spec.goal is None:
        raise RunError(f'no goal: give --goal X Y (world {config.world} has none for '
                       f'{config.robot_id})')
    gx, gy = spec.goal
    if not (0.0 <= gx <= world.width and 0.0 <= gy <= world.height):
        raise RunError(f'--goal ({gx}, {gy}) is outside the {world.width} x {world.height} m '
                       'workspace')
    return world, path


def node_parameters(config: RunConfig, world_file: Path) -> dict[str, dict[str, Any]]:
    """The parameters of every node of the run, by fully qualified node name."""
    ns = f'/{config.robot_id}'
    world = load_world(world_file)
    robot = world.robot(config.robot_id)
    sub = '/compressed' if config.transport == 'compressed' else ''
    # In lockstep the runner hands every node's clock to one shared time source instead.
    sim_time = config.realtime or config.processes
    image_type = 'sensor_msgs/msg/CompressedImage' if sub else 'sensor_msgs/msg/Image'

    def link(delay: float, seed: int, src: str, dst: str, msg_type: str) -> dict[str, Any]:
        return {'use_sim_time': sim_time, 'input_topic': src, 'output_topic': dst,
                'message_type': msg_type, 'delay': float(delay), 'jitter': float(config.jitter),
                'distribution': 'uniform',  # netem's default with a jitter
                'loss': float(config.loss), 'seed': seed}

    control = {'use_sim_time': sim_time, 'goal_tolerance': config.goal_tolerance / 2,
               'downlink_delay': float(config.downlink_delay),
               'wheel_radius': robot.wheel_radius, 'track_width': robot.track_width,
               'max_wheel_speed': robot.max_wheel_speed,
               'max_linear_speed': robot.max_wheel_speed * robot.wheel_radius}
    if config.compensation is not None:
        control['compensation'] = config.compensation
    control['use_stamped_cmd_vel'] = config.stamped_commands
    control['command_latency'] = config.playout()
    if config.stamped_commands and config.loss > 0:
        control['command_copies'] = COMMAND_COPIES
    cmd_type = ('geometry_msgs/msg/TwistStamped' if config.stamped_commands
                else 'geometry_msgs/msg/Twist')
    params = {
        # Processes talk over DDS, which no lockstep can order: they pace to the wall clock.
        '/sim': {'world': str(world_file), 'real_time_factor': 1.0 if sim_time else 0.0,
                 'lockstep': not (config.realtime or config.processes),
                 'clock_period': CLOCK_PERIOD, 'use_stamped_cmd_vel': config.stamped_commands,
                 'command_latency': config.playout()},
        '/camera': {'use_sim_time': sim_time, 'rate': float(config.camera_rate),
                    'seed': config.seed, 'width_px': 320,
                    'height_px': round(320 * world.height / world.width)},
        f'{ns}/uplink': link(config.uplink_delay, 2 * config.seed + 1, f'/camera/image_raw{sub}',
                             f'{ns}/nc/camera/image_raw{sub}', image_type),
        f'{ns}/perception': {'use_sim_time': sim_time, 'workspace_width': world.width,
                             'workspace_height': world.height, 'marker_id': robot.marker_id,
                             'body_radius': robot.body_radius, 'transport': config.transport},
        f'{ns}/planner': {'use_sim_time': sim_time},
        f'{ns}/control': control,
        f'{ns}/downlink': link(config.downlink_delay, 2 * config.seed + 2, f'{ns}/nc/cmd_vel',
                               f'{ns}/cmd_vel', cmd_type),
    }
    if config.params_file is not None:
        entries = load_params_file(config.params_file)
        for name in params:
            user = params_for(entries, name)
            # The run's own options win over the file where both set a parameter.
            keep = {k: params[name][k] for k in _RUN_OWNED if k in params[name]}
            params[name] = {**params[name], **user, **keep}
    return params


def _overrides(values: dict[str, Any]) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


def _make_monitor(node: Node, goal: tuple[float, float], robot_id: str,
                  start: tuple[float, float], resolution: float, stamped: bool,
                  planner: Any = None) -> Monitor:
    mon = Monitor(node, goal, planner=planner, start=start, resolution=resolution)
    clock = node.get_clock()

    def now() -> float:
        return clock.now().nanoseconds * 1e-9

    def on_truth(msg: Odometry) -> None:
        x, y, th = pose_to_xyyaw(msg.pose.pose)
        mon.samples.append(Sample(stamp_to_sec(msg.header.stamp), x, y, th, mon.estimate,
                                  mon.delivered))

    def on_pose(msg: PoseStamped) -> None:
        mon.estimate = pose_to_xyyaw(msg.pose)

    def on_command(msg: Twist | TwistStamped) -> None:
        mon.commands += 1
        if mon.first_command_t is None:
            mon.first_command_t = now()

    def on_delivered(msg: Twist | TwistStamped) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        mon.delivered = (twist.linear.x, twist.angular.z)

    def on_edges(msg: OccupancyGrid) -> None:
        try:
            edges = occupancy_grid_to_array(msg) >= 50
        except ValueError:
            return
        mon.last_edges = edges.copy()
        if mon.first_edges is None:
            mon.first_edges = mon.last_edges

    def on_field(msg: Image) -> None:
        try:
            vx, vy = image_to_field(msg)
        except ValueError:
            return
        mon.last_field = (vx.copy(), vy.copy())
        if mon.first_field is None:
            mon.first_field = mon.last_field
            mon.ideal = _ideal_path(mon)

    def on_reachable(msg: Bool) -> None:
        mon.reachable = bool(msg.data)
        if not msg.data and mon.unreachable_since is None:
            mon.unreachable_since = now()
        elif msg.data:
            mon.unreachable_since = None

    def on_count(msg: UInt32) -> None:
        mon.collisions = int(msg.data)

    def on_frame(msg: CompressedImage) -> None:
        mon.frames += 1
        frame = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if frame is None:
            return
        mon.last_frame = frame
        if mon.frames == 1 and mon.out is not None:  # the clean first view of the floor
            cv2.imwrite(str(mon.out / 'overhead.png'), frame)
        if mon.overlay_pub.get_subscription_count() > 0:  # drawing costs ~2 ms: on demand
            trajectory = np.array([[s.x, s.y] for s in mon.samples]) if mon.samples else None
            img = draw_overlay(frame, mon.resolution, mon.last_edges, mon.last_field, mon.ideal,
                               trajectory, mon.goal)
            mon.overlay_pub.publish(array_to_image(img, 'bgr8', msg.header))

    node.create_subscription(Odometry, f'/{robot_id}/ground_truth', on_truth, 10)
    node.create_subscription(PoseStamped, f'/{robot_id}/ugv_pose', on_pose, SENSOR_QOS)
    cmd_type = TwistStamped if stamped else Twist
    node.create_subscription(cmd_type, f'/{robot_id}/nc/cmd_vel', on_command, COMMAND_QOS)
    node.create_subscription(cmd_type, f'/{robot_id}/cmd_vel', on_delivered, COMMAND_QOS)
    node.create_subscription(OccupancyGrid, f'/{robot_id}/edge_map', on_edges, LATCHED_QOS)
    node.create_subscription(Image, f'/{robot_id}/guidance_field', on_field, LATCHED_QOS)
    node.create_subscription(Bool, f'/{robot_id}/goal_reachable', on_reachable, LATCHED_QOS)
    node.create_subscription(UInt32, f'/{robot_id}/collision_count', on_count, LATCHED_QOS)
    # The monitor watches the site's JPEG stream for the overlay (not the NC's copy).
    node.create_subscription(CompressedImage, '/camera/image_raw/compressed', on_frame,
                             SENSOR_QOS)
    mon.overlay_pub = node.create_publisher(Image, f'/{robot_id}/overlay', SENSOR_QOS)
    return mon


class OrderedExecutor(SingleThreadedExecutor):
    """A single-threaded executor that visits its nodes in the order they were added.

    rclpy keeps an executor's nodes in a set, whose order follows the nodes' addresses and
    so changes from process to process: which of two ready callbacks runs first (the
    planner's or the controller's, say) would then differ between two runs of one seed.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._ordered: list[Node] = []

    def add_node(self, node: Node) -> bool:
        added = super().add_node(node)
        if node not in self._ordered:
            self._ordered.append(node)
        return added

    def remove_node(self, node: Node) -> None:
        super().remove_node(node)
        if node in self._ordered:
            self._ordered.remove(node)

    def get_nodes(self) -> list[Node]:
        with self._nodes_lock:
            return [n for n in self._ordered if n in self._nodes]


class CallbackTimer:
    """Runs ready callbacks of an executor one at a time, timing each by its node."""

    def __init__(self, executor: SingleThreadedExecutor) -> None:
        self.executor = executor
        # (node name, last part of the topic name or 'timer') -> durations [s]
        self.times: dict[tuple[str, str], list[float]] = defaultdict(list)

    def run_one(self, timeout: float) -> bool:
        """Run one ready callback (waiting up to ``timeout`` [s]); whether one ran."""
        try:
            handler, entity, node = self.executor.wait_for_ready_callbacks(timeout_sec=timeout)
        except TimeoutException:
            return False
        t0 = time.perf_counter()
        handler()
        topic = getattr(entity, 'topic_name', None) or 'timer'
        self.times[(node.get_name(), topic.rsplit('/', 1)[-1])].append(time.perf_counter() - t0)
        if handler.exception() is not None:
            raise handler.exception()
        return True

    def drain(self) -> None:
        """Run callbacks until none is ready."""
        while self.run_one(0.0):
            pass


def _publish_goal(node: Node, robot_id: str, goal: tuple[float, float]) -> Any:
    pub = node.create_publisher(PoseStamped, f'/{robot_id}/goal_pose', EVENT_QOS)
    return pub, make_pose_stamped(goal[0], goal[1], 0.0, Header(frame_id='map'))


def _finished(mon: Monitor, config: RunConfig, t: float) -> str | None:
    """Why the run ends now, or None: 'arrived', 'unreachable' or 'time_limit'."""
    if mon.samples:
        s = mon.samples[-1]
        if math.hypot(s.x - mon.goal[0], s.y - mon.goal[1]) <= config.goal_tolerance:
            return 'arrived'
    if mon.unreachable_since is not None and t - mon.unreachable_since >= config.unreachable_hold:
        return 'unreachable'
    if t >= config.time_limit:
        return 'time_limit'
    return None


def _ideal_path(mon: Monitor) -> np.ndarray:
    """The ideal path [m]: ``follow`` on the first frame's field from the UGV's start.

    In one process the planner's own solve of that frame is used; otherwise the first edge
    map is solved again here, the same way.
    """
    from ispace_planner.harmonic import follow, solve

    hf = getattr(mon.planner, 'field', None)
    if hf is None and mon.first_edges is not None:
        row, col = map_to_cell(mon.goal[0], mon.goal[1], mon.resolution)
        goal_cell = (int(np.rint(row)), int(np.rint(col)))
        occupied = mon.first_edges.copy()
        occupied[goal_cell] = False
        hf = solve(occupied, goal_cell)
    if hf is None:
        return np.zeros((0, 2))
    r0, c0 = map_to_cell(mon.start[0], mon.start[1], mon.resolution)
    path_rc = follow(hf, (float(r0), float(c0)))
    x, y = cell_to_map(path_rc[:, 0], path_rc[:, 1], mon.resolution)
    return np.stack([x, y], axis=1)


def _median_ms(values: list[float]) -> float:
    return _quantile_ms(values, 0.5)


def _quantile_ms(values: list[float], q: float) -> float:
    return round(float(np.quantile(values, q)) * 1e3, 3) if values else 0.0


def _write_results(config: RunConfig, out: Path, mon: Monitor, reason: str, ideal: np.ndarray,
                   resolution: float, extra: dict[str, Any]) -> dict[str, Any]:
    """trajectory.csv, summary.json, overlay.png, error.png; returns the summary."""
    t0 = mon.first_command_t if mon.first_command_t is not None else 0.0
    samples = mon.samples
    pos = np.array([[s.x, s.y] for s in samples]) if samples else np.zeros((0, 2))
    err = distance_to_polyline(pos, ideal) if len(ideal) else np.full(len(pos), np.nan)
    # The error of the run: from the first command to the end (arrival or the limit).
    arrive = arrival_index(pos, mon.goal, config.goal_tolerance) if len(pos) else None
    moving = np.array([s.t >= t0 for s in samples], dtype=bool)
    if arrive is not None:
        moving[arrive + 1:] = False
    run_err = err[moving] if len(err) else err
    start_xy = pos[0] if len(pos) else np.zeros(2)
    with open(out / 'trajectory.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['t', 'x', 'y', 'theta', 'est_x', 'est_y', 'est_theta', 'cmd_v', 'cmd_omega',
                    'error_m'])
        for s, e in zip(samples, err, strict=True):
            est = s.est if s.est is not None else (math.nan,) * 3
            w.writerow([f'{s.t:.4f}', f'{s.x:.5f}', f'{s.y:.5f}', f'{s.theta:.5f}',
                        *(f'{v:.5f}' for v in est), f'{s.cmd[0]:.4f}', f'{s.cmd[1]:.4f}',
                        f'{e:.5f}'])
    np.savetxt(out / 'ideal_path.csv', ideal, delimiter=',', header='x,y', comments='',
               fmt='%.5f')
    curvature = discrete_curvature(pos)
    finite = run_err[np.isfinite(run_err)] if len(run_err) else run_err
    summary = {
        'reached': reason == 'arrived',
        'reason': reason,
        'unreachable': reason == 'unreachable',
        'total_time_s': (round(samples[arrive].t - t0, 3) if arrive is not None else None),
        'mean_error_cm': round(float(finite.mean()) * 100, 3) if len(finite) else None,
        'max_error_cm': round(float(finite.max()) * 100, 3) if len(finite) else None,
        'collisions': mon.collisions,
        'frames': mon.frames,
        'commands': mon.commands,
        'moved_m': round(float(np.linalg.norm(pos - start_xy, axis=1).max()), 4)
        if len(pos) else 0.0,
        'mean_abs_curvature': round(float(np.abs(curvature).mean()), 4) if len(curvature)
        else 0.0,
        'world': config.world,
        'goal': list(mon.goal),
        'delay_s': {'uplink': config.uplink_delay, 'downlink': config.downlink_delay},
        'jitter_s': config.jitter,
        'loss': config.loss,
        'seed': config.seed,
        'sim_time_s': round(samples[-1].t, 3) if samples else 0.0,
        **extra,
        'out': str(out),
    }
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    if mon.last_frame is not None:
        img = draw_overlay(mon.last_frame, resolution, mon.last_edges, mon.last_field, ideal,
                           pos, mon.goal)
        cv2.imwrite(str(out / 'overlay.png'), img)
    times = np.array([s.t - t0 for s in samples])
    plot_error(out / 'error.png', times[moving], err[moving] * 100,
               f'{config.world}, delay {config.uplink_delay + config.downlink_delay:.2f} s, '
               f'{summary["reason"]}')
    return summary


def _prepare_out(config: RunConfig) -> Path:
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def run(config: RunConfig, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the loop and write the results folder; the summary dict (see README.md)."""
    out = _prepare_out(config)
    world, world_file = _world_for_run(config, out)
    spec = world.robot(config.robot_id)
    assert spec.goal is not None
    params = node_parameters(config, world_file)
    if config.processes:
        return _run_processes(config, out, world, params, log)
    return _run_in_process(config, out, world, params, log)


def _run_in_process(config: RunConfig, out: Path, world: World,
                    params: dict[str, dict[str, Any]], log: Callable[[str], None]) -> dict:
    from ispace_camera.camera_node import CameraNode
    from ispace_common.params import ParameterError
    from ispace_control.control_node import ControlNode
    from ispace_delay.delay_node import DelayNode
    from ispace_perception.perception_node import PerceptionNode
    from ispace_planner.planner_node import PlannerNode
    from ispace_sim.sim_node import SimNode

    # One process, one Context: deaf to the network, so runs never hear each other.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    context = Context()
    rclpy.init(args=[], context=context)
    executor = OrderedExecutor(context=context)
    nodes: list[Node] = []
    ns = config.robot_id
    spec = world.robot(ns)
    recorder = None
    try:
        def add(node: Node) -> Any:
            nodes.append(node)
            executor.add_node(node)
            return node

        try:
            sim = add(SimNode(context=context, parameter_overrides=_overrides(params['/sim'])))
            camera = add(CameraNode(context=context,
                                    parameter_overrides=_overrides(params['/camera'])))
            # the relays take their input in the run's executor: one thread, so lockstep
            # runs stay reproducible
            uplink = add(DelayNode('uplink', context=context, namespace=ns,
                                   parameter_overrides=_overrides(
                                       {**params[f'/{ns}/uplink'], 'input_thread': False})))
            perception = add(PerceptionNode(
                context=context, namespace=ns,
                parameter_overrides=_overrides(params[f'/{ns}/perception'])))
            planner = add(PlannerNode(context=context, namespace=ns,
                                      parameter_overrides=_overrides(params[f'/{ns}/planner'])))
            control = add(ControlNode(context=context, namespace=ns,
                                      parameter_overrides=_overrides(params[f'/{ns}/control'])))
            downlink = add(DelayNode('downlink', context=context, namespace=ns,
                                     parameter_overrides=_overrides(
                                         {**params[f'/{ns}/downlink'], 'input_thread': False})))
        except ParameterError as exc:
            raise RunError(str(exc)) from exc
        watcher = add(Node('run_monitor', context=context, namespace=ns,
                           parameter_overrides=[Parameter('use_sim_time', value=True)]))
        if not config.realtime:
            # One /clock subscription for the whole process instead of one per node: each
            # node's clock follows the monitor's time source (their use_sim_time stays off,
            # their clocks run on sim time all the same). Halves the executor's work.
            for node in nodes:
                if node is not sim and node is not watcher:
                    watcher._time_source.attach_clock(node.get_clock())
        resolution = world.width / params['/camera']['width_px']
        mon = _make_monitor(watcher, spec.goal, ns, spec.start[:2], resolution,
                            config.stamped_commands, planner)
        mon.out = out
        goal_pub, goal_msg = _publish_goal(watcher, ns, spec.goal)
        if config.record is not None:
            from ispace_bringup.bag import BagError
            from ispace_bringup.record import Recorder

            if Path(config.record).exists():
                raise RunError(f'--record {config.record}: exists; refusing to overwrite it')
            try:
                recorder = Recorder(config.record, None, [], 'mcap', context=context,
                                    parameter_overrides=[Parameter('use_sim_time',
                                                                   value=config.realtime)])
            except BagError as exc:
                raise RunError(f'--record: {exc}') from exc
            add(recorder)
            if not config.realtime:
                watcher._time_source.attach_clock(recorder.get_clock())
        timer = CallbackTimer(executor)
        timer.drain()
        goal_pub.publish(goal_msg)
        timer.drain()
        wall0 = time.monotonic()
        reason = None
        if config.realtime:
            while reason is None:
                timer.run_one(0.05)
                reason = _finished(mon, config, sim.sim.time)
        else:
            steps = sim.clock_every
            while reason is None:
                sim.advance(steps)
                timer.drain()
                reason = _finished(mon, config, sim.sim.time)
        wall = time.monotonic() - wall0
        ideal = mon.ideal if mon.ideal is not None else np.zeros((0, 2))
        latency = {stage: round(sum(_median_ms(timer.times.get((stage, key), []))
                                    for key in _STAGE_WORK[stage]), 3) for stage in STAGES}
        latency['total'] = round(sum(latency.values()), 3)
        # The command's own path: control runs on the newest field it has, so in a deployment
        # (one process per node) the planner's solve is not on it.
        latency['command_path'] = round(latency['total'] - latency['planner'], 3)
        # The tail: frames whose edge map changed make the planner re-solve.
        p90 = {stage: round(sum(_quantile_ms(timer.times.get((stage, key), []), 0.9)
                                for key in _STAGE_WORK[stage]), 3) for stage in STAGES}
        p90['total'] = round(sum(p90.values()), 3)
        u, d = uplink.stats(), downlink.stats()
        extra = {
            'dropped_uplink': int(u['dropped']),
            'dropped_downlink': int(d['dropped']),
            'latency_ms': latency,
            'latency_p90_ms': p90,
            'wall_time_s': round(wall, 3),
            'mode': 'realtime' if config.realtime else 'lockstep',
            # frames the NC's perception processed (fewer than `frames` when the uplink
            # lost some, or when a paced run fell behind the camera: the sensor-data queue
            # keeps the newest frames, so a backlog cannot grow)
            'frames_processed': perception.frames_processed,
            'compensation': control.get_parameter('compensation').value,
        }
        mon.frames = camera.frames
        summary = _write_results(config, out, mon, reason, ideal, resolution, extra)
        log(f'{world.name}: {reason} after {summary["sim_time_s"]:.1f} s sim '
            f'({wall:.1f} s wall); results in {out}')
        return summary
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


def _run_processes(config: RunConfig, out: Path, world: World,
                   params: dict[str, dict[str, Any]], log: Callable[[str], None]) -> dict:
    """Every node in its own process, over DDS on a private domain; this one watches."""
    ns = config.robot_id
    spec = world.robot(ns)
    domain = config.domain_id
    if domain is None:
        env_domain = os.environ.get('ROS_DOMAIN_ID', '')
        domain = int(env_domain) if env_domain.isdigit() else 100 + os.getpid() % 100
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    binaries = {'/sim': 'ispace-sim', '/camera': 'ispace-camera',
                f'/{ns}/uplink': 'ispace-delay', f'/{ns}/perception': 'ispace-perception',
                f'/{ns}/planner': 'ispace-planner', f'/{ns}/control': 'ispace-control',
                f'/{ns}/downlink': 'ispace-delay'}
    bindir = Path(sys.executable).parent
    procs: list[subprocess.Popen] = []
    logs = out / 'logs'
    logs.mkdir(exist_ok=True)
    context = Context()
    rclpy.init(args=[], context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    watcher = Node('run_monitor', context=context, namespace=ns,
                   parameter_overrides=[Parameter('use_sim_time', value=True)])
    executor.add_node(watcher)
    try:
        resolution = world.width / params['/camera']['width_px']
        mon = _make_monitor(watcher, spec.goal, ns, spec.start[:2], resolution,
                            config.stamped_commands)
        mon.out = out
        goal_pub, goal_msg = _publish_goal(watcher, ns, spec.goal)
        with tempfile.TemporaryDirectory() as tmp:
            for fqn, exe in binaries.items():
                name = fqn.rsplit('/', 1)[1]
                node_ns = fqn.rsplit('/', 1)[0].strip('/')
                file = Path(tmp) / f'{name}.yaml'
                file.write_text(yaml.safe_dump({fqn: {'ros__parameters': params[fqn]}}))
                cmd = [str(bindir / exe), *_ros_args(name, node_ns, file)]
                with open(logs / f'{name}.log', 'w') as fh:
                    procs.append(subprocess.Popen(cmd, env=env, stdout=fh,
                                                  stderr=subprocess.STDOUT))
            timer = CallbackTimer(executor)
            deadline = time.monotonic() + 30.0
            # The goal is volatile: publish it once planner and control listen.
            while goal_pub.get_subscription_count() < 2 and time.monotonic() < deadline:
                timer.run_one(0.05)
            goal_pub.publish(goal_msg)
            wall0 = time.monotonic()
            reason = None
            wall_limit = config.time_limit * 3 + 30
            while reason is None:
                timer.run_one(0.05)
                # Re-send the goal until the planner answers (a late subscriber misses it).
                if mon.first_field is None and mon.reachable is None:
                    goal_pub.publish(goal_msg)
                t = mon.samples[-1].t if mon.samples else 0.0
                reason = _finished(mon, config, t)
                if reason is None and time.monotonic() - wall0 > wall_limit:
                    reason = 'time_limit'
            wall = time.monotonic() - wall0
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        executor.shutdown()
    try:
        ideal = mon.ideal if mon.ideal is not None else np.zeros((0, 2))
        extra = {'dropped_uplink': None, 'dropped_downlink': None, 'latency_ms': {},
                 'wall_time_s': round(wall, 3), 'mode': 'processes', 'domain_id': domain}
        summary = _write_results(config, out, mon, reason, ideal, resolution, extra)
        log(f'{world.name}: {reason} after {summary["sim_time_s"]:.1f} s sim '
            f'({wall:.1f} s wall, one process per node); results in {out}')
        return summary
    finally:
        watcher.destroy_node()
        rclpy.shutdown(context=context)
