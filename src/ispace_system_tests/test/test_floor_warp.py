"""A tilted, distorted camera's frame through its calibration lands on the floor grid.

Flat patches (height 0) seen through the calibrated lens and warped onto the floor grid
cover the cells the ideal top-down camera's obstacle mask gives them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import yaml
from ispace_camera.perspective import draw_scene_3d
from ispace_camera.render import RenderConfig, obstacle_mask
from ispace_common.calibration import load_calibration_file
from ispace_perception.floor_warp import floor_maps, warp_to_floor
from ispace_sim.world import load_world

ISPACE = str(Path(sys.executable).parent / 'ispace')


def test_flat_patches_land_on_their_cells_of_the_floor_grid(tmp_path: Path) -> None:
    doc = {'workspace': {'width': 4.0, 'height': 3.0}, 'floor': {'texture': 0.04},
           'camera': {'width_px': 1280, 'height_px': 960, 'position': [2.0, 0.41, 3.0],
                      'look_at': [2.0, 1.5], 'fov_deg': 75.0,
                      'distortion': [-0.25, 0.05, 0.0, 0.0, 0.0]},
           'obstacles': [
               {'type': 'rectangle', 'center': [0.7, 2.4], 'size': [0.5, 0.3], 'yaw': 0.4,
                'color': 'red', 'height': 0.0},
               {'type': 'circle', 'center': [3.3, 0.6], 'radius': 0.25, 'color': 'blue',
                'height': 0.0},
               {'type': 'polygon', 'points': [[1.8, 1.2], [2.5, 1.3], [2.1, 1.9]],
                'color': 'green', 'height': 0.0}],
           'robots': [{'id': 'ugv0', 'start': [0.4, 0.4, 0.0]}]}
    path = tmp_path / 'flat.yaml'
    path.write_text(yaml.safe_dump(doc))
    cal_file = tmp_path / 'cal.yaml'
    done = subprocess.run([ISPACE, 'calibrate', '--world', str(path), '--out', str(cal_file)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    cal = load_calibration_file(cal_file)
    world = load_world(path)
    maps = floor_maps(cal, world.width, world.height)
    assert maps.map_u.shape == (240, 320) and maps.seen.all()
    frame = draw_scene_3d(world, world.camera.model, {})
    grid = warp_to_floor(frame, maps)
    floor = np.array(world.floor_bgr, float)
    # a cell is a patch's where it is far from the floor's colour (the texture is 4 %)
    painted = np.abs(grid.astype(float) - floor).max(axis=2) > 60
    truth = obstacle_mask(world, RenderConfig(width_px=320, height_px=240))
    inner = cv2.erode(truth.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    outer = cv2.dilate(truth.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert painted[inner].mean() > 0.99  # the patches' cells, a cell in from the outline
    assert not painted[~outer].any()  # nothing a cell out from the outline
    iou = (painted & truth).sum() / (painted | truth).sum()
    assert iou > 0.95, iou
