"""The ``control`` node: the QCFPT tracker on the guidance field, one command per pose.

Glue only: messages <-> arrays, parameters, warnings. The loop body is
``ispace_control.controller.Controller`` (tracker in ``qcfpt``, predictor in ``predictor``,
gain table in ``gsm``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np
import yaml
from geometry_msgs.msg import PointStamped, PoseStamped, Twist, TwistStamped
from ispace_common.conversions import image_to_field, sec_to_stamp, stamp_to_sec
from ispace_common.frames import MAP_FRAME, base_link, robot_of
from ispace_common.geometry import quaternion_to_yaw
from ispace_common.input_guard import InputGuard
from ispace_common.lifecycle import ManagedNode
from ispace_common.node_main import run_node
from ispace_common.params import NodeParams, ParameterError, declare_params
from ispace_common.qos import COMMAND_QOS, EVENT_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_common.validation import (
    InvalidInputError,
    check_finite_array,
    check_frame,
    check_grid_info,
    check_point,
    check_stamp,
    unit_quaternion,
)
from nav_msgs.msg import MapMetaData
from sensor_msgs.msg import Image
from std_msgs.msg import Float64, Header

from ispace_control.control_params import PARAMS
from ispace_control.controller import Controller, ControllerConfig
from ispace_control.gsm import GainTable, load_gain_table
from ispace_control.neighbours_input import NeighboursInput
from ispace_control.plan_input import PlanInput
from ispace_control.qcfpt import GuidanceField, TrackerConfig, outgoing_command
from ispace_control.safety_filter import SafetyConfig

# Period of the pose watchdog [s of ROS time].
WATCHDOG_PERIOD = 0.1



class ControlNode(ManagedNode):
    """The tracker node: one ``nc/cmd_vel`` per ``ugv_pose``, on the latest guidance field.

    Subscribes ``ugv_pose``, ``guidance_field``, ``guidance_field/info`` and ``goal_pose``;
    publishes ``nc/cmd_vel``, ``~/reference`` and ``~/lookahead``.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('control', **kwargs)
        self._values = declare_params(self, PARAMS, on_change=self._on_params,
                                      extra_check=self._check_combination)
        self._gain_tables = self._load_tables(self._values)
        self.controller = self._make_controller(self._values)

        self.field: GuidanceField | None = None
        self.field_shape: tuple[int, int] | None = None
        self.info: MapMetaData | None = None
        self.goal: tuple[float, float] | None = None
        self.field_stamp = 0.0  # [s] capture time of the newest edge map the planner took
        self._newest_pose: tuple[float, float] | None = None  # (received, capture) [s]
        self.watchdog_stops = 0  # zero commands the pose watchdog sent
        self.guard = InputGuard(self)  # refused input, counted on diagnostics
        self.commands_sent = 0
        self.holds = 0  # zero commands sent for poses while ``hold`` is set

        self._stamped = bool(self._values['use_stamped_cmd_vel'])
        # Commands: reliable, short queue (COMMAND_QOS): each one matters to the watchdog.
        self.cmd_pub = self.create_publisher(
            TwistStamped if self._stamped else Twist, 'nc/cmd_vel', COMMAND_QOS
        )
        # Display: ROS default QoS (reliable, depth 10) matches viewers' default subscriptions.
        self.ref_pub = self.create_publisher(PointStamped, '~/reference', 10)
        self.lookahead_pub = self.create_publisher(Float64, '~/lookahead', 10)
        # Poses: newest-only sensor data; field and info: latched, a late joiner gets them.
        self.create_subscription(PoseStamped, 'ugv_pose', self._on_pose, SENSOR_QOS)
        self.create_subscription(Image, 'guidance_field', self._on_field, LATCHED_QOS)
        self.create_subscription(MapMetaData, 'guidance_field/info', self._on_info, LATCHED_QOS)
        # Goals: reliable, volatile events.
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, EVENT_QOS)
        # Commands are sent per pose: with no pose the watchdog sends the stops.
        self.create_timer(WATCHDOG_PERIOD, self._on_watchdog)
        # path tracking (the baseline NC): the planner's plan instead of the field (the plan
        # is subscribed in either mode, as the graph table says)
        plan = PlanInput(self)
        self.plan = plan if self._values['mode'] == 'path_tracking' else None
        # the other robots, for the safety filter (subscribed in every scheme, as the graph
        # table says; used with traffic filter)
        neighbours = NeighboursInput(self)
        self.neighbours = neighbours if self._values['traffic'] == 'filter' else None
        self.start_lifecycle(self._values['autostart'])

    def deactivated(self) -> None:
        """One zero command as it stops (the robot stands), then nothing until active."""
        now = self.get_clock().now().nanoseconds * 1e-9
        self._stop(now, now)

    def _stop(self, now: float, stamp: float) -> None:
        """A zero command stamped ``stamp`` [s], the predictor told the robot stands."""
        self.controller.hold(now, stamp)
        self._publish(PoseStamped(header=Header(stamp=sec_to_stamp(stamp), frame_id=MAP_FRAME)),
                      0.0, 0.0)

    # -- parameters -------------------------------------------------------------------
    def _load_tables(self, v: Mapping[str, Any]) -> dict[str, GainTable]:
        try:
            return {'gsm': load_gain_table(v['gsm_table'], 'gsm')}
        except (OSError, ValueError, yaml.YAMLError) as exc:
            if v['compensation'] == 'gsm':
                raise ParameterError(f"parameter 'gsm_table': {exc}") from exc
            self.get_logger().warning(f'no gsm gain table: {exc}')
            return {}

    def _check_combination(self, merged: Mapping[str, Any]) -> str | None:
        mode = merged['compensation']
        if mode == 'gsm' and mode not in self._gain_tables:
            return f"parameter 'compensation': {mode!r} needs a gain table, none was loaded"
        return None

    def _make_controller(self, v: Mapping[str, Any]) -> Controller:
        tracker = TrackerConfig(
            dmax=v['dmax'], beta=v['beta'], alpha=v['alpha'], min_lookahead=v['min_lookahead'],
            max_linear_speed=v['max_linear_speed'], max_angular_speed=v['max_angular_speed'],
            wheel_radius=v['wheel_radius'], track_width=v['track_width'],
            max_wheel_speed=v['max_wheel_speed'], goal_tolerance=v['goal_tolerance'],
            lookahead_rule=v['lookahead_rule'],
            fixed_lookahead_steps=v['fixed_lookahead_steps'],
        )
        if v['command_latency'] > 0.0 and not v['use_stamped_cmd_vel']:
            raise ParameterError(
                "parameter 'command_latency': needs use_stamped_cmd_vel, the robot schedules "
                'commands by their stamps'
            )
        safety = None
        if v['traffic'] == 'filter':
            safety = SafetyConfig(
                body_radius=v['body_radius'], margin=v['safety_margin'],
                gamma=v['safety_gamma'], offset=v['safety_offset'],
                sensing_range=v['safety_range'], keep_right=v['keep_right'],
                keep_right_range=v['keep_right_range'])
        cfg = ControllerConfig(tracker=tracker, compensation=v['compensation'],
                               downlink_delay=v['downlink_delay'],
                               command_latency=v['command_latency'],
                               max_wheel_accel=v['max_wheel_accel'],
                               cmd_timeout=v['cmd_timeout'], safety=safety)
        return Controller(cfg, self._gain_tables.get(v['compensation']))

    def _on_params(self, values: NodeParams, changed: frozenset[str]) -> None:
        old = self.controller
        self.controller = self._make_controller(values)
        self.controller.history = old.history  # keep the commands already sent
        self.controller.prev_abs_a = old.prev_abs_a

    # -- inputs -----------------------------------------------------------------------
    @property
    def rejected(self) -> dict[str, int]:
        """Refused inputs and zero commands so far, per reason (every topic)."""
        return dict(self.guard.by_reason())

    def _reject(self, reason: str, text: str) -> None:
        """A pose that gives a zero command, counted and logged (throttled) by the guard."""
        self.guard.reject('ugv_pose', reason, f'{text}: sending a zero command')

    def _on_field(self, msg: Image) -> None:
        """A new field; a malformed or non-finite one is refused and the last one kept."""
        try:
            check_frame('guidance_field', msg.header.frame_id)
            vx, vy = image_to_field(msg)
            check_finite_array('guidance_field', vx)
            check_finite_array('guidance_field', vy)
        except InvalidInputError as exc:
            self.guard.refuse('guidance_field', exc)
            return
        self.field_shape = vx.shape
        self._vx, self._vy = np.array(vx, dtype=np.float32), np.array(vy, dtype=np.float32)
        self._rebuild_field()

    def _on_info(self, msg: MapMetaData) -> None:
        """The field's grid; bad metadata is refused and the last one kept."""
        try:
            check_grid_info(width=msg.width, height=msg.height, resolution=msg.resolution,
                            origin_x=msg.origin.position.x, origin_y=msg.origin.position.y)
            check_stamp('guidance_field/info map_load_time', msg.map_load_time.sec,
                        msg.map_load_time.nanosec)
        except InvalidInputError as exc:
            self.guard.refuse('guidance_field/info', exc)
            return
        # The planner sends info again for every edge map it takes: a fresh stamp alone
        # keeps the field (and the tracker's state) as it is.
        self.field_stamp = stamp_to_sec(msg.map_load_time)
        old, self.info = self.info, msg
        if old is not None and self.field is not None and (
                old.width, old.height, old.resolution, old.origin) == (
                msg.width, msg.height, msg.resolution, msg.origin):
            return
        self._rebuild_field()

    def _field_age(self, now: float) -> float:
        """How long ago [s] the field's newest source edge map was captured (0: unknown)."""
        return now - self.field_stamp if self.field_stamp > 0.0 else 0.0

    def _on_watchdog(self) -> None:
        """Send a zero command while the newest pose is older than ``pose_timeout``."""
        if self._newest_pose is None or not self.active:
            return
        now = self.get_clock().now().nanoseconds * 1e-9
        received, capture = self._newest_pose
        timeout = float(self._values['pose_timeout'])
        if now - capture <= timeout:
            return
        self._reject('pose_lost', f'no ugv_pose for {now - capture:.2f} s (> {timeout} s)')
        # Stamped as a pose arriving now would be (now - the uplink's last age): due at the
        # robot as the commands were, and older than the first pose after the link returns.
        self._stop(now, now - max(0.0, received - capture))
        self.watchdog_stops += 1

    def _rebuild_field(self) -> None:
        if self.field_shape is None or self.info is None:
            return
        if self.field_shape != (self.info.height, self.info.width):
            self.field = None
            return
        origin = self.info.origin.position
        old = self.field
        self.field = GuidanceField(self._vx, self._vy, float(self.info.resolution),
                                   origin=(float(origin.x), float(origin.y)))
        # A re-solve on the same grid (edge flicker, the robot's own motion: most frames
        # with a noisy camera) keeps the look-ahead; a field on another grid starts afresh.
        if old is None or (old.vx.shape, old.resolution, old.origin) != (
                self.field.vx.shape, self.field.resolution, self.field.origin):
            self.controller.prev_abs_a = None

    def _on_goal(self, msg: PoseStamped) -> None:
        """The goal of the goal_tolerance stop; one off the field's map is refused."""
        x, y = msg.pose.position.x, msg.pose.position.y
        try:
            check_frame('goal_pose', msg.header.frame_id)
            check_point('goal_pose position', x, y)
        except InvalidInputError as exc:
            self.guard.refuse('goal_pose', exc)
            return
        if self.field is not None:
            row, col = self.field.to_cell(x, y)
            h, w = self.field.vx.shape
            if not (-0.5 <= row <= h - 0.5 and -0.5 <= col <= w - 0.5):
                self.guard.reject('goal_pose', 'off_map',
                                  f'goal ({x:.3f}, {y:.3f}) m is off the map')
                return
        self.goal = (x, y)
        self.controller.prev_abs_a = None

    def _on_pose(self, msg: PoseStamped) -> None:
        if not self.active:
            return  # inactive: no command (it sent its zero as it stopped)
        now = self.get_clock().now().nanoseconds * 1e-9
        capture = stamp_to_sec(msg.header.stamp)
        try:
            x, y, yaw = self._read_pose(msg)
            bad = None
        except InvalidInputError as exc:
            x = y = yaw = math.nan
            bad = exc
        timeout = float(self._values['pose_timeout'])
        field_timeout = float(self._values['field_timeout'])
        if (all(math.isfinite(c) for c in (x, y, yaw, capture)) and abs(now - capture) <= timeout
                and (self._newest_pose is None or capture > self._newest_pose[1])):
            self._newest_pose = (now, capture)  # what the watchdog goes by
        if bad is not None:
            self._reject(bad.reason, str(bad))
        elif now - capture > timeout:
            self._reject('stale_pose', f'ugv_pose is {now - capture:.2f} s old (> {timeout} s)')
        elif capture - now > timeout:
            self._reject('future_pose', f'ugv_pose stamp is {capture - now:.2f} s in the future')
        elif self._values['hold']:
            self.holds += 1  # the operator's stop: the zero command below, not a refusal
        elif self.plan is not None and (why := self.plan.refusal(now, field_timeout)):
            self._reject(*why)
        elif self.plan is None and (self.field_shape is None or self.info is None):
            self._reject('no_field', 'no guidance_field and info yet')
        elif self.plan is None and self.field is None:
            self._reject(
                'grid_mismatch',
                f'guidance_field is {self.field_shape[1]} x {self.field_shape[0]}, its info '
                f'says {self.info.width} x {self.info.height}',
            )
        elif self.plan is None and 0.0 < field_timeout < self._field_age(now):
            self._reject('stale_field', f'guidance_field is {self._field_age(now):.2f} s old '
                         f'(> {field_timeout} s): no planner?')
        else:
            guidance = self.field if self.plan is None else self.plan.path
            others = self.neighbours
            step = self.controller.step(
                (x, y, yaw), capture, now=now, guidance=guidance, goal=self.goal,
                others=others.robots if others is not None else (),
                others_stamp=others.stamp if others is not None else 0.0)
            self._publish(msg, step.v, step.omega)
            out = step.tracker
            ref = PointStamped()
            ref.header.stamp = msg.header.stamp
            ref.header.frame_id = msg.header.frame_id or MAP_FRAME
            ref.point.x, ref.point.y = float(out.ref_x), float(out.ref_y)
            self.ref_pub.publish(ref)
            self.lookahead_pub.publish(Float64(data=float(out.d0)))
            return
        # a refused stamp is not the zero's: it could run ahead of every later command's
        if bad is not None or abs(now - capture) > timeout:
            capture = now
            msg.header.stamp = sec_to_stamp(now)
        self.controller.hold(now, capture)
        self._publish(msg, 0.0, 0.0)

    def _read_pose(self, msg: PoseStamped) -> tuple[float, float, float]:
        """(x, y, yaw) of a ``ugv_pose``, its quaternion normalised.

        :raises InvalidInputError: a bad stamp or frame, a position that is not a bounded map
            point, or a quaternion that is not (near) unit.
        """
        stamp = msg.header.stamp
        check_stamp('ugv_pose', stamp.sec, stamp.nanosec)
        check_frame('ugv_pose', msg.header.frame_id)
        p, q = msg.pose.position, msg.pose.orientation
        check_point('ugv_pose position', p.x, p.y)
        qx, qy, qz, qw = unit_quaternion('ugv_pose', q.x, q.y, q.z, q.w)
        return p.x, p.y, quaternion_to_yaw(qx, qy, qz, qw)

    def _safe_command(self, v: float, omega: float) -> tuple[float, float]:
        """The last check before a command leaves (``qcfpt.outgoing_command``).

        The controller clips its commands already; this one triggering is a bug, and is
        counted and logged as a refusal on ``nc/cmd_vel``.
        """
        v, omega, refusal = outgoing_command(
            v, omega, max_linear_speed=float(self._values['max_linear_speed']),
            max_angular_speed=float(self._values['max_angular_speed']))
        if refusal is not None:
            self.guard.reject('nc/cmd_vel', *refusal)
        return v, omega

    def _publish(self, pose: PoseStamped, v: float, omega: float) -> None:
        v, omega = self._safe_command(v, omega)
        twist = Twist()
        twist.linear.x, twist.angular.z = float(v), float(omega)
        if self._stamped:
            out = TwistStamped()
            out.header.stamp = pose.header.stamp
            out.header.frame_id = base_link(robot_of(self.get_namespace()))
            out.twist = twist
            # Copies over a lossy link: the robot applies one and drops the others (same
            # stamp), so a command is lost only when every copy is.
            for _ in range(int(self._values['command_copies'])):
                self.cmd_pub.publish(out)
        else:
            self.cmd_pub.publish(twist)
        self.commands_sent += 1


def main(args: list[str] | None = None) -> None:
    """Console entry point ``ispace-control``."""
    sys.exit(run_node(lambda: ControlNode(), args))


__all__ = ['PARAMS', 'ControlNode', 'main']
