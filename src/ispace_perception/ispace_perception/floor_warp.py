"""A calibrated camera's frame seen from straight above: the floor grid (no ROS).

The maps are computed once per calibration: every cell centre of the floor grid (cell size
``calibration.cell_size``, rows top first as in ``ispace_common.geometry``: row 0 is the
workspace's far side, y = height) is projected through the lens to its raw pixel, so one
``cv2.remap`` a frame undistorts and warps it in one step (the same as
``cv2.initUndistortRectifyMap`` followed by the floor homography, without a second
resampling). What stands above the floor lands on the grid displaced away from the camera
(parallax); the floor itself lands where it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from ispace_common.calibration import Calibration
from numpy.typing import NDArray


@dataclass(frozen=True)
class FloorMaps:
    """The remap tables of a calibration onto a workspace's floor grid.

    :param map_u: raw pixel column of each cell (rows x cols, float32).
    :param map_v: raw pixel row of each cell.
    :param seen: whether the camera sees the cell (its pixel inside the image).
    """

    map_u: NDArray[np.float32]
    map_v: NDArray[np.float32]
    seen: NDArray[np.bool_]
    cell_size: float  # [m]


def floor_maps(cal: Calibration, width_m: float, height_m: float) -> FloorMaps:
    """The maps of the floor grid of a ``width_m`` x ``height_m`` workspace [m]."""
    cell = cal.cell_size
    cols, rows = round(width_m / cell), round(height_m / cell)
    c, r = np.meshgrid(np.arange(cols), np.arange(rows))
    x = (c.ravel() + 0.5) * cell
    y = height_m - (r.ravel() + 0.5) * cell
    uv = cal.project(np.column_stack([x, y, np.zeros(x.size)]))
    map_u = uv[:, 0].reshape(rows, cols).astype(np.float32)
    map_v = uv[:, 1].reshape(rows, cols).astype(np.float32)
    seen = ((map_u >= -0.5) & (map_u <= cal.width_px - 0.5) & (map_v >= -0.5)
            & (map_v <= cal.height_px - 0.5))
    return FloorMaps(map_u, map_v, seen, cell)


def warp_to_floor(frame: NDArray[np.uint8], maps: FloorMaps) -> NDArray[np.uint8]:
    """The frame on the floor grid (cells the camera does not see are black)."""
    out: NDArray[np.uint8] = np.asarray(
        cv2.remap(frame, maps.map_u, maps.map_v, cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=0), np.uint8)
    return out
