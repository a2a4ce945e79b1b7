"""The run metrics of DESIGN.md (no ROS imports): ideal path, errors, curvature, clearance.

D_M, stalls; the clearance is between the UGV's body and the world's true obstacles.

Points are map coordinates [m], arrays of shape (N, 2) with columns (x, y).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from ispace_common.geometry import cell_to_map, map_to_cell, nearest_cell
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from ispace_planner.harmonic import HarmonicField
    from ispace_sim.world import World

Points = NDArray[np.float64]


def solve_edges(edges: NDArray[np.bool_], goal: tuple[float, float], *, resolution: float,
                origin: tuple[float, float] = (0.0, 0.0), growth: float = 0.0,
                start: tuple[float, float] | None = None,
                footprint: float = 0.0) -> HarmonicField:
    """The harmonic field of an edge map (bottom row first) to ``goal`` [m], goal cell freed.

    Solved on the configuration space as the planner does: edges grown by ``growth`` [m],
    a disc of ``footprint`` [m] around ``start`` [m] kept free.

    :param resolution: metres per cell; ``origin``: the grid's lower-left corner [m].
    """
    from ispace_planner.configuration_space import configuration_space
    from ispace_planner.harmonic import solve

    goal_cell = nearest_cell(goal[0], goal[1], resolution, origin=origin)
    robot = None
    if start is not None:
        r, c = map_to_cell(start[0], start[1], resolution, origin=origin)
        robot = (float(r), float(c))
    occupied = configuration_space(edges, growth=growth / resolution, robot=robot,
                                   footprint=footprint / resolution)
    occupied[goal_cell] = False
    return solve(occupied, goal_cell)


def ideal_path(field: HarmonicField, start: tuple[float, float], *, resolution: float,
               origin: tuple[float, float] = (0.0, 0.0)) -> Points:
    """The ideal path [m]: ``follow`` on a field from the UGV's start point [m].

    :param resolution: metres per cell; ``origin``: the grid's lower-left corner [m].
    """
    from ispace_planner.harmonic import follow

    r0, c0 = map_to_cell(start[0], start[1], resolution, origin=origin)
    path_rc = follow(field, (float(r0), float(c0)))
    x, y = cell_to_map(path_rc[:, 0], path_rc[:, 1], resolution, origin=origin)
    return np.stack([x, y], axis=1)


def distance_to_polyline(points: ArrayLike, path: ArrayLike, *, chunk: int = 2048) -> Points:
    """Distance [m] from each point to the nearest point of the polyline ``path``.

    :param points: (N, 2) query points.
    :param path: (M, 2) vertices; a single vertex is a point, none gives ``inf``.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    poly = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(poly) == 0:
        return np.full(len(pts), np.inf)
    if len(poly) == 1:
        return np.asarray(np.linalg.norm(pts - poly[0], axis=1), dtype=float)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    len2 = np.maximum((ab**2).sum(axis=1), 1e-18)
    out = np.empty(len(pts))
    for i in range(0, len(pts), chunk):
        p = pts[i:i + chunk, None, :]  # (n, 1, 2) against (1, M-1, 2) segments
        t = np.clip(((p - a) * ab).sum(axis=2) / len2, 0.0, 1.0)
        nearest = a + t[..., None] * ab
        out[i:i + chunk] = np.sqrt(((p - nearest) ** 2).sum(axis=2)).min(axis=1)
    return out


def path_length(path: ArrayLike) -> float:
    """Length [m] of a polyline."""
    poly = np.asarray(path, dtype=float).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(poly, axis=0), axis=1).sum())


def discrete_curvature(trajectory: ArrayLike, min_step: float = 0.005) -> Points:
    """Menger curvature [1/m] at the interior vertices of a trajectory (paper Figs. 20, 21).

    The trajectory is first resampled so that consecutive vertices are at least
    ``min_step`` [m] apart: a UGV at rest or turning in place has no defined curvature,
    and the position noise of tiny steps would dominate.
    """
    traj = np.asarray(trajectory, dtype=float).reshape(-1, 2)
    if len(traj) == 0:
        return np.zeros(0)
    keep = [traj[0]]
    for p in traj[1:]:
        if np.linalg.norm(p - keep[-1]) >= min_step:
            keep.append(p)
    pts = np.array(keep)
    if len(pts) < 3:
        return np.zeros(0)
    a, b, c = pts[:-2], pts[1:-1], pts[2:]
    ab, bc, ca = b - a, c - b, a - c
    cross = ab[:, 0] * bc[:, 1] - ab[:, 1] * bc[:, 0]
    denom = (np.linalg.norm(ab, axis=1) * np.linalg.norm(bc, axis=1)
             * np.linalg.norm(ca, axis=1))
    return np.asarray(2.0 * cross / np.maximum(denom, 1e-18), dtype=float)


def min_pairwise_distance(positions: Mapping[str, ArrayLike]) -> Points:
    """D_M(t): the smallest distance [m] between any two UGVs at each sample (Figs. 28, 29).

    :param positions: robot id -> (N, 2) positions, all sampled at the same N times.
    """
    ids = sorted(positions)
    if len(ids) < 2:
        n = len(np.asarray(next(iter(positions.values())))) if positions else 0
        return np.full(n, np.inf)
    stacked = np.stack([np.asarray(positions[i], dtype=float) for i in ids])  # (R, N, 2)
    diff = stacked[:, None] - stacked[None, :]
    dist = np.linalg.norm(diff, axis=3)
    r = len(ids)
    dist[np.arange(r), np.arange(r)] = np.inf
    return np.asarray(dist.min(axis=(0, 1)), dtype=float)


