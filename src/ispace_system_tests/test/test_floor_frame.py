"""A tilted, distorted camera's frame through its calibration: the edge map and the poses.

The camera of the calibration checks (1280 x 960, 20 degrees of tilt, k1 = -0.25, noise,
blur, vignetting, flicker) over the default world, its obstacles 0.2 m tall; the calibration
is the camera's true model, so these checks measure perception alone.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from ispace_camera.perspective import render_camera
from ispace_camera.render import RenderConfig, obstacle_mask
from ispace_common.calibration import Calibration, write_calibration_file
from ispace_common.conversions import array_to_image, occupancy_grid_to_array, pose_to_xyyaw
from ispace_common.geometry import map_to_pixel
from ispace_common.params import ParameterError
from ispace_common.testing import publish_until, spin_until
from ispace_perception.edge_map import EdgeMapConfig
from ispace_perception.floor_frame import floor_camera, floor_frame
from ispace_perception.perception_node import PerceptionNode
from ispace_sim.world import World, load_world, world_path
from rclpy.parameter import Parameter
from std_msgs.msg import Header

CAMERA = {'width_px': 1280, 'height_px': 960, 'position': [2.0, 0.41, 3.0],
          'look_at': [2.0, 1.5], 'fov_deg': 75.0, 'distortion': [-0.25, 0.05, 0.0, 0.0, 0.0],
          'noise': 3.0, 'blur_px': 0.8, 'vignetting': 0.2, 'exposure_flicker': 0.05}
CONFIG = EdgeMapConfig()


def _world(tmp_path: Path, markers: str = 'aruco_4x4_50') -> World:
    doc = yaml.safe_load(world_path('default').read_text())
    doc['camera'] = CAMERA
    doc['markers'] = markers
    path = tmp_path / f'tilted_{markers}.yaml'
    path.write_text(yaml.safe_dump(doc))
    return load_world(path)


def true_calibration(world: World) -> Calibration:
    """The calibration a perfect ``ispace calibrate`` would give of the world's camera."""
    assert world.camera is not None
    return Calibration.of_model(world.camera.model, marker_height=world.robots[0].marker_height)


