"""The field kept as log u: Laplace residuals, unit directions and work-list relaxation.

u itself underflows a few hundred cells down a corridor, so these kernels take ``log_u``
(-inf where u = 0) and ``u = exp(log_u)`` side by side: they compute with u where u and its
neighbours are normal floats (one exponential per cell, taken once by numpy's vectorised
exp) and with differences of log u, which hold at any depth, elsewhere.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ispace_planner.kernels import jit, jit_inline
from ispace_planner.kernels.stencil import cross, cross_flat

U_MIN = 1e-280  # below this u = exp(key) loses precision (subnormals start at 2.2e-308)


@jit_inline
def _ratios(key: NDArray[np.float64], u: NDArray[np.float64], i: int, j: int
            ) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """u_n / u at (i, j) for the neighbours up, down, left, right (``u = exp(key)``).

    As a quotient of u where u and the neighbours' u are normal floats, else as
    exp(key_n - key).
    """
    ui = u[i, j]
    uu, ud, ul, ur = cross(u, i, j)
    ku, kd, kl, kr = cross(key, i, j)
    if (U_MIN <= ui and (U_MIN <= uu or ku == -np.inf) and (U_MIN <= ud or kd == -np.inf)
            and (U_MIN <= ul or kl == -np.inf) and (U_MIN <= ur or kr == -np.inf)):
        inv = 1.0 / ui
        return uu * inv, ud * inv, ul * inv, ur * inv
    k = key[i, j]
    return np.exp(ku - k), np.exp(kd - k), np.exp(kl - k), np.exp(kr - k)


@jit_inline
def set_unit_gradient(key: NDArray[np.float64], u: NDArray[np.float64], i: int, j: int,
                      vx: NDArray[np.float64],
                      vy: NDArray[np.float64]) -> None:  # pragma: no cover - compiled
    """vx, vy at (i, j) = unit grad(u) by central differences of u / u_centre (0 if flat)."""
    up, down, left, right = _ratios(key, u, i, j)
    gx = (right - left) / 2.0
    gy = (down - up) / 2.0
    norm = np.hypot(gx, gy)
    if norm > 0.0 and np.isfinite(norm):
        vx[i, j] = gx / norm
        vy[i, j] = gy / norm
    else:
        vx[i, j] = 0.0
        vy[i, j] = 0.0


@jit_inline
def cell_residual(log_u: NDArray[np.float64], u: NDArray[np.float64], i: int, j: int
                  ) -> float:  # pragma: no cover - compiled
    """Relative Laplace residual |sum_n u_n / u - 4| / 4 of cell (i, j)."""
    up, down, left, right = _ratios(log_u, u, i, j)
    return abs(up + down + left + right - 4.0) / 4.0


@jit
def directions(key: NDArray[np.float64], u: NDArray[np.float64], *,
               reachable: NDArray[np.bool_], goal: tuple[int, int]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover
    """Unit grad(u) by central differences of u / u_centre: (vx, vy); ``u = exp(key)``."""
    h, w = key.shape
    gr, gc = goal
    vx = np.zeros((h, w))
    vy = np.zeros((h, w))
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if reachable[i, j] and not (i == gr and j == gc) and np.isfinite(key[i, j]):
                set_unit_gradient(key, u, i, j, vx, vy)
    return vx, vy


@jit
def max_laplace_residual(log_u: NDArray[np.float64], u: NDArray[np.float64], *,
                         cells: NDArray[np.bool_]) -> float:  # pragma: no cover - compiled
    """Max |sum_n u_n / u - 4| / 4 over ``cells``; ``u = exp(log_u)``."""
    h, w = log_u.shape
    res = 0.0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if cells[i, j]:
                d = cell_residual(log_u, u, i, j)
                if d > res:
                    res = d
    return res


@jit
def residual_above(log_u: NDArray[np.float64], u: NDArray[np.float64], *,
                   cells: NDArray[np.bool_],
                   tol: float) -> NDArray[np.bool_]:  # pragma: no cover - compiled
    """``cells`` whose relative Laplace residual |sum_n u_n / u - 4| / 4 exceeds ``tol``."""
    h, w = log_u.shape
    out = np.zeros((h, w), np.bool_)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if cells[i, j] and not cell_residual(log_u, u, i, j) <= tol:
                out[i, j] = True
    return out


@jit
def relax_log_local(log_u: NDArray[np.float64], u: NDArray[np.float64], *,
                    unknown: NDArray[np.uint8], seeds: NDArray[np.int64], tol: float,
                    max_updates: int
                    ) -> tuple[int, NDArray[np.uint8], bool]:  # pragma: no cover - compiled
    """Work-list Gauss-Seidel on log u, in place: u_c = mean of its 4 neighbours.

    It starts from the ``seeds`` (flat indices); a cell is updated when its relative
    Laplace residual |sum u_n / (4 u) - 1| exceeds ``tol``, and then its unknown neighbours
    are queued. When the list empties, every cell it reached satisfies the residual bound;
    the others kept their neighbours.

    The mean is taken on u itself where u and its neighbours' u are normal floats (one log
    per update), else by log-sum-exp on log u (exact at any depth, no underflow). One work
    loop, kept whole (over 60 lines) so that its queue discipline reads in one place.

    :param log_u: float64[H, W], C-ordered; -inf where u = 0.
    :param u: exp(log_u), kept in step with it.
    :param unknown: uint8[H, W], cells solved for (never on the border).
    :returns: (updates, touched uint8 flat mask, converged: False when more than
        ``max_updates`` updates were needed; log_u is then partly relaxed).
    """
    h, w = log_u.shape
    n = h * w
    lu = log_u.ravel()
    uf = u.ravel()
    unk = unknown.ravel()
    inq = np.zeros(n, np.uint8)
    touched = np.zeros(n, np.uint8)
    cap = n + 1
    queue = np.empty(cap, np.int32)
    head = 0
    tail = 0
    size = 0
    for s in seeds:
        if unk[s] and not inq[s]:
            inq[s] = 1
            queue[tail] = s
            tail += 1
            size += 1
    updates = 0
    while size > 0:
        a = queue[head]
        head = head + 1 if head + 1 < cap else 0
        size -= 1
        inq[a] = 0
        ua = uf[a]
        up, down, left, right = cross_flat(uf, a, w)
        l_up, l_down, l_left, l_right = cross_flat(lu, a, w)
        if ((U_MIN <= left or l_left == -np.inf) and (U_MIN <= right or l_right == -np.inf)
                and (U_MIN <= up or l_up == -np.inf) and (U_MIN <= down or l_down == -np.inf)):
            un = 0.25 * (left + right + up + down)
            if un == 0.0:
                continue
            if U_MIN <= ua and abs(un / ua - 1.0) <= tol:
                continue
            new = np.log(un)
        else:
            m = max(max(l_left, l_right), max(l_up, l_down))
            if m == -np.inf:
                continue
            new = m + np.log(0.25 * (np.exp(l_left - m) + np.exp(l_right - m)
                                     + np.exp(l_up - m) + np.exp(l_down - m)))
            la = lu[a]
            if la != -np.inf and abs(np.exp(new - la) - 1.0) <= tol:
                continue
            un = np.exp(new)
        lu[a] = new
        uf[a] = un
        touched[a] = 1
        updates += 1
        if updates > max_updates:
            return updates, touched, False
        for b in (a - 1, a + 1, a - w, a + w):
            if unk[b] and not inq[b]:
                inq[b] = 1
                queue[tail] = b
                tail = tail + 1 if tail + 1 < cap else 0
                size += 1
    return updates, touched, True
