"""The run metrics against analytic answers."""

import numpy as np
import pytest
from ispace_evaluation.metrics import (
    arrival_index,
    clearance,
    discrete_curvature,
    distance_to_polygon,
    distance_to_polyline,
    ideal_path,
    min_pairwise_distance,
    path_length,
    solve_edges,
)
from ispace_sim.world import parse_world


def test_distance_to_a_polyline_is_the_perpendicular_or_the_end_distance() -> None:
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    pts = np.array([[0.5, 0.2], [1.3, 0.5], [-0.3, -0.4], [1.0, 2.0], [0.5, 0.0]])
    assert distance_to_polyline(pts, path) == pytest.approx([0.2, 0.3, 0.5, 1.0, 0.0])


def test_distance_to_a_single_point_and_to_nothing() -> None:
    assert distance_to_polyline([[3.0, 4.0]], [[0.0, 0.0]]) == pytest.approx([5.0])
    assert np.isinf(distance_to_polyline([[3.0, 4.0]], np.zeros((0, 2)))).all()


def test_curvature_of_a_circle_is_one_over_its_radius() -> None:
    t = np.linspace(0, np.pi, 200)
    circle = np.stack([0.5 * np.cos(t), 0.5 * np.sin(t)], axis=1)
    assert discrete_curvature(circle) == pytest.approx(2.0, rel=1e-3)
    assert discrete_curvature(circle[::-1]) == pytest.approx(-2.0, rel=1e-3)
    line = np.stack([t, 2 * t], axis=1)
    assert np.abs(discrete_curvature(line)).max() < 1e-9


def test_curvature_ignores_standing_still() -> None:
    still = np.repeat([[1.0, 1.0]], 50, axis=0)
    assert discrete_curvature(still).size == 0


def test_min_pairwise_distance() -> None:
    a = np.array([[0.0, 0.0], [0.0, 0.0]])
    b = np.array([[1.0, 0.0], [0.3, 0.4]])
    c = np.array([[5.0, 5.0], [5.0, 5.0]])
    assert min_pairwise_distance({'a': a, 'b': b, 'c': c}) == pytest.approx([1.0, 0.5])


def test_arrival_and_length() -> None:
    traj = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    assert arrival_index(traj, (2.0, 0.05), tolerance=0.1) == 2
    assert arrival_index(traj, (9.0, 9.0), tolerance=0.1) is None
    assert path_length(traj) == pytest.approx(3.0)


def test_the_ideal_path_runs_from_start_to_goal_and_follows_the_grid_origin() -> None:
    res = 0.05
    edges = np.zeros((40, 60), dtype=bool)
    edges[0, :] = edges[-1, :] = edges[:, 0] = edges[:, -1] = True
    edges[8:, 30] = True  # a wall to go around, open at the bottom rows
    base = ideal_path(solve_edges(edges, (2.5, 1.0), resolution=res), (0.5, 1.0),
                      resolution=res)
    assert np.linalg.norm(base[0] - [0.5, 1.0]) < 1e-9
    assert np.linalg.norm(base[-1] - [2.5, 1.0]) < res
    assert base[:, 1].min() < 8 * res  # around the wall, not through it
    origin = (1.0, -0.5)
    field = solve_edges(edges, (3.5, 0.5), resolution=res, origin=origin)
    shifted = ideal_path(field, (1.5, 0.5), resolution=res, origin=origin)
    assert np.allclose(shifted, base + origin)


def test_distance_to_a_polygon_outside_on_and_inside() -> None:
    square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    pts = [[0.5, 0.5], [1.5, 0.5], [2.0, 2.0], [0.5, 1.0], [-0.3, 0.2]]
    expected = [0.0, 0.5, np.sqrt(2.0), 0.0, 0.3]
    assert distance_to_polygon(pts, square) == pytest.approx(expected)
    assert distance_to_polygon(pts, square[::-1]) == pytest.approx(expected)  # clockwise
    # concave: an L whose notch [1, 2] x [1, 2] is outside
    ell = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]
    assert distance_to_polygon([[1.6, 1.5], [0.5, 1.5], [1.5, 0.5]], ell) == pytest.approx(
        [0.5, 0.0, 0.0])


def test_clearance_of_a_disc_from_circles_turned_rectangles_polygons_and_the_walls() -> None:
    world = parse_world({
        'workspace': {'width': 4.0, 'height': 3.0},
        'obstacles': [
            {'type': 'circle', 'center': [1.0, 1.0], 'radius': 0.2, 'color': 'red'},
            {'type': 'rectangle', 'center': [3.0, 1.5], 'size': [0.2, 1.0],
             'yaw': float(np.pi / 2), 'color': 'blue'},  # turned: 1.0 wide, 0.2 high
            {'type': 'polygon', 'points': [[2.0, 2.5], [2.4, 2.5], [2.2, 2.9]],
             'color': 'green'}],
        'robots': [{'id': 'ugv0', 'start': [0.5, 0.5, 0.0]}]})
    pts = np.array([
        [1.0, 1.5],  # 0.3 above the circle's top
        [3.0, 1.9],  # 0.3 above the turned rectangle's top face (y = 1.6)
        [3.7, 1.5],  # 0.2 right of its end (x = 3.5): the walls are 0.3 away
        [2.2, 2.2],  # 0.3 below the triangle's base
        [0.1, 2.0],  # 0.1 from the left wall
        [1.1, 1.0],  # inside the circle: overlapping
    ])
    assert clearance(pts, world, radius=0.12) == pytest.approx(
        [0.18, 0.18, 0.08, 0.18, -0.02, -0.12])
