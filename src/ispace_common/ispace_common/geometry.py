"""Pixel, grid cell and map coordinates of the overhead view (no ROS imports).

Conventions (DESIGN.md): frame ``map`` has its origin at the bottom-left corner of the
workspace, x right, y up. Image pixels have column ``u`` right and row ``v`` down with
(0, 0) at the top-left. An OccupancyGrid row ``r`` is image row ``H - 1 - r`` (grids are
stored bottom row first), column ``c`` is image column ``u``. A pixel's coordinates are
those of its centre.
"""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

_T = TypeVar('_T', bound=np.generic)


def pixel_to_map(
    u: ArrayLike, v: ArrayLike, resolution: float, height_px: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Map coordinates [m] of image pixel (u, v); sub-pixel values allowed.

    :param resolution: metres per pixel (G_D).
    :param height_px: image height H in pixels.
    """
    x = (np.asarray(u, dtype=float) + 0.5) * resolution
    y = (height_px - 0.5 - np.asarray(v, dtype=float)) * resolution
    return x, y


def map_to_pixel(
    x: ArrayLike, y: ArrayLike, resolution: float, height_px: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sub-pixel image coordinates (u, v) of map point (x, y) [m]; inverse of pixel_to_map."""
    u = np.asarray(x, dtype=float) / resolution - 0.5
    v = height_px - 0.5 - np.asarray(y, dtype=float) / resolution
    return u, v


def map_to_cell(
    x: ArrayLike, y: ArrayLike, resolution: float, *, origin: tuple[float, float] = (0.0, 0.0)
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sub-cell grid coordinates (row, col) of map point (x, y) [m].

    Cell (r, c) covers x in origin_x + [c, c + 1) * resolution and y in origin_y + [r, r + 1)
    * resolution; its centre has integer coordinates, so ``np.rint`` of the result gives the
    containing cell (see :func:`nearest_cell`).

    :param resolution: metres per cell.
    :param origin: map coordinates [m] of the grid's lower-left corner (an OccupancyGrid's
        ``info.origin.position``, rotation not supported).
    """
    col = (np.asarray(x, dtype=float) - origin[0]) / resolution - 0.5
    row = (np.asarray(y, dtype=float) - origin[1]) / resolution - 0.5
    return row, col


def cell_to_map(
    row: ArrayLike, col: ArrayLike, resolution: float, *,
    origin: tuple[float, float] = (0.0, 0.0),
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Map coordinates [m] of the centre of grid cell (row, col); inverse of map_to_cell."""
    x = origin[0] + (np.asarray(col, dtype=float) + 0.5) * resolution
    y = origin[1] + (np.asarray(row, dtype=float) + 0.5) * resolution
    return x, y


def nearest_cell(
    x: float, y: float, resolution: float, *, origin: tuple[float, float] = (0.0, 0.0)
) -> tuple[int, int]:
    """The (row, col) of the grid cell that contains map point (x, y) [m].

    The result may lie outside the grid; callers check it against the shape.
    """
    row, col = map_to_cell(x, y, resolution, origin=origin)
    return int(np.rint(row)), int(np.rint(col))


def image_to_grid(image: NDArray[_T]) -> NDArray[_T]:
    """The image's rows reordered bottom row first (a view, no copy): grid[r] = image[H-1-r]."""
    return image[::-1]


def grid_to_image(grid: NDArray[_T]) -> NDArray[_T]:
    """Inverse of image_to_grid (a view): image[v] = grid[H-1-v]."""
    return grid[::-1]


def wrap_angle(theta: ArrayLike) -> NDArray[np.float64]:
    """Angle(s) wrapped to [-pi, pi) [rad]."""
    return (np.asarray(theta, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` [rad] about +z."""
    return 0.0, 0.0, float(np.sin(yaw / 2.0)), float(np.cos(yaw / 2.0))


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw [rad] of a quaternion, the rotation about +z (roll and pitch ignored)."""
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def bilinear(array: NDArray[Any], row: float, col: float) -> float:
    """The bilinear interpolation of a 2-D ``array`` at sub-cell (row, col).

    Cell (r, c) is the sample at integer coordinates. Inside the grid's extent (row in
    [-0.5, H - 0.5], col likewise) the coordinates are clamped to the cell centres; outside
    it the value is 0 (no guidance off the map).
    """
    h, w = int(array.shape[0]), int(array.shape[1])
    if not (-0.5 <= row <= h - 0.5 and -0.5 <= col <= w - 0.5):
        return 0.0
    r = min(max(row, 0.0), h - 1.0)
    c = min(max(col, 0.0), w - 1.0)
    r0, c0 = min(int(r), max(h - 2, 0)), min(int(c), max(w - 2, 0))
    r1, c1 = min(r0 + 1, h - 1), min(c0 + 1, w - 1)
    fr, fc = r - r0, c - c0
    top = (1.0 - fc) * float(array[r0, c0]) + fc * float(array[r0, c1])
    bottom = (1.0 - fc) * float(array[r1, c0]) + fc * float(array[r1, c1])
    return (1.0 - fr) * top + fr * bottom
