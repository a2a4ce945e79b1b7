"""The run's watcher: one node that subscribes the loop's topics into a RunState.

The topics come from the graph table (:mod:`ispace_bringup.graph`): ground truth and
collisions from the sim, the NC's pose estimate and edge map from perception, the field
and reachability from the planner, the commands on both sides of the downlink, and the
site's JPEG stream for the overlay. The monitor also publishes the goal and, on demand,
the overlay picture.

For the latency figures it notes (sim and wall time) when each capture stamp reaches it on
the site's camera stream, the NC's image (with ``nc_image``), ``nc/cmd_vel`` and the robot's
``cmd_vel``, and the wall time of every /clock tick it hears (a frame is captured at its
tick): each frame's capture-to-command time (:func:`~ispace_evaluation.latency.frame_latency`).
With ``stamps``
it also notes the pose, edge map and field (the stages of a run with one process per node).
With ``diagnostics`` it reads the relays' counters and the perception and planner figures
from their ``diagnostics``.

Converting the camera frames and fields for the overlay waits until one is drawn or the
run ends (:meth:`Monitor.settle`): in one process the monitor's callbacks lie on the
frames' way.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from ispace_common.conversions import (
    array_to_image,
    image_to_field,
    make_pose_stamped,
    occupancy_grid_to_array,
    path_to_points,
    pose_to_xyyaw,
    stamp_to_sec,
)
from ispace_common.frames import MAP_FRAME
from ispace_common.image_codec import decode_bgr, write_image_file
from ispace_common.input_guard import DIAGNOSTICS_TOPIC
from ispace_common.qos import COMMAND_QOS, EVENT_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_evaluation.metrics import ideal_path, solve_edges
from ispace_evaluation.overlay import draw_overlay
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from numpy.typing import NDArray
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Bool, Header, UInt32

from ispace_bringup.entries import topic_name
from ispace_bringup.graph import MONITOR_NAME, RUN_OUTPUTS, entry, topic
from ispace_bringup.run_state import RunState, Sample, StampTimes, TickTimes


def monitor_node(robot: str, *, quiet: bool = False, **node_kwargs: Any) -> Node:
    """The monitor's node, on sim time, in the robot's namespace.

    :param quiet: without the type description service (an in-process run's nodes).
    """
    overrides = [Parameter('use_sim_time', value=True)]
    if quiet:
        overrides.append(Parameter('start_type_description_service', value=False))
    return Node(MONITOR_NAME, namespace=robot, **node_kwargs, parameter_overrides=overrides)


class Monitor:
    """Fills a RunState from the loop's topics of one robot.

    :param occupied_threshold: edge-map cells at or above it are obstacles (the planner's).
    :param planner: the in-process planner node, whose field gives the ideal path; None:
        the first edge map is solved again here, the same way.
    :param configuration: the planner's configuration space, (growth, footprint) [m]: the
        edge growth (body radius plus margin) and the own footprint's radius.
    :param out: the results folder, for the first camera frame (``overhead.png``).
    :param stamps: also note the arrivals of each stage's output (see the module).
    :param diagnostics: read the relays' counters (see :meth:`dropped`).
    :param transport: what the uplink carries (the NC's image topic); ``edges``: the encoded
        edge maps of ``--edge-at-site``, stamped with their frame's capture.
    :param nc_image: note the NC image's arrivals without ``stamps`` (a delaying uplink's
        release, for :func:`~ispace_evaluation.latency.frame_latency`).
    :param picture: turns a decoded camera frame into the picture of the edge map's grid (a
        camera array's tiled views into one top-down picture); None: the frame is that.
    """

    def __init__(self, node: Node, state: RunState, *, robot: str, stamped: bool,
                 occupied_threshold: int, planner: Any = None, out: Path | None = None,
                 stamps: bool = False, diagnostics: bool = False,
                 transport: str = 'compressed', nc_image: bool = False,
                 configuration: tuple[float, float] = (0.0, 0.0),
                 picture: Callable[[NDArray[np.uint8]], NDArray[np.uint8]] | None = None,
                 ) -> None:
        self.node = node
        self._picture = picture
        self.configuration = configuration
        self.state = state
        self.planner = planner
        self.out = out
        self.occupied_threshold = occupied_threshold
        self._clock = node.get_clock()
        self._stamps = stamps
        # event -> capture stamp [ns] -> (sim time, wall time) [s] of its first arrival
        self.arrivals: dict[str, StampTimes] = {
            e: StampTimes() for e in ('frame', 'image', 'pose', 'edges', 'field', 'sent',
                                      'delivered')}
        # sim time [ns] of each /clock tick -> wall time [s] it was heard, and in lockstep
        # the wall time [s] spent stepping the simulation up to it (see stepped)
        self.ticks = TickTimes()
        self.stepping = TickTimes()
        self._stepped = 0.0
        self._jump = self._clock.create_jump_callback(
            JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None,
                          on_clock_change=False), post_callback=self._on_tick)
        # relay node name -> its newest counters, and what earlier lives of it dropped
        self.relays: dict[str, dict[str, float]] = {}
        self._relay_base: dict[str, float] = {}
        self.relay_heard: dict[str, float] = {}  # relay name -> wall time of its newest status
        # node name -> the values of its newest diagnostics status (perception, planner)
        self.statuses: dict[str, dict[str, str]] = {}
        self.status_heard: dict[str, float] = {}  # node name -> wall time of its newest
        # the newest camera frame and field, converted when needed (settle)
        self._last_jpeg: Any = None
        self._last_field_msg: Image | None = None

        def sub(msg_type: Any, name: str, role: str, callback: Any, qos: Any) -> None:
            node.create_subscription(msg_type, topic(name, role, robot=robot), callback, qos)

        # Subscribed in this order: within one step the executor runs ready callbacks of a
        # node in the order they were created.
        sub(Odometry, 'sim', 'ground_truth', self._on_truth, 10)
        sub(PoseStamped, 'perception', 'ugv_pose', self._on_pose, SENSOR_QOS)
        cmd_type = TwistStamped if stamped else Twist
        sub(cmd_type, 'control', 'cmd_vel', self._on_command, COMMAND_QOS)
        sub(cmd_type, 'downlink', 'output', self._on_delivered, COMMAND_QOS)
        sub(OccupancyGrid, 'perception', 'edge_map', self._on_edges, LATCHED_QOS)
        sub(Image, 'planner', 'guidance_field', self._on_field, LATCHED_QOS)
        sub(Bool, 'planner', 'goal_reachable', self._on_reachable, LATCHED_QOS)
        sub(PathMsg, 'planner', 'plan', self._on_plan, LATCHED_QOS)
        sub(UInt32, 'sim', 'collision_count', self._on_count, LATCHED_QOS)
        sub(UInt32, 'sim', 'robot_collision_count', self._on_robot_count, LATCHED_QOS)
        # The monitor watches the site's JPEG stream for the overlay (not the NC's copy).
        sub(CompressedImage, 'camera', 'compressed', self._on_frame, SENSOR_QOS)
        if stamps or nc_image:
            image_type = CompressedImage if transport in ('compressed', 'edges') else Image
            uplink = (topic_name(entry('uplink', edge_at_site=True).template('output'),
                                 robot=robot) if transport == 'edges'
                      else topic('uplink', 'output', robot=robot, transport=transport))
            node.create_subscription(
                image_type, uplink,
                lambda msg: self._arrived('image', msg.header.stamp, always=True), SENSOR_QOS)
        if diagnostics:  # the relays of this robot publish in its namespace
            node.create_subscription(DiagnosticArray,
                                     DIAGNOSTICS_TOPIC,
                                     self._on_diagnostics, 10)
        self.overlay_pub: Publisher = node.create_publisher(
            Image, topic_name(RUN_OUTPUTS['overlay'], robot=robot),
            SENSOR_QOS)
        self.goal_pub: Publisher = node.create_publisher(
            PoseStamped, topic_name(RUN_OUTPUTS['goal_pose'], robot=robot), EVENT_QOS)
        self._goal_msg = make_pose_stamped(state.goal[0], state.goal[1], 0.0,
                                           Header(frame_id=MAP_FRAME))

    def _decode(self, jpeg: Any) -> NDArray[np.uint8]:
        """A camera frame as the picture of the edge map's grid (see ``picture``)."""
        frame = decode_bgr(jpeg)
        return frame if self._picture is None else self._picture(frame)

    def _now(self) -> float:
        return float(self._clock.now().nanoseconds * 1e-9)

    def _on_tick(self, jump: Any) -> None:
        self.ticks[self._clock.now().nanoseconds] = time.monotonic()

    def stepped(self, seconds: float) -> None:
        """Note ``seconds`` of wall time spent stepping the simulation to the newest tick.

        Lockstep's own time: the step, and the executor's last look for ready callbacks
        before it.
        """
        self._stepped += seconds
        self.stepping[self._clock.now().nanoseconds] = self._stepped

    def _arrived(self, event: str, stamp: Time, *, always: bool = False) -> None:
        """Note the first arrival of capture ``stamp`` at stage ``event``."""
        if not (self._stamps or always):
            return
        key = stamp.sec * 1_000_000_000 + stamp.nanosec
        self.arrivals[event].add(key, self._now(), time.monotonic())

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.statuses[status.name] = {kv.key: kv.value for kv in status.values}
            self.status_heard[status.name] = time.monotonic()
            values = {}
            for kv in status.values:
                try:
                    values[kv.key] = float(kv.value)
                except ValueError:
                    continue
            if 'dropped' not in values or 'in' not in values:
                continue
            name = status.name
            old = self.relays.get(name)
            if old is not None and values['in'] < old['in']:  # a restarted relay
                self._relay_base[name] = self._relay_base.get(name, 0.0) + old['dropped']
            self.relays[name] = values
            self.relay_heard[name] = time.monotonic()

    def dropped(self, relay: str) -> int | None:
        """What relay ``relay`` (full node name) dropped over all its lives; None: unheard."""
        if relay not in self.relays:
            return None
        return int(self._relay_base.get(relay, 0.0) + self.relays[relay]['dropped'])

    def publish_goal(self) -> None:
        """Send the state's goal to the robot's planner and control."""
        self.goal_pub.publish(self._goal_msg)

    def _on_truth(self, msg: Odometry) -> None:
        x, y, th = pose_to_xyyaw(msg.pose.pose)
        s = self.state
        s.samples.append(Sample(stamp_to_sec(msg.header.stamp), x, y, th, s.estimate,
                                s.delivered))

    def _on_pose(self, msg: PoseStamped) -> None:
        self.state.estimate = pose_to_xyyaw(msg.pose)
        self._arrived('pose', msg.header.stamp)

    def _on_command(self, msg: Twist | TwistStamped) -> None:
        self.state.commands += 1
        if isinstance(msg, TwistStamped):
            self._arrived('sent', msg.header.stamp, always=True)
        if self.state.first_command_t is None:
            self.state.first_command_t = self._now()

    def _on_delivered(self, msg: Twist | TwistStamped) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        self.state.delivered = (twist.linear.x, twist.angular.z)
        if isinstance(msg, TwistStamped):
            self._arrived('delivered', msg.header.stamp, always=True)

    def _on_edges(self, msg: OccupancyGrid) -> None:
        self._arrived('edges', msg.header.stamp)
        try:
            edges = occupancy_grid_to_array(msg) >= self.occupied_threshold
        except ValueError:
            return
        s = self.state
        s.last_edges = edges.copy()
        if s.first_edges is None:
            s.first_edges = s.last_edges
            s.origin = (msg.info.origin.position.x, msg.info.origin.position.y)

    def _on_field(self, msg: Image) -> None:
        self._arrived('field', msg.header.stamp)
        s = self.state
        if s.first_field is not None:
            self._last_field_msg = msg
            return
        try:
            vx, vy = image_to_field(msg)
        except ValueError:
            return
        s.last_field = s.first_field = (vx.copy(), vy.copy())
        s.ideal = self._ideal_path()

    def _on_plan(self, msg: PathMsg) -> None:
        """The baseline's first plan is its ideal path (the NC's own plan, from the start)."""
        self._arrived('field', msg.header.stamp)  # the planner's output, as a field is
        s = self.state
        if s.plan_points is None and s.first_field is None:
            s.ideal = path_to_points(msg)
            s.plan_points = len(s.ideal)

    def settle(self) -> None:
        """Convert the newest camera frame and field into the state (for the overlay)."""
        s = self.state
        if self._last_field_msg is not None:
            try:
                vx, vy = image_to_field(self._last_field_msg)
                s.last_field = (vx.copy(), vy.copy())
            except ValueError:
                pass
            self._last_field_msg = None
        if self._last_jpeg is not None:
            try:
                s.last_frame = self._decode(self._last_jpeg)
            except ValueError:
                pass
            self._last_jpeg = None

    def _ideal_path(self) -> NDArray[np.float64]:
        """The ideal path [m]: ``follow`` on the first frame's field from the UGV's start."""
        s = self.state
        hf = getattr(self.planner, 'field', None)
        if hf is None and s.first_edges is not None:
            growth, footprint = self.configuration
            hf = solve_edges(s.first_edges, s.goal, resolution=s.resolution, origin=s.origin,
                             growth=growth, start=s.start, footprint=footprint)
        if hf is None:
            return np.zeros((0, 2))
        return ideal_path(hf, s.start, resolution=s.resolution, origin=s.origin)

    def _on_reachable(self, msg: Bool) -> None:
        s = self.state
        s.reachable = bool(msg.data)
        if not msg.data and s.unreachable_since is None:
            s.unreachable_since = self._now()
        elif msg.data:
            s.unreachable_since = None

    def _on_count(self, msg: UInt32) -> None:
        self.state.collisions = int(msg.data)

    def _on_robot_count(self, msg: UInt32) -> None:
        self.state.robot_collisions = int(msg.data)

    def _on_frame(self, msg: CompressedImage) -> None:
        self._arrived('frame', msg.header.stamp, always=True)
        s = self.state
        s.frames += 1
        overlay = self.overlay_pub.get_subscription_count() > 0  # drawing takes time
        if not (s.frames == 1 or overlay):
            self._last_jpeg = msg.data  # decoded when needed (settle)
            return
        try:
            frame = self._decode(msg.data)
        except ValueError:
            return
        s.last_frame, self._last_jpeg = frame, None
        if s.frames == 1 and self.out is not None:  # the clean first view of the floor
            write_image_file(self.out / 'overhead.png', frame)
        if overlay:
            self.settle()
            trajectory = s.samples.table()[:, 1:3] if s.samples else None
            img = draw_overlay(frame, s.resolution, edges=s.last_edges, field=s.last_field,
                               ideal_path=s.ideal, trajectory=trajectory, goal=s.goal)
            self.overlay_pub.publish(array_to_image(img, 'bgr8', header=msg.header))
