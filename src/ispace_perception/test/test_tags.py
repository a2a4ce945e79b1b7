"""Robots found by their tags: the pose of a tag, and tags drawn by the top-down renderer.

Through a tilted, distorted camera (true and calibrated): ``test_calibrate.py``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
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
