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
All levels live in one flat array (``off[k]`` is where level k starts, ``hh[k]`` x ``ww[k]``
its shape).
"""

from __future__ import annotations

import numba
import numpy as np

_NB = {'cache': True, 'nogil': True}
MAX_LEVELS = 16


@numba.njit(**_NB)
def build_levels(unknown):  # pragma: no cover - compiled
    """Coarse masks of ``unknown`` (uint8[H, W]) down to no unknown cell or a 3-cell side.

    :returns: (mk, off, hh, ww, levels): flat uint8 masks of all levels, start offsets,
        heights and widths per level, number of levels.
    """
    h, w = unknown.shape
    hh = np.zeros(MAX_LEVELS, np.int64)
    ww = np.zeros(MAX_LEVELS, np.int64)
    off = np.zeros(MAX_LEVELS + 1, np.int64)
    hh[0], ww[0] = h, w
    n = 1
    while n < MAX_LEVELS and hh[n - 1] >= 6 and ww[n - 1] >= 6:
        hh[n] = (hh[n - 1] + 1) // 2
        ww[n] = (ww[n - 1] + 1) // 2
        n += 1
    for k in range(n):
        off[k + 1] = off[k] + hh[k] * ww[k]
    mk = np.zeros(off[n], np.uint8)
    cnt = 0
    for i in range(h):
        for j in range(w):
            if unknown[i, j]:
                mk[i * w + j] = 1
                cnt += 1
    levels = 1
    for k in range(1, n):
        hf, wf, of = hh[k - 1], ww[k - 1], off[k - 1]
        hc, wc, oc = hh[k], ww[k], off[k]
        cnt = 0
        for ci in range(1, hc - 1):
            i = 2 * ci
            if i + 1 >= hf:
                continue
            for cj in range(1, wc - 1):
                j = 2 * cj
                if j + 1 >= wf:
                    continue
                a = of + i * wf + j
                if mk[a] and mk[a + 1] and mk[a + wf] and mk[a + wf + 1]:
                    mk[oc + ci * wc + cj] = 1
                    cnt += 1
        if cnt == 0:
            break
        levels += 1
    return mk, off, hh, ww, levels


@numba.njit(**_NB)
def _sweep(mk, x, b, o, h, w, colour):  # pragma: no cover - compiled
    """One Gauss-Seidel half-sweep over the cells with (row + col) % 2 == colour."""
    for i in range(1, h - 1):
        j = 1 if ((i + 1 + colour) & 1) == 0 else 2
        base = o + i * w
        while j < w - 1:
            a = base + j
            if mk[a]:
                x[a] = 0.25 * (b[a] + x[a - 1] + x[a + 1] + x[a - w] + x[a + w])
            j += 2


@numba.njit(**_NB)
def _restrict_residual(mk, x, b, k, off, hh, ww):  # pragma: no cover - compiled
    """b[level k + 1] = sum over the four children of the level-k residual b - A x."""
    of, wf = off[k], ww[k]
    oc, hc, wc = off[k + 1], hh[k + 1], ww[k + 1]
    for ci in range(hc):
        for cj in range(wc):
            c = oc + ci * wc + cj
            x[c] = 0.0
            if not mk[c]:
                b[c] = 0.0
                continue
            s = 0.0
            for di in range(2):
                for dj in range(2):
                    a = of + (2 * ci + di) * wf + 2 * cj + dj
                    s += b[a] - 4.0 * x[a] + x[a - 1] + x[a + 1] + x[a - wf] + x[a + wf]
            b[c] = s


@numba.njit(**_NB)
def _prolong_add(mk, x, k, off, hh, ww):  # pragma: no cover - compiled
    """x[level k] += the level k + 1 values on the children (unknown cells only)."""
    of, hf, wf = off[k], hh[k], ww[k]
    oc, wc = off[k + 1], ww[k + 1]
    for i in range(1, hf - 1):
        for j in range(1, wf - 1):
            a = of + i * wf + j
            if mk[a]:
                x[a] += x[oc + (i >> 1) * wc + (j >> 1)]


@numba.njit(**_NB)
def vcycle(mk, off, hh, ww, levels, r, z, xs, bs, nu, coarse_sweeps):  # pragma: no cover
    """z = one V(nu, nu) cycle from zero applied to the level-0 residual r (flat)."""
    n0 = hh[0] * ww[0]
    for a in range(n0):
        bs[a] = r[a]
        xs[a] = 0.0
    for k in range(levels):
        o, h, w = off[k], hh[k], ww[k]
        last = k == levels - 1
        for _ in range(coarse_sweeps if last else nu):
            _sweep(mk, xs, bs, o, h, w, 0)
            _sweep(mk, xs, bs, o, h, w, 1)
        if last:
            for _ in range(coarse_sweeps):
                _sweep(mk, xs, bs, o, h, w, 1)
                _sweep(mk, xs, bs, o, h, w, 0)
        else:
            _restrict_residual(mk, xs, bs, k, off, hh, ww)
    for k in range(levels - 2, -1, -1):
        _prolong_add(mk, xs, k, off, hh, ww)
        o, h, w = off[k], hh[k], ww[k]
        for _ in range(nu):
            _sweep(mk, xs, bs, o, h, w, 1)
            _sweep(mk, xs, bs, o, h, w, 0)
    for a in range(n0):
        z[a] = xs[a]


@numba.njit(**_NB)
def _matvec(mk, p, q, h, w):  # pragma: no cover - compiled
    """q = A p on unknown cells (0 elsewhere); p is 0 on non-unknown cells."""
    for i in range(h):
        for j in range(w):
            a = i * w + j
            if mk[a]:
                q[a] = 4.0 * p[a] - p[a - 1] - p[a + 1] - p[a - w] - p[a + w]
            else:
                q[a] = 0.0


@numba.njit(**_NB)
def rhs(unknown, fixed):  # pragma: no cover - compiled
    """b = sum of the Dirichlet neighbours' values at unknown cells (flat, 0 elsewhere)."""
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


