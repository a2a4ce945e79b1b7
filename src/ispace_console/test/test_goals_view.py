"""Goal checks and view data on tiny and random grids, with answers known in closed form."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from ispace_console.goals import Clearance, GridModel, check_goal, free_space, reachable_from
from ispace_console.view_data import Trajectory, edges_png, field_arrows, thin, trace_path
from ispace_planner.configuration_space import configuration_space

# 40 x 30 cells of 0.1 m: a 4 m x 3 m map whose lower-left corner is at (1, 2)
MODEL = GridModel(width=40, height=30, resolution=0.1, origin=(1.0, 2.0))
NO_SIZE = Clearance(body_radius=0.0, clearance_margin=0.0)


def test_a_click_at_a_view_fraction_is_that_fraction_of_the_map() -> None:
    assert MODEL.view_to_map(0.0, 0.0) == pytest.approx((1.0, 5.0))  # top-left corner
    assert MODEL.view_to_map(1.0, 1.0) == pytest.approx((5.0, 2.0))  # bottom-right
    assert MODEL.view_to_map(0.5, 0.5) == pytest.approx((3.0, 3.5))
    # the centre of the view's pixel (u, v) of a 40 x 30 image is cell (29 - v, u)
    rng = np.random.default_rng(1)
    for _ in range(50):
        u, v = int(rng.integers(40)), int(rng.integers(30))
        x, y = MODEL.view_to_map((u + 0.5) / 40, (v + 0.5) / 30)
        assert MODEL.cell(x, y) == (29 - v, u)
        assert MODEL.map_to_view(x, y) == pytest.approx(((u + 0.5) / 40, (v + 0.5) / 30))


def test_off_the_map_and_its_border_cells_are_refused() -> None:
    edges = np.zeros((30, 40), bool)
    for x, y in ((0.9, 3.0), (5.2, 3.0), (3.0, 1.99), (3.0, 5.01), (1.05, 3.0), (math.nan, 3)):
        check = check_goal(x, y, model=MODEL, edges=edges, clearance=NO_SIZE, robot=None)
        assert not check.ok
        assert 'off the map' in check.message or 'finite' in check.message
    assert check_goal(1.15, 2.15, model=MODEL, edges=edges, clearance=NO_SIZE, robot=None).ok


def test_a_goal_within_the_grown_obstacle_is_refused_and_just_outside_taken() -> None:
    edges = np.zeros((30, 40), bool)
    edges[15, 20] = True  # one edge cell, centre (3.05, 3.55)
    size = Clearance(body_radius=0.25, clearance_margin=0.05)  # 3 cells of growth
    on = check_goal(3.05, 3.55, model=MODEL, edges=edges, clearance=size, robot=None)
    assert not on.ok and 'on an obstacle' in on.message
    inside = check_goal(3.05 + 0.3, 3.55, model=MODEL, edges=edges, clearance=size, robot=None)
    assert not inside.ok and 'inside an obstacle' in inside.message and '0.30 m' in inside.message
    assert check_goal(3.05 + 0.4, 3.55, model=MODEL, edges=edges, clearance=size,
                      robot=None).ok
    # diagonal: 2 cells each way is 2.83 cells from the edge, within 3
    assert not check_goal(3.25, 3.75, model=MODEL, edges=edges, clearance=size, robot=None).ok


def test_a_goal_in_a_walled_off_pocket_is_unreachable() -> None:
    edges = np.zeros((30, 40), bool)
    edges[5:25, 25] = True  # a box: columns 25..35, rows 5..24
    edges[5:25, 35] = True
    edges[5, 25:36] = True
    edges[24, 25:36] = True
    robot = MODEL.view_to_map(0.2, 0.5)
    goal = (1.0 + 3.05, 2.0 + 1.55)  # cell (15, 30): inside the box
    check = check_goal(*goal, model=MODEL, edges=edges, clearance=NO_SIZE, robot=robot,
                       name='ugv0')
    assert not check.ok and 'unreachable' in check.message and 'ugv0' in check.message
    # without the robot's position no reachability is known: taken
    assert check_goal(*goal, model=MODEL, edges=edges, clearance=NO_SIZE, robot=None).ok
    # a gap of 3 cells is open to a point robot, closed to a growth of 2 cells (needs 5)
    edges[14:17, 25] = False
    assert check_goal(*goal, model=MODEL, edges=edges, clearance=NO_SIZE, robot=robot).ok
    fat = Clearance(body_radius=0.15, clearance_margin=0.05)
    assert not check_goal(*goal, model=MODEL, edges=edges, clearance=fat, robot=robot).ok


def test_free_space_is_the_planners_configuration_space_on_random_grids() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        edges = rng.random((30, 40)) < 0.03
        size = Clearance(body_radius=float(rng.uniform(0, 0.2)),
                         clearance_margin=float(rng.uniform(0, 0.05)))
        robot = (float(rng.uniform(1.2, 4.8)), float(rng.uniform(2.2, 4.8)))
        row, col = (robot[1] - 2.0) / 0.1 - 0.5, (robot[0] - 1.0) / 0.1 - 0.5
        planner = configuration_space(edges, growth=size.growth / 0.1, robot=(row, col),
                                      footprint=size.body_radius / 0.1)
        free = free_space(edges, MODEL, size, robot)
        assert np.array_equal(free, ~planner)
        # reachability agrees with a flood fill from the robot's cell
        start = MODEL.cell(*robot)
        assert start is not None
        reach = reachable_from(free, start)
        if free[start]:
            mask = np.zeros((32, 42), np.uint8)
            img = free.astype(np.uint8)
            cv2.floodFill(img, mask, (start[1], start[0]), 2, flags=4)
            assert np.array_equal(reach, img == 2)
        else:
            assert not reach.any()


def test_edges_png_is_rgba_top_row_first_with_edges_opaque() -> None:
    edges = np.zeros((30, 40), bool)
    edges[0, 3] = True  # the bottom row: the image's last
    png = edges_png(edges)
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img.shape == (30, 40, 4)
    assert img[29, 3, 3] == 255 and img[29, 3, 2] > 200  # opaque red (BGRA)
    assert (img[..., 3] > 0).sum() == 1


def test_field_arrows_are_subsampled_unit_vectors_at_cell_centres() -> None:
    vx = np.full((30, 40), 1.0, np.float32)
    vy = np.zeros((30, 40), np.float32)
    vx[:, :10] = 0.0  # no field there: no arrows
    arrows = field_arrows(vx, vy, MODEL, step=4)
    assert arrows and all(a[2] == 1.0 and a[3] == 0.0 for a in arrows)
    xs = sorted({a[0] for a in arrows})
    assert xs[0] == pytest.approx(1.0 + 10.5 * 0.1)  # column 10: the first with a field
    assert xs[1] - xs[0] == pytest.approx(0.4)
    assert len(arrows) == len(range(2, 30, 4)) * len(range(10, 40, 4))


def test_the_traced_path_runs_down_a_uniform_field_to_the_goal() -> None:
    vx = np.full((30, 40), 1.0, np.float32)
    vy = np.zeros((30, 40), np.float32)
    path = trace_path(vx, vy, MODEL, start=(1.55, 3.55), goal=(4.05, 3.55))
    assert path[0] == pytest.approx((1.55, 3.55))
    assert np.allclose(path[:, 1], 3.55)
    assert 0.0 <= 4.05 - path[-1, 0] <= 0.1 + 1e-9
    # a vanishing field: the path stops where it does
    vx[:, 20:] = 0.0
    stop = trace_path(vx, vy, MODEL, start=(1.55, 3.55), goal=(4.05, 3.55))
    assert stop[-1, 0] < 3.1


def test_thin_and_trajectory_bound_the_points_and_keep_the_ends() -> None:
    pts = np.column_stack([np.arange(1000.0), np.zeros(1000)])
    out = thin(pts, 50)
    assert len(out) <= 50 and out[0] == [0.0, 0.0] and out[-1] == [999.0, 0.0]
    traj = Trajectory(spacing=0.02, most=100)
    for i in range(1000):
        traj.add(i * 0.01, 0.0)  # every second point is closer than the spacing
    assert len(traj.points) <= 101
    assert traj.points[0] == (0.0, 0.0) and traj.points[-1][0] == pytest.approx(9.98)
