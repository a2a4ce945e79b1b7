"""In-process tests of the planner node with real rclpy (the ``ros`` fixture)."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from ispace_common.conversions import (
    array_to_occupancy_grid,
    image_to_field,
    make_pose_stamped,
    sec_to_stamp,
)
from ispace_common.qos import EVENT_QOS, LATCHED_QOS
from ispace_common.testing import publish_until, spin_until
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


# The raw edges as the configuration space (a point robot): the tests of the solve and the
# inputs; the growth has tests of its own below.
POINT_ROBOT = {'body_radius': 0.0, 'clearance_margin': 0.0}


GROWN_12 = {'body_radius': 0.12, 'clearance_margin': 0.03}  # 12 cells of growth


def setup(ros, params=POINT_ROBOT):
    from rclpy.parameter import Parameter

    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()]))
    probe = Probe(ros)
    return planner, probe


def _xy(row, col):
    """The map point [m] of a cell's centre."""
    return (col + 0.5) * RES, (row + 0.5) * RES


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


def test_the_field_is_solved_on_edges_grown_by_the_body_radius(ros):
    # body 0.12 m + margin 0.03 m = 12 cells; the UGV 11 cells from the block
    planner, probe = setup(ros, params=GROWN_12)
    probe.pose_pub.publish(make_pose_stamped(*_xy(15, 32), 0.0, Header(frame_id='map')))
    assert spin_until(ros.executor, lambda: planner.robot_xy is not None, 5.0)
    probe.send_map(edge_map())
    probe.send_goal(0.6, 0.3)
    assert spin_until(ros.executor, lambda: probe.fields and probe.reach, 10.0)
    vx, vy = image_to_field(probe.fields[-1])
    assert vx[25, 24] == 0 and vy[25, 24] == 0  # raw free, within 12 cells of the block
    assert vx[5, 40] == 0 and vy[5, 40] == 0  # within 12 cells of the map's edge
    assert np.hypot(vx[30, 40], vy[30, 40]) > 0.99
    # the own footprint stays free, and it joins the goal's free space
    assert not planner.occupied[15, 32] and probe.reach[-1] is True
    # moved out of the footprint kept free, into the grown edges: solved again around it
    solves = planner.solves
    probe.pose_pub.publish(make_pose_stamped(*_xy(26, 28), 0.0, Header(frame_id='map')))
    assert spin_until(ros.executor, lambda: planner.solves > solves, 5.0)
    assert not planner.occupied[26, 28] and planner.reachable


def test_a_goal_within_the_clearance_of_an_edge_is_refused_as_unreachable(ros):
    planner, probe = setup(ros, params=GROWN_12)
    probe.send_map(edge_map())
    probe.send_goal(*_xy(15, 26))  # a free cell of the edge map, 5 cells from the block
    assert spin_until(ros.executor, lambda: planner.rejected == 1 and probe.reach, 10.0)
    assert planner.guard.by_reason()['goal_in_clearance'] == 1
    assert probe.reach[-1] is False and planner.solves == 0 and not probe.fields
    probe.send_goal(*_xy(15, 20))  # on an edge
    assert spin_until(ros.executor, lambda: planner.rejected == 2, 5.0)
    assert planner.guard.by_reason()['goal_occupied'] == 1 and planner.solves == 0
    probe.send_goal(0.6, 0.3)  # a good one is solved, and reachable again
    assert spin_until(ros.executor, lambda: planner.solves == 1 and probe.reach[-1], 10.0)


@pytest.mark.parametrize(('body', 'open_'), [(0.05, True), (0.12, False)])
def test_a_passage_narrower_than_the_robot_closes(ros, body, open_):
    cells = np.zeros((48, 64), np.int8)
    cells[:, 32] = 100
    cells[18:30, 32] = 0  # 12 cells = 0.15 m: open for a 0.05 m body, closed for 0.12 m
    planner, probe = setup(ros, params={'body_radius': body, 'clearance_margin': 0.01})
    probe.pose_pub.publish(make_pose_stamped(*_xy(24, 16), 0.0, Header(frame_id='map')))
    assert spin_until(ros.executor, lambda: planner.robot_xy is not None, 5.0)
    probe.send_map(cells)
    probe.send_goal(*_xy(24, 48))
    assert spin_until(ros.executor, lambda: probe.reach, 10.0)
    assert probe.reach[-1] is open_


def test_solves_are_counted_by_kind_and_timed_on_diagnostics(ros):
    planner, probe = setup(ros)
    probe.send_goal(0.6, 0.3)  # first, so that the first solve is an edge map's
    assert spin_until(ros.executor, lambda: planner.goal_xy is not None, 5.0)
    probe.send_map(edge_map(), t=1.0)
    assert spin_until(ros.executor, lambda: planner.solves == 1, 10.0)
    probe.send_map(edge_map(), t=1.2)  # byte-identical: skipped, not solved
    assert spin_until(ros.executor, lambda: planner.skipped_maps == 1, 5.0)
    changed = edge_map()
    changed[40, 5] = 100  # one cell far from the goal: the last field corrected
    probe.send_map(changed, t=1.4)
    assert spin_until(ros.executor, lambda: planner.solves == 2, 10.0)
    assert planner.map_solves['full'] == 1 and planner.map_solves['corrected'] == 1
    values = {kv.key: kv.value for kv in planner.guard.key_values()}
    assert (values['maps_full'], values['maps_corrected'], values['maps_skipped']) == (
        '1', '1', '1')
    assert values['solves'] == '2' and 0 < float(values['solve_ms_p50']) <= float(
        values['solve_ms_p90'])


