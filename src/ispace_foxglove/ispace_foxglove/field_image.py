"""The guidance field as an RGB picture: direction as hue, magnitude as brightness.

A ``32FC2`` field (unit -grad(phi) along map x and map y, bottom row first like its grid)
cannot be shown by an image viewer. Each cell becomes one pixel whose hue is the direction
the field points in the map frame (counter-clockwise from +x: 0 deg +x red, 90 deg +y
yellow-green, 180 deg -x cyan, 270 deg -y blue-violet) at full saturation, and whose value
is the vector's length clipped to 1, so cells where the field is undefined (zero: obstacles,
regions cut off from the goal) or not finite are black. The picture is top row first (image
orientation, +y up on screen), the same way up as the camera view.
"""

from __future__ import annotations

import numpy as np
from ispace_common.geometry import grid_to_image
from numpy.typing import NDArray


def direction_hue(vx: NDArray[np.floating], vy: NDArray[np.floating]) -> NDArray[np.float64]:
    """The hue [deg, 0 to 360) of each vector (vx, vy): its angle from +x, counter-clockwise."""
    angle = np.degrees(np.arctan2(np.asarray(vy, dtype=np.float64),
                                  np.asarray(vx, dtype=np.float64)))
    hue: NDArray[np.float64] = np.mod(angle, 360.0)
    return np.where(hue >= 360.0, 0.0, hue)  # mod of a tiny negative angle rounds to 360


def hsv_to_rgb8(hue: NDArray[np.floating], value: NDArray[np.floating]) -> NDArray[np.uint8]:
    """RGB bytes (..., 3) of fully saturated colours of ``hue`` [deg] and ``value`` in [0, 1]."""
    h6 = np.mod(np.asarray(hue, dtype=np.float64), 360.0) / 60.0
    c = np.clip(np.asarray(value, dtype=np.float64), 0.0, 1.0)
    x = c * (1.0 - np.abs(np.mod(h6, 2.0) - 1.0))
    zero = np.zeros_like(c)
    sector = np.floor(h6).astype(np.int64) % 6
    # Sector k of the hue circle: (R, G, B) as (C, X, 0), (X, C, 0), (0, C, X), ...
    r = np.choose(sector, [c, x, zero, zero, x, c])
    g = np.choose(sector, [x, c, c, x, zero, zero])
    b = np.choose(sector, [zero, zero, x, c, c, x])
    rgb = np.stack([r, g, b], axis=-1)
    out: NDArray[np.uint8] = np.rint(rgb * 255.0).astype(np.uint8)
    return out


def field_rgb(vx: NDArray[np.floating], vy: NDArray[np.floating]) -> NDArray[np.uint8]:
    """The (H, W, 3) ``rgb8`` picture of a field given bottom row first; top row first.

    :raises ValueError: ``vx`` and ``vy`` are not two arrays of one (H, W) shape.
    """
    ax = np.asarray(vx, dtype=np.float64)
    ay = np.asarray(vy, dtype=np.float64)
    if ax.ndim != 2 or ax.shape != ay.shape:
        raise ValueError(f'field components must be two (H, W) arrays of one shape, got '
                         f'{ax.shape} and {ay.shape}')
    finite = np.isfinite(ax) & np.isfinite(ay)
    ax = np.where(finite, ax, 0.0)
    ay = np.where(finite, ay, 0.0)
    rgb = hsv_to_rgb8(direction_hue(ax, ay), np.hypot(ax, ay))
    return np.ascontiguousarray(grid_to_image(rgb))
