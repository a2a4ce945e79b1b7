"""Conjugate gradients on the masked 5-point Laplacian, preconditioned by the V-cycle.

``rhs`` makes the right-hand side of A u = b from the Dirichlet values, ``pcg`` solves it in
the red-black layout of ``multigrid`` (CG in float64 or float32, the V-cycle in float32) and
``relative_residual`` checks the result cell by cell, relative to u.
"""

from __future__ import annotations

import threading
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from ispace_planner.kernels import jit
from ispace_planner.kernels.multigrid import Levels, from_planes, matvec, to_planes, vcycle
from ispace_planner.kernels.stencil import cross, cross_flat


@jit
def rhs(unknown: NDArray[np.uint8], fixed: NDArray[np.float64]
        ) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """B = sum of the Dirichlet neighbours' values at unknown cells (flat, 0 elsewhere)."""
    h, w = unknown.shape
    b = np.zeros(h * w)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if unknown[i, j]:
                in_up, in_down, in_left, in_right = cross(unknown, i, j)
                up, down, left, right = cross(fixed, i, j)
                s = 0.0
                if not in_up:
                    s += up
                if not in_down:
                    s += down
                if not in_left:
                    s += left
                if not in_right:
                    s += right
                b[i * w + j] = s
    return b


@jit
def relative_residual(unknown: NDArray[np.uint8], u: NDArray[np.float64], *,
                      b: NDArray[np.float64]
                      ) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """|b - A u| / (4 u) on unknown cells (inf where u <= 0), 0 elsewhere (all flat)."""
    h, w = unknown.shape
    mk = unknown.ravel()
    out = np.zeros(h * w)
    for a in range(w, h * w - w):
        if mk[a]:
            up, down, left, right = cross_flat(u, a, w)
            r = abs(b[a] - 4.0 * u[a] + left + right + up + down)
            out[a] = r / (4.0 * u[a]) if u[a] > 0.0 else np.inf
    return out


@numba.njit(cache=True, nogil=True, fastmath={'reassoc'})
def _dot(a: NDArray[np.floating[Any]], b: NDArray[np.floating[Any]]
         ) -> float:  # pragma: no cover - compiled
    """Sum a * b, reassociated so that it vectorises.

    The order is the same on every run of one build, so solves stay reproducible.
    """
    s = 0.0
    for k in range(a.size):
        s += a[k] * b[k]
    return s


@numba.njit(cache=True, nogil=True, fastmath={'reassoc'})
def _step(x: NDArray[np.floating[Any]], r: NDArray[np.floating[Any]],
          p: NDArray[np.floating[Any]], q: NDArray[np.floating[Any]], alpha: float
          ) -> float:  # pragma: no cover - compiled
    """X += alpha p, r -= alpha q and the new r . r, in one pass (reassociated as ``_dot``)."""
    s = 0.0
    for k in range(r.size):
        x[k] += alpha * p[k]
        rk = r[k] - alpha * q[k]
        r[k] = rk
        s += rk * rk
    return s


def pcg_work_size(lv: Levels) -> tuple[int, int]:
    """Lengths of the CG and the float32 V-cycle scratch arrays that ``pcg`` needs."""
    return int(6 * lv.off[1]), int(3 * lv.off[lv.levels])


_SCRATCH = threading.local()


def pcg_scratch(lv: Levels, dtype: type[np.floating[Any]] = np.float64
                ) -> tuple[NDArray[np.floating[Any]], NDArray[np.float32]]:
    """CG (``dtype``) and V-cycle (float32) work arrays for ``pcg`` on ``lv``.

    They are kept per thread and reused, so that a solve does not page-fault fresh memory in.
    """
    sizes = pcg_work_size(lv)
    bufs = getattr(_SCRATCH, 'bufs', None)
    if bufs is None:
        bufs = _SCRATCH.bufs = {}
    cg, vc = bufs.get(dtype), bufs.get('v')
    if cg is None or cg.size < sizes[0]:
        cg = bufs[dtype] = np.empty(sizes[0], dtype)
    if vc is None or vc.size < sizes[1]:
        vc = bufs['v'] = np.empty(sizes[1], np.float32)
    return cg, vc


@jit
def pcg(lv: Levels, b: NDArray[np.float64], *, x: NDArray[np.float64], rtol: float,
        maxiter: int, nu: int, coarse_sweeps: int, work: NDArray[np.floating[Any]],
        work32: NDArray[np.float32]) -> tuple[int, float]:  # pragma: no cover - compiled
    """Multigrid-preconditioned CG on A x = b from the initial guess ``x``, in place.

    Both are flat natural grids. Stops when ||b - A x||_2 <= rtol ||b||_2.

    The body is one CG loop, kept whole (over 60 lines) so that it reads as the textbook
    algorithm.

    :param work: scratch of at least ``pcg_work_size()[0]`` (CG runs in its dtype);
        ``work32``: float32 scratch of ``pcg_work_size()[1]`` for the V-cycle.
    :returns: (iterations, max-norm of the final true residual).
    """
    h, w, pw = lv.hh[0], lv.ww[0], lv.hw[0]
    m = lv.m
    n = lv.off[1]
    nl = lv.off[lv.levels]
    bp = work[0:n]
    xp = work[n:2 * n]
    r = work[2 * n:3 * n]
    z = work[3 * n:4 * n]
    p = work[4 * n:5 * n]
    q = work[5 * n:6 * n]
    xs = work32[0:nl]
    bs = work32[nl:2 * nl]
    t = work32[2 * nl:3 * nl]
    bp[:] = 0.0  # the padding column of an odd width must hold zeros
    xp[:] = 0.0
    to_planes(b, 0, h, w, pw, bp)
    to_planes(x, 0, h, w, pw, xp)
    for a in range(n):
        xp[a] *= m[a]
    matvec(lv, xp, q)
    for a in range(n):
        r[a] = m[a] * (bp[a] - q[a])
    bb = _dot(bp, bp)  # b is 0 off the unknown cells
    rr = _dot(r, r)
    tol2 = rtol * rtol * bb
    it = 0
    if rr > tol2:
        vcycle(lv, r, z, xs, bs, t, nu, coarse_sweeps)
        p[:] = z
        rz = _dot(r, z)
        while it < maxiter:
            it += 1
            matvec(lv, p, q)
            pq = _dot(p, q)
            if pq <= 0.0:
                break
            rr = _step(xp, r, p, q, rz / pq)
            if rr <= tol2 or it == maxiter:
                break
            vcycle(lv, r, z, xs, bs, t, nu, coarse_sweeps)
            rz_new = _dot(r, z)
            beta = rz_new / rz
            rz = rz_new
            for a in range(n):
                p[a] = z[a] + beta * p[a]
    matvec(lv, xp, q)
    res = 0.0
    for a in range(n):
        d = m[a] * abs(bp[a] - q[a])
        if d > res:
            res = d
    from_planes(xp, 0, h, w, pw, x)
    return it, res
