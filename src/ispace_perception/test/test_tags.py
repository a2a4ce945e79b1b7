"""Robots found by their tags through a tilted, distorted camera: right ids, exact poses."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from ispace_camera.perspective import render_camera
from ispace_camera.render import RenderConfig
from ispace_perception.tags import tag_detector, tag_pose, tag_poses
from ispace_sim.world import parse_world

# the camera: 1280 x 960, 20 degrees of tilt, k1 = -0.25; noise, blur, flicker on
CAMERA = {'width_px': 1280, 'height_px': 960, 'position': [2.0, 0.41, 3.0],
          'look_at': [2.0, 1.5], 'fov_deg': 75.0, 'distortion': [-0.25, 0.05, 0.0, 0.0, 0.0],
          'noise': 3.0, 'blur_px': 0.8, 'vignetting': 0.2, 'exposure_flicker': 0.05}


def _twelve(kind: str) -> dict:
    robots = [{'id': f'ugv{k}', 'marker_id': k, 'start': [0.5 + i, 0.5 + j, 0.0]}
              for k, (j, i) in enumerate((j, i) for j in range(3) for i in range(4))]
    return {'workspace': {'width': 4.0, 'height': 3.0}, 'markers': kind, 'camera': CAMERA,
            'robots': robots}


def test_the_pose_of_a_tag_is_its_centre_and_the_way_its_top_edge_faces() -> None:
    square = np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])  # top edge at x = 1
    assert tag_pose(square) == pytest.approx((0.5, 0.5, 0.0))
    turned = square @ np.array([[0.0, 1.0], [-1.0, 0.0]])  # a quarter turn to the left
    assert tag_pose(turned)[2] == pytest.approx(math.pi / 2)


@pytest.mark.parametrize('kind', ['aruco_4x4_50', 'apriltag_36h11'])
def test_twelve_tagged_robots_are_found_with_their_ids_and_poses(kind: str) -> None:
    world = parse_world(_twelve(kind))
    spec = world.camera
    assert spec is not None and spec.model.tilt_deg == pytest.approx(20.0, abs=0.1)
    config = RenderConfig(width_px=1280, height_px=960, noise_std=spec.noise,
                          blur_sigma=spec.blur_px)
    detector = tag_detector(kind)
    rng = np.random.default_rng(28)
    errors, headings = [], []
    for _ in range(17):  # 204 random poses
        poses = {r.id: (r.start[0] + rng.uniform(-0.3, 0.3), r.start[1] + rng.uniform(-0.3, 0.3),
                        rng.uniform(-math.pi, math.pi)) for r in world.robots}
        grey = cv2.cvtColor(render_camera(world, spec, poses, config=config, rng=rng),
                            cv2.COLOR_BGR2GRAY)
        found = tag_poses(grey, detector, lambda c: spec.model.to_plane(c, 0.10))
        assert set(found) == {r.marker_id for r in world.robots}  # every one, none confused
        for r in world.robots:
            x, y, theta = poses[r.id]
            gx, gy, gt = found[r.marker_id]
            errors.append(math.hypot(gx - x, gy - y))
            headings.append((gt - theta + math.pi) % (2 * math.pi) - math.pi)
    assert math.sqrt(np.mean(np.square(errors))) <= 0.01  # [m] RMS
    assert math.degrees(math.sqrt(np.mean(np.square(headings)))) <= 1.0  # RMS


def test_the_top_down_renderer_draws_the_same_tags_where_the_robots_are() -> None:
    from ispace_camera.render import render_overhead
    from ispace_common.geometry import pixel_to_map

    doc = _twelve('aruco_4x4_50')
    camera = dict(doc.pop('camera'))
    world = parse_world({**doc, 'camera': {**camera, 'position': [2.0, 1.5, 3.0],
                                           'look_at': [2.0, 1.5]}})
    poses = {r.id: (r.start[0] + 0.1, r.start[1] - 0.05, 0.3 * k)
             for k, r in enumerate(world.robots)}
    img = render_overhead(world, poses, config=RenderConfig(width_px=1280, height_px=960))
    res = 4.0 / 1280

    def to_floor(c: np.ndarray) -> np.ndarray:
        x, y = pixel_to_map(c[:, 0], c[:, 1], res, 960)
        return np.stack([x, y], axis=-1)

    found = tag_poses(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), tag_detector('aruco_4x4_50'),
                      to_floor)
    assert set(found) == set(range(12))
    for r in world.robots:
        x, y, theta = poses[r.id]
        gx, gy, gt = found[r.marker_id]
        assert math.hypot(gx - x, gy - y) < 0.003
        assert abs((gt - theta + math.pi) % (2 * math.pi) - math.pi) < math.radians(1.0)
