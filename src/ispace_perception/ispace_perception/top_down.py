"""A camera frame as a top-down picture of the workspace on the edge map's grid (no ROS).

For pictures (the run's ``overhead.png`` and overlay, the console's view): the frame of a
calibrated camera warped onto its floor grid (``floor_warp``), a camera array's tiled views
fused (``mosaic.mosaic_image``), the ideal camera's frame as it is. The calibration file is
read once per path.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from ispace_common.calibration import Calibration, camera_calibration
from ispace_common.camera_array import CameraArray, load_calibration
from numpy.typing import NDArray

from ispace_perception.floor_warp import FloorMaps, floor_maps, warp_to_floor
from ispace_perception.mosaic import mosaic_image


@lru_cache(maxsize=4)
def _read(path: str) -> Calibration | CameraArray:
    cal = camera_calibration(path)
    return cal if cal is not None else load_calibration(path)


@lru_cache(maxsize=4)
def _maps(path: str, width_m: float, height_m: float) -> FloorMaps:
    cal = _read(path)
    assert isinstance(cal, Calibration)
    return floor_maps(cal, width_m, height_m)


def grid_cell(calibration: str, width_m: float, width_px: int) -> float:
    """The edge map's cell [m] of perception's ``calibration`` ('' the ideal camera).

    :param width_px: the ideal camera's image width (a pixel is a cell).
    """
    if not calibration:
        return width_m / width_px
    cal = _read(calibration)
    if isinstance(cal, Calibration):
        return cal.cell_size
    return width_m / cal.tiled_size[0]  # an array without grid_resolution: perception's rule


def top_down_picture(frame: NDArray[np.uint8], calibration: str, width_m: float,
                     height_m: float, resolution: float) -> NDArray[np.uint8]:
    """``frame`` seen from straight above, one pixel a cell of ``resolution`` [m].

    :param calibration: perception's ``calibration`` parameter ('' the ideal camera: the
        frame is returned as it is).
    """
    if not calibration:
        return frame
    cal = _read(calibration)
    if isinstance(cal, Calibration):
        return warp_to_floor(frame, _maps(calibration, width_m, height_m))
    rows, cols = max(1, round(height_m / resolution)), max(1, round(width_m / resolution))
    return mosaic_image(frame, cal, (rows, cols), resolution)
