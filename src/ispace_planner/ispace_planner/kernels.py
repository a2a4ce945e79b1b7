"""Compiled kernels of the harmonic field solver (numba; no ROS imports).

Grids are C-ordered float64 / uint8 arrays; a cell is *unknown* when its value is solved for
(the 5-point Laplace equation holds there), every other cell is a Dirichlet cell. Unknown cells
never lie on the array border, so stencils never leave the array.

Geometric multigrid (``build_levels``, ``pcg``): level k + 1 halves level k; a coarse cell is
unknown only when all four of its children are unknown, so coarse grids lose narrow gaps but
never join two regions that a wall (however thin) separates. Transfers are piecewise constant:
prolongation adds a coarse value to its four children, restriction (its transpose) sums the
four children's residuals; coarse operators are the same unscaled 5-point stencil
(diagonal 4) on the coarse mask, which matches the fine operator on smooth errors. The V-cycle
smooths with red-black Gauss-Seidel (red then black before the coarse correction, black then
red after it), so it is a symmetric positive definite preconditioner for conjugate gradients.

Red-black layout: the solver stores every level as two colour planes, cell (i, j) of colour
c = (i + j) % 2 at plane c, row i, column j // 2. A half-sweep then reads the other plane
with unit stride (the compiler vectorises it: 4x faster than striding over the natural grid)
and a cell's four children (2i + di, 2j + dj) all sit at column j of their planes. All levels
live in one flat array: level k starts at ``off[k]``, is ``hh[k]`` x ``ww[k]`` cells, each
plane ``hh[k]`` x ``hw[k]`` with ``hw[k] = (ww[k] + 1) // 2``; the arithmetic (and its order)
is the same as on the natural grid.
"""

from __future__ import annotations

import numba
import numpy as np

_NB = {'cache': True, 'nogil': True}
# the V-cycle runs in float32 (a preconditioner needs no more: CG in float64 takes as many
# iterations to 1e-13 as with a float64 V-cycle, which takes 1.5x as long); typed constants
# keep its arithmetic in float32
QUARTER = np.float32(0.25)
FOUR = np.float32(4.0)
# helpers called per cell are inlined in numba's IR: a compiled call that takes arrays
# increments and decrements their reference counts, which cost 3x the stencil itself
MAX_LEVELS = 16


@numba.njit(**_NB)
def build_levels(unknown):  # pragma: no cover - compiled
    """Coarse masks of ``unknown`` (uint8[H, W]) down to no unknown cell or a 3-cell side.

    :returns: (m, off, hh, ww, hw, levels): float32 masks (1 on unknown cells) of all levels
        in red-black layout, start offsets, heights, widths and plane widths per level,
        number of levels.
    """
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
        for ci in range(1, hh[k] - 1):
            i = 2 * ci
            if i + 1 >= hh[k - 1]:
                continue
            for cj in range(1, ww[k] - 1):
                j = 2 * cj
                if j + 1 >= ww[k - 1]:
                    continue
                o, fh, fw = off[k - 1], hh[k - 1], hw[k - 1]
                if (m[_at(o, fh, fw, i, j)] and m[_at(o, fh, fw, i, j + 1)]
                        and m[_at(o, fh, fw, i + 1, j)] and m[_at(o, fh, fw, i + 1, j + 1)]):
                    m[_at(off[k], hh[k], hw[k], ci, cj)] = 1.0
                    cnt += 1
        if cnt == 0:
            break
        levels += 1
    return m, off, hh, ww, hw, levels


@numba.njit(**_NB)
def _at(o, h, hw, i, j):  # pragma: no cover - compiled
    """Flat index of natural cell (i, j) of the level at ``o`` (``h`` rows, plane width hw)."""
    return o + ((i + j) & 1) * h * hw + i * hw + (j >> 1)


@numba.njit(**_NB)
def _to_planes(a, o, h, w, hw, out):  # pragma: no cover - compiled
    """out[level at o] = flat natural grid ``a`` (h x w) in red-black layout."""
    for i in range(h):
        for j in range(w):
            out[_at(o, h, hw, i, j)] = a[i * w + j]


