"""The paper's solver, for comparison: red-black successive over-relaxation on phi.

A fixed number of sweeps from phi = 1, as in the paper; far down a corridor phi stays
exactly 1 in floating point, so the field is flat there and the robot stalls (``stalls``
counts those cells).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ispace_planner.field import HarmonicField, SolverConfig
from ispace_planner.kernels import grid_ops


def sor_phi(
    occupied: NDArray[np.bool_], goal: tuple[int, int], *, iterations: int, omega: float
) -> NDArray[np.float64]:
    """The paper's relaxation: red-black SOR sweeps on phi (1 everywhere at start, 0 at goal)."""
    h, w = occupied.shape
    free = ~occupied
    free[0, :] = free[-1, :] = False
    free[:, 0] = free[:, -1] = False
    free[goal] = False
    phi = np.ones((h, w))
    phi[goal] = 0.0
    rows, cols = np.indices((h, w))
    colours = [free & ((rows + cols) % 2 == k) for k in (0, 1)]
    for _ in range(iterations):
        for mask in colours:
            avg = np.zeros_like(phi)
            avg[1:-1, 1:-1] = 0.25 * (
                phi[:-2, 1:-1] + phi[2:, 1:-1] + phi[1:-1, :-2] + phi[1:-1, 2:]
            )
            phi[mask] += omega * (avg[mask] - phi[mask])
    return phi


def solve_sor(
    occupied: NDArray[np.bool_], goal: tuple[int, int], *, reach: NDArray[np.bool_],
    config: SolverConfig,
) -> HarmonicField:
    """The field of ``sor_phi`` with eq. (9)'s directions; ``reach``: the goal's component."""
    phi = sor_phi(occupied, goal, iterations=config.sor_iterations, omega=config.sor_omega)
    u = 1.0 - phi
    with np.errstate(divide='ignore'):
        log_u = np.where(reach & (u > 0), np.log(np.maximum(u, 1e-320)), -np.inf)
    key = np.where(reach, log_u, -np.inf)
    # -grad(phi) by central differences of phi itself (the paper's eq. (9))
    pad = np.pad(phi, 1, constant_values=1.0)
    gx = (pad[1:-1, :-2] - pad[1:-1, 2:]) / 2.0
    gy = (pad[:-2, 1:-1] - pad[2:, 1:-1]) / 2.0
    norm = np.hypot(gx, gy)
    ok = reach & (norm > 0)
    ok[goal] = False
    vx = np.where(ok, gx / np.where(ok, norm, 1.0), 0.0)
    vy = np.where(ok, gy / np.where(ok, norm, 1.0), 0.0)
    stalled = grid_ops.stall_mask(key, reach, goal=goal)
    return HarmonicField(log_u=log_u, key=key, vx=vx, vy=vy, reachable=reach, goal=goal,
                         method='sor', iterations=config.sor_iterations,
                         stalls=int(stalled.sum()), kind='sor')
