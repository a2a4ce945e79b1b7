"""The configuration space the planner solves on: edges grown by the UGV's size (no ROS).

A disc UGV of radius R is a point in a map whose edges are grown by R plus a margin: a
cell is blocked when its centre lies within the growth radius of an edge cell's centre or
of a cell just outside the map (the workspace's walls, and the edge of the camera's view).
A passage of w free cells between two edges therefore stays open when w >= 2 r + 1 (r the
growth radius in cells, rounded down) and closes when it is narrower: the goals beyond a
passage narrower than the UGV's diameter plus twice the margin are unreachable (paper
Fig. 25). The cells of the UGV's own footprint, a disc of its body radius around its
position, are kept free after the growth, so a UGV that came closer to an edge than the
margin still has a field that leads it out; when that footprint does not connect to the
goal's free space the goal is unreachable from it. Arrays are (row, col); radii in cells.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray


def grow(occupied: NDArray[np.bool_], radius: float, *, walled: bool = True) -> NDArray[np.bool_]:
    """``occupied`` with every cell within ``radius`` of an occupied cell blocked.

    Exact Euclidean distances between cell centres (OpenCV's precise distance transform), so
    the cost does not depend on the radius.

    :param radius: growth radius [cells]; below 1 no free cell is within it of an edge.
    :param walled: the cells outside the map count as occupied (grown inward too).
    """
    if not radius >= 0:
        raise ValueError(f'radius must be >= 0, got {radius}')
    occ: NDArray[np.bool_] = np.array(occupied, dtype=bool, copy=True)
    if radius < 1.0 or not (walled or occ.any()):  # nothing within reach / nothing to grow
        return occ
    pad = 1 if walled else 0
    free = np.zeros((occ.shape[0] + 2 * pad, occ.shape[1] + 2 * pad), np.uint8)
    free[pad:pad + occ.shape[0], pad:pad + occ.shape[1]] = ~occ
    # distance of each free cell to the nearest occupied one (0 on occupied cells)
    dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if pad:
        dist = dist[pad:-pad, pad:-pad]
    # no distance on the map exceeds h + w: a larger radius (a tiny resolution) is the same
    reach = np.float32(min(radius, float(sum(occ.shape)))) * np.float32(1 + 1e-6)
    grown: NDArray[np.bool_] = dist <= reach
    return grown


def free_disc(occupied: NDArray[np.bool_], centre: tuple[float, float], *,
              radius: float) -> NDArray[np.bool_]:
    """A copy of ``occupied`` with the cells within ``radius`` of ``centre`` (row, col) free."""
    out: NDArray[np.bool_] = np.array(occupied, dtype=bool, copy=True)
    r0, c0 = centre
    h, w = out.shape
    rows = slice(max(0, math.floor(r0 - radius)), min(h, math.ceil(r0 + radius) + 1))
    cols = slice(max(0, math.floor(c0 - radius)), min(w, math.ceil(c0 + radius) + 1))
    if rows.start >= rows.stop or cols.start >= cols.stop:
        return out
    rr, cc = np.ogrid[rows, cols]
    out[rows, cols] &= (rr - r0) ** 2 + (cc - c0) ** 2 > radius * radius
    return out


def configuration_space(occupied: NDArray[np.bool_], *, growth: float,
                        robot: tuple[float, float] | None = None,
                        footprint: float = 0.0) -> NDArray[np.bool_]:
    """The cells a UGV's centre may not take: ``occupied`` grown, its own footprint freed.

    :param growth: body radius plus margin [cells].
    :param robot: the UGV's position (row, col), or None (no footprint is freed).
    :param footprint: radius of the UGV's own footprint [cells].
    """
    space = grow(occupied, growth)
    if robot is not None and footprint > 0:
        space = free_disc(space, robot, radius=footprint)
    return space
