"""ROS glue of the simulator: /clock, ground truth, world markers, cmd_vel, collisions."""

from __future__ import annotations

import bisect
import sys
import time
from collections.abc import Mapping
from typing import Any

from geometry_msgs.msg import PointStamped, Twist, TwistStamped
from ispace_common.conversions import sec_to_stamp, xyyaw_to_pose
from ispace_common.frames import MAP_FRAME, base_link
from ispace_common.input_guard import InputGuard
from ispace_common.node_main import run_node
from ispace_common.params import Param, ParameterError, declare_params
from ispace_common.qos import COMMAND_QOS, EVENT_QOS, LATCHED_QOS
from ispace_common.validation import (
    OUT_OF_RANGE,
    InvalidInputError,
    check_bounded,
    check_stamp,
)
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import UInt32
from visualization_msgs.msg import MarkerArray

from ispace_sim.physics import SimConfig, Simulation
from ispace_sim.world import WorldError, load_world
from ispace_sim.world_msgs import world_to_markers

# |v| [m/s] and |omega| [rad/s] above this are garbage, not commands: refused. Below it the
# drive clips the wheel speeds to max_wheel_speed, and eq. (1) stays far from overflow.
MAX_COMMAND = 1e3
# [s] A TwistStamped stamped further ahead of sim time than this is refused: the sim is the
# clock, so it is garbage, and taken it would make every later command look stale.
MAX_STAMP_LEAD = 1.0

PARAMS = (
    Param('world', 'default',
          'Packaged world name (`ispace worlds` lists them) or YAML path',
          read_only=True),
    Param('time_step', 0.005, 'Physics step [s]', low=0.0005, high=0.05, read_only=True),
    Param('real_time_factor', 1.0,
          'Sim seconds per wall second: 1 paces to the wall clock, 0 runs as fast as possible',
          low=0.0, high=1000.0, read_only=True),
    Param('cmd_timeout', 0.5, 'Brake the wheels to zero after this long without a command '
          '[s of sim time]', low=0.01, high=3600.0, read_only=True),
    Param('ground_truth_rate', 50.0, 'Rate of ground_truth per robot [Hz of sim time]',
          low=1.0, high=1000.0, read_only=True),
    Param('use_stamped_cmd_vel', False, 'Subscribe cmd_vel as TwistStamped instead of Twist; '
          'a command stamped earlier than the last one applied is dropped', read_only=True),
    Param('command_latency', 0.0, 'With use_stamped_cmd_vel: apply each command at its stamp + '
          'this [s] of sim time (a playout buffer: a constant loop delay however the link '
          'jitters); one that comes later is applied at once. 0: apply on arrival. May change '
          'while running (for the commands that come after)', low=0.0, high=10.0),
    Param('max_command_age', 0.5, 'With use_stamped_cmd_vel: drop a command that comes this '
          'much later than its due time (stamp + command_latency; its stamp when '
          'command_latency is 0) [s of sim time]; 0: never drop. A zero stamp is never late',
          low=0.0, high=3600.0),
    Param('clock_period', 0.0, 'Sim time between /clock messages [s]; 0: every physics step. '
          'Coarser is cheaper for the nodes that follow the clock', low=0.0, high=1.0,
          read_only=True),
    Param('lockstep', False, 'No pacing timer: the process that owns the node steps it with '
          'advance() (ispace run, for results that do not depend on the machine speed)',
          read_only=True),
)


def _playout_refusal(p: Mapping[str, Any]) -> str | None:
    """Why these values cannot be (a playout buffer needs stamped commands), or None."""
    if p['command_latency'] > 0 and not p['use_stamped_cmd_vel']:
        return ("parameter 'command_latency': needs use_stamped_cmd_vel, commands are "
                'scheduled by their stamps')
    return None


