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
from rclpy.parameter import Parameter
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


def _setup(ros, traffic='rules'):
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[
        Parameter('traffic', value=traffic)]))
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


def _plain(planner):
    """The field of the empty map from START to GOAL: no other robot in it."""
    from ispace_planner.configuration_space import configuration_space
    from ispace_planner.harmonic import solve

    own = (START[1] / RES - 0.5, START[0] / RES - 0.5)
    return solve(configuration_space(np.zeros(SHAPE, bool), growth=0.13 / RES, robot=own,
                                     footprint=0.12 / RES), planner._cell(*GOAL))


def _same_field(field_msg, hf):
    vx, vy = image_to_field(field_msg)
    return (np.array_equal(vx, hf.vx.astype(np.float32))
            and np.array_equal(vy, hf.vy.astype(np.float32)))


def test_traffic_filter_leaves_a_moving_robot_out_and_leads_round_a_standing_one(ros):
    """The field is the static workspace's; a robot that stands is one of its obstacles."""
    planner, probe = _setup(ros, 'filter')
    for k, t in enumerate((1.0, 1.2, 1.4)):  # head-on, coming at 0.5 m/s
        probe.frame(ros, t, [(2, 1.2 - 0.1 * k, 0.6)])
    plain = _plain(planner)
    assert planner.others.mode == 'goal' and probe.reach[-1] is True
    assert _same_field(probe.fields[-1], plain)  # no disc, no stub, no detour
    for k, t in enumerate((1.6, 1.8, 2.0, 2.2)):  # it stops between the UGV and the goal
        probe.frame(ros, t, [(2, 1.0 - 0.001 * k, 0.6)])  # (a new list: a new solve)
    assert not _same_field(probe.fields[-1], plain)
    assert planner.occupied[planner._cell(1.0, 0.6)]  # its disc is in the solved space
    assert not planner.static_occupied[planner._cell(1.0, 0.6)]  # not in the goal checks
    assert planner.field.goal == planner._cell(*GOAL) and probe.reach[-1] is True


def test_traffic_filter_keeps_the_goal_under_a_standing_robot(ros):
    planner, probe = _setup(ros, 'filter')
    for k, t in enumerate((1.0, 1.2, 1.4)):  # standing on the goal: it will move off
        probe.frame(ros, t, [(1, GOAL[0] + 0.001 * k, GOAL[1])])
    assert planner.field.goal == planner._cell(*GOAL) and probe.reach[-1] is True
    assert _same_field(probe.fields[-1], _plain(planner))


def test_traffic_filter_leaves_out_standing_robots_that_close_every_way(ros):
    planner, probe = _setup(ros, 'filter')
    for k, t in enumerate((1.0, 1.2, 1.4)):  # five robots standing across the whole map
        probe.frame(ros, t, [(i, 1.0 + 0.001 * k, y) for i, y in enumerate(
            (0.12, 0.36, 0.6, 0.84, 1.08), start=1)])
    assert probe.reach[-1] is True and planner.field.reachable_goal
    assert _same_field(probe.fields[-1], _plain(planner))


def test_traffic_none_ignores_the_other_robots(ros):
    """Only the edge map counts: a listed robot with no edges changes nothing."""
    planner, probe = _setup(ros, 'none')
    probe.frame(ros, 1.0, [(1, 1.0, 0.6)])
    assert _same_field(probe.fields[-1], _plain(planner))
    n = planner.solves
    probe.pose_pub.publish(make_pose_stamped(*START, 0.0, Header(stamp=sec_to_stamp(1.2),
                                                                 frame_id='map')))
    probe.others_pub.publish(robots_to_markers([(1, 0.9, 0.6, 0.0)], radius=0.12, header=Header(
        stamp=sec_to_stamp(1.2), frame_id='map')))
    assert spin_until(ros.executor, lambda: planner.others.received == 2, 5.0)
    probe.map_pub.publish(array_to_occupancy_grid(np.zeros(SHAPE, np.int8), RES, header=Header(
        stamp=sec_to_stamp(1.2), frame_id='map'), stamp=sec_to_stamp(1.2)))
    assert spin_until(ros.executor, lambda: planner.skipped_maps == 1, 5.0)
    assert planner.solves == n  # the same map: skipped, however the others moved