def test_fm_method_publishes_a_path_around_the_obstacle_and_replans(ros):
    from ispace_common.conversions import path_to_points
    from nav_msgs.msg import Path

    planner, probe = setup(ros, {**POINT_ROBOT, 'method': 'fm'})
    plans: list[Path] = []
    probe.node.create_subscription(Path, 'plan', plans.append, LATCHED_QOS)
    wall = np.zeros((48, 64), np.int8)
    wall[0:40, 30:33] = 100  # a wall from the bottom; the way round is above it
    probe.pose_pub.publish(make_pose_stamped(*_xy(10, 10), 0.0, Header(frame_id='map')))
    assert spin_until(ros.executor, lambda: planner.robot_xy is not None, 5.0)
    probe.send_map(wall, t=3.0)
    probe.send_goal(*_xy(10, 55))
    assert spin_until(ros.executor, lambda: plans and probe.reach, 10.0)
    assert probe.reach[-1] is True and not probe.fields  # fm: a path, no field
    msg = plans[-1]
    assert msg.header.frame_id == 'map' and msg.header.stamp.sec == 3
    pts = path_to_points(msg)
    rows, cols = pts[:, 1] / RES - 0.5, pts[:, 0] / RES - 0.5
    assert np.allclose(pts[0], _xy(10, 10)) and np.allclose(pts[-1], _xy(10, 55))
    assert rows.max() >= 40  # round the top of the wall ...
    cells = wall[np.rint(rows).astype(int), np.rint(cols).astype(int)]
    assert not cells.any()  # ... never through it
    # the map changes (the wall opens at the bottom): a new, shorter plan through the gap
    wall[0:8, 30:33] = 0
    probe.send_map(wall, t=4.0)
    assert spin_until(ros.executor, lambda: len(plans) >= 2, 10.0)
    new = path_to_points(plans[-1])
    assert plans[-1].header.stamp.sec == 4 and (new[:, 1] / RES - 0.5).max() < 12
    assert len(new) < len(pts)


def test_fm_planned_once_per_goal_keeps_its_path_whatever_the_map_shows(ros):
    from ispace_common.conversions import path_to_points
    from nav_msgs.msg import Path

    planner, probe = setup(ros, {**POINT_ROBOT, 'method': 'fm', 'fm_replan': 'goal'})
    plans: list[Path] = []
    probe.node.create_subscription(Path, 'plan', plans.append, LATCHED_QOS)
    wall = np.zeros((48, 64), np.int8)
    wall[0:40, 30:33] = 100
    probe.pose_pub.publish(make_pose_stamped(*_xy(10, 10), 0.0, Header(frame_id='map')))
    assert spin_until(ros.executor, lambda: planner.robot_xy is not None, 5.0)
    probe.send_map(wall, t=3.0)
    probe.send_goal(*_xy(10, 55))
    assert spin_until(ros.executor, lambda: plans and probe.reach, 10.0)
    first = path_to_points(plans[-1])
    solves = planner.solves
    # the wall opens and the robot moves on: the same path again, stamped with the new map
    wall[0:8, 30:33] = 0
    moved = make_pose_stamped(*_xy(20, 20), 0.0, Header(frame_id='map'))
    assert publish_until(ros.executor, probe.pose_pub, moved,
                         lambda: np.allclose(planner.robot_xy, _xy(20, 20)))
    probe.send_map(wall, t=4.0)
    assert spin_until(ros.executor, lambda: plans[-1].header.stamp.sec == 4, 10.0)
    assert np.array_equal(path_to_points(plans[-1]), first) and planner.solves == solves
    # a new goal is planned again, once, from where the robot is now
    n = len(plans)
    probe.send_goal(*_xy(40, 10))
    assert spin_until(ros.executor, lambda: len(plans) > n, 10.0)
    assert planner.solves == solves + 1
    assert np.allclose(path_to_points(plans[-1])[0], _xy(20, 20))


def test_inactive_it_takes_maps_and_goals_publishes_nothing_and_solves_on_activation(ros):
    from ispace_common.testing import spin_for

    planner, probe = setup(ros, {**POINT_ROBOT, 'autostart': False})
    assert planner.lifecycle_state == 'unconfigured'
    probe.send_map(edge_map(), t=3.0)
    probe.send_goal(0.6, 0.3)
    assert spin_until(ros.executor, lambda: planner.goal_xy is not None
                      and planner.map_msg is not None, 10.0)
    spin_for(ros.executor, 0.3)
    assert (probe.fields, probe.infos, probe.reach, planner.solves) == ([], [], [], 0)
    planner.bring_up()  # what the lifecycle manager does
    assert spin_until(ros.executor, lambda: probe.fields and probe.reach, 10.0)
    assert planner.solves == 1 and probe.fields[-1].header.stamp.sec == 3
    planner.trigger_deactivate()
    n = len(probe.fields)
    probe.send_map(edge_map(barrier=True), t=4.0)
    assert spin_until(ros.executor, lambda: planner.map_msg.header.stamp.sec == 4, 5.0)
    spin_for(ros.executor, 0.3)
    assert len(probe.fields) == n and planner.solves == 1