class SimNode(Node):
    """Steps the pymunk world and publishes sim time; see README.md for topics."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sim', **kwargs)
        if self.get_parameter('use_sim_time').value:
            raise ParameterError("parameter 'use_sim_time': the sim makes /clock; leave it off")
        p = declare_params(self, PARAMS, on_change=self._on_params,
                           extra_check=_playout_refusal)
        if (why := _playout_refusal(p)) is not None:
            raise ParameterError(why)
        try:
            self.world = load_world(p['world'])
        except WorldError as exc:
            raise ParameterError(f"parameter 'world': {exc}") from exc
        self.sim = Simulation(self.world, SimConfig(time_step=p['time_step'],
                                                    cmd_timeout=p['cmd_timeout']))
        self.real_time_factor: float = p['real_time_factor']
        self._gt_every = max(1, round(1.0 / (p['ground_truth_rate'] * p['time_step'])))
        self.clock_every = max(1, round(p['clock_period'] / p['time_step']))
        self._reported_events = 0
        self._reported_shoves = 0
        self._counts = dict.fromkeys(self.sim.robots, 0)
        self._robot_counts = dict.fromkeys(self.sim.robots, 0)  # of those, with a robot
        self._last_stamp: dict[str, int] = {}  # [ns] newest TwistStamped applied, per robot
        self.stale_commands = 0  # TwistStamped commands dropped for arriving out of order
        self.late_commands = 0  # buffered commands that came after their due time
        self.expired_commands = 0  # TwistStamped commands dropped as max_command_age late
        self._on_params(p, frozenset())
        # Playout buffer per robot: (due [ns], v, omega), in due order.
        self._pending: dict[str, list[tuple[int, float, float]]] = {
            rid: [] for rid in self.sim.robots}

        # /clock: default QoS, as every ROS 2 simulator publishes it.
        self._clock_pub = self.create_publisher(ClockMsg, '/clock', 10)
        self._markers_pub = self.create_publisher(MarkerArray, 'world_markers', LATCHED_QOS)
        self.guard = InputGuard(self)  # refused commands, counted on diagnostics
        self._gt_pubs = {}
        self._collision_pubs = {}
        self._count_pubs = {}
        self._robot_count_pubs = {}
        cmd_type = TwistStamped if p['use_stamped_cmd_vel'] else Twist
        for rid in self.sim.robots:
            # Ground truth: reliable, so the evaluation sees every sample it is sent.
            self._gt_pubs[rid] = self.create_publisher(Odometry, f'{rid}/ground_truth', 10)
            self._collision_pubs[rid] = self.create_publisher(
                PointStamped, f'{rid}/collision', EVENT_QOS)
            self._count_pubs[rid] = self.create_publisher(
                UInt32, f'{rid}/collision_count', LATCHED_QOS)
            self._robot_count_pubs[rid] = self.create_publisher(
                UInt32, f'{rid}/robot_collision_count', LATCHED_QOS)
            self.create_subscription(
                cmd_type, f'{rid}/cmd_vel', lambda msg, rid=rid: self._on_cmd(rid, msg),
                COMMAND_QOS)
        self._markers_pub.publish(world_to_markers(self.world, sec_to_stamp(0.0)))
        for rid in self.sim.robots:
            self._count_pubs[rid].publish(UInt32(data=0))
            self._robot_count_pubs[rid].publish(UInt32(data=0))
        self._publish_state()

        self._wall0 = time.monotonic()
        self._sim0 = self.sim.time
        self._timer = None
        if not p['lockstep']:
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            period = 0.0 if self.real_time_factor == 0 else p['time_step'] / self.real_time_factor
            # The pacing timer runs on the steady clock: the sim is the source of ROS time.
            self._timer = self.create_timer(period, self._on_timer, clock=steady)

    def _on_params(self, p: Mapping[str, Any], changed: frozenset[str]) -> None:
        """The playout buffer's latency and age limit [ns], from the current values."""
        self._max_age_ns = round(p['max_command_age'] * 1e9)
        self._latency_ns = round(p['command_latency'] * 1e9)

    def _command_ok(self, rid: str, msg: Twist | TwistStamped) -> bool:
        """Whether a command may reach the physics (else it is counted and logged)."""
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        try:
            check_bounded('cmd_vel (linear.x, angular.z)', twist.linear.x, twist.angular.z,
                          bound=MAX_COMMAND)
            if isinstance(msg, TwistStamped):
                stamp = msg.header.stamp
                check_stamp('cmd_vel', stamp.sec, stamp.nanosec)
                lead = stamp.sec + stamp.nanosec * 1e-9 - self.sim.time
                if lead > MAX_STAMP_LEAD:
                    raise InvalidInputError(OUT_OF_RANGE, f'cmd_vel stamp is {lead:.3f} s '
                                                          'ahead of sim time')
        except InvalidInputError as exc:
            self.guard.refuse(f'{rid}/cmd_vel', exc)
            return False
        return True

    def _on_cmd(self, rid: str, msg: Twist | TwistStamped) -> None:
        if not self._command_ok(rid, msg):
            return
        if isinstance(msg, TwistStamped) and self._latency_ns > 0:
            self._buffer(rid, msg)
            return
        if isinstance(msg, TwistStamped):
            # A network may reorder: a command older than the newest received is stale.
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if stamp < self._last_stamp.get(rid, -1):
                self.stale_commands += 1
                return
            if stamp == self._last_stamp.get(rid, -1):
                return  # a copy of the command already taken (a redundant sender)
            self._last_stamp[rid] = stamp
            twist = msg.twist
            if self._expired(rid, stamp):
                return
        else:
            twist = msg
        self._apply(rid, twist.linear.x, twist.angular.z)

    def _expired(self, rid: str, stamp: int) -> bool:
        """Whether a command [ns stamp] comes max_command_age past its due time (dropped)."""
        late_ns = round(self.sim.time * 1e9) - (stamp + self._latency_ns)
        if stamp > 0 and 0 < self._max_age_ns < late_ns:
            # Acting on it now would replay the past (diff_drive_controller's
            # cmd_vel_timeout): the watchdog brakes if nothing fresh follows.
            self.expired_commands += 1
            self.get_logger().warning(
                f'{rid}: command {late_ns * 1e-9:.3f} s past its due time dropped '
                f'({self.expired_commands} so far)', throttle_duration_sec=1.0)
            return True
        return False

    def _buffer(self, rid: str, msg: TwistStamped) -> None:
        """The playout buffer: a command waits for stamp + command_latency, in stamp order.

        A network may reorder: a command that comes after a newer one but before its own
        due time takes its place in the queue; one older than the command acting now is
        stale, and a copy of one already taken is ignored.
        """
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        queue = self._pending[rid]
        last = self._last_stamp.get(rid, -1)  # the newest applied
        if stamp == last or any(stamp == q[0] - self._latency_ns for q in queue):
            return  # a copy of a command already taken (a redundant sender)
        if stamp < last:
            self.stale_commands += 1
            return
        if self._expired(rid, stamp):
            return
        due = stamp + self._latency_ns
        v, omega = msg.twist.linear.x, msg.twist.angular.z
        if due > round(self.sim.time * 1e9):
            bisect.insort(queue, (due, v, omega))
            return
        self.late_commands += 1  # older than everything queued: nothing newer is skipped
        self._last_stamp[rid] = stamp
        self._apply(rid, v, omega)

    def _apply(self, rid: str, v: float, omega: float) -> None:
        try:
            self.sim.set_command(rid, v=v, omega=omega)
        except ValueError as exc:
            self.get_logger().warning(f'{exc}: command ignored', throttle_duration_sec=5.0)

    def _apply_due(self) -> None:
        """Apply the buffered commands whose time has come (the queues are in due order)."""
        now = round(self.sim.time * 1e9)
        for rid, queue in self._pending.items():
            while queue and queue[0][0] <= now:
                due, v, omega = queue.pop(0)
                self._last_stamp[rid] = due - self._latency_ns
                self._apply(rid, v, omega)

    def _on_timer(self) -> None:
        if self.real_time_factor == 0:
            self.advance(1)
            return
        target = self._sim0 + (time.monotonic() - self._wall0) * self.real_time_factor
        behind = int((target - self.sim.time) / self.sim.config.time_step)
        # Catch up in one go, but never more than 0.1 s of sim time per call: a stalled
        # process resumes at the wall clock instead of racing to make up the gap.
        if behind > 0:
            self.advance(min(behind, max(1, round(0.1 / self.sim.config.time_step))))

    def advance(self, steps: int) -> None:
        """Step the physics ``steps`` times, publishing /clock and state as it goes."""
        for _ in range(steps):
            if self._latency_ns:
                self._apply_due()
            self.sim.step()
            if self.sim.steps % self.clock_every == 0:
                self._clock_pub.publish(ClockMsg(clock=sec_to_stamp(self.sim.time)))
            if self.sim.steps % self._gt_every == 0:
                self._publish_state()
        self._publish_collisions()
        if len(self.sim.shoves) > self._reported_shoves:
            for ev in self.sim.shoves[self._reported_shoves:]:
                self.get_logger().info(
                    f'{ev.robot_id} shoved {ev.moved:+.3f} m to its left (asked {ev.asked:+.3f})'
                    f' at t = {ev.time:.2f} s: ({ev.start[0]:.3f}, {ev.start[1]:.3f}) -> '
                    f'({ev.end[0]:.3f}, {ev.end[1]:.3f}) m')
            self._reported_shoves = len(self.sim.shoves)

    def _publish_state(self) -> None:
        stamp = sec_to_stamp(self.sim.time)
        for rid in self.sim.robots:
            x, y, theta = self.sim.pose(rid)
            v, v_lat, omega = self.sim.twist(rid)
            odom = Odometry()
            odom.header.stamp = stamp
            odom.header.frame_id = MAP_FRAME
            odom.child_frame_id = base_link(rid)
            odom.pose.pose = xyyaw_to_pose(x, y, theta)
            odom.twist.twist.linear.x = v
            odom.twist.twist.linear.y = v_lat
            odom.twist.twist.angular.z = omega
            self._gt_pubs[rid].publish(odom)

    def _publish_collisions(self) -> None:
        events = self.sim.events[self._reported_events:]
        if not events:
            return
        self._reported_events = len(self.sim.events)
        for ev in events:
            msg = PointStamped()
            msg.header.stamp = sec_to_stamp(ev.time)
            msg.header.frame_id = MAP_FRAME
            msg.point.x, msg.point.y = ev.point
            self._collision_pubs[ev.robot_id].publish(msg)
            self.get_logger().info(f'{ev.robot_id} hit {ev.other} at t={ev.time:.2f} s')
            self._counts[ev.robot_id] += 1
            if ev.other.startswith('robot '):
                self._robot_counts[ev.robot_id] += 1
        for rid in {ev.robot_id for ev in events}:
            self._count_pubs[rid].publish(UInt32(data=self._counts[rid]))
            self._robot_count_pubs[rid].publish(UInt32(data=self._robot_counts[rid]))


def main(args: list[str] | None = None) -> None:
    """Console entry point ``ispace-sim``."""
    sys.exit(run_node(SimNode, args))
