"""Camera array through the nodes: the camera tiles its views, perception fuses them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from ispace_camera.camera_node import CameraNode
from ispace_common.camera_array import grid_views, write_calibration
from ispace_common.conversions import occupancy_grid_to_array, pose_to_xyyaw
from ispace_common.image_codec import decode_bgr
from ispace_common.params import ParameterError
from ispace_common.qos import LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import spin_until
from ispace_perception.perception_node import PerceptionNode
from ispace_sim.sim_node import SimNode
from ispace_sim.world import load_world
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage


def test_camera_tiles_the_views_and_perception_fuses_them(ros, tmp_path: Path) -> None:
    world = load_world('default')
    array = grid_views(world.width, world.height, 2, 2)
    calibration = tmp_path / 'cameras.yaml'
    write_calibration(calibration, array)
    res = max(v.resolution() for v in array.views)
    ros.add(SimNode(context=ros.context, parameter_overrides=[
        Parameter('world', value='default'), Parameter('real_time_factor', value=0.0)]))
    ros.add(CameraNode(context=ros.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('calibration', value=str(calibration)),
        Parameter('noise_std', value=2.0)]))
    perception = ros.add(PerceptionNode(
        context=ros.context, cli_args=['--ros-args', '-r',
                                       'nc/camera/image_raw/compressed:='
                                       'camera/image_raw/compressed'],
        parameter_overrides=[Parameter('transport', value='compressed'),
                             Parameter('calibration', value=str(calibration)),
                             Parameter('grid_resolution', value=res)]))
    viewer = ros.node('viewer')
    jpegs: list[CompressedImage] = []
    grids: list[OccupancyGrid] = []
    poses: list[PoseStamped] = []
    viewer.create_subscription(CompressedImage, 'camera/image_raw/compressed', jpegs.append,
                               SENSOR_QOS)
    viewer.create_subscription(OccupancyGrid, 'edge_map', grids.append, LATCHED_QOS)
    viewer.create_subscription(PoseStamped, 'ugv_pose', poses.append, SENSOR_QOS)
    assert spin_until(ros.executor, lambda: len(grids) >= 3 and len(poses) >= 3, 60.0)
    assert decode_bgr(jpegs[-1].data).shape == (480, 640, 3)  # 2 x 2 tiles of 320 x 240
    grid = grids[-1]
    assert (grid.info.height, grid.info.width) == (411, 549)
    assert grid.info.resolution == pytest.approx(res, rel=1e-6)
    cells = occupancy_grid_to_array(grid)
    assert 500 < int((cells == 100).sum()) < 0.1 * cells.size  # the obstacles' edges
    x, y, _ = pose_to_xyyaw(poses[-1].pose)
    start = world.robot('ugv0').start
    assert np.hypot(x - start[0], y - start[1]) < 0.01
    assert perception.frames_bad == 0


def test_bad_array_parameters_fail_fast(ros, tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('columns: 1\nviews: [{name: a, width_px: 320, height_px: 240}]\n')
    with pytest.raises(ParameterError, match=r'calibration.*views\[0\]\.homography: missing'):
        PerceptionNode(context=ros.context, parameter_overrides=[
            Parameter('calibration', value=str(bad))])
    with pytest.raises(ParameterError,
                       match="'grid_resolution': needs a camera array's calibration"):
        PerceptionNode(context=ros.context, parameter_overrides=[
            Parameter('grid_resolution', value=0.01)])
    with pytest.raises(ParameterError, match=r'calibration.*homography: missing'):
        CameraNode(context=ros.context, parameter_overrides=[
            Parameter('calibration', value=str(bad))])
