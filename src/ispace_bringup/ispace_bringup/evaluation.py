"""The run metrics of DESIGN.md (no ROS imports): distance error, curvature, D_M.

Points are map coordinates [m], arrays of shape (N, 2) with columns (x, y).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def distance_to_polyline(points: NDArray, path: NDArray, chunk: int = 2048) -> NDArray:
    """Distance [m] from each point to the nearest point of the polyline ``path``.

    :param points: (N, 2) query points.
    :param path: (M, 2) vertices; a single vertex is a point, none gives ``inf``.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) == 0:
        return np.full(len(points), np.inf)
    if len(path) == 1:
        return np.linalg.norm(points - path[0], axis=1)
    a, b = path[:-1], path[1:]
    ab = b - a
    len2 = np.maximum((ab**2).sum(axis=1), 1e-18)
    out = np.empty(len(points))
    for i in range(0, len(points), chunk):
        p = points[i:i + chunk, None, :]  # (n, 1, 2) against (1, M-1, 2) segments
        t = np.clip(((p - a) * ab).sum(axis=2) / len2, 0.0, 1.0)
        nearest = a + t[..., None] * ab
        out[i:i + chunk] = np.sqrt(((p - nearest) ** 2).sum(axis=2)).min(axis=1)
    return out


def path_length(path: NDArray) -> float:
    """Length [m] of a polyline."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def discrete_curvature(trajectory: NDArray, min_step: float = 0.005) -> NDArray:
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
    return 2.0 * cross / np.maximum(denom, 1e-18)


def min_pairwise_distance(positions: dict[str, NDArray]) -> NDArray:
    """D_M(t): the smallest distance [m] between any two UGVs at each sample (Figs. 28, 29).

    :param positions: robot id -> (N, 2) positions, all sampled at the same N times.
    """
    ids = sorted(positions)
    if len(ids) < 2:
        n = len(next(iter(positions.values()))) if positions else 0
        return np.full(n, np.inf)
    stacked = np.stack([np.asarray(positions[i], dtype=float) for i in ids])  # (R, N, 2)
    diff = stacked[:, None] - stacked[None, :]
    dist = np.linalg.norm(diff, axis=3)
    r = len(ids)
    dist[np.arange(r), np.arange(r)] = np.inf
    return dist.min(axis=(0, 1))


def arrival_index(positions: NDArray, goal: tuple[float, float], tolerance: float) -> int | None:
    """The first sample within ``tolerance`` [m] of ``goal``, or None."""
    d = np.linalg.norm(np.asarray(positions, dtype=float) - np.asarray(goal), axis=1)
    hits = np.nonzero(d <= tolerance)[0]
    return int(hits[0]) if len(hits) else None
