"""The console's node on the loop's graph: the NC's topics in, goals and parameters out (glue).

Per robot it takes what its NC publishes (``edge_map``, ``ugv_pose``, ``guidance_field`` and
its info, ``goal_reachable``, ``plan``, ``other_robots``, ``nc/cmd_vel`` for the command's
age, ``goal_pose`` for goals set by anyone), the NC's camera input (the view) and its
relays' ``diagnostics``; it reads the perception, planner, control and relay parameters it
needs through their services once they answer. Goals go out on ``<id>/goal_pose``
(PoseStamped, frame ``map``, as RViz sends them) after the checks of
:mod:`ispace_console.goals`; link settings and the stop-all (control's ``hold``) are set
through the nodes' SetParameters services, with the parameters that follow from a link's
change (``LiveGraph.link_followups``). State goes to the web side through the
:class:`~ispace_console.hub.Hub`; requests come from it through
:class:`~ispace_console.hub.Requests`, drained on this node's executor thread when the
web side triggers the node's guard condition.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import Future
from functools import partial
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from ispace_bringup.graph import place, topic
from ispace_common.conversions import (
    image_to_array,
    image_to_field,
    markers_to_robots,
    occupancy_grid_to_array,
    path_to_points,
    pose_to_xyyaw,
    stamp_to_sec,
)
from ispace_common.frames import MAP_FRAME
from ispace_common.image_codec import decode_bgr
from ispace_common.input_guard import DIAGNOSTICS_TOPIC
from ispace_common.qos import EVENT_QOS, LATCHED_QOS, NEWEST_FRAME_QOS, SENSOR_QOS
from nav_msgs.msg import MapMetaData, OccupancyGrid, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Bool
from visualization_msgs.msg import MarkerArray

from ispace_console.goals import Clearance, GridModel
from ispace_console.hub import Hub, Requests
from ispace_console.param_client import ParamClient
from ispace_console.protocol import GoalRequest, LinkRequest, Refusal, Request, StopRequest
from ispace_console.robot_state import LINKS, RobotState
from ispace_console.view import frame_converter
from ispace_console.view_data import edges_png, field_arrows

STATE_PERIOD = 0.2  # [s] the state message's period (5 Hz)
Followups = Callable[[str, str, dict[str, float]], dict[str, dict[str, Any]]]
# what the console reads of each NC node once its services answer
_READS = {'perception': ['transport', 'calibration'],
          'planner': ['body_radius', 'clearance_margin', 'occupied_threshold',
                      'robot_clear_margin'],
          'control': ['use_stamped_cmd_vel', 'goal_tolerance', 'hold'],
          'uplink': ['delay', 'jitter', 'loss'], 'downlink': ['delay', 'jitter', 'loss']}


class _Job:
    """A request answered when its parameter calls are all done."""

    def __init__(self, reply: Future[dict[str, Any]], kind: str, text: str) -> None:
        self.reply, self.kind, self.text = reply, kind, text
        self.calls, self.closed = 0, False
        self.errors: list[str] = []

    def call(self) -> Callable[[str | None], None]:
        """A call's ``on_done``: counted now, ticked off when it answers."""
        self.calls += 1

        def done(error: str | None) -> None:
            self.calls -= 1
            if error:
                self.errors.append(error)
            self._finish()
        return done

    def close(self) -> None:
        """Every call is issued: answer when they are done."""
        self.closed = True
        self._finish()

    def _finish(self) -> None:
        if not self.closed or self.calls or self.reply.done():
            return
        if self.errors:
            self.reply.set_result(Refusal(self.kind, '; '.join(self.errors)).as_json())
        else:
            self.reply.set_result({'type': 'ack', 'request': self.kind, 'message': self.text})


