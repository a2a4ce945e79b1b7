"""The curvature experiment's measures: curvature of resampled paths, and the planned paths."""

from __future__ import annotations

import numpy as np
from ispace_evaluation.metrics import obstacle_distance
from ispace_experiments.curvature import planned_paths, variation
from ispace_sim.world import load_world


def test_curvature_variation_is_zero_on_a_circle_and_large_at_a_corner() -> None:
    a = np.linspace(0.0, np.pi, 400)
    circle = np.stack([0.5 * np.cos(a), 0.5 * np.sin(a)], axis=1)  # radius 0.5 m
    v = variation(circle)
    assert abs(v['mean_abs'] - 2.0) < 0.05 and v['std'] < 0.05
    assert v['tv_per_m'] < 0.5 and abs(v['length_m'] - 0.5 * np.pi) < 0.1
    # the same length with one right-angle corner: a spike of curvature, much variation
    corner = np.array([[0.0, 0.0], [0.8, 0.0], [0.8, 0.8]])
    c = variation(corner)
    assert c['max_abs'] > 10.0 and c['tv_per_m'] > 20 * v['tv_per_m'] + 10.0
    # a path sampled densely or sparsely has the same figures (resampled alike)
    sparse = variation(circle[::20])
    assert abs(sparse['mean_abs'] - v['mean_abs']) < 0.1


def test_planned_paths_reach_the_goal_clear_of_the_obstacles() -> None:
    world = load_world('default')
    hpf, fm, space = planned_paths(world)
    robot = world.robots[0]
    assert robot.goal is not None
    for path in (hpf, fm):
        assert np.hypot(*(path[0] - robot.start[:2])) < 0.02
        assert np.hypot(*(path[-1] - np.asarray(robot.goal))) < 0.02
        # the body (its radius) stays clear of the true obstacles: the map was grown by it
        assert obstacle_distance(path, world).min() > robot.body_radius - 0.02
    assert space.shape == (240, 320) and 0.05 < space.mean() < 0.6
