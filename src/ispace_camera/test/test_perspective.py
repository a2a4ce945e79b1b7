"""The 3-D render through a lens: surfaces where the camera model projects them.

Each check compares the image with the camera model's own projection of a known point, so
the renderer and the model (which calibration and perception will use) agree.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_camera.perspective import draw_scene_3d, render_camera
from ispace_camera.render import RenderConfig
from ispace_common.camera_model import CameraModel, top_down
from ispace_sim.world import CameraSpec, parse_world

from ispace_common import markers

RED, BLUE = (200, 40, 40), (40, 70, 200)  # RGB, as in world files


def _world(obstacles: list[dict], robots: list[dict] | None = None):
    return parse_world({'workspace': {'width': 4.0, 'height': 3.0},
                        'floor': {'texture': 0.0}, 'obstacles': obstacles,
                        'robots': robots or []})


def _tilted(distortion: tuple[float, ...] = (0.0,) * 5) -> CameraModel:
    return CameraModel(width_px=960, height_px=720, position=(2.0, -0.3, 3.0),
                       look_at=(2.0, 1.5), fov_deg=85.0, distortion=distortion)


def _centroid(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 12) -> np.ndarray:
    bgr = np.array(rgb[::-1])
    rows, cols = np.nonzero(np.abs(img.astype(int) - bgr).max(axis=2) <= tol)
    assert rows.size > 0, rgb
    return np.array([cols.mean(), rows.mean()])


@pytest.mark.parametrize('distortion', [(0.0,) * 5, (-0.25, 0.05, 0.0, 0.0, 0.0)])
def test_a_box_top_is_drawn_where_the_model_projects_it(distortion: tuple[float, ...]) -> None:
    world = _world([{'type': 'rectangle', 'center': [0.9, 2.3], 'size': [0.3, 0.3],
                     'color': 'red', 'height': 0.4}])
    cam = _tilted(distortion)
    img = draw_scene_3d(world, cam, {})
    # the top's pixels are the red ones (the sides are shaded darker)
    top = cam.project([[0.9, 2.3, 0.4]])[0]
    assert np.linalg.norm(_centroid(img, RED, tol=6) - top) < 1.0
    # and not where the top would be without height (the parallax of a 0.4 m box)
    floor = cam.project([[0.9, 2.3, 0.0]])[0]
    assert np.linalg.norm(top - floor) > 10.0


def test_a_tall_box_hides_a_robot_behind_it_and_not_one_in_front() -> None:
    robots = [{'id': 'ugv0', 'marker_id': 0, 'start': [2.0, 2.6, 0.0]},
              {'id': 'ugv1', 'marker_id': 1, 'start': [2.0, 1.2, 0.0]}]
    world = _world([{'type': 'rectangle', 'center': [2.0, 2.05], 'size': [1.2, 0.3],
                     'color': 'blue', 'height': 1.5}], robots)
    img = draw_scene_3d(world, _tilted(), {'ugv0': (2.0, 2.6, 0.0), 'ugv1': (2.0, 1.2, 0.0)})
    behind = markers.MARKER_PALETTE_BGR[0]
    front = markers.MARKER_PALETTE_BGR[1]
    assert (np.abs(img.astype(int) - behind).max(axis=2) <= 10).sum() == 0
    assert (np.abs(img.astype(int) - front).max(axis=2) <= 10).sum() > 20


def test_the_marker_is_seen_on_the_robot_s_top_at_its_height() -> None:
    robots = [{'id': 'ugv0', 'marker_id': 2, 'start': [0.8, 0.7, 0.0], 'marker_height': 0.25}]
    world = _world([], robots)
    cam = _tilted((-0.2, 0.0, 0.0, 0.0, 0.0))
    theta = math.radians(30)
    img = draw_scene_3d(world, cam, {'ugv0': (0.8, 0.7, theta)})
    r = 0.12
    centre = np.array([0.8, 0.7]) + markers.ID_OFFSET * r * np.array([math.cos(theta),
                                                                        math.sin(theta)])
    expected = cam.project([[centre[0], centre[1], 0.25]])[0]
    rgb = markers.MARKER_PALETTE_BGR[2][::-1]
    assert np.linalg.norm(_centroid(img, rgb, tol=10) - expected) < 0.6


def test_straight_down_through_an_ideal_lens_the_floor_fills_the_image() -> None:
    world = _world([])
    img = draw_scene_3d(world, top_down(4.0, 3.0, 320, 240), {})
    floor = np.array(world.floor_bgr)
    assert np.abs(img.astype(int) - floor).max() <= 1  # no border, nothing outside


def test_vignetting_darkens_the_corners_and_flicker_changes_each_frame_s_exposure() -> None:
    world = _world([])
    cam = top_down(4.0, 3.0, 320, 240)
    config = RenderConfig(width_px=320, height_px=240)
    rng = np.random.default_rng(3)
    dim = render_camera(world, CameraSpec(model=cam, vignetting=0.4), {}, config=config,
                        rng=rng).astype(float)
    assert dim[0, 0].mean() / dim[120, 160].mean() == pytest.approx(0.6, abs=0.02)
    spec = CameraSpec(model=cam, exposure_flicker=0.05)
    means = [render_camera(world, spec, {}, config=config, rng=rng).mean() for _ in range(40)]
    assert np.std(means) / np.mean(means) == pytest.approx(0.05, rel=0.4)