@numba.njit(**_NB)
def _from_planes(a, o, h, w, hw, out):  # pragma: no cover - compiled
    """Out (flat natural h x w) = the level at ``o`` of red-black ``a``."""
    for i in range(h):
        for j in range(w):
            out[i * w + j] = a[_at(o, h, hw, i, j)]


@numba.njit(inline='always', **_NB)
def _row(o, h, w, hw, i, colour):  # pragma: no cover - compiled
    """Where row i's interior cells of ``colour`` lie in the level at ``o`` (see ``_sweep``).

    :returns: (rx, ry, n, p): flat index of the first such cell, of the other plane's cell in
        the same row and column, the number of cells, and p = (i + colour) % 2 (the other
        plane's left and right neighbours start at ry + p - 1 and ry + p).
    """
    p = (i + colour) & 1
    lo = 1 - p  # first k with j >= 1
    n = (w - 2 - p) // 2 + 1 - lo  # cells with 1 <= j <= w - 2
    size = h * hw
    return o + colour * size + i * hw + lo, o + (1 - colour) * size + i * hw + lo, n, p


@numba.njit(**_NB)
def _sweep(m, x, b, o, h, w, hw, colour):  # pragma: no cover - compiled
    """One Gauss-Seidel half-sweep over the cells with (row + col) % 2 == colour.

    Each row's cells of this colour are j = 2 k + p (p = (row + colour) % 2), its other-colour
    neighbours (j - 1) // 2 = k + p - 1 and (j + 1) // 2 = k + p in their plane; the loop runs
    over views that start at the first interior cell, so every index is a plain k >= 0 and
    the compiler vectorises it (a negative offset inside the loop keeps it scalar, 2x slower).
    """
    for i in range(1, h - 1):
        rx, ry, n, p = _row(o, h, w, hw, i, colour)
        xr = x[rx:rx + n]
        br = b[rx:rx + n]
        mr = m[rx:rx + n]
        left = x[ry + p - 1:ry + p - 1 + n]
        right = x[ry + p:ry + p + n]
        up = x[ry - hw:ry - hw + n]
        down = x[ry + hw:ry + hw + n]
        for k in range(n):
            xr[k] = mr[k] * (QUARTER * (br[k] + left[k] + right[k] + up[k] + down[k]))


@numba.njit(**_NB)
def _residual(m, x, b, r, o, h, w, hw):  # pragma: no cover - compiled
    """R = b - A x on the unknown cells of the level at ``o`` (0 elsewhere); loops as
    ``_sweep``.
    """
    size = h * hw
    r[o:o + 2 * size] = 0.0
    for c in range(2):
        for i in range(1, h - 1):
            rx, ry, n, p = _row(o, h, w, hw, i, c)
            xr = x[rx:rx + n]
            br = b[rx:rx + n]
            mr = m[rx:rx + n]
            rr = r[rx:rx + n]
            left = x[ry + p - 1:ry + p - 1 + n]
            right = x[ry + p:ry + p + n]
            up = x[ry - hw:ry - hw + n]
            down = x[ry + hw:ry + hw + n]
            for k in range(n):
                rr[k] = mr[k] * (br[k] - FOUR * xr[k] + left[k] + right[k] + up[k] + down[k])


@numba.njit(**_NB)
def _restrict_residual(m, x, b, t, k, off, hh, ww, hw):  # pragma: no cover - compiled
    """b[level k + 1] = sum over the four children of the level-k residual b - A x
    (``t``: scratch of level k's size); x[level k + 1] = 0.
    """
    of, hf, wf, pf = off[k], hh[k], ww[k], hw[k]
    _residual(m, x, b, t, of, hf, wf, pf)
    sf = hf * pf
    oc, hc, wc, pc = off[k + 1], hh[k + 1], ww[k + 1], hw[k + 1]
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


