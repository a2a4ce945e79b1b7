"""The traffic rules on tiny grids: invariants of the stubs, the yield and the wait."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_common.other_robots import MotionEstimate
from ispace_planner.configuration_space import configuration_space
from ispace_planner.right_of_way import (
    OtherRobot,
    RightOfWay,
    TrafficConfig,
    capsule,
    labels_of,
    model_mask,
)

RES = 0.0125  # [m/cell]
GROWTH, FOOT = 0.13 / RES, 0.12 / RES  # [cells]
SHAPE = (120, 160)
R = 0.12 / RES  # body radius [cells]


def _plan(rules, edges, own, goal, others, lead=0.0, own_id=0):
    return rules.plan(edges, own=own, goal=goal, others=others, lead=lead, resolution=RES,
                      growth=GROWTH, footprint=FOOT, own_id=own_id)


def _other(row, col, **kw):
    return OtherRobot(marker_id=kw.pop('marker_id', 1), row=row, col=col, radius=R, **kw)


def _cross(own, to, p):
    """The z of (to - own) x (p - own) in map axes (x = col, y = row): > 0 is on the left."""
    ax, ay = to[1] - own[1], to[0] - own[0]
    bx, by = p[1] - own[1], p[0] - own[0]
    return ax * by - ay * bx


def test_no_other_robot_leaves_the_plain_configuration_space():
    rng = np.random.default_rng(3)
    edges = rng.random(SHAPE) < 0.002
    own, goal = (30.0, 30.0), (90, 130)
    plan = _plan(RightOfWay(), edges, own, goal, [])
    plain = configuration_space(edges, growth=GROWTH, robot=own, footprint=FOOT)
    assert plan.mode == 'goal' and plan.target == goal
    assert np.array_equal(plan.occupied, plain)


@pytest.mark.parametrize('seed', range(6))
def test_the_stub_is_on_the_left_as_seen_from_the_own_robot(seed):
    rng = np.random.default_rng(seed)
    own = (float(rng.uniform(20, 100)), float(rng.uniform(20, 140)))
    while True:
        other = (float(rng.uniform(20, 100)), float(rng.uniform(20, 140)))
        if math.dist(own, other) > 3 * R:
            break
    o = _other(*other)
    with_stub = model_mask(SHAPE, own, [o], lead=0.0, margin=4.0, stub=30.0,
                           stub_range=1e9, stubs=True)
    disc = model_mask(SHAPE, own, [o], lead=0.0, margin=4.0, stub=30.0, stub_range=1e9,
                      stubs=False)
    stub = with_stub & ~disc
    assert stub.sum() > 20
    rows, cols = np.nonzero(stub)
    assert all(_cross(own, other, (r, c)) > 0 for r, c in zip(rows, cols, strict=True))
    # out of range: no stub
    far = model_mask(SHAPE, own, [o], lead=0.0, margin=4.0, stub=30.0,
                     stub_range=math.dist(own, other) - 1, stubs=True)
    assert np.array_equal(far, disc)


def test_head_on_pair_both_keep_right():
    """Each of two robots facing each other blocks its left: they pass on opposite sides."""
    a, b = (60.0, 30.0), (60.0, 130.0)
    for own, other in ((a, b), (b, a)):
        plan = _plan(RightOfWay(), np.zeros(SHAPE, bool), own, (int(other[0]), int(
            other[1] + (20 if other[1] > own[1] else -20))), [_other(*other)])
        assert plan.stubs
        left = (other[0] + (1 if other[1] > own[1] else -1) * (R + 30), other[1])
        right = (other[0] - (1 if other[1] > own[1] else -1) * (R + 30), other[1])
        assert plan.occupied[round(left[0]), round(left[1])]
        assert not plan.occupied[round(right[0]), round(right[1])]


def test_capsule_covers_the_motion_ahead():
    mask = np.zeros(SHAPE, bool)
    capsule(mask, (60.0, 40.0), (60.0, 80.0), 5.0)
    assert mask[60, 40] and mask[60, 80] and mask[64, 60] and not mask[66, 60]
    assert not mask[60, 86] and not mask[60, 34]
    o = _other(60.0, 40.0, v_col=40.0)  # 40 cells/s along +col
    ahead = model_mask(SHAPE, None, [o], lead=1.0, margin=0.0, stub=0.0, stub_range=0.0,
                       stubs=False)
    assert ahead[60, 80 + int(R) - 1] and not ahead[60, 40 - int(R) - 1]


@pytest.mark.parametrize('seed', range(8))
def test_goal_on_another_robot_yields_to_a_free_connected_waypoint_on_its_right(seed):
    rng = np.random.default_rng(100 + seed)
    own = (float(rng.uniform(25, 95)), float(rng.uniform(25, 135)))
    while True:
        goal = (int(rng.integers(30, 90)), int(rng.integers(30, 130)))
        if math.dist(own, goal) > 6 * R:
            break
    blocker = _other(goal[0] + float(rng.uniform(-3, 3)), goal[1] + float(rng.uniform(-3, 3)))
    rules = RightOfWay()
    plan = _plan(rules, np.zeros(SHAPE, bool), own, goal, [blocker])
    assert plan.mode == 'yield'
    wp = plan.target
    assert wp is not None and not plan.occupied[wp]
    labels = labels_of(plan.occupied)
    assert labels[wp] == labels[round(own[0]), round(own[1])] != 0
    assert math.dist(wp, (blocker.row, blocker.col)) > 2 * R
    assert _cross(own, (blocker.row, blocker.col), wp) < 0 or math.dist(
        wp, (blocker.row, blocker.col)) > 5 * R  # on the right unless that side is walled


def test_yield_has_hysteresis_and_ends_when_the_goal_is_clear():
    own, goal = (60.0, 20.0), (60, 110)
    rules = RightOfWay(TrafficConfig(goal_hysteresis=0.1))
    assert _plan(rules, np.zeros(SHAPE, bool), own, goal, [_other(60.0, 110.0)]).mode == 'yield'
    rim = R + (TrafficConfig().robot_margin / RES) + GROWTH + 1  # the cover's reach [cells]
    just_off = _other(60.0 + rim + 2, 110.0)  # out of the cover, within the hysteresis
    assert _plan(rules, np.zeros(SHAPE, bool), own, goal, [just_off]).mode == 'yield'
    fresh = RightOfWay(TrafficConfig(goal_hysteresis=0.1))
    assert _plan(fresh, np.zeros(SHAPE, bool), own, goal, [just_off]).mode == 'goal'
    gone = _other(60.0 + rim + 0.1 / RES + 2, 110.0)
    plan = _plan(rules, np.zeros(SHAPE, bool), own, goal, [gone])
    assert plan.mode == 'goal' and plan.target == goal and rules.waypoint is None


def test_robot_in_the_only_passage_makes_the_other_wait_and_not_unreachable():
    edges = np.zeros(SHAPE, bool)
    edges[:, 80] = True
    edges[50:70, 80] = False  # a 20-cell gap (0.25 m) in a wall
    edges[:, 81] = edges[:, 80]
    own, goal = (60.0, 30.0), (60, 130)
    wide = np.zeros(SHAPE, bool)
    wide[:, 80:82] = True
    wide[35:85, 80:82] = False  # 50 cells: open for the UGV
    plan = _plan(RightOfWay(), wide, own, goal, [_other(60.0, 81.0)])
    assert plan.mode == 'wait' and plan.target is None and plan.reachable
    walled = wide.copy()
    walled[:, 120] = True  # the goal cut off by a wall: unreachable even without the robot
    plan = _plan(RightOfWay(), walled, own, goal, [_other(60.0, 81.0)])
    assert plan.mode == 'wait' and not plan.reachable


def test_of_two_robots_blocking_each_other_the_higher_id_backs_off():
    wall = np.zeros(SHAPE, bool)
    wall[:, 80:82] = True
    wall[35:85, 80:82] = False  # a 0.62 m gap, open for one UGV at a time
    a, b = (60.0, 60.0), (60.0, 102.0)  # either side of it, facing each other
    low = _plan(RightOfWay(), wall, a, (60, 150), [_other(*b, marker_id=1)])
    assert low.mode == 'wait'
    high = RightOfWay()
    plan = _plan(high, wall, b, (60, 10), [_other(*a, marker_id=0)], own_id=1)
    assert plan.mode == 'retreat' and plan.target is not None and not plan.occupied[plan.target]
    assert math.dist(plan.target, a) > math.dist(b, a) + 20  # away from the robot with priority
    labels = labels_of(plan.occupied)
    assert labels[plan.target] == labels[round(b[0]), round(b[1])]
    again = _plan(high, wall, (b[0], b[1] + 3), (60, 10), [_other(*a, marker_id=0)], own_id=1)
    assert again.target == plan.target  # kept while it stays free


def test_stub_that_closes_the_way_is_left_out():
    own, goal = (60.0, 20.0), (60, 140)
    edges = np.zeros(SHAPE, bool)
    edges[:40, 80] = True  # wall on the right-hand side below, open above
    # a robot just above the wall's end: its stub (on its left as seen from the own robot)
    # closes the open side; its right side is the wall
    plan = _plan(RightOfWay(), edges, own, goal, [_other(60.0, 80.0)])
    assert plan.mode == 'goal' and plan.target == goal and not plan.stubs


def test_motion_estimate_recovers_a_constant_velocity_and_forgets():
    m = MotionEstimate()
    v = {}
    for k in range(20):
        t = 0.1 * k
        v = m.update(t, [(2, 1.0 + 0.3 * t, 2.0 - 0.1 * t), (3, 0.5, 0.5)])
    assert v[2] == pytest.approx((0.3, -0.1), abs=1e-9)
    assert v[3] == pytest.approx((0.0, 0.0))
    assert m.update(2.05, [(4, 1.0, 1.0)])[4] == (0.0, 0.0)  # one pose: no velocity
    assert 2 in m._tracks
    m.update(5.0, [(4, 1.0, 1.0)])
    assert 2 not in m._tracks and 3 not in m._tracks  # unseen for over a second
    assert m.update(1.0, [(4, 2.0, 1.0)])[4] == (0.0, 0.0)  # time went back: reset


def test_config_refuses_negative_lengths():
    with pytest.raises(ValueError, match='robot_margin'):
        TrafficConfig(robot_margin=-0.1)
