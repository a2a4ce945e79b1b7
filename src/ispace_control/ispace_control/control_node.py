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
from ispace_common.geometry import quaternion_to_yaw
from ispace_common.input_guard import InputGuard
from ispace_common.node_main import run_node
from ispace_common.params import NodeParams, Param, ParameterError, declare_params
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
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Float64, Header

from ispace_control.controller import COMPENSATIONS, Controller, ControllerConfig
from ispace_control.gsm import GainTable, load_gain_table
from ispace_control.qcfpt import GuidanceField, TrackerConfig, outgoing_command

# Period of the pose watchdog [s of ROS time].
WATCHDOG_PERIOD = 0.1

PARAMS = (
    Param('dmax', 0.3, 'maximum look-ahead distance d_max [m] (eq. 11a)', low=0.02, high=5.0),
    Param('beta', 0.5, 'look-ahead shrink rate with abs(A) [m] (eq. 11a)', low=0.0, high=100.0),
    Param('alpha', 0.3, 'tracker speed gain alpha [m/s] (eq. 11b)', low=0.01, high=2.0),
    Param(
        'min_lookahead', 0.0,
        'floor of the look-ahead d0 [m] (a few pose errors: a one-cell reference can lock '
        "the tracker into a turn in place); 0: one cell, the paper's", low=0.0, high=1.0,
    ),
    Param('max_linear_speed', 0.45, 'limit on |v| [m/s]', low=0.01, high=5.0),
    Param('max_angular_speed', 3.0, 'limit on |omega| [rad/s]', low=0.05, high=20.0),
    Param('wheel_radius', 0.03, 'wheel radius r [m] (eq. 1)', low=0.001, high=1.0),
    Param('track_width', 0.2, 'track width W [m] (eq. 1)', low=0.01, high=5.0),
    Param(
        'max_wheel_speed', 15.0, 'wheel speed limit [rad/s] through eq. (1); 0 disables it',
        low=0.0, high=1000.0,
    ),
    Param(
        'max_wheel_accel', 0.0,
        "the robot's wheel acceleration limit [rad/s^2], which the predictor models; 0: a "
        'command acts at once', low=0.0, high=1e5,
    ),
    Param(
        'cmd_timeout', 0.0,
        "the robot's watchdog [s]: it brakes this long after its last command when no other "
        'comes (lost frames or commands); the predictor models it; 0: none', low=0.0,
        high=3600.0,
    ),
    Param('goal_tolerance', 0.05, 'stop within this distance of the goal [m]', low=0.0, high=2.0),
    Param(
        'pose_timeout', 1.5,
        'a pose older than this [s] (now - capture stamp) gives a stop, and so does a newest '
        'pose this old when no other comes (the watchdog sends zero commands)',
        low=0.01, high=60.0,
    ),
    Param(
        'field_timeout', 1.5,
        'a guidance field whose source edge map was captured longer ago than this [s] '
        '(guidance_field/info map_load_time) gives a stop; 0: track the last field however '
        'old. A zero map_load_time is never stale',
        low=0.0, high=3600.0,
    ),
    Param(
        'compensation', 'predictor', 'delay compensation (predictor measures best: README)',
        choices=COMPENSATIONS,
    ),
    Param(
        'downlink_delay', 0.0, 'expected delay from sending a command to its effect [s]',
        low=0.0, high=10.0,
    ),
    Param(
        'use_stamped_cmd_vel', False,
        'publish TwistStamped (stamp = pose capture stamp) instead of Twist', read_only=True,
    ),
    Param('gsm_table', '', 'GSM gain table YAML (empty: the packaged table)', read_only=True),
    Param(
        'command_copies', 1,
        'send each TwistStamped this many times (a lossy downlink then loses a command only '
        'when it loses every copy; the robot keeps one per stamp)', low=1, high=10,
    ),
    Param(
        'command_latency', 0.0,
        'the robot applies each command at its pose capture stamp + this [s] (a playout '
        'buffer; needs use_stamped_cmd_vel); 0: on arrival, downlink_delay after sending',
        low=0.0, high=10.0, read_only=True,
    ),
)


class ControlNode(Node):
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

    # -- parameters -------------------------------------------------------------------
    def _load_tables(self, v: Mapping[str, Any]) -> dict[str, GainTable]:
        tables: dict[str, GainTable] = {}
        for mode in ('gsm', 'gsm+predictor'):
            try:
                tables[mode] = load_gain_table(v['gsm_table'], mode)
            except (OSError, ValueError, yaml.YAMLError) as exc:
                if v['compensation'] == mode:
                    raise ParameterError(f"parameter 'gsm_table': {exc}") from exc
                self.get_logger().warning(f'no {mode} gain table: {exc}')
        return tables

    def _check_combination(self, merged: Mapping[str, Any]) -> str | None:
        mode = merged['compensation']
        if mode in ('gsm', 'gsm+predictor') and mode not in self._gain_tables:
            return f"parameter 'compensation': {mode!r} needs a gain table, none was loaded"
        return None

    def _make_controller(self, v: Mapping[str, Any]) -> Controller:
        tracker = TrackerConfig(
            dmax=v['dmax'], beta=v['beta'], alpha=v['alpha'], min_lookahead=v['min_lookahead'],
            max_linear_speed=v['max_linear_speed'], max_angular_speed=v['max_angular_speed'],
            wheel_radius=v['wheel_radius'], track_width=v['track_width'],
            max_wheel_speed=v['max_wheel_speed'], goal_tolerance=v['goal_tolerance'],
        )
        if v['command_latency'] > 0.0 and not v['use_stamped_cmd_vel']:
            raise ParameterError(
                "parameter 'command_latency': needs use_stamped_cmd_vel, the robot schedules "
                'commands by their stamps'
            )
        cfg = ControllerConfig(tracker=tracker, compensation=v['compensation'],
                               downlink_delay=v['downlink_delay'],
                               command_latency=v['command_latency'],
                               max_wheel_accel=v['max_wheel_accel'],
                               cmd_timeout=v['cmd_timeout'])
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
        if self._newest_pose is None:
            return
        now = self.get_clock().now().nanoseconds * 1e-9
        received, capture = self._newest_pose
        timeout = float(self._values['pose_timeout'])
        if now - capture <= timeout:
            return
        self._reject('pose_lost', f'no ugv_pose for {now - capture:.2f} s (> {timeout} s)')
        # Stamped as a pose arriving now would be (now - the uplink's last age): due at the
        # robot as the commands were, and older than the first pose after the link returns.
        stamp = now - max(0.0, received - capture)
        self.controller.hold(now, stamp)
        zero = PoseStamped(header=Header(stamp=sec_to_stamp(stamp), frame_id='map'))
        self._publish(zero, 0.0, 0.0)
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
        elif self.field_shape is None or self.info is None:
            self._reject('no_field', 'no guidance_field and info yet')
        elif self.field is None:
            self._reject(
                'grid_mismatch',
                f'guidance_field is {self.field_shape[1]} x {self.field_shape[0]}, its info '
                f'says {self.info.width} x {self.info.height}',
            )
        elif 0.0 < field_timeout < self._field_age(now):
            self._reject('stale_field', f'guidance_field is {self._field_age(now):.2f} s old '
                         f'(> {field_timeout} s): no planner?')
        else:
            step = self.controller.step((x, y, yaw), capture, now=now, guidance=self.field,
                                        goal=self.goal)
            self._publish(msg, step.v, step.omega)
            out = step.tracker
            ref = PointStamped()
            ref.header.stamp = msg.header.stamp
            ref.header.frame_id = msg.header.frame_id or 'map'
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
            out.header.frame_id = 'base_link'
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