@numba.njit(**_NB)
def _prolong_add(m, x, k, off, hh, ww, hw):  # pragma: no cover - compiled
    """x[level k] += the level k + 1 values on the children (unknown cells only)."""
    of, hf, pf = off[k], hh[k], hw[k]
    oc, hc, wc, pc = off[k + 1], hh[k + 1], ww[k + 1], hw[k + 1]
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
                mr = m[base:base + pf]
                for q in range(min(pf, wc)):
                    xr[q] += mr[q] * row[q]


@numba.njit(**_NB)
def vcycle(m, off, hh, ww, hw, levels, r, z, xs, bs, t, nu, coarse_sweeps):  # pragma: no cover
    """Z = one V(nu, nu) cycle from zero applied to the level-0 residual r (flat, red-black
    layout); ``xs``, ``bs``, ``t`` are scratch of all levels' size, of m's dtype.
    """
    n0 = off[1]
    bs[:n0] = r[:n0]
    xs[:n0] = 0.0
    for k in range(levels):
        o, h, w, p = off[k], hh[k], ww[k], hw[k]
        last = k == levels - 1
        for _ in range(coarse_sweeps if last else nu):
            _sweep(m, xs, bs, o, h, w, p, 0)
            _sweep(m, xs, bs, o, h, w, p, 1)
        if last:
            for _ in range(coarse_sweeps):
                _sweep(m, xs, bs, o, h, w, p, 1)
                _sweep(m, xs, bs, o, h, w, p, 0)
        else:
            _restrict_residual(m, xs, bs, t, k, off, hh, ww, hw)
    for k in range(levels - 2, -1, -1):
        _prolong_add(m, xs, k, off, hh, ww, hw)
        o, h, w, p = off[k], hh[k], ww[k], hw[k]
        for _ in range(nu):
            _sweep(m, xs, bs, o, h, w, p, 1)
            _sweep(m, xs, bs, o, h, w, p, 0)
    z[:n0] = xs[:n0]


@numba.njit(**_NB)
def _matvec(m, p, q, h, w, hw):  # pragma: no cover - compiled
    """Q = A p on unknown cells (0 elsewhere); p is 0 on non-unknown cells (red-black
    layout, loops as ``_sweep``).
    """
    size = h * hw
    q[:2 * size] = 0.0
    for c in range(2):
        for i in range(1, h - 1):
            rx, ry, n, par = _row(0, h, w, hw, i, c)
            xr = p[rx:rx + n]
            mr = m[rx:rx + n]
            qr = q[rx:rx + n]
            left = p[ry + par - 1:ry + par - 1 + n]
            right = p[ry + par:ry + par + n]
            up = p[ry - hw:ry - hw + n]
            down = p[ry + hw:ry + hw + n]
            for k in range(n):
                qr[k] = mr[k] * (FOUR * xr[k] - left[k] - right[k] - up[k] - down[k])


@numba.njit(**_NB)
def rhs(unknown, fixed):  # pragma: no cover - compiled
    """B = sum of the Dirichlet neighbours' values at unknown cells (flat, 0 elsewhere)."""
    h, w = unknown.shape
    b = np.zeros(h * w)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if unknown[i, j]:
                s = 0.0
                if not unknown[i - 1, j]:
                    s += fixed[i - 1, j]
                if not unknown[i + 1, j]:
                    s += fixed[i + 1, j]
                if not unknown[i, j - 1]:
                    s += fixed[i, j - 1]
                if not unknown[i, j + 1]:
                    s += fixed[i, j + 1]
                b[i * w + j] = s
    return b


@numba.njit(fastmath={'reassoc'}, **_NB)
def _dot(a, b):  # pragma: no cover - compiled
    """Sum a * b, reassociated so that it vectorises (the same order on every run of one
    build, so solves stay reproducible).
    """
    s = 0.0
    for k in range(a.size):
        s += a[k] * b[k]
    return s


def pcg_work_size(off, levels):
    """Lengths of the float64 and the float32 scratch arrays that ``pcg`` needs."""
    return int(6 * off[1]), int(3 * off[levels])


