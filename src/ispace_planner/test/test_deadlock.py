"""Deadlocks under the safety filter: detection by progress, the way off a blocker's path."""

from __future__ import annotations

import math

import numpy as np
from ispace_planner.deadlock import Deadlock, DeadlockConfig, blocker_of, yield_cell
from ispace_planner.right_of_way import OtherRobot

CFG = DeadlockConfig()


def test_no_progress_for_the_patience_is_a_deadlock_and_progress_resets_it():
    d = Deadlock(CFG)
    goal = (10, 10)
    assert not d.update(0.0, 2.0, goal)
    assert not d.update(CFG.patience, 1.99, goal)  # 1 cm closer: not progress
    assert d.update(CFG.patience + 0.1, 1.98, goal)
    assert not d.update(CFG.patience + 0.2, 1.9, goal)  # 10 cm closer: patience restarts
    assert not d.update(2 * CFG.patience, 1.9, goal)
    assert d.update(2 * CFG.patience + 0.3, 1.9, goal)


def test_near_the_goal_or_a_new_goal_is_never_a_deadlock():
    d = Deadlock(CFG)
    assert not d.update(0.0, 0.1, (1, 1))
    assert not d.update(100.0, 0.1, (1, 1))  # arrived: standing there is no deadlock
    assert not d.update(101.0, 2.0, (5, 5))  # a new goal: patience from now
    assert not d.update(101.0 + CFG.patience - 0.1, 2.0, (5, 5))


def test_a_yield_ends_when_the_blocker_is_gone_or_the_hold_is_over():
    d = Deadlock(CFG, blocker=1, yielded_at=10.0)
    near = [OtherRobot(marker_id=1, row=0.0, col=20.0, radius=10.0)]
    far = [OtherRobot(marker_id=1, row=0.0, col=100.0, radius=10.0)]
    assert not d.release(11.0, (0.0, 0.0), near, 0.01)
    assert d.release(11.0, (0.0, 0.0), far, 0.01)  # 1 m > released
    assert d.release(11.0, (0.0, 0.0), [], 0.01)  # out of sight
    assert d.release(10.0 + CFG.hold + 0.1, (0.0, 0.0), near, 0.01)


def test_the_lower_id_goes_first():
    others = [OtherRobot(marker_id=3, row=0.0, col=30.0, radius=12.0),
              OtherRobot(marker_id=1, row=0.0, col=50.0, radius=12.0),
              OtherRobot(marker_id=0, row=0.0, col=200.0, radius=12.0)]
    got = blocker_of((0.0, 0.0), 2, others, resolution=0.01, reach=0.8)
    assert got is not None and got.marker_id == 1  # 3 gives way to 2; 0 is out of reach
    assert blocker_of((0.0, 0.0), 0, others, resolution=0.01, reach=0.8) is None


def test_yield_cell_steps_aside_into_the_side_opening_off_the_blocker_s_way():
    """A hall one robot wide along +col with an opening up at col 60 to 75 (a T-junction)."""
    free = np.zeros((100, 200), bool)
    free[20:30, :] = True  # the lane, rows 20 to 29
    free[30:90, 60:76] = True  # the opening, going up
    blocker = OtherRobot(marker_id=0, row=25.0, col=20.0, radius=5.0)
    cell = yield_cell(free, (25.0, 45.0), blocker, own_radius=5.0, margin=5.0, ahead=200.0)
    assert cell is not None
    r, c = cell
    assert free[r, c] and 60 <= c < 76 and r > 25 + 15  # up the opening, clear of the way
    # the nearest such cell: a breadth-first path through the lane and up the opening
    assert (r, c) == (41, 60)


def test_yield_cell_is_none_when_nothing_is_off_the_way():
    free = np.zeros((50, 200), bool)
    free[20:30, 8:] = True  # a lane and nothing else, closed just behind the blocker
    blocker = OtherRobot(marker_id=0, row=25.0, col=20.0, radius=5.0)
    assert yield_cell(free, (25.0, 45.0), blocker, own_radius=5.0, margin=5.0,
                      ahead=400.0) is None
    assert yield_cell(free, (5.0, 45.0), blocker, own_radius=5.0, margin=5.0,
                      ahead=10.0) is None  # its own cell is not free


def test_bad_geometry_gives_no_cell():
    free = np.ones((10, 10), bool)
    same = OtherRobot(marker_id=0, row=5.0, col=5.0, radius=1.0)
    assert yield_cell(free, (5.0, 5.0), same, own_radius=1.0, margin=0.0, ahead=1.0) is None
    assert math.isinf(Deadlock(CFG).best)
