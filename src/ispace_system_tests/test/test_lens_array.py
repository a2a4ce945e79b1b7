"""An array of two tilted, distorted cameras, each calibrated, fused onto one floor grid.

Each half of the default world is seen by its own 1280 x 960 camera (tilted toward the other
half, k1 = -0.2, noise and blur); the calibrations are the cameras' true models, so these
checks measure the fusion alone: the poses through either view and across the seam, the
obstacles' edges from both, the file's form and its refusals.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from ispace_bringup.config import RunConfig, RunError, check_camera
from ispace_camera.camera_node import CameraNode
from ispace_camera.perspective import render_camera
from ispace_camera.render import RenderConfig, obstacle_mask
from ispace_common.calibration import Calibration
from ispace_common.camera_array import (
    CalibrationError,
    CameraArray,
    calibrated_view,
    load_calibration,
    parse_array,
    write_calibration,
)
from ispace_common.conversions import array_to_image, pose_to_xyyaw
from ispace_common.params import ParameterError
from ispace_common.testing import publish_until, spin_until
from ispace_perception.edge_map import EdgeMapConfig
from ispace_perception.lens_array import lens_array_frame, lens_cameras
from ispace_perception.mosaic import WorkspaceGrid
from ispace_perception.perception_node import PerceptionNode
from ispace_sim.world import World, WorldError, load_world, world_path
from rclpy.parameter import Parameter
from std_msgs.msg import Header

VIEW = {'width_px': 1280, 'height_px': 960, 'fov_deg': 80.0,
        'distortion': [-0.2, 0.04, 0.0, 0.0, 0.0], 'noise': 2.0, 'blur_px': 0.7}
# each camera over one half, looking a little toward the other (tilts of 9 to 12 degrees)
CAMERAS = ({'position': [1.0, 1.3, 2.4], 'look_at': [1.4, 1.5]},
           {'position': [3.0, 1.7, 2.4], 'look_at': [2.6, 1.5]})
CONFIG = EdgeMapConfig()


def _worlds(tmp_path: Path) -> list[World]:
    """The default world with tags, once per camera (the sim renders one lens a world)."""
    out = []
    for k, cam in enumerate(CAMERAS):
        doc = yaml.safe_load(world_path('default').read_text())
        doc['camera'] = {**VIEW, **cam}
        doc['markers'] = 'aruco_4x4_50'
        path = tmp_path / f'half{k}.yaml'
        path.write_text(yaml.safe_dump(doc))
        out.append(load_world(path))
    return out


def _array(worlds: list[World]) -> CameraArray:
    views = []
    for k, w in enumerate(worlds):
        assert w.camera is not None
        cal = Calibration.of_model(w.camera.model, marker_height=w.robots[0].marker_height)
        views.append(calibrated_view(f'cam{k}', cal))
    return CameraArray(views=tuple(views), columns=2)


def _tiled(worlds: list[World], array: CameraArray, pose: tuple[float, float, float],
           rng: np.random.Generator) -> np.ndarray:
    tiles = []
    for w in worlds:
        spec = w.camera
        assert spec is not None
        render = RenderConfig(width_px=spec.model.width_px, height_px=spec.model.height_px,
                              noise_std=spec.noise, blur_sigma=spec.blur_px)
        tiles.append(render_camera(w, spec, {w.robots[0].id: pose}, config=render, rng=rng))
    return array.tile(tiles)


def test_the_views_poses_and_edges_meet_on_one_floor_grid(tmp_path: Path) -> None:
    worlds = _worlds(tmp_path)
    array = _array(worlds)
    world = worlds[0]
    grid = WorkspaceGrid(width=world.width, height=world.height, resolution=0.0125)
    cams = lens_cameras(array, grid, markers='aruco_4x4_50', config=CONFIG)
    truth = obstacle_mask(world, RenderConfig(width_px=320, height_px=240))
    assert truth.shape == grid.shape
    dist_out = cv2.distanceTransform((~truth).astype(np.uint8), cv2.DIST_L2, 5)  # [cells]
    outline = truth & ~cv2.erode(truth.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    rows, cols = grid.shape
    cx, cy = np.meshgrid((np.arange(cols) + 0.5) * grid.resolution,
                         world.height - (np.arange(rows) + 0.5) * grid.resolution)
    # an obstacle's top lands up to (1 - 1/k) of its distance from a camera's nadir farther
    # out, in whichever view saw it
    reach = np.max([(1 - 1 / cam.parallax(0.2)) * np.hypot(cx - cam.nadir[0], cy - cam.nadir[1])
                    / grid.resolution + 2.0 for cam in cams], axis=0)
    rng = np.random.default_rng(5)
    errors, headings = [], []
    # in the first view, in the second, and on the seam (both see it)
    for x, y in ((0.6, 0.5), (3.4, 2.5), (2.0, 1.0), (2.05, 2.6)):
        theta = float(rng.uniform(-math.pi, math.pi))
        result = lens_array_frame(_tiled(worlds, array, (x, y, theta), rng), array, cams, grid,
                                  marker_id=world.robots[0].marker_id, config=CONFIG)
        assert result.own is not None, (x, y)
        errors.append(math.hypot(result.own.x - x, result.own.y - y))
        headings.append(abs((result.own.theta - theta + math.pi) % (2 * math.pi) - math.pi))
        edges = result.edge_map
        # every edge is an obstacle's: on its outline or its top's image beyond it
        assert (dist_out[edges] <= reach[edges]).all()
        near = cv2.distanceTransform((~edges).astype(np.uint8), cv2.DIST_L2, 5)
        # every outline has an edge within its top's reach (a base hidden by its own top)
        assert (near[outline] <= reach[outline]).mean() > 0.97
    assert max(errors) <= 0.01, errors  # [m]
    assert math.degrees(max(headings)) <= 3.0, headings


def test_the_file_keeps_each_view_s_lens_and_refuses_a_mixed_array(tmp_path: Path) -> None:
    array = _array(_worlds(tmp_path))
    path = tmp_path / 'lens_array.yaml'
    write_calibration(path, array)
    back = load_calibration(path)
    assert back.calibrated and [v.name for v in back.views] == ['cam0', 'cam1']
    for a, b in zip(array.views, back.views, strict=True):
        assert a.calibration is not None and b.calibration is not None
        assert np.array_equal(a.calibration.distortion, b.calibration.distortion)
        assert np.array_equal(a.calibration.rotation, b.calibration.rotation)
    doc = yaml.safe_load(path.read_text())
    ideal = {'name': 'flat', 'width_px': 640, 'height_px': 480,
             'homography': [[160.0, 0.0, -0.5], [0.0, -160.0, 479.5], [0.0, 0.0, 1.0]]}
    with pytest.raises(CalibrationError, match=re.escape('views[1]: every view must be of '
                                                         'the kind of views[0]')):
        parse_array({'views': [doc['views'][0], ideal]})
    bad = {**doc['views'][1], 'distortion': [0.1, 0.0]}
    with pytest.raises(CalibrationError, match=re.escape('views[1].distortion: expected 5')):
        parse_array({'views': [doc['views'][0], bad]})
    coarse = {**doc['views'][1], 'cell_size': 0.02}
    with pytest.raises(CalibrationError, match=re.escape('views[1].cell_size: every view')):
        parse_array({'views': [doc['views'][0], coarse]})
    # the sim renders ideal arrays only: a world's cameras with lenses are refused
    world = yaml.safe_load(world_path('default').read_text())
    world['cameras'] = doc
    world['markers'] = 'aruco_4x4_50'
    (tmp_path / 'w.yaml').write_text(yaml.safe_dump(world))
    with pytest.raises(WorldError, match='a view with a lens is rendered as camera:'):
        load_world(tmp_path / 'w.yaml')
    # nor does a run take it for one camera's calibration
    with pytest.raises(RunError, match='renders arrays of ideal views only'):
        check_camera(RunConfig(world='half0', calibration=path), _worlds(tmp_path)[0])


def test_the_node_fuses_a_calibrated_array_s_tiled_frame(
        ros, perception_io, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    worlds = _worlds(tmp_path)
    array = _array(worlds)
    path = tmp_path / 'lens_array.yaml'
    write_calibration(path, array)
    world = worlds[0]
    params = [Parameter('calibration', value=str(path)),
              Parameter('markers', value='aruco_4x4_50'),
              Parameter('workspace_width', value=world.width),
              Parameter('workspace_height', value=world.height)]
    with pytest.raises(ParameterError, match='by their tags only'):
        PerceptionNode(context=ros.context, parameter_overrides=params[:1] + params[2:])
    # the sim's camera renders ideal arrays only
    with pytest.raises(ParameterError, match='a lens is rendered from'):
        CameraNode(context=ros.context, parameter_overrides=params[:1])
    node, pub, grids, poses = perception_io(params)
    pose = (2.05, 1.4, -0.4)
    frame = _tiled(worlds, array, pose, np.random.default_rng(2))
    msg = array_to_image(frame, 'bgr8', header=Header(frame_id='camera', stamp=Time(sec=3)))
    assert publish_until(ros.executor, pub, msg, lambda: bool(grids and poses))
    assert (grids[-1].info.width, grids[-1].info.height) == (320, 240)
    x, y, yaw = pose_to_xyyaw(poses[-1].pose)
    assert math.hypot(x - pose[0], y - pose[1]) <= 0.01 and abs(yaw - pose[2]) <= 0.035
    # one view's frame alone is not the array's tiled frame: refused, counted
    pub.publish(array_to_image(frame[:, :1280].copy(), 'bgr8',
                               header=Header(frame_id='camera', stamp=Time(sec=4))))
    assert spin_until(ros.executor, lambda: node.frames_bad == 1, 5.0)