@numba.njit(**_NB)
def pcg(m, off, hh, ww, hw, levels, b, x, rtol, maxiter, nu, coarse_sweeps, work, work32
        ):  # pragma: no cover - compiled
    """Multigrid-preconditioned CG on A x = b from the initial guess ``x`` (both flat natural
    grids; x in place). Stops when ||b - A x||_2 <= rtol ||b||_2.

    :param work: float64 scratch of at least ``pcg_work_size()[0]`` (reused between solves:
        fresh large arrays cost a page fault per 4 KiB page on first touch, 0.7 ms at
        320 x 240); ``work32``: float32 scratch of ``pcg_work_size()[1]`` for the V-cycle.
    :returns: (iterations, max-norm of the final true residual).
    """
    h, w, pw = hh[0], ww[0], hw[0]
    n = off[1]
    nl = off[levels]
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
    _to_planes(b, 0, h, w, pw, bp)
    _to_planes(x, 0, h, w, pw, xp)
    for a in range(n):
        xp[a] *= m[a]
    _matvec(m, xp, q, h, w, pw)
    for a in range(n):
        r[a] = m[a] * (bp[a] - q[a])
    bb = _dot(bp, bp)  # b is 0 off the unknown cells
    rr = _dot(r, r)
    tol2 = rtol * rtol * bb
    it = 0
    if rr > tol2:
        vcycle(m, off, hh, ww, hw, levels, r, z, xs, bs, t, nu, coarse_sweeps)
        p[:] = z
        rz = _dot(r, z)
        while it < maxiter:
            it += 1
            _matvec(m, p, q, h, w, pw)
            pq = _dot(p, q)
            if pq <= 0.0:
                break
            alpha = rz / pq
            for a in range(n):
                xp[a] += alpha * p[a]
                r[a] -= alpha * q[a]
            rr = _dot(r, r)
            if rr <= tol2 or it == maxiter:
                break
            vcycle(m, off, hh, ww, hw, levels, r, z, xs, bs, t, nu, coarse_sweeps)
            rz_new = _dot(r, z)
            beta = rz_new / rz
            rz = rz_new
            for a in range(n):
                p[a] = z[a] + beta * p[a]
    _matvec(m, xp, q, h, w, pw)
    res = 0.0
    for a in range(n):
        d = m[a] * abs(bp[a] - q[a])
        if d > res:
            res = d
    _from_planes(xp, 0, h, w, pw, x)
    return it, res


@numba.njit(**_NB)
def flood_fill(occupied, r0, c0):  # pragma: no cover - compiled
    """Free non-border cells 4-connected to (r0, c0) (breadth-first), as bool[H, W]."""
    h, w = occupied.shape
    out = np.zeros((h, w), np.bool_)
    queue = np.empty(h * w, np.int32)
    out[r0, c0] = True
    queue[0] = r0 * w + c0
    head, tail = 0, 1
    while head < tail:
        a = queue[head]
        head += 1
        i, j = a // w, a % w
        for di, dj in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            ni, nj = i + di, j + dj
            if 0 < ni < h - 1 and 0 < nj < w - 1 and not out[ni, nj] and not occupied[ni, nj]:
                out[ni, nj] = True
                queue[tail] = ni * w + nj
                tail += 1
    return out


@numba.njit(**_NB)
def fallback_keys(key, resolved, reachable):  # pragma: no cover - compiled
    """Key of reachable unresolved cells: below every resolved key, decreasing with their
    breadth-first distance to the resolved set (-inf elsewhere).

    :returns: (key, number of unresolved reachable cells).
    """
    h, w = key.shape
    out = np.full((h, w), -np.inf)
    kmin = np.inf
    dist = np.full(h * w, -1, np.int32)
    queue = np.empty(h * w, np.int32)
    tail = 0
    for i in range(h):
        for j in range(w):
            if resolved[i, j]:
                out[i, j] = key[i, j]
                if key[i, j] < kmin:
                    kmin = key[i, j]
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if resolved[i, j]:
                for di, dj in ((0, 1), (0, -1), (1, 0), (-1, 0)):
                    if reachable[i + di, j + dj] and not resolved[i + di, j + dj]:
                        dist[i * w + j] = 0
                        queue[tail] = i * w + j
                        tail += 1
                        break
    floor = kmin - 1.0
    head = 0
    count = 0
    while head < tail:
        a = queue[head]
        head += 1
        i, j = a // w, a % w
        for di, dj in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            ni, nj = i + di, j + dj
            b = ni * w + nj
            if reachable[ni, nj] and not resolved[ni, nj] and dist[b] < 0:
                dist[b] = dist[a] + 1
                out[ni, nj] = floor - 1e-3 * dist[b]
                queue[tail] = b
                tail += 1
                count += 1
    return out, count


