"""The template-matching baseline (paper Sec. V.A)."""

from __future__ import annotations

import math

import numpy as np
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.image_codec import jpeg_roundtrip
from ispace_perception.templates import (
    TemplateConfig,
    detect_obstacles,
    disc_template,
    find_peaks,
    locate_ugv,
)
from ispace_sim.world import load_world


def test_disc_template_and_peaks():
    t = disc_template(20)
    assert t.shape == (20, 20) and t[10, 10] == 1.0 and t[0, 0] == 0.0
    response = np.zeros((30, 30), np.float32)
    response[5, 5], response[6, 6], response[20, 25] = 0.9, 0.8, 0.7
    peaks = find_peaks(response, threshold=0.5, min_separation=5)
    assert peaks == [(5, 5, np.float32(0.9)), (25, 20, np.float32(0.7))]


def test_locate_ugv_by_template():
    world = load_world('default')
    for pose in ((1.0, 1.0, 0.7), (3.0, 2.5, -2.0), (0.5, 0.5, 3.0)):
        img = jpeg_roundtrip(
            render_overhead(world, {'ugv0': pose}, config=RenderConfig(noise_std=3)), 50)
        found = locate_ugv(img, 0.0125)
        assert found is not None
        x, y, theta = found
        assert math.hypot(x - pose[0], y - pose[1]) <= 1.5 * 0.0125 * math.sqrt(2)
        assert abs(math.remainder(theta - pose[2], 2 * math.pi)) < math.radians(10)


def test_obstacles_reported_as_centres_with_safety_radius():
    world = load_world('default')
    img = render_overhead(world, {}, config=RenderConfig(noise_std=3))
    found = detect_obstacles(img, 0.0125, config=TemplateConfig(safety_radius=0.25))
    assert found and all(o.radius == 0.25 for o in found)
    for ob in world.obstacles:  # every obstacle is covered by some reported centre
        if ob.kind == 'circle':
            cx, cy = ob.center
            assert min(math.hypot(o.x - cx, o.y - cy) for o in found) < ob.radius
    # No centre on bare floor: each lies near an obstacle's centre or corner.
    anchors = [ob.center for ob in world.obstacles] + [
        tuple(p) for ob in world.obstacles for p in ob.vertices]
    for o in found:
        assert min(math.hypot(o.x - a[0], o.y - a[1]) for a in anchors) < 0.45


def test_disc_image_marks_the_pixels_within_r_safe() -> None:
    from ispace_perception.obstacle_discs import disc_image

    discs = disc_image((40, 60), np.array([10.0, 50.0]), np.array([20.0, 5.0]), radius_px=4.0)
    vv, uu = np.mgrid[0:40, 0:60]
    want = ((uu - 10) ** 2 + (vv - 20) ** 2 <= 16) | ((uu - 50) ** 2 + (vv - 5) ** 2 <= 16)
    assert np.array_equal(discs, want)
    assert not disc_image((8, 8), np.zeros(0), np.zeros(0), radius_px=3.0).any()


def test_template_discs_cover_the_obstacles_and_not_the_ugv() -> None:
    from ispace_camera.render import obstacle_mask, robot_mask
    from ispace_perception.obstacle_discs import template_frame

    world = load_world('cluttered')
    cfg = RenderConfig(noise_std=4)
    pose = {'ugv0': (0.35, 0.35, 0.0)}
    img = jpeg_roundtrip(render_overhead(world, pose, config=cfg), 65)
    result = template_frame(img, 0.0125, marker_id=0)
    truth = obstacle_mask(world, cfg)
    # r_safe (0.0875 m) covers the obstacles (README: 99.96 % on the packaged worlds) ...
    assert (result.edge_map & truth).sum() / truth.sum() > 0.995
    # ... the own body is no obstacle, and the grid is the edge map's (bottom row first)
    assert not (result.edge_map & robot_mask(world, pose, config=cfg)).any()
    assert np.array_equal(result.cells[::-1] == 100, result.edge_map)
    assert result.own is not None and math.hypot(result.own.x - 0.35, result.own.y - 0.35) < 0.02


def test_locate_ugv_respects_the_marker_id() -> None:
    from ispace_sim.world import parse_world

    world = parse_world({
        'name': 'two', 'workspace': {'width': 4.0, 'height': 3.0},
        'obstacles': [{'type': 'circle', 'center': [2.0, 1.5], 'radius': 0.3, 'color': 'red'}],
        'robots': [{'id': 'a', 'marker_id': 0, 'start': [1.0, 1.0, 0.5]},
                   {'id': 'b', 'marker_id': 1, 'start': [3.0, 2.2, -2.0]}]})
    img = jpeg_roundtrip(render_overhead(world, {'a': (1.0, 1.0, 0.5), 'b': (3.0, 2.2, -2.0)},
                                         config=RenderConfig(noise_std=3)), 65)
    for marker, (x, y, theta) in ((0, (1.0, 1.0, 0.5)), (1, (3.0, 2.2, -2.0))):
        found = locate_ugv(img, 0.0125, marker_id=marker)
        assert found is not None
        assert math.hypot(found[0] - x, found[1] - y) < 0.02
        assert abs(math.remainder(found[2] - theta, 2 * math.pi)) < math.radians(8)
    assert locate_ugv(img, 0.0125, marker_id=2) is None
