"""The paper's solver, for comparison: red-black successive over-relaxation on phi.

A fixed number of sweeps from phi = 1, as in the paper; far down a corridor phi stays
exactly 1 in floating point, so the field is flat there and the robot stalls (``stalls``
counts those cells). ``stall_history`` measures how many cells stall after how many
sweeps, continuing one relaxation through increasing sweep counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from numpy.typing import NDArray

from ispace_planner.field import HarmonicField, SolverConfig
from ispace_planner.kernels import grid_ops, relaxation


def sor_unknown(occupied: NDArray[np.bool_], goal: tuple[int, int]) -> NDArray[np.bool_]:
    """The cells the relaxation moves: free, off the array border, not the goal."""
    free = ~np.asarray(occupied, dtype=bool)
    free[0, :] = free[-1, :] = False
    free[:, 0] = free[:, -1] = False
    free[goal] = False
    return free


def sor_start(shape: tuple[int, int], goal: tuple[int, int]) -> NDArray[np.float64]:
    """The paper's start: phi = 1 everywhere (obstacles' value), 0 at the goal."""
    phi = np.ones(shape)
    phi[goal] = 0.0
    return phi


def sor_phi(
    occupied: NDArray[np.bool_], goal: tuple[int, int], *, iterations: int, omega: float
) -> NDArray[np.float64]:
    """The paper's relaxation: red-black SOR sweeps on phi (1 everywhere at start, 0 at goal)."""
    phi = sor_start(occupied.shape, goal)
    return relaxation.sor_sweeps(phi, sor_unknown(occupied, goal), omega=omega,
                                 sweeps=iterations)


def sor_key(phi: NDArray[np.float64], reach: NDArray[np.bool_]) -> NDArray[np.float64]:
    """log(1 - phi) on reachable cells where phi < 1, -inf elsewhere (the potential climbed)."""
    u = 1.0 - phi
    with np.errstate(divide='ignore'):
        return np.where(reach & (u > 0), np.log(np.maximum(u, 1e-320)), -np.inf)


def solve_sor(
    occupied: NDArray[np.bool_], goal: tuple[int, int], *, reach: NDArray[np.bool_],
    config: SolverConfig,
) -> HarmonicField:
    """The field of ``sor_phi`` with eq. (9)'s directions; ``reach``: the goal's component."""
    phi = sor_phi(occupied, goal, iterations=config.sor_iterations, omega=config.sor_omega)
    log_u = sor_key(phi, reach)
    key = log_u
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


@dataclass(frozen=True)
class StallHistory:
    """How many cells the paper's SOR leaves stalled after each checked sweep count.

    :param sweeps: the sweep counts checked, increasing.
    :param stalls: reachable non-goal cells with no strictly higher 4-neighbour (flat or a
        local maximum of phi: the robot stops there), at each count.
    :param cells: reachable non-goal cells (the share's denominator).
    """

    sweeps: tuple[int, ...]
    stalls: tuple[int, ...]
    cells: int

    def share(self, index: int = -1) -> float:
        """The stalled share of the reachable cells at ``sweeps[index]``."""
        return self.stalls[index] / self.cells if self.cells else 0.0

    @property
    def first_clear(self) -> int | None:
        """The first checked sweep count that left no cell stalled, or None."""
        return next((n for n, s in zip(self.sweeps, self.stalls, strict=True) if s == 0), None)


def checkpoints(first: int, last: int, *, ratio: float = 1.1) -> list[int]:
    """Sweep counts from ``first`` to ``last`` (both included), each ~``ratio`` times the last.

    :raises ValueError: ``first`` < 1, ``last`` < ``first`` or ``ratio`` <= 1.
    """
    if first < 1 or last < first or not ratio > 1.0:
        raise ValueError(f'checkpoints({first}, {last}, ratio={ratio}): need 1 <= first <= '
                         'last and ratio > 1')
    out = [first]
    while out[-1] < last:
        out.append(min(last, max(out[-1] + 1, round(out[-1] * ratio))))
    return out


def stall_history(occupied: NDArray[np.bool_], goal: tuple[int, int], *, omega: float,
                  sweeps: Sequence[int], stop_when_clear: bool = True) -> StallHistory:
    """The stalls of ``sor_phi`` after each count of ``sweeps``, continuing one relaxation.

    :param sweeps: increasing sweep counts (one relaxation runs through all of them).
    :param stop_when_clear: stop at the first count that leaves no stall.
    :raises ValueError: counts that do not increase, or a goal on an occupied cell.
    """
    counts = [int(n) for n in sweeps]
    if any(b <= a for a, b in pairwise(counts)) or counts[0] < 0:
        raise ValueError(f'sweep counts must increase from >= 0, got {counts}')
    occupied = np.ascontiguousarray(occupied, dtype=bool)
    if occupied[goal]:
        raise ValueError(f'goal {goal} is on an occupied cell')
    reach = grid_ops.flood_fill(occupied, goal)
    unknown = sor_unknown(occupied, goal)
    phi = sor_start(occupied.shape, goal)
    done, seen, stalls = 0, [], []
    for n in counts:
        relaxation.sor_sweeps(phi, unknown, omega=omega, sweeps=n - done)
        done = n
        stalled = int(grid_ops.stall_mask(sor_key(phi, reach), reach, goal=goal).sum())
        seen.append(n)
        stalls.append(stalled)
        if stop_when_clear and stalled == 0:
            break
    return StallHistory(sweeps=tuple(seen), stalls=tuple(stalls),
                        cells=max(0, int(reach.sum()) - 1))
