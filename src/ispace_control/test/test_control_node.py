"""The control node in-process with real rclpy: one command per pose, zero on bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, PoseStamped, Twist, TwistStamped
from ispace_common.conversions import field_to_image, make_map_info, make_pose_stamped
from ispace_common.params import ParameterError
from ispace_common.qos import COMMAND_QOS, EVENT_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import spin_until
from ispace_control.control_node import ControlNode
from nav_msgs.msg import MapMetaData
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import Float64, Header

H, W, RES = 48, 64, 0.0125


class Rig:
    """A control node plus a helper node publishing its inputs and hearing its outputs."""

    def __init__(self, ros, **params) -> None:
        overrides = [
            __import__('rclpy').parameter.Parameter(k, value=v) for k, v in params.items()
        ]
        self.ctl = ros.add(ControlNode(context=ros.context, parameter_overrides=overrides))
        self.ros = ros
        self.io: Node = ros.node('control_test_io')
        stamped = params.get('use_stamped_cmd_vel', False)
        self.cmds: list = []
        self.refs: list[PointStamped] = []
        self.looks: list[Float64] = []
        self.io.create_subscription(
            TwistStamped if stamped else Twist, 'nc/cmd_vel', self.cmds.append, COMMAND_QOS
        )
        self.io.create_subscription(PointStamped, 'control/reference', self.refs.append, 10)
        self.io.create_subscription(Float64, 'control/lookahead', self.looks.append, 10)
        self.pose_pub = self.io.create_publisher(PoseStamped, 'ugv_pose', SENSOR_QOS)
        self.field_pub = self.io.create_publisher(Image, 'guidance_field', LATCHED_QOS)
        self.info_pub = self.io.create_publisher(MapMetaData, 'guidance_field/info', LATCHED_QOS)
        self.goal_pub = self.io.create_publisher(PoseStamped, 'goal_pose', EVENT_QOS)

    def send_field(self, vx: np.ndarray, vy: np.ndarray, info_hw: tuple[int, int] = (H, W)):
        self.field_pub.publish(field_to_image(vx, vy, header=Header(frame_id='map')))
        self.info_pub.publish(make_map_info(info_hw[0], info_hw[1], RES))
        ok = spin_until(
            self.ros.executor,
            lambda: self.ctl.info is not None and self.ctl.field_shape is not None,
            5.0,
        )
        assert ok, 'field and info did not arrive'

    def send_pose(self, x: float, y: float, yaw: float, age: float = 0.0):
        stamp = self.io.get_clock().now().nanoseconds * 1e-9 - age
        header = Header(frame_id='map')
        header.stamp.sec = int(stamp)
        header.stamp.nanosec = int((stamp - int(stamp)) * 1e9)
        n = len(self.cmds)
        # best effort: republish until the command for it arrives
        for _ in range(20):
            self.pose_pub.publish(make_pose_stamped(x, y, yaw, header))
            if spin_until(self.ros.executor, lambda: len(self.cmds) > n, 0.5):
                return self.cmds[-1], header
        raise AssertionError('no command arrived')


def uniform(h: int = H, w: int = W) -> tuple[np.ndarray, np.ndarray]:
    return np.ones((h, w), np.float32), np.zeros((h, w), np.float32)


def test_uniform_field_gives_forward_command(ros) -> None:
    rig = Rig(ros)
    rig.send_field(*uniform())
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
    assert cmd.linear.x > 0.0
    assert abs(cmd.angular.z) < 1e-6
    # the second pose uses the look-ahead of the first (|A| = 0): d0 = dmax
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
    assert cmd.linear.x == pytest.approx(0.3, rel=1e-6)
    # a re-solved field on the same grid (every frame of a noisy camera) keeps the
    # look-ahead: d0 stays dmax instead of falling back to one cell
    old = rig.ctl.field
    rig.field_pub.publish(field_to_image(*uniform(), header=Header(frame_id='map')))
    assert spin_until(ros.executor, lambda: rig.ctl.field is not old, 5.0)
    n = len(rig.looks)
    rig.send_pose(0.3, 0.3, 0.0)
    assert spin_until(ros.executor, lambda: len(rig.looks) > n, 3.0)
    assert rig.looks[-1].data == pytest.approx(0.3)
    assert spin_until(ros.executor, lambda: len(rig.refs) > 0 and len(rig.looks) > 0, 3.0)
    assert rig.refs[-1].point.x > 0.3 and rig.refs[-1].point.y == pytest.approx(0.3, abs=1e-3)


def test_stamped_command_carries_the_capture_stamp(ros) -> None:
    rig = Rig(ros, use_stamped_cmd_vel=True)
    rig.send_field(*uniform())
    cmd, header = rig.send_pose(0.3, 0.3, 0.0)
    assert isinstance(cmd, TwistStamped)
    assert cmd.twist.linear.x > 0.0
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (
        header.stamp.sec, header.stamp.nanosec,
    )
    assert cmd.header.frame_id == 'base_link'  # in the root namespace: no robot's name


def test_stale_pose_gives_zero(ros) -> None:
    rig = Rig(ros, pose_timeout=0.5)
    rig.send_field(*uniform())
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0, age=3.0)
    assert (cmd.linear.x, cmd.angular.z) == (0.0, 0.0)
    assert rig.ctl.rejected.get('stale_pose', 0) >= 1
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)  # and it recovers with a fresh one
    assert cmd.linear.x > 0.0


def test_nan_pose_gives_zero(ros) -> None:
    rig = Rig(ros)
    rig.send_field(*uniform())
    cmd, _ = rig.send_pose(math.nan, 0.3, 0.0)
    assert (cmd.linear.x, cmd.angular.z) == (0.0, 0.0)
    assert rig.ctl.guard.counts[('ugv_pose', 'non_finite')] >= 1


def test_nan_field_refused_and_the_last_one_kept(ros) -> None:
    rig = Rig(ros)
    rig.send_field(*uniform())
    vx, vy = uniform()
    vx[10, 10] = np.nan
    vy[:, :] = 1.0  # a field that would turn the robot, were it taken
    rig.field_pub.publish(field_to_image(vx, vy, header=Header(frame_id='map')))
    assert spin_until(ros.executor,
                      lambda: rig.ctl.guard.counts[('guidance_field', 'non_finite')] >= 1, 5.0)
    rig.send_pose(0.3, 0.3, 0.0)
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
    assert cmd.linear.x == pytest.approx(0.3, rel=1e-6) and abs(cmd.angular.z) < 1e-6


def test_field_info_mismatch_gives_zero(ros) -> None:
    rig = Rig(ros)
    rig.send_field(*uniform(), info_hw=(H + 2, W))
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
    assert (cmd.linear.x, cmd.angular.z) == (0.0, 0.0)
    assert rig.ctl.rejected.get('grid_mismatch', 0) >= 1


def test_goal_tolerance_stop_through_goal_pose(ros) -> None:
    rig = Rig(ros, goal_tolerance=0.05)
    rig.send_field(*uniform())
    rig.goal_pub.publish(make_pose_stamped(0.32, 0.3, 0.0, Header(frame_id='map')))
    assert spin_until(ros.executor, lambda: rig.ctl.goal is not None, 3.0)
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
    assert (cmd.linear.x, cmd.angular.z) == (0.0, 0.0)


def test_bad_parameter_fails_fast(ros) -> None:
    from rclpy.parameter import Parameter

    with pytest.raises(ParameterError, match='compensation'):
        ControlNode(context=ros.context, parameter_overrides=[
            Parameter('compensation', value='magic'),
        ])
    with pytest.raises(ParameterError, match='alpha'):
        ControlNode(context=ros.context, parameter_overrides=[Parameter('alpha', value=-1.0)])


def test_runtime_mode_change_applies(ros) -> None:
    from rclpy.parameter import Parameter

    rig = Rig(ros)
    res = rig.ctl.set_parameters([Parameter('compensation', value='gsm')])
    assert res[0].successful
    assert rig.ctl.controller.cfg.compensation == 'gsm'
    res = rig.ctl.set_parameters([Parameter('dmax', value=-3.0)])
    assert not res[0].successful


def test_command_copies_send_each_stamped_command_several_times(ros) -> None:
    from rclpy.parameter import Parameter

    node = ros.add(ControlNode(context=ros.context, parameter_overrides=[
        Parameter('use_stamped_cmd_vel', value=True), Parameter('command_copies', value=3)]))
    got: list[TwistStamped] = []
    helper = ros.node('helper')
    helper.create_subscription(TwistStamped, 'nc/cmd_vel', got.append, COMMAND_QOS)
    pose_pub = helper.create_publisher(PoseStamped, 'ugv_pose', SENSOR_QOS)
    header = Header(frame_id='map', stamp=node.get_clock().now().to_msg())
    pose_pub.publish(make_pose_stamped(1.0, 1.0, 0.0, header))
    assert spin_until(ros.executor, lambda: len(got) >= 3, timeout=5.0)
    assert {(g.header.stamp.sec, g.header.stamp.nanosec) for g in got} == {
        (header.stamp.sec, header.stamp.nanosec)}
    assert node.commands_sent == 1


def test_probe_rule_and_fixed_steps_set_the_lookahead(ros) -> None:
    from rclpy.parameter import Parameter

    # the paper's probe needs no previous |A|: the first pose already looks d_max ahead
    rig = Rig(ros, lookahead_rule='probe', dmax=0.2, beta=1.0)
    rig.send_field(*uniform())
    n = len(rig.looks)
    rig.send_pose(0.3, 0.3, 0.0)
    assert spin_until(ros.executor, lambda: len(rig.looks) > n, 3.0)
    assert rig.looks[-1].data == pytest.approx(0.2)
    assert rig.ctl.set_parameters([Parameter('fixed_lookahead_steps', value=3)])[0].successful
    n = len(rig.looks)
    rig.send_pose(0.3, 0.3, 0.0)
    assert spin_until(ros.executor, lambda: len(rig.looks) > n, 3.0)
    assert rig.looks[-1].data == pytest.approx(3 * RES)
    assert not rig.ctl.set_parameters([Parameter('lookahead_rule', value='floor')])[0].successful


def test_hold_sends_zero_commands_until_released(ros) -> None:
    from rclpy.parameter import Parameter

    rig = Rig(ros, use_stamped_cmd_vel=True, command_latency=0.2)
    rig.send_field(*uniform())
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
    assert cmd.twist.linear.x > 0.0
    assert rig.ctl.set_parameters([Parameter('hold', value=True)])[0].successful
    for _ in range(3):
        cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
        assert (cmd.twist.linear.x, cmd.twist.angular.z) == (0.0, 0.0)
    assert rig.ctl.holds == 3
    assert 'hold' not in rig.ctl.rejected  # the operator's stop is not a refused pose
    # the playout may change while running (a console's new link delay)
    assert rig.ctl.set_parameters([Parameter('command_latency', value=0.6)])[0].successful
    assert rig.ctl.controller.cfg.command_latency == pytest.approx(0.6)
    assert rig.ctl.set_parameters([Parameter('hold', value=False)])[0].successful
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
    assert cmd.twist.linear.x > 0.0


def test_deactivated_it_sends_one_zero_then_nothing_until_active_again(ros) -> None:
    from ispace_common.testing import spin_for

    rig = Rig(ros, use_stamped_cmd_vel=True)
    rig.send_field(*uniform())
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
    assert cmd.twist.linear.x > 0.0
    n = len(rig.cmds)
    rig.ctl.trigger_deactivate()
    assert spin_until(ros.executor, lambda: len(rig.cmds) > n, 3.0)
    assert (rig.cmds[-1].twist.linear.x, rig.cmds[-1].twist.angular.z) == (0.0, 0.0)
    n = len(rig.cmds)
    for _ in range(10):  # poses while inactive give no command at all
        header = Header(frame_id='map', stamp=rig.io.get_clock().now().to_msg())
        rig.pose_pub.publish(make_pose_stamped(0.3, 0.3, 0.0, header))
        spin_for(ros.executor, 0.1)
    assert len(rig.cmds) == n and rig.ctl.lifecycle_state == 'inactive'
    rig.ctl.trigger_activate()
    cmd, _ = rig.send_pose(0.3, 0.3, 0.0)
    assert cmd.twist.linear.x > 0.0
