"""A 2 x 2 camera array fused into one grid: walls across seams, no seam edges, robots."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from ispace_camera.camera_array import render_array
from ispace_camera.render import RenderConfig, boundary_pixels, obstacle_mask, render_overhead
from ispace_common.camera_array import CameraArray, grid_views
from ispace_common.image_codec import jpeg_roundtrip
from ispace_perception.edge_map import EdgeMapConfig, process_frame
from ispace_perception.edges import EdgeConfig
from ispace_perception.mosaic import (
    WorkspaceGrid,
    array_frame,
    border_margin,
    fuse_edges,
    mosaic_image,
)
from ispace_perception.tags import tag_detector
from ispace_sim.world import World, WorldError, parse_world

ARRAY = grid_views(4.0, 3.0, 2, 2)
RES = max(v.resolution() for v in ARRAY.views)  # one cell per view pixel
GRID = WorkspaceGrid(width=4.0, height=3.0, resolution=RES)
CAMERA = RenderConfig(noise_std=2.0, gradient=0.3)
FAR = 0.12  # [m] JPEG ringing around an obstacle reaches ~10 cm: farther is no edge


def _world(obstacles: list[dict], robots: bool = False) -> World:
    doc: dict = {'workspace': {'width': 4.0, 'height': 3.0}, 'obstacles': obstacles}
    if robots:
        doc['robots'] = [{'id': 'ugv0', 'start': [0.5, 0.5, 0.0]}]
    return parse_world(doc)


def _frame(world: World, poses: dict, rng: np.random.Generator,
           array: CameraArray = ARRAY) -> np.ndarray:
    return jpeg_roundtrip(render_array(world, poses, array, config=CAMERA, rng=rng), 65)


def _seam_cells(array: CameraArray, grid: WorkspaceGrid, width_m: float) -> np.ndarray:
    """Cells within ``width_m`` of a view border inside the workspace, off its own border."""
    rows, cols = grid.shape
    x = (np.arange(cols) + 0.5) * grid.resolution
    y = (rows - 0.5 - np.arange(rows)) * grid.resolution
    xx, yy = np.meshgrid(x, y)
    out = np.zeros(grid.shape, bool)
    for view in array.views:
        x0, y0 = view.to_map(-0.5, view.height_px - 0.5)
        x1, y1 = view.to_map(view.width_px - 0.5, -0.5)
        inside = (xx >= x0 - width_m) & (xx <= x1 + width_m) & (yy >= y0 - width_m) & (
            yy <= y1 + width_m)
        for edge, far_side in ((x0, 0.0), (x1, 4.0)):
            if abs(edge - far_side) > 1e-6:
                out |= inside & (np.abs(xx - edge) <= width_m)
        for edge, far_side in ((y0, 0.0), (y1, 3.0)):
            if abs(edge - far_side) > 1e-6:
                out |= inside & (np.abs(yy - edge) <= width_m)
    off = 0.05  # [m] the workspace's own border has edges where a view's does
    return out & (xx > off) & (xx < 4.0 - off) & (yy > off) & (yy < 3.0 - off)


def _check_walls(world: World, edges: np.ndarray) -> tuple[int, int]:
    """(longest run of boundary cells with no edge within a cell, seam edges off obstacles).

    Seam edges: edges in the seam bands farther than ``FAR`` from every obstacle.
    """
    rows, cols = GRID.shape
    mask = obstacle_mask(world, RenderConfig(width_px=cols, height_px=rows))
    boundary = boundary_pixels(mask)
    near = cv2.dilate(edges.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    missed = (boundary & ~near).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(missed, connectivity=8)
    gap = int(stats[1:, cv2.CC_STAT_AREA].max()) if n > 1 else 0
    k = 2 * math.ceil(FAR / RES) + 1
    away = cv2.dilate(mask.astype(np.uint8), np.ones((k, k), np.uint8)) == 0
    seam = _seam_cells(ARRAY, GRID, 0.1)
    return gap, int((edges & away & seam).sum())


@pytest.mark.parametrize('seed', [11, 12, 13])
def test_a_wall_across_a_seam_has_no_gap_and_the_seams_draw_no_edge(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # a thin wall across the vertical seam and one across the horizontal, any slant
    walls = [{'type': 'rectangle', 'color': 'red', 'yaw': float(rng.uniform(-0.7, 0.7)),
              'center': [2.0 + float(rng.uniform(-0.25, 0.25)), float(rng.uniform(0.6, 0.9))],
              'size': [1.2, float(rng.uniform(0.03, 0.08))]},
             {'type': 'rectangle', 'color': 'blue',
              'yaw': math.pi / 2 + float(rng.uniform(-0.7, 0.7)),
              'center': [float(rng.uniform(2.8, 3.3)), 1.5 + float(rng.uniform(-0.2, 0.2))],
              'size': [1.2, float(rng.uniform(0.03, 0.08))]}]
    world = _world(walls)
    result = array_frame(_frame(world, {}, rng), ARRAY, GRID, marker_id=0)
    assert result.edge_map.shape == GRID.shape == (411, 549)
    gap, seam_edges = _check_walls(world, result.edge_map)
    assert gap <= 1
    assert seam_edges == 0


@pytest.mark.parametrize('seed', [21, 22])
def test_random_worlds_fuse_without_gaps_or_seam_edges(seed: int) -> None:
    rng = np.random.default_rng(seed)
    obstacles = []
    for i in range(5):
        colour = ['red', 'green', 'blue', 'orange', 'black'][i]
        centre = [float(rng.uniform(0.5, 3.5)), float(rng.uniform(0.5, 2.5))]
        if i % 2:
            obstacles.append({'type': 'circle', 'center': centre, 'color': colour,
                              'radius': float(rng.uniform(0.1, 0.3))})
        else:
            obstacles.append({'type': 'rectangle', 'center': centre, 'color': colour,
                              'yaw': float(rng.uniform(0, 3)),
                              'size': [float(rng.uniform(0.1, 1.0)),
                                       float(rng.uniform(0.05, 0.5))]})
    world = _world(obstacles)
    result = array_frame(_frame(world, {}, rng), ARRAY, GRID, marker_id=0)
    gap, seam_edges = _check_walls(world, result.edge_map)
    assert gap <= 1 and seam_edges == 0


def test_view_borders_draw_no_edge_but_the_workspace_border_does() -> None:
    # Edges along every side of every view (what a filter sees at an image's edge): only the
    # ones on the workspace's own border, where no other view sees better, are kept.
    framed = []
    for view in ARRAY.views:
        e = np.zeros((view.height_px, view.width_px), bool)
        e[[0, 1, -2, -1], :] = True
        e[:, [0, 1, -2, -1]] = True
        framed.append(e)
    fused = fuse_edges(framed, ARRAY, GRID, margin=border_margin(EdgeConfig()))
    assert not (fused & _seam_cells(ARRAY, GRID, 0.1)).any()
    assert fused[0, 5:-5].all() and fused[-1, 5:-5].all()  # the workspace's top and bottom
    assert fused[5:-5, 0].all() and fused[5:-5, -1].all()
    assert fused[5:-5, 5:-5].sum() == 0


CROSSINGS = [((1.8, 0.8), (1.0, 0.0)), ((3.0, 1.3), (0.0, 1.0)),
             ((1.75, 1.25), (1 / math.sqrt(2), 1 / math.sqrt(2)))]  # the four-view corner


@pytest.mark.parametrize(('start', 'direction'), CROSSINGS)
def test_a_robot_crossing_a_seam_keeps_its_id_and_a_continuous_pose(start, direction) -> None:
    rng = np.random.default_rng(int(1000 * start[0] + 100 * start[1]))
    world = _world([], robots=True)
    theta0 = float(rng.uniform(-math.pi, math.pi))
    offset = np.array(start) + rng.uniform(-0.05, 0.05, 2) * np.array(direction)[::-1]
    step = 0.006  # [m] per frame, less than a cell (0.73 cm)
    prev = None
    for k in range(70):  # 0.42 m: through both views' weight ramps
        p = offset + k * step * np.array(direction)
        pose = (float(p[0]), float(p[1]), theta0 + 0.003 * k)
        result = array_frame(_frame(world, {'ugv0': pose}, rng), ARRAY, GRID, marker_id=0)
        own = result.own
        assert own is not None and [r.marker_id for r in result.robots] == [0], pose
        est = np.array([own.x, own.y])
        assert np.hypot(*(est - p)) < RES  # within a cell of the truth
        assert abs((own.theta - pose[2] + math.pi) % (2 * math.pi) - math.pi) < math.radians(4)
        if prev is not None:
            excess = np.hypot(*((est - prev[0]) - (p - prev[1])))
            assert excess < RES, (k, pose)
        prev = (est, p)
        # the own footprint is cleared in grid space
        u, v = own.u, own.v
        r_cells = 0.2 / RES
        yy, xx = np.mgrid[:GRID.shape[0], :GRID.shape[1]]
        assert not result.edge_map[(xx - u) ** 2 + (yy - v) ** 2 < r_cells ** 2].any()


def test_array_pose_is_as_accurate_as_one_camera() -> None:
    rng = np.random.default_rng(31)
    world = _world([{'type': 'circle', 'center': [2.0, 1.5], 'radius': 0.2, 'color': 'green'}],
                   robots=True)
    err_array, err_single = [], []
    while len(err_array) < 12:
        pose = (float(rng.uniform(0.2, 3.8)), float(rng.uniform(0.2, 2.8)),
                float(rng.uniform(-math.pi, math.pi)))
        if math.hypot(pose[0] - 2.0, pose[1] - 1.5) < 0.4:
            continue
        arr = array_frame(_frame(world, {'ugv0': pose}, rng), ARRAY, GRID, marker_id=0).own
        one = process_frame(jpeg_roundtrip(render_overhead(world, {'ugv0': pose},
                                                           config=CAMERA, rng=rng), 65),
                            4.0 / 320, marker_id=0).own
        assert arr is not None and one is not None
        err_array.append(math.hypot(arr.x - pose[0], arr.y - pose[1]))
        err_single.append(math.hypot(one.x - pose[0], one.y - pose[1]))
    rms = math.sqrt(float(np.mean(np.square(err_array))))
    assert rms < 0.5 * RES  # sub-pixel of a view
    assert rms < 1.5 * math.sqrt(float(np.mean(np.square(err_single))))


def test_an_array_finds_robots_of_several_sizes_each_at_its_own() -> None:
    doc: dict = {'workspace': {'width': 4.0, 'height': 3.0}, 'obstacles': [],
                 'robots': [{'id': f'ugv{k}', 'marker_id': k, 'body_radius': r,
                             'start': [0.6 + 1.4 * k, 1.0, 0.0]}
                            for k, r in enumerate((0.12, 0.18, 0.09))]}
    world = parse_world(doc)
    poses = {'ugv0': (0.6, 1.0, 0.3), 'ugv1': (2.0, 1.6, -1.0), 'ugv2': (3.4, 2.2, 2.0)}
    frame = _frame(world, poses, np.random.default_rng(4))
    config = EdgeMapConfig(robot_radii=(0.12, 0.18, 0.09))
    found = array_frame(frame, ARRAY, GRID, marker_id=0, config=config).robots
    assert [r.marker_id for r in found] == [0, 1, 2]
    for r in found:
        x, y, _ = poses[f'ugv{r.marker_id}']
        assert math.hypot(r.x - x, r.y - y) < 0.02, r


def test_an_array_of_ideal_views_reads_tags_across_its_seams() -> None:
    doc: dict = {'workspace': {'width': 4.0, 'height': 3.0}, 'obstacles': [],
                 'markers': 'aruco_4x4_50', 'cameras': {'grid': [2, 2]},
                 'robots': [{'id': f'ugv{k}', 'marker_id': 7 * k,
                             'start': [0.6 + 1.4 * k, 1.0, 0.0]} for k in range(3)]}
    world = parse_world(doc)
    assert world.cameras is not None
    array = world.cameras
    grid = WorkspaceGrid(width=4.0, height=3.0,
                         resolution=max(v.resolution() for v in array.views))
    rng = np.random.default_rng(8)
    detector = tag_detector('aruco_4x4_50')
    for _ in range(4):  # the middle robot on or near the seams
        poses = {'ugv0': (0.6, 0.7, float(rng.uniform(-3, 3))),
                 'ugv1': (float(rng.uniform(1.8, 2.2)), float(rng.uniform(1.3, 1.7)),
                          float(rng.uniform(-3, 3))),
                 'ugv2': (3.4, 2.3, float(rng.uniform(-3, 3)))}
        frame = jpeg_roundtrip(render_array(world, poses, array, config=CAMERA, rng=rng), 65)
        found = array_frame(frame, array, grid, marker_id=0, tags=detector).robots
        assert [r.marker_id for r in found] == [0, 7, 14]
        for r, (x, y, theta) in zip(found, poses.values(), strict=True):
            assert math.hypot(r.x - x, r.y - y) < 0.01, r
            assert abs((r.theta - theta + math.pi) % (2 * math.pi) - math.pi) < 0.06, r
    # one view alone gives too few pixels a module: the world is refused, saying so
    doc['cameras'] = {'grid': [1, 1]}
    with pytest.raises(WorldError, match='the camera array'):
        parse_world(doc)


def test_mosaic_image_is_the_workspace_seen_from_above() -> None:
    world = _world([{'type': 'rectangle', 'center': [2.0, 1.5], 'size': [1.0, 0.4],
                     'color': 'red', 'yaw': 0.4}])
    rng = np.random.default_rng(5)
    tiled = render_array(world, {}, ARRAY, config=RenderConfig(), rng=rng)
    rows, cols = GRID.shape
    picture = mosaic_image(tiled, ARRAY, GRID.shape, RES)
    truth = render_overhead(world, {}, config=RenderConfig(width_px=cols, height_px=rows))
    assert picture.shape == truth.shape
    diff = np.abs(picture.astype(int) - truth.astype(int)).mean(axis=2)
    assert np.median(diff) < 8 and np.percentile(diff, 99) < 60