@numba.njit(**_NB)
def stall_mask(key, reachable, gr, gc):  # pragma: no cover - compiled
    """Reachable non-goal cells without a strictly higher 4-neighbour."""
    h, w = key.shape
    out = np.zeros((h, w), np.bool_)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if reachable[i, j] and not (i == gr and j == gc):
                k = key[i, j]
                best = max(max(key[i - 1, j], key[i + 1, j]), max(key[i, j - 1], key[i, j + 1]))
                if not best > k:
                    out[i, j] = True
    return out


U_MIN = 1e-280  # below this u = exp(key) loses precision (subnormals start at 2.2e-308)


@numba.njit(inline='always', **_NB)
def _ratios(key, u, i, j):  # pragma: no cover - compiled
    """u_n / u at (i, j) for the neighbours (i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1).

    From ``u = exp(key)`` (one exponential per cell, taken once by numpy's vectorised exp)
    where u and the neighbours' u are normal floats, else as exp(key_n - key), which holds
    at any depth.
    """
    ui = u[i, j]
    uu, ud, ul, ur = u[i - 1, j], u[i + 1, j], u[i, j - 1], u[i, j + 1]
    if (U_MIN <= ui and (U_MIN <= uu or key[i - 1, j] == -np.inf)
            and (U_MIN <= ud or key[i + 1, j] == -np.inf)
            and (U_MIN <= ul or key[i, j - 1] == -np.inf)
            and (U_MIN <= ur or key[i, j + 1] == -np.inf)):
        inv = 1.0 / ui
        return uu * inv, ud * inv, ul * inv, ur * inv
    k = key[i, j]
    return (np.exp(key[i - 1, j] - k), np.exp(key[i + 1, j] - k), np.exp(key[i, j - 1] - k),
            np.exp(key[i, j + 1] - k))


@numba.njit(inline='always', **_NB)
def _set_unit_gradient(key, u, i, j, vx, vy):  # pragma: no cover - compiled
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


@numba.njit(**_NB)
def directions(key, u, reachable, gr, gc):  # pragma: no cover - compiled
    """Unit grad(u) by central differences of u / u_centre: (vx, vy); ``u = exp(key)``."""
    h, w = key.shape
    vx = np.zeros((h, w))
    vy = np.zeros((h, w))
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if reachable[i, j] and not (i == gr and j == gc) and np.isfinite(key[i, j]):
                _set_unit_gradient(key, u, i, j, vx, vy)
    return vx, vy


@numba.njit(**_NB)
def max_laplace_residual(log_u, u, cells):  # pragma: no cover - compiled
    """Max |sum_n u_n / u - 4| / 4 over ``cells``; ``u = exp(log_u)``."""
    h, w = log_u.shape
    res = 0.0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if cells[i, j]:
                up, down, left, right = _ratios(log_u, u, i, j)
                d = abs(up + down + left + right - 4.0) / 4.0
                if d > res:
                    res = d
    return res


@numba.njit(**_NB)
def residual_above(log_u, u, cells, tol):  # pragma: no cover - compiled
    """``cells`` whose relative Laplace residual |sum_n u_n / u - 4| / 4 exceeds ``tol``."""
    h, w = log_u.shape
    out = np.zeros((h, w), np.bool_)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if cells[i, j]:
                up, down, left, right = _ratios(log_u, u, i, j)
                if not abs(up + down + left + right - 4.0) / 4.0 <= tol:
                    out[i, j] = True
    return out


