"""The pinhole-with-distortion camera: its frame, its projection and its rays agree."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_common.camera_model import CameraModel, top_down


def _tilted(**kw: object) -> CameraModel:
    args: dict = dict(width_px=640, height_px=480, position=(2.0, -0.2, 3.0),
                      look_at=(2.0, 1.5), fov_deg=80.0)
    args.update(kw)
    return CameraModel(**args)


def test_straight_down_sees_the_map_as_the_top_down_image_does() -> None:
    cam = top_down(4.0, 3.0, 320, 240)
    assert cam.tilt_deg == pytest.approx(0.0, abs=1e-9)
    uv = cam.project([[2.0, 1.5, 0.0], [3.0, 1.5, 0.0], [2.0, 2.5, 0.0], [4.0, 1.5, 0.0]])
    assert uv[0] == pytest.approx([159.5, 119.5])  # the centre of the image
    assert uv[1, 0] > uv[0, 0] and uv[1, 1] == pytest.approx(uv[0, 1])  # +x is +u
    assert uv[2, 1] < uv[0, 1] and uv[2, 0] == pytest.approx(uv[0, 0])  # +y is -v
    assert uv[3, 0] == pytest.approx(319.5)  # the workspace's right side: the image's
    assert cam.depth([[2.0, 1.5, 0.0], [2.0, 1.5, 1.0]]) == pytest.approx([3.0, 2.0])


def test_tilt_is_the_angle_of_the_axis_from_the_vertical_and_look_at_is_on_it() -> None:
    cam = _tilted()
    assert cam.tilt_deg == pytest.approx(math.degrees(math.atan2(1.7, 3.0)))
    assert cam.project([[2.0, 1.5, 0.0]])[0] == pytest.approx([319.5, 239.5])
    # no roll: a vertical line of the map through the axis stays a vertical image line
    uv = cam.project([[2.0, 0.5, 0.0], [2.0, 2.5, 0.0]])
    assert uv[:, 0] == pytest.approx([319.5, 319.5])
    assert uv[0, 1] > uv[1, 1]  # nearer the camera (smaller y) is lower in the image


@pytest.mark.parametrize('distortion', [(0.0,) * 5, (-0.25, 0.05, 0.001, -0.001, 0.0)])
def test_every_pixel_s_ray_meets_the_plane_where_the_pixel_projects_from(
        distortion: tuple[float, ...]) -> None:
    cam = _tilted(distortion=distortion)
    for z in (0.0, 0.1):
        x, y, hit = cam.plane_points(z)
        assert hit.all()
        rows, cols = np.mgrid[0:480:37, 0:640:41]
        pts = np.stack([x[rows, cols].ravel(), y[rows, cols].ravel(),
                        np.full(rows.size, z)], axis=-1)
        uv = cam.project(pts)
        assert np.abs(uv[:, 0] - cols.ravel()).max() < 0.02
        assert np.abs(uv[:, 1] - rows.ravel()).max() < 0.02


def test_barrel_distortion_pulls_the_corners_in() -> None:
    plain, barrel = _tilted(), _tilted(distortion=(-0.25, 0.0, 0.0, 0.0, 0.0))
    corner = [[0.3, 2.8, 0.0]]
    centre = np.array([319.5, 239.5])
    assert np.linalg.norm(barrel.project(corner)[0] - centre) < np.linalg.norm(
        plain.project(corner)[0] - centre)
    assert barrel.distorted and not plain.distorted


def test_a_camera_below_the_floor_or_with_a_wild_field_of_view_is_refused() -> None:
    with pytest.raises(ValueError, match='above the floor'):
        _tilted(position=(2.0, 1.5, 0.0))
    with pytest.raises(ValueError, match='fov_deg'):
        _tilted(fov_deg=179.0)