def stall_spans(times: ArrayLike, positions: ArrayLike, *, goal: tuple[float, float],
                tolerance: float, max_speed: float, after: float, fraction: float = 0.2,
                hold: float = 3.0, window: float = 0.5) -> list[tuple[float, float]]:
    """The stalls of a run: (begin, end) [s] of each span of ``hold`` seconds or more.

    In a stall the UGV's speed stays below ``fraction`` x ``max_speed`` away from its goal.

    The speed at a sample is its displacement over the last ``window`` seconds, so sensor
    noise and a brief turn in place do not end a stall; samples before ``after`` (the first
    command plus a window) and within ``tolerance`` [m] of the goal never stall.

    :param times: sample times [s], increasing; ``positions`` (N, 2) [m] at those times.
    """
    t = np.asarray(times, dtype=float)
    xy = np.asarray(positions, dtype=float).reshape(-1, 2)
    if len(t) < 2:
        return []
    back = np.searchsorted(t, t - window, side='left')
    dt = t - t[back]
    speed = np.where(dt > 0, np.linalg.norm(xy - xy[back], axis=1) / np.maximum(dt, 1e-9),
                     np.inf)
    away = np.linalg.norm(xy - np.asarray(goal, dtype=float), axis=1) > tolerance
    slow = (speed < fraction * max_speed) & away & (t >= after + window)
    spans: list[tuple[float, float]] = []
    edges = np.diff(np.concatenate([[0], slow.astype(np.int8), [0]]))
    for begin, end in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True):
        if t[end - 1] - t[begin] >= hold:
            spans.append((float(t[begin]), float(t[end - 1])))
    return spans


def aligned_positions(tables: Mapping[str, NDArray[np.float64]]) -> tuple[
        NDArray[np.float64], dict[str, NDArray[np.float64]]]:
    """The sample times every robot has, and each robot's (N, 2) positions at them.

    :param tables: robot id -> its samples (columns t, x, y, ...); the simulator stamps the
        ground truth of every robot of one step alike.
    """
    keys = {rid: np.rint(tab[:, 0] * 1e6).astype(np.int64) for rid, tab in tables.items()}
    common = None
    for k in keys.values():
        common = k if common is None else np.intersect1d(common, k)
    if common is None:
        return np.zeros(0), {}
    out = {}
    for rid, tab in tables.items():
        idx = np.searchsorted(keys[rid], common)
        out[rid] = tab[idx, 1:3]
    return common.astype(float) * 1e-6, out


def arrival_index(positions: ArrayLike, goal: tuple[float, float], *,
                  tolerance: float) -> int | None:
    """The first sample within ``tolerance`` [m] of ``goal``, or None."""
    d = np.linalg.norm(np.asarray(positions, dtype=float) - np.asarray(goal), axis=1)
    hits = np.nonzero(d <= tolerance)[0]
    return int(hits[0]) if len(hits) else None


def distance_to_polygon(points: ArrayLike, vertices: ArrayLike) -> Points:
    """Distance [m] from each point to a polygon (its boundary and inside), 0 inside.

    :param vertices: (K, 2) corners in order, either winding; concave polygons too.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    a = np.asarray(vertices, dtype=float).reshape(-1, 2)
    b = np.roll(a, -1, axis=0)
    dist = distance_to_polyline(pts, np.vstack([a, a[:1]]))
    # even-odd rule: a horizontal ray to +x crosses the edges an odd number of times inside
    x, y = pts[:, 0:1], pts[:, 1:2]
    straddles = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide='ignore', invalid='ignore'):
        cross_x = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    inside = (np.count_nonzero(straddles & (x < cross_x), axis=1) % 2) == 1
    return np.where(inside, 0.0, dist)


def obstacle_distance(points: ArrayLike, world: World, *, walls: bool = True) -> Points:
    """Distance [m] from each point to the nearest obstacle of ``world`` or floor edge.

    The true geometry: rectangles and polygons by their corners, circles by centre and
    radius, and the workspace's walls, whose faces are the floor's edges (negative outside
    the floor).

    :param walls: count the walls (else the obstacles only; inf with none).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    x, y = pts[:, 0], pts[:, 1]
    best = (np.minimum.reduce([x, world.width - x, y, world.height - y]) if walls
            else np.full(len(pts), np.inf))
    for ob in world.obstacles:
        if ob.kind == 'circle':
            d = np.linalg.norm(pts - np.asarray(ob.center), axis=1) - ob.radius
            best = np.minimum(best, np.maximum(d, 0.0))
        else:
            best = np.minimum(best, distance_to_polygon(pts, ob.vertices))
    return np.asarray(best, dtype=float)


def clearance(points: ArrayLike, world: World, *, radius: float) -> Points:
    """Clearance [m] of a disc of ``radius`` at each point from ``world``'s obstacles and walls.

    0 or less: the disc touches or overlaps one.
    """
    return obstacle_distance(points, world) - radius
