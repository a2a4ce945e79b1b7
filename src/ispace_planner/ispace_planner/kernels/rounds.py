"""The rescaled rounds' per-region work in one pass each: a region's problem and its result.

``ispace_planner.full_solve`` re-solves each deep region with its boundary values rescaled so
that the largest is 1; ``region_problem`` sets that problem up and ``accept_region`` takes
the solution's accepted cells back into log u. Each replaces a dozen numpy passes over the
region's box (a round's fixed cost, paid by every warm correction with a deep shadow).
Both take the round's whole arrays and the region's box as its mask and first cell
(``corner``); the region's cells never lie on the box border (the box is the region's,
grown by one).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ispace_planner.kernels import jit
from ispace_planner.kernels.stencil import OFFSETS


@jit
def region_problem(log_u: NDArray[np.float64], guess: NDArray[np.float64], *,
                   region: NDArray[np.bool_], corner: tuple[int, int]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_],
                              float]:  # pragma: no cover - compiled
    """The rescaled Dirichlet problem of ``region`` (box-shaped, its first cell ``corner``).

    :param guess: log u estimates (-inf: none), CG's start where log u is not finite.
    :returns: (box-shaped: boundary values exp(log_u - offset) on the finite cells next to
        the region, 0 elsewhere; CG's start exp(min(start - offset, 0)) on the region;
        those boundary cells; offset = their largest log u, -inf when there are none).
    """
    h, w = region.shape
    r0, c0 = corner
    known = np.zeros((h, w), np.bool_)
    offset = -np.inf
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if not region[i, j]:
                continue
            for dr, dc in OFFSETS:
                a, b = i + dr, j + dc
                v = log_u[r0 + a, c0 + b]
                if not region[a, b] and np.isfinite(v):
                    known[a, b] = True
                    offset = max(offset, v)
    bvals = np.zeros((h, w))
    x0 = np.zeros((h, w))
    if offset == -np.inf:
        return bvals, x0, known, offset
    for i in range(h):
        for j in range(w):
            v = log_u[r0 + i, c0 + j]
            if known[i, j]:
                bvals[i, j] = np.exp(v - offset)
            elif region[i, j]:
                start = v if np.isfinite(v) else guess[r0 + i, c0 + j]
                x0[i, j] = np.exp(min(start - offset, 0.0))
    return bvals, x0, known, offset


@jit
def accept_region(log_u: NDArray[np.float64], guess: NDArray[np.float64],
                  remaining: NDArray[np.bool_], *, region: NDArray[np.bool_],
                  corner: tuple[int, int], u: NDArray[np.float64], rel: NDArray[np.float64],
                  offset: float, accept: float,
                  depth_cut: float) -> int:  # pragma: no cover - compiled
    """Take a region's solution ``u`` (rescaled by ``offset``) into log u, in place.

    ``region``, ``u`` and ``rel`` are box-shaped (first cell ``corner``), the rest whole.

    A region cell is accepted when u >= ``depth_cut`` and its relative residual ``rel`` and
    that of its region neighbours are <= ``accept``: its log u is set, it leaves
    ``remaining``; the others get -inf and join ``remaining``. ``guess`` gets every region
    cell's offset + log u (-inf where u <= 0).

    :returns: the cells accepted.
    """
    h, w = region.shape
    r0, c0 = corner
    ok = np.zeros((h, w), np.bool_)
    for i in range(h):
        for j in range(w):
            ok[i, j] = region[i, j] and rel[i, j] <= accept and u[i, j] >= depth_cut
    n = 0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if not region[i, j]:
                continue
            good = ok[i, j]
            if good:
                for dr, dc in OFFSETS:
                    a, b = i + dr, j + dc
                    if region[a, b] and not ok[a, b]:
                        good = False
            v = u[i, j]
            lv = offset + np.log(v) if v > 0.0 else -np.inf
            guess[r0 + i, c0 + j] = lv
            log_u[r0 + i, c0 + j] = lv if good else -np.inf
            remaining[r0 + i, c0 + j] = not good
            n += good
    return n


@jit
def break_edge(log_u: NDArray[np.float64], remaining: NDArray[np.bool_], *,
               deep: NDArray[np.bool_], unknown: NDArray[np.bool_],
               tol: float) -> int:  # pragma: no cover - compiled
    """Reset the resolved cells next to ``deep`` whose Laplace residual exceeds ``tol``.

    Their relative residual |sum_n exp(log u_n - log u) - 4| / 4 is taken on the values
    before any reset; they get -inf and join ``remaining`` (in place).

    :returns: the cells reset.
    """
    h, w = log_u.shape
    bad = np.zeros((h, w), np.bool_)
    n = 0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            k = log_u[i, j]
            if deep[i, j] or not unknown[i, j] or not np.isfinite(k):
                continue
            s = 0.0
            touches = False
            for dr, dc in OFFSETS:
                touches = touches or deep[i + dr, j + dc]
                s += np.exp(log_u[i + dr, j + dc] - k)
            if touches and not abs(s - 4.0) / 4.0 <= tol:
                bad[i, j] = True
                n += 1
    for i in range(h):
        for j in range(w):
            if bad[i, j]:
                log_u[i, j] = -np.inf
                remaining[i, j] = True
    return n
