"""Robot poses from the top marker on rendered frames: accuracy, ids, false positives."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
from ispace_camera.render import (
    RenderConfig,
    obstacle_mask,
    render_overhead,
    resolution_of,
)
from ispace_common.image_codec import jpeg_roundtrip
from ispace_perception.localise import PALETTE_HUES_DEG, classify_hue, detect_robots
from ispace_sim.world import RobotSpec, load_world

VARIATIONS = (
    dict(noise_std=4.0),
    dict(gain=0.5, gamma=1.6, noise_std=3.0),
    dict(gain=0.5, gamma=0.6, noise_std=3.0),
    dict(gain=1.5, gamma=0.6, noise_std=3.0),
    dict(gain=1.5, gamma=1.6, noise_std=3.0),
    dict(gradient=0.8, noise_std=3.0),
    dict(gradient=0.8, gain=0.6, gamma=1.4, noise_std=3.0),
)


def _free_pose(world, cfg, rng) -> tuple[float, float, float]:
    """A pose whose body (plus 2 cm) touches no obstacle, at a random heading."""
    res = resolution_of(world, cfg)
    grow = math.ceil(0.14 / res)
    blocked = cv2.dilate(obstacle_mask(world, cfg).astype(np.uint8),
                         np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)) > 0
    while True:
        x = rng.uniform(0.15, world.width - 0.15)
        y = rng.uniform(0.15, world.height - 0.15)
        u, v = int(x / res), int(cfg.height_px - y / res)
        if not blocked[min(v, cfg.height_px - 1), min(u, cfg.width_px - 1)]:
            return x, y, rng.uniform(-math.pi, math.pi)


def _render(world, robots: dict[str, tuple[int, tuple[float, float, float]]], cfg):
    specs = tuple(RobotSpec(rid, mid, pose) for rid, (mid, pose) in robots.items())
    w = dataclasses.replace(world, robots=specs)
    poses = {rid: pose for rid, (_, pose) in robots.items()}
    return jpeg_roundtrip(render_overhead(w, poses, config=cfg), 50)


def test_palette_hues_are_told_apart():
    for i, hue in enumerate(PALETTE_HUES_DEG):
        assert classify_hue(hue + 10.0, 25.0) == i
    assert classify_hue(PALETTE_HUES_DEG[0] + 30.0, 20.0) is None


def test_pose_accuracy_random_sample():
    rng = np.random.default_rng(3)
    pos_err, head_err = [], []
    for k in range(56):
        world = load_world(('default', 'cluttered', 'empty', 'barrier')[k % 4])
        cfg = RenderConfig(**VARIATIONS[k % len(VARIATIONS)], seed=k)
        pose = _free_pose(world, cfg, rng)
        mid = int(rng.integers(0, 5))
        img = _render(world, {'r': (mid, pose)}, cfg)
        found = detect_robots(img, resolution_of(world, cfg))
        assert [d.marker_id for d in found] == [mid], (k, pose, cfg)
        d = found[0]
        pos_err.append(math.hypot(d.x - pose[0], d.y - pose[1]))
        head_err.append(math.remainder(d.theta - pose[2], 2 * math.pi))
    pos_rms = math.sqrt(np.mean(np.square(pos_err)))
    head_rms = math.degrees(math.sqrt(np.mean(np.square(head_err))))
    assert pos_rms <= 0.0125, pos_rms
    assert head_rms <= 3.0, head_rms


def test_five_robots_in_one_frame_are_told_apart():
    world = load_world('empty')
    cfg = RenderConfig(noise_std=3.0, gain=0.8, gradient=0.5)
    poses = {f'ugv{i}': (i, (0.6 + 0.7 * i, 0.8 + 0.35 * i, 1.3 * i - 2.0)) for i in range(5)}
    found = detect_robots(_render(world, poses, cfg), resolution_of(world, cfg))
    assert [d.marker_id for d in found] == [0, 1, 2, 3, 4]
    for d in found:
        _, (x, y, th) = poses[f'ugv{d.marker_id}']
        assert math.hypot(d.x - x, d.y - y) < 0.0125
        assert abs(math.remainder(d.theta - th, 2 * math.pi)) < math.radians(6)


@pytest.mark.parametrize('world_name', ('default', 'cluttered', 'barrier'))
def test_no_robot_no_detection(world_name):
    world = load_world(world_name)
    for variation in VARIATIONS:
        cfg = RenderConfig(**variation)
        img = _render(world, {}, cfg)
        assert detect_robots(img, resolution_of(world, cfg)) == []


def test_robot_next_to_an_obstacle_of_its_id_colour():
    world = load_world('default')  # a red rectangle spans x 1.15 .. 1.45 m
    cfg = RenderConfig(noise_std=3.0)
    pose = (1.62, 1.0, math.pi)  # body 5 cm from the red obstacle, id disc towards it
    found = detect_robots(_render(world, {'r': (0, pose)}, cfg), resolution_of(world, cfg))
    assert [d.marker_id for d in found] == [0]
    assert math.hypot(found[0].x - pose[0], found[0].y - pose[1]) < 0.0125


def test_640x480():
    world = load_world('default')
    cfg = RenderConfig(width_px=640, height_px=480, noise_std=3.0)
    pose = (2.9, 2.6, 0.4)
    found = detect_robots(_render(world, {'r': (3, pose)}, cfg), resolution_of(world, cfg))
    assert [d.marker_id for d in found] == [3]
    assert math.hypot(found[0].x - pose[0], found[0].y - pose[1]) < 0.00625


@pytest.mark.parametrize('pose', [
    (2.93057, 2.27779, 0.39656),  # against the red square (id 0 is red as well)
    (1.58677, 1.44403, 1.31748),  # against the orange triangle
    (1.67140, 1.79786, 0.03088),  # against the teal rectangle
    (2.98377, 2.35624, 0.92520),  # between the red square and the orange disc
    (1.198, 0.6, 2.4),  # against the red block's side
])
@pytest.mark.parametrize('quality', [None, 50])
def test_robot_touching_a_coloured_obstacle_is_found(pose: tuple[float, float, float],
                                                     quality: int | None) -> None:
    """Saturated obstacles are dark in the min channel: a touching body must not merge."""
    from ispace_camera.render import RenderConfig, render_overhead
    from ispace_sim.world import load_world

    world = load_world('cluttered')  # poses where a closed-loop run once lost the robot
    img = render_overhead(world, {'ugv0': pose}, config=RenderConfig())
    if quality is not None:
        img = jpeg_roundtrip(img, quality)
    found = [d for d in detect_robots(img, 4.0 / 320) if d.marker_id == 0]
    assert found, 'robot not found'
    d = found[0]
    assert math.hypot(d.x - pose[0], d.y - pose[1]) < 0.0125
    assert abs((d.theta - pose[2] + math.pi) % (2 * math.pi) - math.pi) < math.radians(3)
