"""The other robots in perception: their list with ids, and the sensing radius."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.conversions import array_to_image, markers_to_robots, robots_to_markers
from ispace_common.params import ParameterError
from ispace_common.qos import LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import publish_until, spin_until
from ispace_perception.edge_map import EdgeMapConfig, process_frame
from ispace_perception.perception_node import PerceptionNode
from ispace_sim.world import parse_world, world_path
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

RES = 4.0 / 320  # [m/px]
# ugv0 at the origin of the test; ugv1 0.7 m away, ugv2 1.5 m, ugv3 2.3 m
POSES = {'ugv0': (0.6, 1.5, 0.0), 'ugv1': (1.3, 1.5, 1.0), 'ugv2': (2.1, 1.5, 2.0),
         'ugv3': (2.9, 1.5, -1.0)}


def _frame(seed=0, radii=None):
    """The four robots (marker ids 0 to 3) at POSES; ``radii``: their body radii [m]."""
    doc = yaml.safe_load(world_path('antipodal4').read_text())
    for robot, radius in zip(doc['robots'], radii or (), strict=False):
        robot['body_radius'] = radius
    return render_overhead(parse_world(doc), POSES, config=RenderConfig(noise_std=2.0),
                           rng=np.random.default_rng(seed))


def _edges_near(edge_map, x, y, radius):
    h = edge_map.shape[0]
    vv, uu = np.mgrid[0:h, 0:edge_map.shape[1]]
    near = (uu + 0.5 - x / RES) ** 2 + (vv + 0.5 - (h - y / RES)) ** 2 <= (radius / RES) ** 2
    return int(edge_map[near].sum())


@pytest.mark.parametrize('seed', [0, 1])
def test_sensing_radius_clears_the_far_robots_and_keeps_the_near_ones(seed):
    frame = _frame(seed)
    every = process_frame(frame, RES, marker_id=0)
    assert [r.marker_id for r in every.others] == [1, 2, 3]
    for rid in ('ugv1', 'ugv2', 'ugv3'):  # each other robot's rim is an obstacle
        assert _edges_near(every.edge_map, *POSES[rid][:2], 0.15) > 10
    near = process_frame(frame, RES, marker_id=0, config=EdgeMapConfig(sensing_radius=1.0))
    assert [r.marker_id for r in near.others] == [1]
    assert _edges_near(near.edge_map, *POSES['ugv1'][:2], 0.15) > 10
    for rid in ('ugv2', 'ugv3'):
        assert _edges_near(near.edge_map, *POSES[rid][:2], 0.2) == 0
    # the obstacles-free floor away from the robots is the same edge map
    assert np.array_equal(near.edge_map[:, :int(1.8 / RES)], every.edge_map[:, :int(1.8 / RES)])


def test_robots_round_trip_through_markers_and_bad_ones_raise():
    header = Header(frame_id='map', stamp=Time(sec=3))
    msg = robots_to_markers([(2, 1.0, 2.0, 0.5), (4, 3.0, 0.5, -2.0)], radius=0.12,
                            header=header)
    assert msg.markers[0].action == Marker.DELETEALL
    assert [m.id for m in msg.markers[1:]] == [2, 4]
    assert msg.markers[1].scale.x == pytest.approx(0.24)
    back = markers_to_robots(msg)
    assert [(i, round(x, 6), round(y, 6), round(t, 6), r) for i, x, y, t, r in back] == [
        (2, 1.0, 2.0, 0.5, 0.12), (4, 3.0, 0.5, -2.0, 0.12)]
    msg.markers[2].pose.position.x = math.inf
    with pytest.raises(ValueError, match='robot marker 4'):
        markers_to_robots(msg)


def _sensed(ros, frame=None):
    """A frame (default ``_frame()``) sent to the node: its other_robots, the publisher, it."""
    helper = ros.node('helper')
    got: list[MarkerArray] = []
    helper.create_subscription(MarkerArray, 'other_robots', got.append, LATCHED_QOS)
    pub = helper.create_publisher(Image, 'nc/camera/image_raw', SENSOR_QOS)
    assert spin_until(ros.executor, lambda: pub.get_subscription_count() > 0, 5.0)
    frame = _frame() if frame is None else frame
    msg = array_to_image(frame, 'bgr8', header=Header(frame_id='camera', stamp=Time(sec=7)))
    assert publish_until(ros.executor, pub, msg, lambda: bool(got)), 'no other_robots'
    return got, pub, msg


def test_node_publishes_the_sensed_robots_with_their_ids(ros):
    node = ros.add(PerceptionNode(context=ros.context, parameter_overrides=[
        Parameter('sensing_radius', value=1.0)]))
    got, pub, msg = _sensed(ros)
    robots = markers_to_robots(got[-1])
    assert [r[0] for r in robots] == [1] and got[-1].markers[1].header.stamp.sec == 7
    assert math.hypot(robots[0][1] - 1.3, robots[0][2] - 1.5) < 0.02
    done = node.set_parameters([Parameter('sensing_radius', value=0.0)])
    assert done[0].successful
    pub.publish(msg)
    assert spin_until(ros.executor, lambda: len(markers_to_robots(got[-1])) == 3, 5.0)


def test_each_other_robot_has_its_own_size(ros):
    config = EdgeMapConfig(robot_radii=(0.0, 0.2, 0.0, 0.15))
    assert [config.radius_of(k) for k in range(5)] == [0.12, 0.2, 0.12, 0.15, 0.12]
    with pytest.raises(ValueError, match='robot_radii'):
        EdgeMapConfig(robot_radii=(0.0, 5.0))
    with pytest.raises(ParameterError, match='robot_radii'):
        PerceptionNode(context=ros.context, parameter_overrides=[
            Parameter('robot_radii', value=[0.0, -0.1])])
    ros.add(PerceptionNode(context=ros.context, parameter_overrides=[
        Parameter('robot_radii', value=[0.0, 0.2, 0.0, 0.15])]))
    got, _, _ = _sensed(ros, _frame(radii=(0.12, 0.2, 0.12, 0.15)))
    sizes = {i: r for i, _, _, _, r in markers_to_robots(got[-1])}
    assert sizes == pytest.approx({1: 0.2, 2: 0.12, 3: 0.15})  # the planner's discs


def test_disc_markers_of_other_sizes_are_found_at_their_own_size():
    radii = (0.12, 0.16, 0.09, 0.2)
    frame = _frame(radii=radii)
    # at the own size alone the larger discs are not markers (measured: ugv1, ugv3 missed)
    alone = process_frame(frame, RES, marker_id=0)
    assert [r.marker_id for r in alone.robots] != [0, 1, 2, 3]
    every = process_frame(frame, RES, marker_id=0, config=EdgeMapConfig(robot_radii=radii))
    assert [r.marker_id for r in every.robots] == [0, 1, 2, 3]
    for r, (x, y, _) in zip(every.robots, POSES.values(), strict=True):
        assert math.hypot(r.x - x, r.y - y) < 0.02, r
