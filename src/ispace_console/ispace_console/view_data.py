"""What the page draws, from the NC's data (no ROS imports).

The edge map as an RGBA PNG in image orientation (top row first; edge cells opaque red as in
the run's overlay, the rest transparent), the guidance field as subsampled unit arrows at
cell centres (map frame), a polyline thinned to a bounded number of points, the driven
trajectory kept at a least spacing, and the ideal path traced down the field from a point.
Grids and fields are stored bottom row first (``ispace_common.geometry``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from ispace_common.geometry import bilinear, cell_to_map, grid_to_image, map_to_cell
from numpy.typing import NDArray

from ispace_console.goals import GridModel

EDGE_RGBA = (235, 40, 40, 255)  # the overlay's edge colour
ARROWS_ACROSS = 27  # about this many arrows across the grid's longer side
MAX_PATH_POINTS = 300  # a path sent to the page has at most this many points


def edges_png(edges: NDArray[np.bool_]) -> bytes:
    """PNG bytes of an RGBA image of ``edges`` (bool, bottom row first): edges opaque."""
    img = grid_to_image(np.asarray(edges, dtype=bool))
    rgba = np.zeros((*img.shape, 4), np.uint8)
    rgba[img] = EDGE_RGBA
    bgra = rgba[..., [2, 1, 0, 3]]  # OpenCV writes BGRA
    ok, buf = cv2.imencode('.png', np.ascontiguousarray(bgra))
    if not ok:
        raise ValueError(f'PNG encoding of a {edges.shape} edge map failed')
    return bytes(buf.tobytes())


def arrow_step(model: GridModel) -> int:
    """Cells between two arrows along each axis."""
    return max(1, round(max(model.width, model.height) / ARROWS_ACROSS))


def field_arrows(vx: NDArray[np.float32], vy: NDArray[np.float32], model: GridModel,
                 step: int | None = None) -> list[list[float]]:
    """``[x, y, ux, uy]`` of every ``step``-th cell's field vector (zero ones left out).

    :param vx: the field along map x, stored like the grid (bottom row first); ``vy`` along y.
    """
    s = step if step is not None else arrow_step(model)
    half = s // 2
    rows = np.arange(half, vx.shape[0], s)
    cols = np.arange(half, vx.shape[1], s)
    rr, cc = np.meshgrid(rows, cols, indexing='ij')
    ux, uy = vx[rr, cc].astype(float), vy[rr, cc].astype(float)
    keep = np.isfinite(ux) & np.isfinite(uy) & ((ux != 0.0) | (uy != 0.0))
    xs, ys = cell_to_map(rr[keep], cc[keep], model.resolution, origin=model.origin)
    out = np.round(np.column_stack([xs, ys, ux[keep], uy[keep]]), 4)
    return [[float(v) for v in row] for row in out]


def thin(points: NDArray[np.float64], most: int = MAX_PATH_POINTS) -> list[list[float]]:
    """At most ``most`` of ``points`` (N x 2), evenly picked, the first and last kept; [m]."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) > most >= 2:
        pts = pts[np.unique(np.linspace(0, len(pts) - 1, most).round().astype(int))]
    return [[round(float(x), 4), round(float(y), 4)] for x, y in pts]


def trace_path(vx: NDArray[np.float32], vy: NDArray[np.float32], model: GridModel,
               start: tuple[float, float], goal: tuple[float, float] | None = None,
               max_steps: int | None = None) -> NDArray[np.float64]:
    """The path [m] from ``start`` down the field by unit-cell steps (eq. 10), N x 2.

    The field is read bilinearly as the controller reads it. The path ends within one cell
    of ``goal``, where the field vanishes (a wall, the goal, a start outside its component),
    off the grid, or after ``max_steps`` (default: twice the grid's perimeter in cells).
    """
    limit = max_steps if max_steps is not None else 4 * (model.width + model.height)
    row, col = (float(a) for a in map_to_cell(*start, model.resolution, origin=model.origin))
    goal_rc = (None if goal is None else
               tuple(float(a) for a in map_to_cell(*goal, model.resolution,
                                                   origin=model.origin)))
    cells = [(row, col)]
    for _ in range(limit):
        if goal_rc is not None and math.hypot(row - goal_rc[0], col - goal_rc[1]) <= 1.0:
            break
        dr, dc = bilinear(vy, row, col), bilinear(vx, row, col)
        norm = math.hypot(dr, dc)
        if norm < 0.05:
            break
        row, col = row + dr / norm, col + dc / norm
        if not (-0.5 <= row <= model.height - 0.5 and -0.5 <= col <= model.width - 0.5):
            break
        cells.append((row, col))
    rc = np.array(cells)
    xs, ys = cell_to_map(rc[:, 0], rc[:, 1], model.resolution, origin=model.origin)
    return np.column_stack([xs, ys])


@dataclass
class Trajectory:
    """The driven trajectory [m]: a point kept when ``spacing`` from the last, at most ``most``.

    When full, every other point is dropped (the first and newest kept), so an hour-long
    drive stays a bounded message with its shape.
    """

    spacing: float = 0.02
    most: int = 500
    points: list[tuple[float, float]] = field(default_factory=list)

    def add(self, x: float, y: float) -> None:
        """Take the robot's newest position."""
        if self.points:
            lx, ly = self.points[-1]
            if math.hypot(x - lx, y - ly) < self.spacing:
                return
        self.points.append((x, y))
        if len(self.points) > self.most:
            self.points = [*self.points[:-1:2], self.points[-1]]

    def clear(self) -> None:
        """Forget the points (a new goal starts a new trajectory)."""
        self.points = []

    def as_list(self) -> list[list[float]]:
        """The points, rounded to 0.1 mm, for JSON."""
        return [[round(x, 4), round(y, 4)] for x, y in self.points]
