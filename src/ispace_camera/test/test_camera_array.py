"""Camera arrays: grid views, calibration files and their refusals, views rendered true."""

from __future__ import annotations

import math
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
import yaml
from ispace_camera.camera_array import draw_array, render_array
from ispace_camera.render import RenderConfig
from ispace_common.camera_array import (
    CalibrationError,
    CameraArray,
    CameraView,
    array_document,
    grid_views,
    load_calibration,
    parse_array,
    write_calibration,
)
from ispace_sim.world import WorldError, load_world, parse_world

from ispace_common import markers


def _rotated_view(angle: float, tilt: float = 0.0) -> CameraView:
    """A view 1.5 m x 1.1 m around (2, 1.5) turned by ``angle``, with a perspective ``tilt``."""
    s = 320 / 1.6
    c, n = math.cos(angle), math.sin(angle)
    # map -> centred metres turned -> pixels (v down), then a mild perspective row
    rot = np.array([[c, n, 0.0], [n, -c, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, -2.0], [0.0, 1.0, -1.5], [0.0, 0.0, 1.0]])
    h = np.array([[s, 0.0, 159.5], [0.0, s, 119.5], [0.0, 0.0, 1.0]]) @ rot
    h[2] += np.array([tilt, 0.5 * tilt, -tilt * 2.0 - 0.75 * tilt])  # keeps w ~ 1 near centre
    return CameraView(name=f'rot{angle:.2f}', width_px=320, height_px=240,
                      homography=tuple(tuple(float(x) for x in row) for row in h))


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_grid_views_cover_the_workspace_with_the_overlap(seed: int) -> None:
    rng = np.random.default_rng(seed)
    width, height = float(rng.uniform(2, 12)), float(rng.uniform(2, 9))
    cols, rows = int(rng.integers(1, 4)), int(rng.integers(1, 4))
    overlap = float(rng.uniform(0.2, 0.6))
    array = grid_views(width, height, cols, rows, overlap=overlap)
    assert len(array.views) == cols * rows and array.tiled_size == (320 * cols, 240 * rows)
    spans = []
    for view in array.views:
        x, y = view.to_map([-0.5, 319.5], [239.5, -0.5])  # image corners
        spans.append((x[0], x[1], y[0], y[1]))
        assert x[1] - x[0] == pytest.approx(320 * view.resolution())  # square pixels
        assert y[1] - y[0] == pytest.approx(240 * view.resolution())
    xs = sorted({(round(a, 9), round(b, 9)) for a, b, _, _ in spans})
    ys = sorted({(round(a, 9), round(b, 9)) for _, _, a, b in spans})
    assert xs[0][0] <= 1e-9 and xs[-1][1] >= width - 1e-9
    assert ys[0][0] <= 1e-9 and ys[-1][1] >= height - 1e-9
    for lo, hi in pairwise(xs):
        assert lo[1] - hi[0] >= overlap - 1e-9  # neighbours share the band
    for lo, hi in pairwise(ys):
        assert lo[1] - hi[0] >= overlap - 1e-9
    # the first tile is the top-left view
    x0, y0 = array.views[0].to_map(0.0, 0.0)
    assert x0 < width / 2 + 1e-9 and y0 > height / 2 - 1e-9


def test_calibration_round_trip_keeps_every_bit(tmp_path: Path) -> None:
    grid = grid_views(4.0, 3.0, 2, 2)
    array = CameraArray(views=(*grid.views, _rotated_view(0.7, tilt=1e-3)), columns=3)
    path = tmp_path / 'cameras.yaml'
    write_calibration(path, array)
    again = load_calibration(path)
    assert again == array
    assert again.tiled_size == (960, 480)
    tiles = array.split(np.arange(480 * 960).reshape(480, 960))
    assert tiles[4][0, 0] == 240 * 960 + 320  # view 4: tile row 1, column 1


def _doc() -> dict:
    return array_document(grid_views(4.0, 3.0, 2, 2))


def _bad(doc: dict, edit) -> dict:
    edit(doc)
    return doc


BAD_DOCS = [
    (lambda d: d['views'][1].pop('homography'), 'views[1].homography: missing'),
    (lambda d: d['views'][0]['homography'][1].__setitem__(0, float('nan')),
     'views[0].homography'),
    (lambda d: d['views'][0].__setitem__('homography', [[1, 2, 3], [2, 4, 6], [0, 0, 1]]),
     'views[0].homography: singular'),
    (lambda d: d['views'][0].__setitem__('homography', [[100, 0, 0], [0, 100, 0], [1, 0, -1]]),
     'views[0].homography: the image'),
    (lambda d: d['views'][1].__setitem__('width_px', 8), 'views[1].width_px'),
    (lambda d: d['views'][1].__setitem__('height_px', 200), 'views[1].width_px: every view'),
    (lambda d: d['views'][1].__setitem__('name', d['views'][0]['name']), 'views[1].name'),
    (lambda d: d.__setitem__('columns', 5), 'columns'),
    (lambda d: d.__setitem__('lens', 'fisheye'), 'lens: unknown field'),
    (lambda d: d['views'][0].__setitem__('focus', 1), 'views[0].focus: unknown field'),
    (lambda d: d.__setitem__('views', []), 'views: expected a non-empty list'),
]


