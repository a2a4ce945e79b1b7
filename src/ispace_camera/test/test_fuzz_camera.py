"""Bad world markers and ground truth on the camera: refused, and it still renders."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from ispace_camera.camera_node import CameraNode
from ispace_common.conversions import sec_to_stamp, xyyaw_to_pose
from ispace_common.fuzzing import FuzzStats
from ispace_common.qos import SENSOR_QOS
from ispace_common.testing import DiagnosticsProbe, fuzz_callback, spin_until
from ispace_sim.world import load_world
from ispace_sim.world_msgs import world_to_markers
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image

from ispace_common import strategies

N_BYTES, N_STRUCTURED = 2000, 500
SETTINGS = settings(max_examples=N_STRUCTURED, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))


def _odom(x: float = 1.0, y: float = 1.0) -> Odometry:
    odom = Odometry()
    odom.header.frame_id = 'map'
    odom.header.stamp = sec_to_stamp(0.0)
    odom.pose.pose = xyyaw_to_pose(x, y, 0.3)
    odom.twist.twist.linear.x = 0.2
    return odom


def test_markers_and_ground_truth(ros) -> None:
    node = ros.add(CameraNode(context=ros.context, parameter_overrides=[
        Parameter('width_px', value=40), Parameter('height_px', value=30),
        Parameter('rate', value=0.1)]))
    markers = world_to_markers(load_world('default'), sec_to_stamp(0.0))
    calls = [0]

    def then_capture(callback):
        def both(msg) -> None:
            callback(msg)
            calls[0] += 1
            if calls[0] % 10 == 0:
                node.capture()  # render what was taken
        return both

    on_markers = then_capture(node._on_markers)
    stats = fuzz_callback(on_markers, markers, n=N_BYTES, seed=40)
    # a marker array is mostly strings and sequences: about half its variants do not
    # deserialise, and a few more or fewer from run to run (a length the allocator refuses)
    assert not stats.problems(min_called=N_BYTES // 3), stats.problems()
    node._on_markers(markers)
    on_odom = then_capture(lambda m: node._on_ground_truth('ugv0', m))
    stats = fuzz_callback(on_odom, _odom(), n=N_BYTES, seed=41)
    assert not stats.problems(min_called=N_BYTES // 2), stats.problems()
    structured = FuzzStats()

    @SETTINGS
    @given(msg=strategies.pose_stamped(now=0.0, low=-1.0, high=5.0),
           twist=strategies.twists())
    def run(msg, twist) -> None:
        odom = Odometry(header=msg.header, child_frame_id='ugv0/base_link')
        odom.pose.pose = msg.pose
        odom.twist.twist = twist
        structured.timed(on_odom, odom)

    run()
    structured.sample_rss()
    assert not structured.problems(), structured.problems()
    assert node.guard.counts_of('world_markers') > 0
    assert node.guard.counts_of('ugv0/ground_truth') > 0

    images: list[Image] = []
    ros.node('listener').create_subscription(Image, 'camera/image_raw', images.append,
                                             SENSOR_QOS)
    node._on_markers(markers)
    node._on_ground_truth('ugv0', _odom())
    assert set(node._subscribed) == {r.id for r in load_world('default').robots}
    frames = node.frames
    node.capture()
    assert node.frames == frames + 1
    assert spin_until(ros.executor, lambda: bool(images), 3.0)
    assert (images[-1].width, images[-1].height) == (40, 30)
    probe = DiagnosticsProbe(ros.node('probe'))
    assert spin_until(ros.executor, lambda: probe.rejected('/camera') >= node.guard.total, 3.0)
