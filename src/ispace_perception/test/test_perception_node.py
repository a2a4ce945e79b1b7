"""The perception node in-process with real rclpy: stamps, bad frames, missing robot."""

from __future__ import annotations

import array

import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.conversions import array_to_image, occupancy_grid_to_array, pose_to_xyyaw
from ispace_common.image_codec import encode_jpeg
from ispace_common.params import ParameterError
from ispace_common.qos import LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import spin_until
from ispace_perception.perception_node import PerceptionNode
from ispace_sim.world import load_world
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header

POSE = (1.0, 1.0, 0.5)


def _frame(with_robot: bool = True):
    world = load_world('default')
    return render_overhead(world, {'ugv0': POSE} if with_robot else {},
                           config=RenderConfig(noise_std=2.0))


def _setup(ros, transport: str):
    node = ros.add(PerceptionNode(context=ros.context, parameter_overrides=[
        Parameter('transport', value=transport)]))
    helper = ros.node('helper')
    grids: list[OccupancyGrid] = []
    poses: list[PoseStamped] = []
    helper.create_subscription(OccupancyGrid, 'edge_map', grids.append, LATCHED_QOS)
    helper.create_subscription(PoseStamped, 'ugv_pose', poses.append, SENSOR_QOS)
    if transport == 'raw':
        pub = helper.create_publisher(Image, 'nc/camera/image_raw', SENSOR_QOS)
    else:
        pub = helper.create_publisher(CompressedImage, 'nc/camera/image_raw/compressed',
                                      SENSOR_QOS)
    assert spin_until(ros.executor, lambda: pub.get_subscription_count() > 0
                      and node.edge_pub.get_subscription_count() > 0, 5.0)
    return node, pub, grids, poses


def _raw(img, sec: int) -> Image:
    return array_to_image(img, 'bgr8', header=Header(frame_id='camera', stamp=Time(sec=sec)))


def _publish_until(ros, pub, msg, condition) -> bool:
    # Best-effort QoS: republish until it arrives (the first may race discovery).
    for _ in range(20):
        pub.publish(msg)
        if spin_until(ros.executor, condition, 0.5):
            return True
    return False


def test_raw_frame_gives_edge_map_and_pose_with_its_stamp(ros):
    node, pub, grids, poses = _setup(ros, 'raw')
    assert _publish_until(ros, pub, _raw(_frame(), 42), lambda: grids and poses)
    grid, pose = grids[-1], poses[-1]
    assert grid.header.stamp.sec == 42 and pose.header.stamp.sec == 42
    assert grid.header.frame_id == 'map' and pose.header.frame_id == 'map'
    assert grid.info.width == 320 and grid.info.height == 240
    assert grid.info.resolution == pytest.approx(4.0 / 320)
    cells = occupancy_grid_to_array(grid)
    assert set(cells.ravel().tolist()) <= {0, 100} and (cells == 100).any()
    x, y, yaw = pose_to_xyyaw(pose.pose)
    assert abs(x - POSE[0]) < 0.0125 and abs(y - POSE[1]) < 0.0125 and abs(yaw - POSE[2]) < 0.05
    assert node.frames_processed >= 1 and node.frames_bad == 0


def test_bad_frames_skipped_counted_then_next_good_processed(ros):
    node, pub, grids, poses = _setup(ros, 'raw')
    good = _frame()
    wrong_encoding = _raw(good, 1)
    wrong_encoding.encoding = '32FC1'  # 4 bytes per pixel: step no longer matches either
    wrong_encoding.step = 320 * 4
    wrong_encoding.data = array.array('B', bytes(320 * 4 * 240))
    bad_step = _raw(good, 2)
    bad_step.step = 320 * 3 + 7  # data length no longer step x height
    assert _publish_until(ros, pub, wrong_encoding, lambda: node.frames_bad >= 1)
    assert _publish_until(ros, pub, bad_step, lambda: node.frames_bad >= 2)
    assert not grids and not poses and node.frames_processed == 0
    assert _publish_until(ros, pub, _raw(good, 3), lambda: grids and poses)
    assert grids[-1].header.stamp.sec == 3
    assert node.frames_processed >= 1


def test_compressed_corrupt_jpeg_then_good_and_robot_absent(ros):
    node, pub, grids, poses = _setup(ros, 'compressed')
    corrupt = CompressedImage(format='jpeg', data=b'\xff\xd8 not really a jpeg')
    assert _publish_until(ros, pub, corrupt, lambda: node.frames_bad >= 1)
    absent = CompressedImage(header=Header(stamp=Time(sec=5)), format='jpeg',
                             data=encode_jpeg(_frame(with_robot=False), 50))
    assert _publish_until(ros, pub, absent, lambda: grids and node.pose_missing >= 1)
    assert not poses and grids[-1].header.stamp.sec == 5
    good = CompressedImage(header=Header(stamp=Time(sec=6)), format='jpeg',
                           data=encode_jpeg(_frame(), 50))
    assert _publish_until(ros, pub, good, lambda: poses)
    assert poses[-1].header.stamp.sec == 6


def test_bad_parameter_fails_fast(ros):
    with pytest.raises(ParameterError, match='contrast'):
        PerceptionNode(context=ros.context,
                       parameter_overrides=[Parameter('contrast', value=-1.0)])


def test_detector_parameters_change_while_running_and_read_only_ones_do_not(ros):
    node = ros.add(PerceptionNode(context=ros.context))
    assert node.set_parameters([Parameter('contrast', value=20.0)])[0].successful
    assert node.config.edges.contrast == 20.0
    assert node.set_parameters([Parameter('footprint_margin', value=0.1)])[0].successful
    assert node.config.footprint_margin == 0.1 and node.config.edges.contrast == 20.0
    assert not node.set_parameters([Parameter('kernel_size', value=4)])[0].successful
    assert node.config.edges.ksize == 0
    assert not node.set_parameters([Parameter('transport', value='compressed')])[0].successful
    assert node.values['transport'] == 'raw'


def test_poses_reach_a_reliable_reader_as_well_as_a_best_effort_one(ros):
    from ispace_common.qos import COMMAND_QOS

    node, pub, _, best_effort = _setup(ros, 'raw')
    reliable: list[PoseStamped] = []
    ros.node('viewer').create_subscription(PoseStamped, 'ugv_pose', reliable.append,
                                           COMMAND_QOS)
    assert spin_until(ros.executor, lambda: node.pose_pub.get_subscription_count() >= 2, 5.0)
    assert _publish_until(ros, pub, _raw(_frame(), 7), lambda: reliable and best_effort)
    assert reliable[-1].header.stamp.sec == 7