@pytest.mark.parametrize(('edit', 'message'), BAD_DOCS)
def test_a_bad_calibration_is_refused_naming_the_field(tmp_path: Path, edit, message) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(_bad(_doc(), edit)))
    with pytest.raises(CalibrationError, match=f'calibration {path}: ') as info:
        load_calibration(path)
    assert message in str(info.value)


def test_unreadable_calibration_and_bad_world_cameras_are_refused(tmp_path: Path) -> None:
    path = tmp_path / 'x.yaml'
    path.write_text('views: [unclosed')
    with pytest.raises(CalibrationError, match='cannot read'):
        load_calibration(path)
    with pytest.raises(CalibrationError, match='document: expected a mapping'):
        parse_array([1, 2])
    base = {'workspace': {'width': 4.0, 'height': 3.0}}
    with pytest.raises(WorldError, match=r'cameras\.grid'):
        parse_world({**base, 'cameras': {'grid': [2, 9]}})
    with pytest.raises(WorldError, match=r'cameras\.grid: in a 2 x 2 array'):
        parse_world({**base, 'cameras': {'grid': [2, 2], 'overlap': 5.0}})
    with pytest.raises(WorldError, match=r'cameras\.overlap'):
        parse_world({**base, 'cameras': {'grid': [2, 2], 'overlap': -1}})
    with pytest.raises(WorldError, match=r'cameras\.views\[0\]\.homography: missing'):
        parse_world({**base, 'cameras': {'views': [{'name': 'a', 'width_px': 320,
                                                     'height_px': 240}]}})
    world = parse_world({**base, 'cameras': {'grid': [3, 2], 'overlap': 0.4}})
    assert world.cameras is not None and len(world.cameras.views) == 6
    listed = parse_world({**base, 'cameras': _doc()})
    assert listed.cameras == grid_views(4.0, 3.0, 2, 2)
    assert parse_world(base).cameras is None


def _marker_centre(img: np.ndarray) -> tuple[float, float]:
    """(u, v) of the robot centre from the colour centroids of its two marker discs."""
    def centroid(bgr: tuple[int, int, int]) -> np.ndarray:
        dist = np.abs(img.astype(int) - np.array(bgr)).sum(axis=2)
        weight = np.clip(1.0 - dist / 120.0, 0.0, 1.0)
        yy, xx = np.mgrid[: img.shape[0], : img.shape[1]]
        return np.array([(weight * xx).sum(), (weight * yy).sum()]) / weight.sum()

    rear = centroid(markers.MARKER_PALETTE_BGR[0])
    front = centroid(markers.HEADING_BGR)
    centre = rear + markers.CENTRE_FRACTION * (front - rear)
    return float(centre[0]), float(centre[1])


@pytest.mark.parametrize('seed', [3, 4])
def test_every_view_draws_the_marker_at_its_homography_pixel(seed: int) -> None:
    world = load_world('empty')
    rng = np.random.default_rng(seed)
    array = CameraArray(views=(*grid_views(4.0, 3.0, 2, 2).views,
                               _rotated_view(float(rng.uniform(0, 6)), tilt=4e-4)), columns=5)
    for _ in range(4):
        pose = (float(rng.uniform(1.5, 2.5)), float(rng.uniform(1.0, 2.0)),
                float(rng.uniform(-3, 3)))
        for view, img in zip(array.views, draw_array(world, {'ugv0': pose}, array),
                             strict=True):
            u, v = view.to_pixel(pose[0], pose[1])
            if view.border_distance(float(u), float(v)) < 0.3 / view.resolution():
                continue  # the marker is not whole in this view
            mu, mv = _marker_centre(img)
            assert math.hypot(mu - u, mv - v) < 0.3, (view.name, pose)


def test_render_array_tiles_the_views_with_their_own_effects() -> None:
    world = load_world('default')
    array = grid_views(world.width, world.height, 2, 2)
    config = RenderConfig(gradient=0.6, noise_std=2.0)
    tiled = render_array(world, {}, array, config=config, rng=np.random.default_rng(0))
    assert tiled.shape == (480, 640, 3) and tiled.dtype == np.uint8
    ideal = draw_array(world, {}, array)
    for view, img in zip(array.split(tiled), ideal, strict=True):
        # each view has the left-to-right gradient of its own camera, and noise
        ratio = view.astype(float).mean(axis=(0, 2)) / np.maximum(img.mean(axis=(0, 2)), 1)
        assert ratio[-20:].mean() - ratio[:20].mean() == pytest.approx(0.6, abs=0.1)
