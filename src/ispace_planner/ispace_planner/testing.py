"""Numpy oracles of the harmonic field for tests (no ROS imports, no solver kernels).

The compiled kernels' arithmetic written again independently: exponentials of log-u
differences over shifted arrays; and the packed test grids' loader.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ispace_planner.harmonic import HarmonicField, follow

CROSS = ndimage.generate_binary_structure(2, 1)  # 4-connectivity
NEIGHBOURS = ((0, 1), (0, -1), (1, 0), (-1, 0))  # (d_row, d_col)


def shift(a: np.ndarray, dr: int, dc: int, fill: float) -> np.ndarray:
    """out[r, c] = a[r + dr, c + dc], ``fill`` outside."""
    out = np.full_like(a, fill)
    h, w = a.shape
    out[max(0, -dr):h - max(0, dr), max(0, -dc):w - max(0, dc)] = a[
        max(0, dr):h - max(0, -dr), max(0, dc):w - max(0, -dc)
    ]
    return out


def neighbour_sum_ratio(log_u: np.ndarray) -> np.ndarray:
    """Oracle: sum over 4-neighbours of u_n / u (as exp differences, no underflow)."""
    with np.errstate(invalid='ignore', over='ignore'):
        total = np.zeros_like(log_u)
        for dr, dc in NEIGHBOURS:
            total += np.exp(shift(log_u, dr, dc, -np.inf) - log_u)
    return total


def laplace_residual(log_u: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Oracle: relative discrete-Laplacian residual |sum_n u_n - 4 u| / (4 u) on ``cells``."""
    out: np.ndarray = np.abs(neighbour_sum_ratio(log_u)[cells] - 4.0) / 4.0
    return out


def count_stalls(key: np.ndarray, reachable: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """Oracle: reachable non-goal cells with no strictly higher 4-neighbour."""
    best = np.full_like(key, -np.inf)
    for dr, dc in NEIGHBOURS:
        np.maximum(best, shift(key, dr, dc, -np.inf), out=best)
    stalled = reachable & ~(best > key)
    stalled[goal] = False
    return stalled


def reaches(hf: HarmonicField, start: tuple[float, float]) -> bool:
    """Whether the path followed from ``start`` ends at the goal."""
    path = follow(hf, start)
    return tuple(np.rint(path[-1]).astype(int)) == hf.goal


def load_packed_grid(path: Path) -> tuple[NDArray[np.bool_], tuple[int, int]]:
    """A bool grid and its goal from an ``.npz`` of ``bits`` (np.packbits), ``shape``, ``goal``."""
    data = np.load(path)
    occ = np.unpackbits(data['bits'])[:int(np.prod(data['shape']))].reshape(
        data['shape']).astype(bool)
    return occ, (int(data['goal'][0]), int(data['goal'][1]))