@pytest.mark.parametrize('markers', ['aruco_4x4_50', 'apriltag_36h11'])
def test_the_floor_grid_gives_the_pose_and_the_obstacles_edges(markers: str,
                                                               tmp_path: Path) -> None:
    world = _world(tmp_path, markers)
    cal = true_calibration(world)
    cam = floor_camera(cal, world.width, world.height, markers=markers, config=CONFIG)
    spec = world.camera
    assert spec is not None
    render = RenderConfig(width_px=1280, height_px=960, noise_std=spec.noise,
                          blur_sigma=spec.blur_px)
    truth = obstacle_mask(world, RenderConfig(width_px=320, height_px=240))
    dist_out = cv2.distanceTransform((~truth).astype(np.uint8), cv2.DIST_L2, 5)  # [cells]
    rows, cols = truth.shape
    cell = cam.cell_size
    cx, cy = np.meshgrid((np.arange(cols) + 0.5) * cell, world.height - (np.arange(rows) + 0.5)
                         * cell)
    k = cam.parallax(0.2)  # the obstacles' tops
    # an obstacle's top lands up to (1 - 1/k) of its distance from the nadir farther out
    reach = (1 - 1 / k) * np.hypot(cx - cam.nadir[0], cy - cam.nadir[1]) / cell + 2.0
    outline = truth & ~cv2.erode(truth.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    rng = np.random.default_rng(3)
    errors, headings = [], []
    for x, y in ((0.45, 0.45), (3.4, 2.5), (2.0, 1.0), (0.5, 2.6)):
        theta = float(rng.uniform(-math.pi, math.pi))
        frame = render_camera(world, spec, {world.robots[0].id: (x, y, theta)}, config=render,
                              rng=rng)
        result = floor_frame(frame, cam, marker_id=world.robots[0].marker_id, config=CONFIG)
        assert result.own is not None, (x, y)
        errors.append(math.hypot(result.own.x - x, result.own.y - y))
        headings.append(abs((result.own.theta - theta + math.pi) % (2 * math.pi) - math.pi))
        edges = result.edge_map
        assert edges.shape == truth.shape
        # every edge is an obstacle's: on its outline or its top's image beyond it
        assert (dist_out[edges] <= reach[edges]).all()
        # and every obstacle's outline has an edge within its top's reach
        near = cv2.distanceTransform((~edges).astype(np.uint8), cv2.DIST_L2, 5)
        assert (near[outline] <= reach[outline]).mean() > 0.97
        # nothing of the robot is left: no edge within its body of its true pose
        u, v = map_to_pixel(x, y, cell, rows)
        free = np.hypot(*np.meshgrid(np.arange(cols) - u, np.arange(rows) - v))
        assert not (edges & (free <= world.robots[0].body_radius / cell + 1)).any()
    assert max(errors) <= 0.01, errors  # [m]
    assert math.degrees(max(headings)) <= 3.0, headings  # one frame each (RMS: test_calibrate)


@pytest.mark.parametrize('markers', ['aruco_4x4_50', 'apriltag_36h11'])
def test_the_node_maps_a_calibrated_camera_s_frame_onto_the_floor(
        ros, perception_io, markers: str, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    world = _world(tmp_path, markers)
    cal_file = tmp_path / 'cal.yaml'
    write_calibration_file(cal_file, true_calibration(world))
    marker_id = 7
    node, pub, grids, poses = perception_io([
        Parameter('calibration', value=str(cal_file)), Parameter('markers', value=markers),
        Parameter('marker_id', value=marker_id)])
    spec = world.camera
    assert spec is not None
    robot = world.robots[0]
    tagged = replace(world, robots=(replace(robot, marker_id=marker_id),))
    pose = (2.6, 2.1, 0.7)
    frame = render_camera(tagged, spec, {robot.id: pose}, config=RenderConfig(
        width_px=1280, height_px=960, noise_std=spec.noise, blur_sigma=spec.blur_px),
        rng=np.random.default_rng(1))
    msg = array_to_image(frame, 'bgr8', header=Header(frame_id='camera', stamp=Time(sec=9)))
    assert publish_until(ros.executor, pub, msg, lambda: bool(grids and poses))
    grid = grids[-1]
    assert (grid.info.width, grid.info.height) == (320, 240)
    assert grid.info.resolution == pytest.approx(0.0125)
    x, y, yaw = pose_to_xyyaw(poses[-1].pose)
    assert math.hypot(x - pose[0], y - pose[1]) <= 0.01 and abs(yaw - pose[2]) <= 0.035
    assert (occupancy_grid_to_array(grid) == 100).any()
    # a frame of another size than the calibration's is refused, counted
    pub.publish(array_to_image(frame[:480, :640].copy(), 'bgr8',
                               header=Header(frame_id='camera', stamp=Time(sec=10))))
    assert spin_until(ros.executor, lambda: node.frames_bad == 1, 5.0)


def test_the_node_refuses_a_marker_or_a_grid_its_calibration_cannot_have(
        ros, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    world = _world(tmp_path)
    cal_file = tmp_path / 'cal.yaml'
    write_calibration_file(cal_file, true_calibration(world))
    refused = [
        ([Parameter('marker_id', value=5)], "'marker_id': 5 is not an id of markers discs"),
        ([Parameter('markers', value='aruco_4x4_50'), Parameter('marker_id', value=50)],
         'markers aruco_4x4_50 (0 to 49)'),
        ([Parameter('markers', value='aruco_4x4_50'), Parameter('detector', value='templates')],
         "needs detector 'edges'"),
        ([Parameter('calibration', value=str(cal_file)),
          Parameter('markers', value='aruco_4x4_50'), Parameter('grid_resolution', value=0.01)],
         'gives the cell'),
        ([Parameter('calibration', value=str(tmp_path / 'none.yaml'))], 'cannot read'),
        ([Parameter('calibration', value=str(cal_file))], 'by their tags only'),
    ]
    for params, text in refused:
        with pytest.raises(ParameterError, match=re.escape(text)):
            PerceptionNode(context=ros.context, parameter_overrides=params)
