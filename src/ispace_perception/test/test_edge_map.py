"""A UGV's edge map: own footprint cleared, other robots kept, grid conventions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from ispace_camera.render import RenderConfig, render_overhead, resolution_of
from ispace_common.geometry import cell_to_map, map_to_pixel, pixel_to_map
from ispace_common.image_codec import jpeg_roundtrip
from ispace_perception.edge_map import (
    OCCUPIED,
    EdgeMapConfig,
    clear_disc,
    occupancy_cells,
    process_frame,
)
from ispace_sim.world import Obstacle, RobotSpec, load_world


def _ring_count(edges, u, v, r0, r1) -> int:
    vv, uu = np.nonzero(edges)
    d = np.hypot(uu - u, vv - v)
    return int(((d >= r0) & (d <= r1)).sum())


def test_own_disc_cleared_and_other_robots_stay():
    world = load_world('default')
    robots = {'ugv0': (0, (0.5, 0.5, 0.3)), 'ugv1': (1, (2.0, 1.2, -1.0)),
              'ugv2': (2, (3.5, 2.6, 2.0))}
    specs = tuple(RobotSpec(rid, mid, pose) for rid, (mid, pose) in robots.items())
    w = dataclasses.replace(world, robots=specs)
    cfg = RenderConfig(noise_std=3.0, gain=0.8)
    poses = {k: p for k, (_, p) in robots.items()}
    img = jpeg_roundtrip(render_overhead(w, poses, config=cfg), 50)
    res = resolution_of(world, cfg)
    config = EdgeMapConfig()
    result = process_frame(img, res, marker_id=0, config=config)
    assert result.own is not None and result.own.marker_id == 0
    assert [r.marker_id for r in result.robots] == [0, 1, 2]
    r_px = 0.12 / res
    clear_px = (0.12 + config.footprint_margin) / res
    u0, v0 = map_to_pixel(0.5, 0.5, res, cfg.height_px)
    assert _ring_count(result.edge_map, u0, v0, 0.0, clear_px) == 0
    for mid in (1, 2):
        x, y, _ = robots[f'ugv{mid}'][1]
        u, v = map_to_pixel(x, y, res, cfg.height_px)
        # The rim of each other robot is an obstacle: most of its circumference has edges.
        rim = _ring_count(result.edge_map, u, v, r_px - 1.5, r_px + 1.5)
        assert rim >= 0.7 * 2 * math.pi * r_px
    # The other robots' maps clear their own disc and keep robot 0.
    other = process_frame(img, res, marker_id=1, config=config)
    assert _ring_count(other.edge_map, u0, v0, r_px - 1.5, r_px + 1.5) >= 0.7 * 2 * math.pi * r_px


def test_missing_robot_keeps_every_edge():
    world = load_world('default')
    cfg = RenderConfig(noise_std=3.0)
    img = render_overhead(world, {}, config=cfg)
    result = process_frame(img, resolution_of(world, cfg), marker_id=0)
    assert result.own is None and result.robots == []
    assert result.edge_map.any()


def test_grid_conventions_known_obstacle():
    """A square obstacle around image pixel (u, v) = (40, 30) lands in grid row H-1-v, col u.

    The frame is 320 x 240; the cell's centre has the map coordinates of that pixel.
    """
    cfg = RenderConfig()
    res = 0.0125
    u, v = 40, 30
    x, y = pixel_to_map(u, v, res, cfg.height_px)
    half = 5 * res
    square = np.array([[x - half, y - half], [x + half, y - half], [x + half, y + half],
                       [x - half, y + half]])
    world = dataclasses.replace(load_world('empty'), floor_texture=0.0, robots=(),
                                obstacles=(Obstacle('rectangle', (0, 0, 0), vertices=square,
                                                   center=(x, y)),))
    img = render_overhead(world, {}, config=cfg)
    result = process_frame(img, res, marker_id=0)
    cells = result.cells
    assert cells.dtype == np.int8 and set(np.unique(cells)) <= {0, OCCUPIED}
    rows, cols = np.nonzero(cells == OCCUPIED)
    # The edges ring the square: their centre is the obstacle's cell (H-1-v, u).
    assert abs(rows.mean() - (cfg.height_px - 1 - v)) < 0.5
    assert abs(cols.mean() - u) < 0.5
    cx, cy = cell_to_map(rows.mean(), cols.mean(), res)
    assert abs(cx - x) < res / 2 and abs(cy - y) < res / 2
    assert np.array_equal(cells[::-1] == OCCUPIED, result.edge_map)


def test_clear_disc():
    mask = np.zeros((21, 21), bool)
    mask[10, :] = True
    cleared = clear_disc(mask, 10.0, 10.0, radius_px=3.0)
    assert cleared[10, :7].all() and not cleared[10, 7:14].any() and cleared[10, 14:].all()
    assert mask[10, 10]  # a copy
    assert np.array_equal(occupancy_cells(mask[::-1].copy())[10], np.full(21, OCCUPIED))


def test_a_robot_lost_for_a_frame_is_cleared_where_it_was_last_seen():
    """Its own outline must not seal it in: the planner would call every goal unreachable."""
    import cv2

    world = load_world('empty')
    cfg = RenderConfig()
    res = resolution_of(world, cfg)
    pose = (2.0, 1.5, 0.3)
    seen = process_frame(render_overhead(world, {'ugv0': pose}, config=cfg), res, marker_id=0)
    assert seen.own is not None
    # The next frame hides the marker's discs (a glare, say): the body's outline is left.
    img = render_overhead(world, {'ugv0': pose}, config=cfg)
    u, v = map_to_pixel(pose[0], pose[1], res, cfg.height_px)
    cv2.circle(img, (round(float(u)), round(float(v))), 8, (40, 40, 40), -1)
    r_px = 0.12 / res
    lost = process_frame(img, res, marker_id=0)
    assert lost.own is None and _ring_count(lost.edge_map, u, v, 0.0, 1.5 * r_px) > 20
    held = process_frame(img, res, marker_id=0, last_seen=seen.own)
    assert held.own is None  # no pose is made up
    assert _ring_count(held.edge_map, u, v, 0.0, 1.5 * r_px) == 0
