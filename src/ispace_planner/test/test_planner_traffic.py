"""The planner node among other robots (``other_robots``), in-process with real rclpy."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from ispace_common.conversions import (
    array_to_occupancy_grid,
    image_to_field,
    make_pose_stamped,
    robots_to_markers,
    sec_to_stamp,
)
from ispace_common.qos import EVENT_QOS, LATCHED_QOS
from ispace_common.testing import spin_until
from ispace_planner.planner_node import PlannerNode
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import Image
from std_msgs.msg import Bool, Header
from visualization_msgs.msg import MarkerArray

RES = 0.0125  # [m/cell]
SHAPE = (96, 160)  # 1.2 m x 2.0 m
START, GOAL = (0.3, 0.6), (1.6, 0.6)  # [m]


class Probe:
    def __init__(self, ros):
        self.node = ros.node('probe')
        self.fields: list[Image] = []
        self.reach: list[bool] = []
        self.node.create_subscription(Image, 'guidance_field', self.fields.append, LATCHED_QOS)
        self.node.create_subscription(Bool, 'goal_reachable', lambda m: self.reach.append(m.data),
                                      LATCHED_QOS)
        self.map_pub = self.node.create_publisher(OccupancyGrid, 'edge_map', LATCHED_QOS)
        self.others_pub = self.node.create_publisher(MarkerArray, 'other_robots', LATCHED_QOS)
        self.goal_pub = self.node.create_publisher(PoseStamped, 'goal_pose', EVENT_QOS)
        self.pose_pub = self.node.create_publisher(PoseStamped, 'ugv_pose', EVENT_QOS)

    planner: PlannerNode

    def node_pose_taken(self, pose):
        return self.planner.robot_xy == pose

    def frame(self, ros, t, others, pose=START):
        """One frame: the other robots (id, x, y), the pose, then the edge map, stamped t."""
        header = Header(stamp=sec_to_stamp(t), frame_id='map')
        if others is not None:
            self.others_pub.publish(robots_to_markers(
                [(i, x, y, 0.0) for i, x, y in others], radius=0.12, header=header))
        self.pose_pub.publish(make_pose_stamped(*pose, 0.0, header))
        assert spin_until(ros.executor, lambda: self.node_pose_taken(pose), 5.0)
        n, m = len(self.fields), len(self.reach)
        self.map_pub.publish(array_to_occupancy_grid(np.zeros(SHAPE, np.int8), RES,
                                                     header=header, stamp=header.stamp))
        assert spin_until(ros.executor, lambda: len(self.fields) > n and len(self.reach) > m,
                          10.0)


def _setup(ros):
    planner = ros.add(PlannerNode(context=ros.context))
    probe = Probe(ros)
    probe.planner = planner
    probe.goal_pub.publish(make_pose_stamped(*GOAL, 0.0, Header(frame_id='map')))
    assert spin_until(ros.executor, lambda: planner.goal_xy is not None, 5.0)
    return planner, probe


def _at(field_msg, x, y):
    vx, vy = image_to_field(field_msg)
    return float(vx[int(y / RES), int(x / RES)]), float(vy[int(y / RES), int(x / RES)])


def test_a_robot_on_the_goal_gives_a_waypoint_on_its_right_then_the_goal(ros):
    planner, probe = _setup(ros)
    probe.frame(ros, 1.0, [(1, *GOAL)])
    assert planner.others.mode == 'yield' and probe.reach[-1] is True
    wr, _ = planner.field.goal
    assert (wr + 0.5) * RES < GOAL[1] - 0.2  # beside the robot, on its right (below, -y)
    vx, vy = _at(probe.fields[-1], *START)
    assert np.hypot(vx, vy) > 0.9  # a field leads the UGV away from its start
    probe.frame(ros, 1.2, [(1, 1.6, 1.05)])  # the robot has moved off the goal
    assert planner.others.mode == 'goal' and probe.reach[-1] is True
    assert planner.field.goal == planner._cell(*GOAL)


def test_no_other_robot_gives_the_plain_field(ros):
    from ispace_planner.configuration_space import configuration_space
    from ispace_planner.harmonic import solve

    planner, probe = _setup(ros)
    probe.frame(ros, 1.0, [])  # an empty list (the others all beyond the sensing radius)
    assert planner.others.received == 1 and planner.others.mode == 'goal'
    own = (START[1] / RES - 0.5, START[0] / RES - 0.5)
    plain = solve(configuration_space(np.zeros(SHAPE, bool), growth=0.13 / RES, robot=own,
                                      footprint=0.12 / RES), planner._cell(*GOAL))
    vx, vy = image_to_field(probe.fields[-1])
    assert np.array_equal(vx, plain.vx.astype(np.float32))
    assert np.array_equal(vy, plain.vy.astype(np.float32))


def test_a_robot_ahead_is_passed_on_the_right_and_bad_lists_are_refused(ros):
    planner, probe = _setup(ros)
    probe.frame(ros, 1.0, [(2, 1.0, 0.6)])  # head-on, between the UGV and its goal
    assert planner.others.mode == 'goal'
    path_rows = []
    from ispace_planner.harmonic import follow
    path = follow(planner.field, (START[1] / RES - 0.5, START[0] / RES - 0.5))
    path_rows = [r for r, c in path if abs((c + 0.5) * RES - 1.0) < 0.02]
    assert path_rows and all((r + 0.5) * RES < 0.6 - 0.25 for r in path_rows)  # below: right
    bad = robots_to_markers([(3, float('nan'), 0.5, 0.0)], radius=0.12,
                            header=Header(stamp=sec_to_stamp(2.0), frame_id='map'))
    probe.others_pub.publish(bad)
    assert spin_until(ros.executor, lambda: planner.rejected == 1, 5.0)
    assert planner.others.robots[0][0] == 2  # the last good list kept
