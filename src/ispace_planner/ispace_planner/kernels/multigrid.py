"""Geometric multigrid: coarse masks in red-black layout, smoothing, transfers, V-cycle.

``build_levels`` coarsens a mask: level k + 1 halves level k, and a coarse cell is unknown
only when all four of its children are unknown, so coarse grids lose narrow gaps but never
join two regions that a wall (however thin) separates. Transfers are piecewise constant:
prolongation adds a coarse value to its four children, restriction (its transpose) sums the
four children's residuals; coarse operators are the same unscaled 5-point stencil
(diagonal 4) on the coarse mask, which matches the fine operator on smooth errors. The V-cycle
smooths with red-black Gauss-Seidel (red then black before the coarse correction, black then
red after it), so it is a symmetric positive definite preconditioner for conjugate gradients.

Red-black layout: every level is stored as two colour planes, cell (i, j) of colour
c = (i + j) % 2 at plane c, row i, column j // 2. A half-sweep then reads the other plane
with unit stride, which the compiler vectorises, and a cell's four children
(2i + di, 2j + dj) all sit at column j of their planes. All levels live in one flat array
(``Levels``): level k starts at ``off[k]``, is ``hh[k]`` x ``ww[k]`` cells, each plane
``hh[k]`` x ``hw[k]`` with ``hw[k] = (ww[k] + 1) // 2``; the arithmetic (and its order) is
the same as on the natural grid.

The kernels that other kernels call (``to_planes``, ``from_planes``, ``matvec``, ``vcycle``)
take positional parameters: numba cannot bind keyword-only ones in a compiled call.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ispace_planner.kernels import jit, jit_inline

# the V-cycle runs in float32 (a preconditioner needs no more: CG in float64 takes as many
# iterations to 1e-13 as with a float64 V-cycle); typed constants keep its arithmetic float32
QUARTER = np.float32(0.25)
FOUR = np.float32(4.0)
MAX_LEVELS = 16


class Levels(NamedTuple):
    """The multigrid levels of one mask, all in one flat red-black array."""

    m: NDArray[np.float32]  # 1 on the unknown cells of every level, 0 elsewhere
    off: NDArray[np.int64]  # level k starts at off[k]; off[levels] is the total size
    hh: NDArray[np.int64]  # height of each level
    ww: NDArray[np.int64]  # width of each level
    hw: NDArray[np.int64]  # width of each level's colour planes, (ww + 1) // 2
    levels: int  # number of levels in use


@jit
def build_levels(unknown: NDArray[np.uint8]) -> Levels:  # pragma: no cover - compiled
    """The coarse masks of ``unknown`` (uint8[H, W]) down to no unknown cell or a 3-cell side."""
    h, w = unknown.shape
    hh = np.zeros(MAX_LEVELS, np.int64)
    ww = np.zeros(MAX_LEVELS, np.int64)
    hw = np.zeros(MAX_LEVELS, np.int64)
    off = np.zeros(MAX_LEVELS + 1, np.int64)
    hh[0], ww[0] = h, w
    n = 1
    while n < MAX_LEVELS and hh[n - 1] >= 6 and ww[n - 1] >= 6:
        hh[n] = (hh[n - 1] + 1) // 2
        ww[n] = (ww[n - 1] + 1) // 2
        n += 1
    for k in range(n):
        hw[k] = (ww[k] + 1) // 2
        off[k + 1] = off[k] + 2 * hh[k] * hw[k]
    m = np.zeros(off[n], np.float32)
    for i in range(h):
        for j in range(w):
            if unknown[i, j]:
                m[_at(off[0], hh[0], hw[0], i, j)] = 1.0
    levels = 1
    for k in range(1, n):
        cnt = 0
        o, fh, fw = off[k - 1], hh[k - 1], hw[k - 1]
        for ci in range(1, hh[k] - 1):
            i = 2 * ci
            if i + 1 >= fh:
                continue
            for cj in range(1, ww[k] - 1):
                j = 2 * cj
                if j + 1 >= ww[k - 1]:
                    continue
                if (m[_at(o, fh, fw, i, j)] and m[_at(o, fh, fw, i, j + 1)]
                        and m[_at(o, fh, fw, i + 1, j)] and m[_at(o, fh, fw, i + 1, j + 1)]):
                    m[_at(off[k], hh[k], hw[k], ci, cj)] = 1.0
                    cnt += 1
        if cnt == 0:
            break
        levels += 1
    return Levels(m, off, hh, ww, hw, levels)


@jit
def _at(o: int, h: int, hw: int, i: int, j: int) -> int:  # pragma: no cover - compiled
    """Flat index of natural cell (i, j) of the level at ``o`` (``h`` rows, plane width hw)."""
    return o + ((i + j) & 1) * h * hw + i * hw + (j >> 1)


@jit_inline
def _level(lv: Levels, k: int) -> tuple[int, int, int, int]:  # pragma: no cover - compiled
    """(start, height, width, plane width) of level ``k``."""
    return lv.off[k], lv.hh[k], lv.ww[k], lv.hw[k]


@jit
def to_planes(a: NDArray[np.floating[Any]], o: int, h: int, w: int, hw: int,
               out: NDArray[np.floating[Any]]) -> None:  # pragma: no cover - compiled
    """out[level at o] = flat natural grid ``a`` (h x w) in red-black layout."""
    for i in range(h):
        for j in range(w):
            out[_at(o, h, hw, i, j)] = a[i * w + j]


@jit
def from_planes(a: NDArray[np.floating[Any]], o: int, h: int, w: int, hw: int,
                 out: NDArray[np.floating[Any]]) -> None:  # pragma: no cover - compiled
    """Out (flat natural h x w) = the level at ``o`` of red-black ``a``."""
    for i in range(h):
        for j in range(w):
            out[i * w + j] = a[_at(o, h, hw, i, j)]


@jit_inline
def _row(lv: Levels, k: int, i: int, colour: int
         ) -> tuple[int, int, int, int]:  # pragma: no cover - compiled
    """Where row i's interior cells of ``colour`` lie in level ``k`` (see ``_sweep``).

    :returns: (rx, ry, n, p): flat index of the first such cell, of the other plane's cell in
        the same row and column, the number of cells, and p = (i + colour) % 2 (the other
        plane's left and right neighbours start at ry + p - 1 and ry + p).
    """
    o, h, w, hw = _level(lv, k)
    p = (i + colour) & 1
    lo = 1 - p  # first column index with j >= 1
    n = (w - 2 - p) // 2 + 1 - lo  # cells with 1 <= j <= w - 2
    size = h * hw
    return o + colour * size + i * hw + lo, o + (1 - colour) * size + i * hw + lo, n, p


@jit_inline
def _plane_cross(x: NDArray[Any], ry: int, p: int, hw: int, n: int) -> tuple[
        NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]:  # pragma: no cover - compiled
    """The stencil in red-black layout: views (up, down, left, right) of the neighbours.

    They lie in the other plane, one view element per cell of the row's ``n`` cells
    (``ry``, ``p`` from ``_row``).
    """
    return (x[ry - hw:ry - hw + n], x[ry + hw:ry + hw + n], x[ry + p - 1:ry + p - 1 + n],
            x[ry + p:ry + p + n])


@jit
def _sweep(lv: Levels, x: NDArray[np.float32], b: NDArray[np.float32], k: int,
           colour: int) -> None:  # pragma: no cover - compiled
    """One Gauss-Seidel half-sweep of level ``k`` over the cells with (row + col) % 2 == colour.

    Each row's cells of this colour are j = 2 q + p (p = (row + colour) % 2), its other-colour
    neighbours (j - 1) // 2 = q + p - 1 and (j + 1) // 2 = q + p in their plane; the loop runs
    over views that start at the first interior cell, so every index is a plain q >= 0 and
    the compiler vectorises it (a negative offset inside the loop keeps it scalar).
    """
    hw = lv.hw[k]
    for i in range(1, lv.hh[k] - 1):
        rx, ry, n, p = _row(lv, k, i, colour)
        xr = x[rx:rx + n]
        br = b[rx:rx + n]
        mr = lv.m[rx:rx + n]
        up, down, left, right = _plane_cross(x, ry, p, hw, n)
        for q in range(n):
            xr[q] = mr[q] * (QUARTER * (br[q] + left[q] + right[q] + up[q] + down[q]))


@jit
def _residual(lv: Levels, x: NDArray[np.float32], b: NDArray[np.float32],
              r: NDArray[np.float32], k: int) -> None:  # pragma: no cover - compiled
    """R = b - A x on the unknown cells of level ``k`` (0 elsewhere); loops as ``_sweep``."""
    o, h, _, hw = _level(lv, k)
    r[o:o + 2 * h * hw] = 0.0
    for c in range(2):
        for i in range(1, h - 1):
            rx, ry, n, p = _row(lv, k, i, c)
            xr = x[rx:rx + n]
            br = b[rx:rx + n]
            mr = lv.m[rx:rx + n]
            rr = r[rx:rx + n]
            up, down, left, right = _plane_cross(x, ry, p, hw, n)
            for q in range(n):
                rr[q] = mr[q] * (br[q] - FOUR * xr[q] + left[q] + right[q] + up[q] + down[q])


@jit
def _restrict_residual(lv: Levels, x: NDArray[np.float32], b: NDArray[np.float32],
                       t: NDArray[np.float32], k: int) -> None:  # pragma: no cover - compiled
    """b[level k + 1] = the level-k residual b - A x summed over the four children.

    ``t`` is scratch of level k's size; x[level k + 1] is set to 0.
    """
    m = lv.m
    of, hf, wf, pf = _level(lv, k)
    _residual(lv, x, b, t, k)
    sf = hf * pf
    oc, hc, wc, pc = _level(lv, k + 1)
    sc = hc * pc
    b[oc:oc + 2 * sc] = 0.0
    x[oc:oc + 2 * sc] = 0.0
    row = np.zeros(2 * pc, t.dtype)  # one coarse row in natural order
    n = min(wc - 1, (wf - 1) // 2)  # coarse columns 1 <= cj < n have both children
    for ci in range(1, hc - 1):
        if 2 * ci + 1 >= hf:
            break
        # children (2ci, 2cj), (2ci, 2cj + 1), (2ci + 1, 2cj), (2ci + 1, 2cj + 1) sit at
        # column cj of plane 0 row 2ci, plane 1 row 2ci, plane 1 and plane 0 row 2ci + 1
        t0 = t[of + 2 * ci * pf:of + (2 * ci + 1) * pf]
        t1 = t[of + sf + 2 * ci * pf:of + sf + (2 * ci + 1) * pf]
        t2 = t[of + sf + (2 * ci + 1) * pf:of + sf + (2 * ci + 2) * pf]
        t3 = t[of + (2 * ci + 1) * pf:of + (2 * ci + 2) * pf]
        for cj in range(n):
            row[cj] = t0[cj] + t1[cj] + t2[cj] + t3[cj]
        row[0] = 0.0
        # natural column cj is in plane (ci + cj) % 2 at column cj // 2
        e = oc + (ci & 1) * sc + ci * pc  # even cj
        o = oc + (1 - (ci & 1)) * sc + ci * pc  # odd cj
        for q in range((n + 1) // 2):
            b[e + q] = m[e + q] * row[2 * q]
        for q in range(n // 2):
            b[o + q] = m[o + q] * row[2 * q + 1]


@jit
def _prolong_add(lv: Levels, x: NDArray[np.float32], k: int
                 ) -> None:  # pragma: no cover - compiled
    """x[level k] += the level k + 1 values on the children (unknown cells only)."""
    of, hf, _, pf = _level(lv, k)
    oc, hc, wc, pc = _level(lv, k + 1)
    sf = hf * pf
    sc = hc * pc
    row = np.zeros(2 * pc, x.dtype)  # one coarse row in natural order
    for ci in range(hc):
        e = oc + (ci & 1) * sc + ci * pc  # natural column cj: plane (ci + cj) % 2, cj // 2
        o = oc + (1 - (ci & 1)) * sc + ci * pc
        for q in range(pc):
            row[2 * q] = x[e + q]
            row[2 * q + 1] = x[o + q]
        # the children of (ci, cj) sit at column cj of both planes in rows 2ci and 2ci + 1
        for i in range(2 * ci, min(2 * ci + 2, hf)):
            for c in range(2):
                base = of + c * sf + i * pf
                xr = x[base:base + pf]
                mr = lv.m[base:base + pf]
                for q in range(min(pf, wc)):
                    xr[q] += mr[q] * row[q]


@jit
def vcycle(lv: Levels, r: NDArray[np.floating[Any]], z: NDArray[np.floating[Any]],
            xs: NDArray[np.float32], bs: NDArray[np.float32], t: NDArray[np.float32], nu: int,
            coarse_sweeps: int) -> None:  # pragma: no cover - compiled
    """Z = one V(nu, nu) cycle from zero applied to the level-0 residual r.

    Both flat, red-black layout; ``xs``, ``bs``, ``t`` are float32 scratch of all levels'
    size.
    """
    levels = lv.levels
    n0 = lv.off[1]
    bs[:n0] = r[:n0]
    xs[:n0] = 0.0
    for k in range(levels):
        last = k == levels - 1
        for _ in range(coarse_sweeps if last else nu):
            _sweep(lv, xs, bs, k, 0)
            _sweep(lv, xs, bs, k, 1)
        if last:
            for _ in range(coarse_sweeps):
                _sweep(lv, xs, bs, k, 1)
                _sweep(lv, xs, bs, k, 0)
        else:
            _restrict_residual(lv, xs, bs, t, k)
    for k in range(levels - 2, -1, -1):
        _prolong_add(lv, xs, k)
        for _ in range(nu):
            _sweep(lv, xs, bs, k, 1)
            _sweep(lv, xs, bs, k, 0)
    z[:n0] = xs[:n0]


@jit
def matvec(lv: Levels, p: NDArray[np.floating[Any]], q: NDArray[np.floating[Any]]
            ) -> None:  # pragma: no cover - compiled
    """Q = A p on the unknown cells of level 0 (0 elsewhere), loops as ``_sweep``.

    Red-black layout; p is 0 on the cells that are not unknown.
    """
    h, hw = lv.hh[0], lv.hw[0]
    q[:2 * h * hw] = 0.0
    for c in range(2):
        for i in range(1, h - 1):
            rx, ry, n, par = _row(lv, 0, i, c)
            xr = p[rx:rx + n]
            mr = lv.m[rx:rx + n]
            qr = q[rx:rx + n]
            up, down, left, right = _plane_cross(p, ry, par, hw, n)
            for k in range(n):
                qr[k] = mr[k] * (FOUR * xr[k] - left[k] - right[k] - up[k] - down[k])
