"""The paper's baseline planner: fast marching travel time from the goal (no ROS imports).

Travel time T from the goal with unit speed (scikit-fmm), obstacles masked and optionally
grown by a safety radius; the path descends T from the start in unit steps along -grad(T).
"""

from __future__ import annotations

import numpy as np
import skfmm
from numpy.typing import NDArray
from scipy import ndimage


def travel_time(
    occupied: NDArray[np.bool_], goal: tuple[int, int], *, safety_radius: float = 0.0
) -> NDArray[np.float64]:
    """Travel time [cells] from ``goal`` (row, col); inf on masked or unreached cells.

    :param safety_radius: [cells] obstacles are grown by this Euclidean radius first.
    """
    occ = np.asarray(occupied, dtype=bool)
    if safety_radius > 0:
        occ = ndimage.distance_transform_edt(~occ) <= safety_radius
    occ = occ.copy()
    occ[goal] = False
    phi = np.ones(occ.shape)
    phi[goal] = -1.0
    t = skfmm.travel_time(np.ma.MaskedArray(phi, occ), np.ones(occ.shape), order=1)
    return np.ma.filled(t.astype(float), np.inf)


def descend(
    t: NDArray[np.float64], start: tuple[float, float], *, max_steps: int | None = None
) -> NDArray[np.float64]:
    """(row, col) path from ``start`` down the travel time to its minimum (the goal).

    Unit steps along -grad(T) (central differences on finite neighbours); a step that does
    not lower T moves to the lowest 8-neighbour instead; stops where no neighbour is lower.
    """
    h, w = t.shape
    pos = np.array(start, dtype=float)
    cell = (int(np.rint(pos[0])), int(np.rint(pos[1])))
    path = [pos.copy()]
    if not (0 <= cell[0] < h and 0 <= cell[1] < w) or not np.isfinite(t[cell]):
        return np.array(path)
    tf = np.where(np.isfinite(t), t, np.nan)
    limit = max_steps if max_steps is not None else h * w
    for _ in range(limit):
        if t[cell] == 0.0:
            break
        r, c = cell
        gy = np.nan_to_num(
            (tf[min(r + 1, h - 1), c] - tf[max(r - 1, 0), c]) / 2.0, nan=0.0
        )
        gx = np.nan_to_num(
            (tf[r, min(c + 1, w - 1)] - tf[r, max(c - 1, 0)]) / 2.0, nan=0.0
        )
        norm = np.hypot(gx, gy)
        moved = False
        if norm > 0:
            cand = pos - np.array([gy, gx]) / norm
            cc = (int(np.rint(cand[0])), int(np.rint(cand[1])))
            if 0 <= cc[0] < h and 0 <= cc[1] < w and t[cc] < t[cell]:
                pos, cell, moved = cand, cc, True
        if not moved:
            window = t[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2]
            k = np.unravel_index(np.argmin(window), window.shape)
            best = (max(r - 1, 0) + int(k[0]), max(c - 1, 0) + int(k[1]))
            if not t[best] < t[cell]:
                break
            pos, cell = np.array(best, dtype=float), best
        path.append(pos.copy())
    return np.array(path)


def plan(
    occupied: NDArray[np.bool_],
    goal: tuple[int, int],
    *,
    start: tuple[float, float],
    safety_radius: float = 0.0,
) -> NDArray[np.float64]:
    """Fast marching path (row, col points) from ``start`` to ``goal``."""
    return descend(travel_time(occupied, goal, safety_radius=safety_radius), start)


def plan_on(
    space: NDArray[np.bool_], goal: tuple[int, int], start: tuple[float, float] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Travel time on a configuration space and the path from ``start`` (row, col) descended.

    :param space: the cells the UGV's centre may not take (already grown: no safety radius).
    :param goal: the goal cell (row, col), free in ``space``.
    :param start: the UGV's sub-cell position, or None (no path).
    :returns: the travel time [cells] (inf where the goal is not reached) and the path's
        (row, col) points, empty when there is no start or it does not reach the goal.
    """
    t = travel_time(space, goal)
    if start is None:
        return t, np.zeros((0, 2))
    cell = (int(np.rint(start[0])), int(np.rint(start[1])))
    h, w = t.shape
    if not (0 <= cell[0] < h and 0 <= cell[1] < w) or not np.isfinite(t[cell]):
        return t, np.zeros((0, 2))
    path = descend(t, start)
    if (int(np.rint(path[-1][0])), int(np.rint(path[-1][1]))) != tuple(goal):
        return t, np.zeros((0, 2))  # stuck short of the goal: no path
    return t, np.vstack([path, np.asarray(goal, dtype=float)])
