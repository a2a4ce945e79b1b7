"""In-process tests of the planner node with real rclpy (the ``ros`` fixture)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from ispace_common.conversions import (
    array_to_occupancy_grid,
    image_to_field,
    make_pose_stamped,
    sec_to_stamp,
)
from ispace_common.qos import EVENT_QOS, LATCHED_QOS
from ispace_common.testing import spin_until
from ispace_planner.planner_node import PlannerNode
from nav_msgs.msg import MapMetaData
from sensor_msgs.msg import Image
from std_msgs.msg import Bool, Header

RES = 0.0125  # [m/cell]


class Probe:
    def __init__(self, ros):
        self.node = ros.node('probe')
        self.fields: list[Image] = []
        self.infos: list[MapMetaData] = []
        self.reach: list[bool] = []
        self.node.create_subscription(Image, 'guidance_field', self.fields.append, LATCHED_QOS)
        self.node.create_subscription(MapMetaData, 'guidance_field/info', self.infos.append,
                                      LATCHED_QOS)
        self.node.create_subscription(Bool, 'goal_reachable', lambda m: self.reach.append(m.data),
                                      LATCHED_QOS)
        self.map_pub = self.node.create_publisher(type(array_to_occupancy_grid(
            np.zeros((2, 2)), RES)), 'edge_map', LATCHED_QOS)
        self.goal_pub = self.node.create_publisher(PoseStamped, 'goal_pose', EVENT_QOS)
        self.pose_pub = self.node.create_publisher(PoseStamped, 'ugv_pose', EVENT_QOS)

    def send_map(self, cells, t=1.0):
        stamp = sec_to_stamp(t)
        self.map_pub.publish(array_to_occupancy_grid(
            cells, RES, header=Header(stamp=stamp, frame_id='map'), stamp=stamp))

    def send_goal(self, x, y, frame='map'):
        self.goal_pub.publish(make_pose_stamped(x, y, 0.0, Header(frame_id=frame)))


def edge_map(barrier=False):
    cells = np.zeros((48, 64), np.int8)
    cells[10:20, 20:22] = 100
    if barrier:
        cells[:, 40] = 100
    return cells


def setup(ros):
    planner = ros.add(PlannerNode(context=ros.context))
    probe = Probe(ros)
    return planner, probe


def test_field_published_with_shape_encoding_stamp(ros):
    planner, probe = setup(ros)
    probe.send_map(edge_map(), t=12.5)
    probe.send_goal(0.6, 0.3)
    assert spin_until(ros.executor, lambda: probe.fields and probe.infos and probe.reach, 10.0)
    msg = probe.fields[-1]
    assert (msg.height, msg.width, msg.encoding) == (48, 64, '32FC2')
    assert msg.header.frame_id == 'map'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000_000)
    vx, _ = image_to_field(msg)
    # goal cell (row 23, col 47): a cell left of it is pulled toward +x
    assert vx[23, 30] > 0.9 and probe.infos[-1].width == 64 and probe.reach[-1]
    # identical map is skipped
    probe.send_map(edge_map(), t=13.0)
    assert spin_until(ros.executor, lambda: planner.skipped_maps == 1, 5.0)
    assert planner.solves == 1


def test_bad_goal_refused_and_field_kept(ros):
    planner, probe = setup(ros)
    probe.send_map(edge_map())
    probe.send_goal(0.6, 0.3)
    assert spin_until(ros.executor, lambda: planner.solves == 1, 10.0)
    for x, y in ((5.0, 0.3), (0.26, 0.18), (float('nan'), 0.2)):  # outside, on an edge, NaN
        probe.send_goal(x, y)
    assert spin_until(ros.executor, lambda: planner.rejected == 3, 5.0)
    assert planner.solves == 1 and planner.field.goal == (23, 47)
    assert spin_until(ros.executor, lambda: len(probe.fields) >= 1, 5.0)


def test_unreachable_goal(ros):
    planner, probe = setup(ros)
    probe.pose_pub.publish(make_pose_stamped(0.1, 0.3, 0.0, Header(frame_id='map')))
    spin_until(ros.executor, lambda: planner.robot_xy is not None, 5.0)
    probe.send_map(edge_map(barrier=True))
    probe.send_goal(0.7, 0.3)
    assert spin_until(ros.executor, lambda: probe.fields and probe.reach, 10.0)
    assert probe.reach[-1] is False
    vx, vy = image_to_field(probe.fields[-1])
    assert np.all(vx[:, :40] == 0) and np.all(vy[:, :40] == 0)


def test_parameter_changes_reach_the_solver_and_bad_ones_are_refused(ros):
    from rclpy.parameter import Parameter

    planner, probe = setup(ros)
    assert planner.config.method == 'mg'
    bad = planner.set_parameters([Parameter('method', value='amg')])[0]
    assert not bad.successful and 'method' in bad.reason
    done = planner.set_parameters([Parameter('method', value='sor'),
                                   Parameter('sor_iterations', value=50)])
    assert all(r.successful for r in done)
    assert (planner.config.method, planner.config.sor_iterations) == ('sor', 50)
    probe.send_map(edge_map())
    probe.send_goal(0.6, 0.3)
    assert spin_until(ros.executor, lambda: planner.solves == 1, 10.0)
    assert planner.field.method == 'sor' and planner.field.iterations == 50
