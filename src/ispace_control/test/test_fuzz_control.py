"""Bad input on every subscription of the control node: it survives, refuses, stays safe."""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist
from hypothesis import HealthCheck, given, settings
from ispace_common.conversions import field_to_image, make_map_info, make_pose_stamped
from ispace_common.fuzzing import FuzzStats
from ispace_common.testing import DiagnosticsProbe, fuzz_callback, spin_until
from ispace_control.control_node import ControlNode
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from ispace_common import strategies

H, W, RES = 30, 40, 0.1  # small: the work per call stays tiny
V_MAX, W_MAX = 0.45, 3.0
N_BYTES, N_STRUCTURED = 2000, 500
SETTINGS = settings(max_examples=N_STRUCTURED, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))


class Rig:
    """A control node with a valid field, its sent commands seen at the publisher."""

    def __init__(self, ros) -> None:
        self.node = ros.add(ControlNode(context=ros.context, parameter_overrides=[
            Parameter('max_linear_speed', value=V_MAX),
            Parameter('max_angular_speed', value=W_MAX),
            Parameter('compensation', value='none')]))
        self.sent: list[Twist] = []
        publish = self.node.cmd_pub.publish

        def spy(msg: Twist) -> None:
            self.sent.append(msg)
            publish(msg)

        self.node.cmd_pub.publish = spy
        self.stats = FuzzStats()

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def pose(self, x: float = 1.0, y: float = 1.5) -> PoseStamped:
        header = Header(frame_id='map', stamp=self.node.get_clock().now().to_msg())
        return make_pose_stamped(x, y, 0.0, header)

    def field_msg(self):
        vx, vy = np.ones((H, W), np.float32), np.zeros((H, W), np.float32)
        return field_to_image(vx, vy, header=Header(frame_id='map'))

    def load_valid(self) -> None:
        self.node._on_field(self.field_msg())
        self.node._on_info(make_map_info(H, W, RES))
        self.node._on_goal(make_pose_stamped(3.8, 1.5, 0.0, Header(frame_id='map')))

    def then_pose(self, callback):
        """``callback``, then a valid pose: the tracker runs on whatever was taken."""
        def both(msg) -> None:
            callback(msg)
            self.node._on_pose(self.pose())
        return both

    def assert_safe_and_working(self) -> None:
        assert self.sent, 'no command was sent'
        for cmd in self.sent:
            v, w = cmd.linear.x, cmd.angular.z
            assert math.isfinite(v) and math.isfinite(w), (v, w)
            assert abs(v) <= V_MAX and abs(w) <= W_MAX, (v, w)
        assert self.node.guard.counts[('nc/cmd_vel', 'non_finite_command')] == 0
        self.load_valid()
        self.node._on_pose(self.pose())
        self.node._on_pose(self.pose())
        last = self.sent[-1]
        assert last.linear.x > 0.1 and abs(last.angular.z) < 1e-6, last


def test_byte_level_cases_on_every_input(ros) -> None:
    rig = Rig(ros)
    node = rig.node
    rig.load_valid()
    cases = {
        'ugv_pose': (node._on_pose, rig.pose()),
        'guidance_field': (rig.then_pose(node._on_field), rig.field_msg()),
        'guidance_field/info': (rig.then_pose(node._on_info), make_map_info(H, W, RES)),
        'goal_pose': (rig.then_pose(node._on_goal),
                      make_pose_stamped(3.0, 1.0, 0.0, Header(frame_id='map'))),
    }
    for seed, (topic, (callback, base)) in enumerate(cases.items()):
        stats = fuzz_callback(callback, base, n=N_BYTES, seed=seed)
        assert not stats.problems(min_called=N_BYTES // 2), (topic, stats.problems())
        assert node.guard.counts_of(topic) > 0, topic
        rig.load_valid()
    rig.assert_safe_and_working()
    probe = DiagnosticsProbe(ros.node('probe'))
    assert spin_until(ros.executor, lambda: probe.rejected('/control') >= node.guard.total, 3.0)
    assert probe.rejected('/control', 'rejected/ugv_pose/non_finite') > 0


def test_structured_cases_on_every_input(ros) -> None:
    rig = Rig(ros)
    node = rig.node
    rig.load_valid()
    now = rig.now()

    @SETTINGS
    @given(msg=strategies.pose_stamped(now=now))
    def poses(msg) -> None:
        rig.stats.timed(node._on_pose, msg)

    @SETTINGS
    @given(msg=strategies.images(encodings=('32FC2', '32FC1', 'bgr8', 'yuv422'), max_side=44))
    def fields(msg) -> None:
        msg.header.frame_id = 'map' if msg.width % 3 else 'odom'
        rig.stats.timed(rig.then_pose(node._on_field), msg)

    @SETTINGS
    @given(msg=strategies.map_infos(width=W, height=H, resolution=RES))
    def infos(msg) -> None:
        rig.stats.timed(rig.then_pose(node._on_info), msg)

    @SETTINGS
    @given(msg=strategies.pose_stamped(now=now, low=-1.0, high=5.0))
    def goals(msg) -> None:
        rig.stats.timed(rig.then_pose(node._on_goal), msg)

    for run in (poses, fields, infos, goals):
        run()
        rig.stats.sample_rss()
        rig.load_valid()
    assert not rig.stats.problems(), rig.stats.problems()
    by_reason = node.guard.by_reason()
    for reason in ('non_finite', 'out_of_range', 'bad_quaternion', 'wrong_frame', 'bad_stamp',
                   'bad_size', 'bad_encoding', 'bad_resolution', 'off_map'):
        assert by_reason[reason] > 0, (reason, by_reason)
    rig.assert_safe_and_working()


def test_publish_guard_stops_a_non_finite_or_over_limit_command(ros) -> None:
    rig = Rig(ros)
    pose = rig.pose()
    rig.node._publish(pose, math.nan, 0.0)
    rig.node._publish(pose, 2.0, -30.0)
    assert (rig.sent[0].linear.x, rig.sent[0].angular.z) == (0.0, 0.0)
    assert abs(rig.sent[1].linear.x) <= V_MAX and abs(rig.sent[1].angular.z) <= W_MAX
    assert rig.sent[1].linear.x > 0.0 > rig.sent[1].angular.z
    counts = rig.node.guard.counts
    assert counts[('nc/cmd_vel', 'non_finite_command')] == 1
    assert counts[('nc/cmd_vel', 'over_limit_command')] == 1