@numba.njit(**_NB)
def pcg(mk, off, hh, ww, levels, b, x, rtol, maxiter, nu, coarse_sweeps):  # pragma: no cover
    """Multigrid-preconditioned CG on A x = b from the initial guess ``x`` (flat, in place).

    Stops when ||b - A x||_2 <= rtol ||b||_2.

    :returns: (iterations, max-norm of the final true residual).
    """
    h, w = hh[0], ww[0]
    n = h * w
    r = np.empty(n)
    z = np.empty(n)
    p = np.empty(n)
    q = np.empty(n)
    xs = np.zeros(off[levels])
    bs = np.zeros(off[levels])
    for a in range(n):
        if not mk[a]:
            x[a] = 0.0
    _matvec(mk, x, q, h, w)
    bb = 0.0
    rr = 0.0
    for a in range(n):
        if mk[a]:
            r[a] = b[a] - q[a]
            bb += b[a] * b[a]
        else:
            r[a] = 0.0
        rr += r[a] * r[a]
    tol2 = rtol * rtol * bb
    it = 0
    if rr > tol2:
        vcycle(mk, off, hh, ww, levels, r, z, xs, bs, nu, coarse_sweeps)
        rz = 0.0
        for a in range(n):
            p[a] = z[a]
            rz += r[a] * z[a]
        while it < maxiter:
            it += 1
            _matvec(mk, p, q, h, w)
            pq = 0.0
            for a in range(n):
                pq += p[a] * q[a]
            if pq <= 0.0:
                break
            alpha = rz / pq
            rr = 0.0
            for a in range(n):
                x[a] += alpha * p[a]
                r[a] -= alpha * q[a]
                rr += r[a] * r[a]
            if rr <= tol2:
                break
            vcycle(mk, off, hh, ww, levels, r, z, xs, bs, nu, coarse_sweeps)
            rz_new = 0.0
            for a in range(n):
                rz_new += r[a] * z[a]
            beta = rz_new / rz
            rz = rz_new
            for a in range(n):
                p[a] = z[a] + beta * p[a]
    _matvec(mk, x, q, h, w)
    res = 0.0
    for a in range(n):
        if mk[a]:
            d = abs(b[a] - q[a])
            if d > res:
                res = d
    return it, res


@numba.njit(**_NB)
def flood_fill(occupied, r0, c0):  # pragma: no cover - compiled
    """Free non-border cells 4-connected to (r0, c0) (breadth-first), as bool[H, W]."""
    h, w = occupied.shape
    out = np.zeros((h, w), np.bool_)
    queue = np.empty(h * w, np.int64)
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
    dist = np.full(h * w, -1, np.int64)
    queue = np.empty(h * w, np.int64)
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