class ConsoleNode(Node):
    """The console's view of every robot's NC, and its goals, links and stop-all.

    :param followups: ``LiveGraph.link_followups``: what else to set with a relay.
    :param sim_time: follow /clock (None: when the graph publishes it), so the frames'
        ages (the uplink's measured delay) and the goals' stamps are on the loop's clock.
    """

    def __init__(self, robots: list[str], hub: Hub, requests: Requests, *,
                 followups: Followups | None = None, sim_time: bool | None = None,
                 **kwargs: Any) -> None:
        super().__init__('console', **kwargs)
        if sim_time is None:  # the graph's clock: sim time where /clock is published
            sim_time = any(name == '/clock' for name, _ in self.get_topic_names_and_types())
        self.set_parameters([Parameter('use_sim_time', value=sim_time)])
        self.robots = list(robots)
        self.hub, self.requests = hub, requests
        self.followups = followups
        self.params = ParamClient(self)
        self.states = {rid: RobotState(rid) for rid in self.robots}
        self.read: dict[str, set[str]] = {rid: set() for rid in self.robots}  # nodes read
        self.asked: dict[tuple[str, str], float] = {}  # (robot, node) -> when last asked
        self.calibration: dict[str, str] = {}
        self.field_info: dict[str, GridModel] = {}
        self._last: dict[tuple[str, str], bytes] = {}  # the newest edges / field bytes
        self.goal_pubs: dict[str, Any] = {}
        for rid in self.robots:
            self._subscribe(rid)
        self._wake = self.create_guard_condition(self._drain)
        requests.wake = self._wake.trigger
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(STATE_PERIOD, self._tick, clock=steady)

    # --- subscriptions -----------------------------------------------------------------------

    def _subscribe(self, rid: str) -> None:
        sub = self.create_subscription
        t = partial(topic, robot=rid)
        sub(OccupancyGrid, t('perception', 'edge_map'), partial(self._on_map, rid), LATCHED_QOS)
        sub(PoseStamped, t('perception', 'ugv_pose'), partial(self._on_pose, rid), SENSOR_QOS)
        sub(MarkerArray, t('perception', 'other_robots'), partial(self._on_others, rid),
            LATCHED_QOS)
        sub(PoseStamped, t('planner', 'goal_pose'), partial(self._on_goal, rid), EVENT_QOS)
        sub(Bool, t('planner', 'goal_reachable'), partial(self._on_reachable, rid), LATCHED_QOS)
        sub(Path, t('planner', 'plan'), partial(self._on_plan, rid), LATCHED_QOS)
        sub(Image, t('planner', 'guidance_field'), partial(self._on_field, rid), LATCHED_QOS)
        sub(MapMetaData, t('planner', 'guidance_field/info'), partial(self._on_info, rid),
            LATCHED_QOS)
        # the relays publish their statistics in the robot's namespace
        sub(DiagnosticArray, DIAGNOSTICS_TOPIC, partial(self._on_diagnostics, rid), 10)
        # an operator's goal: delivered reliably, never replayed to a late joiner
        self.goal_pubs[rid] = self.create_publisher(PoseStamped, t('planner', 'goal_pose'),
                                                    EVENT_QOS)

    def _configure(self, rid: str, node: str, values: dict[str, Any]) -> None:
        """Take a node's parameters that were read; subscribe what depends on them."""
        s = self.states[rid]
        if node == 'perception':
            transport = 'raw' if values['transport'] == 'raw' else 'compressed'
            cls = Image if transport == 'raw' else CompressedImage
            self.calibration[rid] = str(values['calibration'] or '')
            # the view: only the newest frame matters
            self.create_subscription(cls, topic('perception', 'image', robot=rid,
                                                transport=transport),
                                     partial(self._on_frame, rid), NEWEST_FRAME_QOS)
        elif node == 'planner':
            s.clearance = Clearance(body_radius=float(values['body_radius']),
                                    clearance_margin=float(values['clearance_margin']),
                                    occupied_threshold=int(values['occupied_threshold']))
            s.robot_clear_margin = float(values['robot_clear_margin'] or 0.0)
        elif node == 'control':
            cls = TwistStamped if values['use_stamped_cmd_vel'] else Twist
            # the run's arrival radius is twice control's stopping distance (ispace run's)
            s.arrive_radius = 2.0 * float(values['goal_tolerance'])
            s.hold = bool(values['hold'])
            self.create_subscription(cls, topic('control', 'cmd_vel', robot=rid),
                                     partial(self._on_command, rid), 10)
        else:
            link = s.links[node]
            link.delay, link.jitter, link.loss = (float(values[k])
                                                  for k in ('delay', 'jitter', 'loss'))
        self.read[rid].add(node)

    def _read_params(self) -> None:
        """Ask every node not read yet for its parameters (again every 2 s until it answers)."""
        now = time.monotonic()
        for rid in self.robots:
            for node, names in _READS.items():
                key = (rid, node)
                if node in self.read[rid] or now - self.asked.get(key, -1e9) < 2.0:
                    continue
                fqn = place(node, robot=rid).fqn
                if not self.params.ready(fqn):
                    continue
                self.asked[key] = now

                def got(values: dict[str, Any] | None, error: str | None, rid: str = rid,
                        node: str = node) -> None:
                    if values is not None and node not in self.read[rid]:
                        self._configure(rid, node, values)
                self.params.get(fqn, names, got)

    def _on_map(self, rid: str, msg: OccupancyGrid) -> None:
        try:
            grid = occupancy_grid_to_array(msg)
        except ValueError:
            return
        o = msg.info.origin.position
        model = GridModel(int(msg.info.width), int(msg.info.height),
                          float(msg.info.resolution), (float(o.x), float(o.y)))
        s = self.states[rid]
        if s.on_map(grid, model):
            self.hub.put(('map', rid), {'type': 'map', 'robot': rid, 'width': model.width,
                                        'height': model.height,
                                        'resolution': model.resolution,
                                        'origin': list(model.origin)})
        data = bytes(msg.data)
        if self._last.get(('edges', rid)) != data:
            self._last[('edges', rid)] = data
            self.hub.put(('edges', rid), s.edges, convert=edges_png)

    def _on_pose(self, rid: str, msg: PoseStamped) -> None:
        x, y, yaw = pose_to_xyyaw(msg.pose)
        self.states[rid].on_pose(x, y, yaw, stamp_to_sec(msg.header.stamp), time.monotonic())

    def _on_others(self, rid: str, msg: MarkerArray) -> None:
        try:
            self.states[rid].others = [(x, y, r) for _, x, y, _, r in markers_to_robots(msg)]
        except ValueError:
            pass

    def _on_goal(self, rid: str, msg: PoseStamped) -> None:
        x, y = msg.pose.position.x, msg.pose.position.y
        s = self.states[rid]
        if s.goal is not None and abs(s.goal[0] - x) < 1e-6 and abs(s.goal[1] - y) < 1e-6 \
                and time.monotonic() - s.goal_time < 1.0:
            return  # this console's own goal, taken when it was sent
        s.on_goal(x, y, time.monotonic())

    def _on_reachable(self, rid: str, msg: Bool) -> None:
        self.states[rid].reachable = bool(msg.data)

    def _on_plan(self, rid: str, msg: Path) -> None:
        self.states[rid].on_plan(path_to_points(msg))

    def _on_info(self, rid: str, msg: MapMetaData) -> None:
        o = msg.origin.position
        self.field_info[rid] = GridModel(int(msg.width), int(msg.height),
                                         float(msg.resolution), (float(o.x), float(o.y)))

    def _on_field(self, rid: str, msg: Image) -> None:
        model = self.field_info.get(rid) or self.states[rid].model
        if model is None or (msg.height, msg.width) != (model.height, model.width):
            return
        try:
            vx, vy = image_to_field(msg)
        except ValueError:
            return
        self.states[rid].on_field(vx, vy, model, time.monotonic())
        data = bytes(msg.data)
        if self._last.get(('field', rid)) != data:
            self._last[('field', rid)] = data
            def arrows(raw: tuple[Any, Any, GridModel]) -> dict[str, Any]:
                return {'type': 'field', 'robot': rid, 'arrows': field_arrows(*raw)}
            self.hub.put(('field', rid), (vx.copy(), vy.copy(), model), convert=arrows)

    def _on_command(self, rid: str, msg: Any) -> None:
        self.states[rid].command_time = time.monotonic()

    def _on_diagnostics(self, rid: str, msg: DiagnosticArray) -> None:
        for status in msg.status:
            for link in LINKS:
                if status.name == place(link, robot=rid).fqn:
                    self.states[rid].on_diagnostics(
                        link, {kv.key: kv.value for kv in status.values})

    def _on_frame(self, rid: str, msg: CompressedImage | Image) -> None:
        if isinstance(msg, CompressedImage):
            fmt = msg.format.lower()
            raw: Any = bytes(msg.data)
            to_bgr = None if 'jpeg' in fmt or 'jpg' in fmt else decode_bgr
        elif msg.encoding == 'bgr8':
            raw = msg  # read in the server's thread, when a page asks for the frame
            to_bgr = partial(image_to_array, encoding='bgr8')
        else:
            return
        out = frame_converter(raw, to_bgr, self.calibration.get(rid, ''), self.states[rid].model)
        if out is not None:
            self.hub.put(('frame', rid), out[0], convert=out[1])

    # --- requests and state ------------------------------------------------------------------

    def _tick(self) -> None:
        self.params.poll()
        self._read_params()
        self._drain()
        now = time.monotonic()
        self.hub.put('state', {
            'type': 'state', 'stopped': self.stopped,
            'robots': {rid: s.as_json(now) for rid, s in self.states.items()}})

    @property
    def stopped(self) -> bool:
        """Whether the stop-all holds any robot."""
        return any(s.hold for s in self.states.values())

    def _drain(self) -> None:
        for request, reply in self.requests.drain():
            try:
                self._handle(request, reply)
            except Exception as exc:  # a bug must not stop the console: the page is told
                self.get_logger().error(f'request {request!r} failed: {exc!r}')
                if not reply.done():
                    reply.set_result(Refusal('message', f'internal error: {exc}').as_json())

    def _handle(self, request: Request, reply: Future[dict[str, Any]]) -> None:
        if isinstance(request, GoalRequest):
            reply.set_result(self._goal(request))
        elif isinstance(request, LinkRequest):
            self._link(request, reply)
        elif isinstance(request, StopRequest):
            self._stop(request.hold, reply)

    def _goal(self, req: GoalRequest) -> dict[str, Any]:
        s = self.states[req.robot]
        if req.view:
            if s.model is None:
                return Refusal('goal', f'goal refused: no map of {req.robot} yet').as_json()
            x, y = s.model.view_to_map(req.a, req.b)
        else:
            x, y = req.a, req.b
        check = s.check(x, y)
        if not check.ok:
            return Refusal('goal', check.message).as_json()
        msg = PoseStamped()
        msg.header.frame_id = MAP_FRAME
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.w = 1.0
        s.on_goal(float(x), float(y), time.monotonic())
        self.goal_pubs[req.robot].publish(msg)
        return {'type': 'ack', 'request': 'goal', 'message': f'{req.robot}: {check.message}',
                'robot': req.robot, 'x': round(float(x), 4), 'y': round(float(y), 4)}

    def _link(self, req: LinkRequest, reply: Future[dict[str, Any]]) -> None:
        text = ', '.join(f'{k} {v:g}' for k, v in req.values.items())
        job = _Job(reply, 'link', f'{"/".join(req.links)} of {", ".join(req.robots)}: {text}')
        for rid in req.robots:
            for link in req.links:
                self._set_link(rid, link, req.values, job)
        job.close()

    def _set_link(self, rid: str, link: str, values: dict[str, float], job: _Job) -> None:
        done = job.call()

        def relay_done(error: str | None) -> None:
            if error is None:
                state = self.states[rid].links[link]
                for k, v in values.items():
                    setattr(state, k, v)
                follow = self.followups(rid, link, dict(values)) if self.followups else {}
                for fqn, params in follow.items():
                    self.params.set(fqn, params, job.call())
            done(error)
        self.params.set(place(link, robot=rid).fqn, values, relay_done)

    def _stop(self, hold: bool, reply: Future[dict[str, Any]]) -> None:
        text = ('every robot stopped: zero commands until released' if hold
                else 'released: the robots track their goals again')
        job = _Job(reply, 'stop', text)
        for rid in self.robots:
            done = job.call()

            def control_done(error: str | None, rid: str = rid,
                             done: Callable[[str | None], None] = done) -> None:
                if error is None:
                    self.states[rid].hold = hold
                done(error)
            self.params.set(place('control', robot=rid).fqn, {'hold': hold}, control_done)
        job.close()
