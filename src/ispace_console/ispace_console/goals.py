"""An operator's goal checked as the planner would take it: on the map, free, reachable.

The view covers exactly the edge map's grid (one camera: its image is the grid; a camera
array: the fused top-down picture is drawn on the grid), so a click at fraction (u, v) of
the view (u right, v down, both in [0, 1]) is the map point at that fraction of the grid's
extent. The goal is refused when it is off the map (or on its outermost cells, which the
planner refuses), on an edge, inside the planner's configuration space (edges grown by
``body_radius + clearance_margin``, the UGV's own footprint kept free:
``ispace_planner.configuration_space``), or in a part of the free space the robot's cell
does not reach (4-connected components, as the harmonic field's ``reachable``). No ROS
imports; arrays are (row, col), stored like the grid (bottom row first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from ispace_common.geometry import map_to_cell, nearest_cell
from ispace_planner.configuration_space import configuration_space
from numpy.typing import NDArray


@dataclass(frozen=True)
class GridModel:
    """The edge map's grid: ``width`` x ``height`` cells of ``resolution`` metres.

    :param origin: map coordinates [m] of the grid's lower-left corner.
    """

    width: int
    height: int
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def view_to_map(self, u: float, v: float) -> tuple[float, float]:
        """The map point [m] at fraction (u right, v down) of the view's extent."""
        x = self.origin[0] + u * self.width * self.resolution
        y = self.origin[1] + (1.0 - v) * self.height * self.resolution
        return x, y

    def map_to_view(self, x: float, y: float) -> tuple[float, float]:
        """The view fraction (u, v) of map point (x, y) [m]; inverse of :meth:`view_to_map`."""
        u = (x - self.origin[0]) / (self.width * self.resolution)
        v = 1.0 - (y - self.origin[1]) / (self.height * self.resolution)
        return u, v

    def cell(self, x: float, y: float) -> tuple[int, int] | None:
        """The (row, col) containing (x, y), or None off the grid."""
        r, c = nearest_cell(x, y, self.resolution, origin=self.origin)
        return (r, c) if 0 <= r < self.height and 0 <= c < self.width else None


@dataclass(frozen=True)
class Clearance:
    """The planner's sizes that make its configuration space [m], and its edge threshold."""

    body_radius: float = 0.12
    clearance_margin: float = 0.01
    occupied_threshold: int = 50

    @property
    def growth(self) -> float:
        """Edges are grown by this [m]."""
        return self.body_radius + self.clearance_margin


@dataclass(frozen=True)
class GoalCheck:
    """A checked goal: ``ok`` and the map point [m], or the refusal's ``message``."""

    ok: bool
    x: float
    y: float
    message: str


def edges_of(grid: NDArray[np.int8], threshold: int) -> NDArray[np.bool_]:
    """The obstacle cells of an OccupancyGrid's data (unknown, -1, is free here)."""
    edges: NDArray[np.bool_] = np.asarray(grid) >= threshold
    return edges


def free_space(edges: NDArray[np.bool_], model: GridModel, clearance: Clearance,
               robot: tuple[float, float] | None) -> NDArray[np.bool_]:
    """The cells the UGV's centre may take: the complement of the configuration space.

    :param robot: the UGV's map position [m] (its footprint stays free), or None.
    """
    res = model.resolution
    robot_rc = None
    if robot is not None:
        row, col = map_to_cell(robot[0], robot[1], res, origin=model.origin)
        robot_rc = (float(row), float(col))
    space = configuration_space(edges, growth=clearance.growth / res, robot=robot_rc,
                                footprint=clearance.body_radius / res)
    free: NDArray[np.bool_] = ~space
    return free


def reachable_from(free: NDArray[np.bool_], cell: tuple[int, int]) -> NDArray[np.bool_]:
    """The free cells 4-connected to ``cell`` (empty when ``cell`` is not free)."""
    if not free[cell]:
        return np.zeros_like(free)
    _, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    reach: NDArray[np.bool_] = labels == labels[cell]
    return reach


def check_goal(x: float, y: float, *, model: GridModel, edges: NDArray[np.bool_],
               clearance: Clearance, robot: tuple[float, float] | None,
               name: str = 'the robot') -> GoalCheck:
    """Whether map point (x, y) [m] is a goal the planner takes and the robot can reach.

    :param edges: the obstacle cells the planner sees (bool, bottom row first).
    :param robot: the robot's map position [m]; None: reachability is not checked.
    :param name: the robot, as the refusal names it.
    """
    def refuse(text: str) -> GoalCheck:
        return GoalCheck(False, x, y, f'goal ({x:.2f}, {y:.2f}) m refused: {text}')

    if not (math.isfinite(x) and math.isfinite(y)):
        return refuse('not a finite point')
    cell = model.cell(x, y)
    if cell is None or not (0 < cell[0] < model.height - 1 and 0 < cell[1] < model.width - 1):
        w, h = model.width * model.resolution, model.height * model.resolution
        return refuse(f'off the map (x in {model.origin[0]:.2f}..{model.origin[0] + w:.2f}, '
                      f'y in {model.origin[1]:.2f}..{model.origin[1] + h:.2f} m)')
    if edges[cell]:
        return refuse('on an obstacle')
    free = free_space(edges, model, clearance, robot)
    if not free[cell]:
        return refuse(f'inside an obstacle: within body radius + clearance margin '
                      f'({clearance.growth:.2f} m) of an edge')
    if robot is not None:
        start = model.cell(*robot)
        if start is None or not reachable_from(free, start)[cell]:
            return refuse(f'unreachable from where {name} is (no way around the obstacles '
                          'for its size)')
    return GoalCheck(True, x, y, f'goal ({x:.2f}, {y:.2f}) m sent')