@numba.njit(**_NB)
def _unit_gradient(key, i, j):  # pragma: no cover - compiled
    """Unit grad(u) at (i, j) by central differences of u / u_centre = exp(key_n - key)."""
    k = key[i, j]
    gx = (np.exp(key[i, j + 1] - k) - np.exp(key[i, j - 1] - k)) / 2.0
    gy = (np.exp(key[i + 1, j] - k) - np.exp(key[i - 1, j] - k)) / 2.0
    norm = np.hypot(gx, gy)
    if norm > 0.0 and np.isfinite(norm):
        return gx / norm, gy / norm
    return 0.0, 0.0


@numba.njit(**_NB)
def directions(key, reachable, gr, gc):  # pragma: no cover - compiled
    """Unit grad(u) by central differences of u / u_centre = exp(key_n - key): (vx, vy)."""
    h, w = key.shape
    vx = np.zeros((h, w))
    vy = np.zeros((h, w))
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if not reachable[i, j] or (i == gr and j == gc) or not np.isfinite(key[i, j]):
                continue
            vx[i, j], vy[i, j] = _unit_gradient(key, i, j)
    return vx, vy


@numba.njit(**_NB)
def max_laplace_residual(log_u, cells):  # pragma: no cover - compiled
    """max |sum_n u_n / u - 4| / 4 over ``cells`` (u_n / u from log differences)."""
    h, w = log_u.shape
    res = 0.0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if cells[i, j]:
                k = log_u[i, j]
                s = (np.exp(log_u[i - 1, j] - k) + np.exp(log_u[i + 1, j] - k)
                     + np.exp(log_u[i, j - 1] - k) + np.exp(log_u[i, j + 1] - k))
                d = abs(s - 4.0) / 4.0
                if d > res:
                    res = d
    return res


@numba.njit(**_NB)
def relax_log_local(log_u, unknown, seeds, tol, max_updates):  # pragma: no cover - compiled
    """Work-list Gauss-Seidel on log u, in place: u_c = mean of its 4 neighbours, by
    log-sum-exp (exact at any depth, no underflow), starting from the ``seeds`` (flat
    indices); a cell is updated when its relative Laplace residual |sum u_n / (4 u) - 1|
    exceeds ``tol`` and then its unknown neighbours are queued. When the list empties,
    every cell it reached satisfies the residual bound; the others kept their neighbours.

    :param log_u: float64[H, W], C-ordered; -inf where u = 0.
    :param unknown: uint8[H, W], cells solved for (never on the border).
    :returns: (updates, touched uint8 flat mask, converged: False when more than
        ``max_updates`` updates were needed; log_u is then partly relaxed).
    """
    h, w = log_u.shape
    n = h * w
    lu = log_u.ravel()
    unk = unknown.ravel()
    inq = np.zeros(n, np.uint8)
    touched = np.zeros(n, np.uint8)
    cap = n + 1
    queue = np.empty(cap, np.int64)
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
        l0, l1, l2, l3 = lu[a - 1], lu[a + 1], lu[a - w], lu[a + w]
        m = max(max(l0, l1), max(l2, l3))
        if m == -np.inf:
            continue
        new = m + np.log(0.25 * (np.exp(l0 - m) + np.exp(l1 - m) + np.exp(l2 - m)
                                 + np.exp(l3 - m)))
        la = lu[a]
        if la != -np.inf and abs(np.exp(new - la) - 1.0) <= tol:
            continue
        lu[a] = new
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
def directions_at(key, reachable, gr, gc, cells, vx, vy):  # pragma: no cover - compiled
    """``directions`` recomputed in place on ``cells`` only (bool[H, W])."""
    h, w = key.shape
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if not cells[i, j]:
                continue
            vx[i, j] = 0.0
            vy[i, j] = 0.0
            if not reachable[i, j] or (i == gr and j == gc) or not np.isfinite(key[i, j]):
                continue
            vx[i, j], vy[i, j] = _unit_gradient(key, i, j)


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
def residual_above(log_u, cells, tol):  # pragma: no cover - compiled
    """``cells`` whose relative Laplace residual |sum_n u_n / u - 4| / 4 exceeds ``tol``."""
    h, w = log_u.shape
    out = np.zeros((h, w), np.bool_)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            if cells[i, j]:
                k = log_u[i, j]
                s = (np.exp(log_u[i - 1, j] - k) + np.exp(log_u[i + 1, j] - k)
                     + np.exp(log_u[i, j - 1] - k) + np.exp(log_u[i, j + 1] - k))
                if not abs(s - 4.0) / 4.0 <= tol:
                    out[i, j] = True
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
    queue = np.empty(n, np.int64)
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