@numba.njit(**_NB)
def relax_log_local(log_u, u, unknown, seeds, tol, max_updates):  # pragma: no cover - compiled
    """Work-list Gauss-Seidel on log u, in place: u_c = mean of its 4 neighbours, starting
    from the ``seeds`` (flat indices); a cell is updated when its relative Laplace residual
    |sum u_n / (4 u) - 1| exceeds ``tol`` and then its unknown neighbours are queued. When
    the list empties, every cell it reached satisfies the residual bound; the others kept
    their neighbours.

    The mean is taken on u itself where u and its neighbours' u are normal floats (one log
    per update), else by log-sum-exp on log u (exact at any depth, no underflow).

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
        s0, s1, s2, s3 = uf[a - 1], uf[a + 1], uf[a - w], uf[a + w]
        if ((U_MIN <= s0 or lu[a - 1] == -np.inf) and (U_MIN <= s1 or lu[a + 1] == -np.inf)
                and (U_MIN <= s2 or lu[a - w] == -np.inf)
                and (U_MIN <= s3 or lu[a + w] == -np.inf)):
            un = 0.25 * (s0 + s1 + s2 + s3)
            if un == 0.0:
                continue
            if U_MIN <= ua and abs(un / ua - 1.0) <= tol:
                continue
            new = np.log(un)
        else:
            l0, l1, l2, l3 = lu[a - 1], lu[a + 1], lu[a - w], lu[a + w]
            m = max(max(l0, l1), max(l2, l3))
            if m == -np.inf:
                continue
            new = m + np.log(0.25 * (np.exp(l0 - m) + np.exp(l1 - m) + np.exp(l2 - m)
                                     + np.exp(l3 - m)))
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


@numba.njit(**_NB)
def relative_residual(unknown, u, b):  # pragma: no cover - compiled
    """|b - A u| / (4 u) on unknown cells (inf where u <= 0), 0 elsewhere (all flat)."""
    h, w = unknown.shape
    mk = unknown.ravel()
    out = np.zeros(h * w)
    for a in range(w, h * w - w):
        if mk[a]:
            r = abs(b[a] - 4.0 * u[a] + u[a - 1] + u[a + 1] + u[a - w] + u[a + w])
            out[a] = r / (4.0 * u[a]) if u[a] > 0.0 else np.inf
    return out


@numba.njit(**_NB)
def keep_climbing(log_u, resolved, gr, gc):  # pragma: no cover - compiled
    """Drop, in place, every resolved cell without a strictly higher resolved 4-neighbour
    (the goal excepted), repeating for the cells that lose their higher neighbour, so that
    every resolved cell starts a strictly increasing resolved chain to the goal.

    :returns: number of cells dropped.
    """
    h, w = log_u.shape
    n = h * w
    queue = np.empty(n, np.int32)
    inq = np.zeros(n, np.uint8)
    tail = 0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if resolved[i, j]:
                queue[tail] = i * w + j
                inq[i * w + j] = 1
                tail += 1
    head = 0
    dropped = 0
    while head < tail:
        a = queue[head % n]
        head += 1
        inq[a] = 0
        i, j = a // w, a % w
        if not resolved[i, j] or (i == gr and j == gc):
            continue
        k = log_u[i, j]
        up = False
        for di, dj in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            if resolved[i + di, j + dj] and log_u[i + di, j + dj] > k:
                up = True
                break
        if up:
            continue
        resolved[i, j] = False
        dropped += 1
        for di, dj in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            b = (i + di) * w + j + dj
            if resolved[i + di, j + dj] and not inq[b]:
                inq[b] = 1
                queue[tail % n] = b
                tail += 1
    return dropped


@numba.njit(**_NB)
def erode_cross(mask):  # pragma: no cover - compiled
    """Cells of bool[H, W] ``mask`` whose 4 neighbours are in it too (border cells False)."""
    h, w = mask.shape
    out = np.zeros((h, w), np.bool_)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            out[i, j] = (mask[i, j] and mask[i - 1, j] and mask[i + 1, j] and mask[i, j - 1]
                         and mask[i, j + 1])
    return out


@numba.njit(**_NB)
def dilate_cross(mask):  # pragma: no cover - compiled
    """Cells of bool[H, W] ``mask`` or 4-adjacent to it (scipy's binary_dilation with the
    cross, 10x faster on these grids).
    """
    h, w = mask.shape
    out = mask.copy()
    for i in range(h):
        for j in range(w):
            if mask[i, j]:
                if i > 0:
                    out[i - 1, j] = True
                if i < h - 1:
                    out[i + 1, j] = True
                if j > 0:
                    out[i, j - 1] = True
                if j < w - 1:
                    out[i, j + 1] = True
    return out


@numba.njit(**_NB)
def correction_domain(log_u, scaled, reach, changed, gr, gc, top, span, depth
                      ):  # pragma: no cover - compiled
    """The problem of a warm correction solve (``harmonic._solve_local``).

    :param scaled: u / U_c = exp(log_u - top) (0 where log_u = -inf).
    :returns: (dom: unknown cells with top - depth < log_u < top + span or changed, r: the
        scaled field's residual sum_n u_n - 4 u at the dom cells next to a change (0
        elsewhere), bounding box of dom as r0, r1, c0, c1 (half-open; empty: r0 = r1)).
    """
    h, w = log_u.shape
    dom = np.zeros((h, w), np.bool_)
    r = np.zeros((h, w))
    r0, r1, c0, c1 = h, 0, w, 0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if not reach[i, j] or (i == gr and j == gc):
                continue
            lu = log_u[i, j]
            if changed[i, j] or (top - depth < lu < top + span):
                dom[i, j] = True
                r0 = min(r0, i)
                r1 = max(r1, i + 1)
                c0 = min(c0, j)
                c1 = max(c1, j + 1)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if dom[i, j] and (changed[i, j] or changed[i - 1, j] or changed[i + 1, j]
                              or changed[i, j - 1] or changed[i, j + 1]):
                r[i, j] = (scaled[i - 1, j] + scaled[i + 1, j] + scaled[i, j - 1]
                           + scaled[i, j + 1] - 4.0 * scaled[i, j])
    if r1 == 0:
        r0 = 0
    return dom, r, r0, r1, c0, c1


@numba.njit(**_NB)
def refresh_cells(log_u, u, old_log_u, reach, gr, gc, cells, eps, vx, vy
                  ):  # pragma: no cover - compiled
    """After a warm correction: the max relative Laplace residual over the unknown
    ``cells``, and vx, vy recomputed in place at the ``cells`` where log u or a neighbour's
    moved by more than ``eps`` since ``old_log_u`` (or became finite or infinite).

    :param u: exp(log_u).
    """
    h, w = log_u.shape
    shifted = np.zeros((h, w), np.bool_)
    for i in range(h):
        for j in range(w):
            a, b = log_u[i, j], old_log_u[i, j]
            shifted[i, j] = not (abs(a - b) <= eps or (a == -np.inf and b == -np.inf))
    res = 0.0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if not cells[i, j]:
                continue
            goal = i == gr and j == gc
            if reach[i, j] and not goal:
                up, down, left, right = _ratios(log_u, u, i, j)
                d = abs(up + down + left + right - 4.0) / 4.0
                if d > res:
                    res = d
            if not (shifted[i, j] or shifted[i - 1, j] or shifted[i + 1, j]
                    or shifted[i, j - 1] or shifted[i, j + 1]):
                continue
            if reach[i, j] and not goal and np.isfinite(log_u[i, j]):
                _set_unit_gradient(log_u, u, i, j, vx, vy)
            else:
                vx[i, j] = 0.0
                vy[i, j] = 0.0
    return res


@numba.njit(**_NB)
def apply_correction(log_u, d, sub, r0, c0, scaled, top):  # pragma: no cover - compiled
    """log_u = log(scaled + d) + top on the ``sub`` cells of the box at (r0, c0) (-inf
    where that is not positive), in place; d is the box's correction (flat).
    """
    bh, bw = sub.shape
    for i in range(bh):
        for j in range(bw):
            if sub[i, j]:
                v = scaled[r0 + i, c0 + j] + d[i * bw + j]
                log_u[r0 + i, c0 + j] = np.log(v) + top if v > 0.0 else -np.inf
