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
