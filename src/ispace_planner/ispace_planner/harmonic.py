"""Harmonic potential field planner, paper eqs. (7), (9), (10) (no ROS imports).

Eq. (7) is solved for ``u = 1 - phi``: u = 0 on occupied cells and on the array border,
u = 1 at the goal, discrete 5-point Laplace equation in every other free cell (4-connected
grid). The field is kept as ``log_u`` so that it stays exact where phi is 1 in floating
point (1 - phi decays by about exp(-pi / (w + 1)) per pixel down a corridor of width w).

``method='mg'`` (default, formerly 'amg'): CG preconditioned by a compiled geometric
multigrid V-cycle (``ispace_planner.kernels``) on u; a cell is resolved when its own
relative Laplace residual (and its neighbours') is within a tenth of ``laplace_tolerance``;
each unresolved region, grown by a band of resolved cells, is solved again with its boundary
values rescaled (small regions by Gauss-Seidel on log u), up to ``max_rescales`` times, so
every resolved cell satisfies the discrete Laplace equation to the relative tolerance
``laplace_tolerance`` (checked at the end; a cell that misses it is demoted). Any cell
still unresolved after that (deep mazes) is ordered by its breadth-first distance to the
resolved region, which keeps a strictly increasing neighbour chain to the goal;
``HarmonicField.fallback_cells`` counts them. A warm re-solve after a small change corrects
the previous field instead (``_solve_local``: CG for u_new - u_old in units of the changed
cells' u, then every moved cell checked against the same tolerance and relaxed on log u),
falling back to the full solve where that check cannot be met. ``method='sor'``: the
paper's successive over-relaxation on phi with a fixed number of sweeps, for comparison: it
leaves flat regions where the field stalls.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ispace_common.geometry import bilinear
from numpy.typing import NDArray
from scipy import ndimage

from ispace_planner import kernels
from ispace_planner.gridmaps import maze

METHODS = ('mg', 'sor')
ALIASES = {'amg': 'mg'}  # the former name of the default solver
CROSS = ndimage.generate_binary_structure(2, 1)  # 4-connectivity
NEIGHBOURS = ((0, 1), (0, -1), (1, 0), (-1, 0))  # (d_row, d_col)
ACCEPT = 0.1  # a cell is resolved when its relative residual <= ACCEPT * laplace_tolerance
SMALL_REGION = 400  # cells: unresolved regions up to this size are relaxed on log u
SMALL_SWEEPS = 400  # most log-domain Gauss-Seidel updates per cell of those regions
BAND = 2  # resolved cells around an unresolved region that are re-solved with it
CORRECTION_RTOL = 3e-5  # CG rule of a warm correction solve (the relaxation finishes it)
CORRECTION_DEPTH = np.log(1e9)  # cells this far below U_c keep their old values
DIRECTION_EPS = 1e-10  # a warm re-solve keeps the directions of cells that moved less
CORRECTION_DTYPE = np.float32  # its CG: the rule 3e-5 is far above float32 rounding
SHADOW_FRACTION = 0.1  # no correction when more of its domain is 1e3 below U_c


@dataclass(frozen=True)
class SolverConfig:
    """How ``solve`` computes the field.

    :param method: 'mg' (multigrid CG on u with rescaled re-solves) or 'sor' (the paper's).
    :param max_iterations: most CG iterations per solve.
    :param smoothing_sweeps: red-black Gauss-Seidel sweeps before and after each coarse
        correction; ``coarse_sweeps`` on the coarsest level.
    :param tolerance: CG stopping rule, relative residual 2-norm of the linear system.
    :param laplace_tolerance: relative discrete-Laplacian residual |sum u_n - 4 u| / (4 u)
        guaranteed on every resolved free cell; cells whose u is too small for it are
        re-solved with rescaled boundary values.
    :param max_rescales: most rescaled re-solves of the deep region.
    :param sor_iterations: sweeps of the 'sor' method (fixed count, as in the paper).
    :param sor_omega: over-relaxation factor of the 'sor' method, in (0, 2).
    :param warm_fraction: largest fraction of changed cells for which a previous field
        is used: returned as is for an unchanged map, corrected (below), or its deep regions
        reused where nothing changed in or around them.
    :param local_max_updates: a warm re-solve toward the same goal corrects the old field
        (see ``correction_iterations``) and then relaxes log u where the Laplace residual is
        still above ``laplace_tolerance`` (work-list Gauss-Seidel); past this many cell
        updates the full solve takes over.
    :param correction_iterations: most CG iterations of that correction solve.
    """

    method: str = 'mg'
    tolerance: float = 1e-13
    laplace_tolerance: float = 1e-6
    max_rescales: int = 6
    sor_iterations: int = 500
    sor_omega: float = 1.9
    warm_fraction: float = 0.02
    max_iterations: int = 500
    local_max_updates: int = 50000
    correction_iterations: int = 12
    smoothing_sweeps: int = 2
    coarse_sweeps: int = 8

    def __post_init__(self) -> None:
        object.__setattr__(self, 'method', ALIASES.get(self.method, self.method))
        if self.method not in METHODS:
            raise ValueError(f'method {self.method!r} is not one of {", ".join(METHODS)}')
        if not 0.0 < self.sor_omega < 2.0:
            raise ValueError(f'sor_omega {self.sor_omega} is not in (0, 2)')


@dataclass
class HarmonicField:
    """The solved field on the grid it was solved on (array axes: row, col).

    :param log_u: log(1 - phi); -inf where u = 0 (obstacles, border, unreachable cells).
    :param key: the potential the path descends, increasing toward the goal: log_u on
        resolved cells, below every resolved value on fallback cells, -inf elsewhere.
    :param vx: unit -grad(phi) along +column; 0 where undefined. ``vy`` along +row.
    :param reachable: free cells 4-connected to the goal (goal included).
    :param stalls: reachable non-goal cells without a strictly higher 4-neighbour.
    :param fallback_cells: reachable cells ordered by distance, not by the harmonic solve.
    :param residual: max relative Laplace residual over resolved free cells.
    :param iterations: CG iterations in all (of the correction, for a corrected field).
    :param warm_started: returned unchanged, corrected, or deep regions reused from ``warm``.
    :param local_updates: log-u relaxation updates after a correction.
    """

    log_u: NDArray[np.float64]
    key: NDArray[np.float64]
    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    reachable: NDArray[np.bool_]
    goal: tuple[int, int]
    method: str
    iterations: int = 0
    rescales: int = 0
    stalls: int = 0
    fallback_cells: int = 0
    residual: float = 0.0
    warm_started: bool = False
    local_updates: int = 0
    reused_regions: int = 0
    seconds: float = 0.0
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def phi(self) -> NDArray[np.float64]:
        """Phi = 1 - u (rounds to 1 in float wherever u < 1e-16)."""
        return 1.0 - np.exp(self.log_u)

    @property
    def reachable_goal(self) -> bool:
        """Whether any cell besides the goal reaches it (False when it is boxed in)."""
        return int(self.reachable.sum()) > 1


def _check_goal(occupied: NDArray[np.bool_], goal: tuple[int, int]) -> tuple[int, int]:
    h, w = occupied.shape
    r, c = int(goal[0]), int(goal[1])
    if not (0 < r < h - 1 and 0 < c < w - 1):
        raise ValueError(f'goal {goal} is outside the grid interior ({h} x {w}, border excluded)')
    if occupied[r, c]:
        raise ValueError(f'goal {goal} is on an occupied cell')
    return r, c


def reachable_cells(occupied: NDArray[np.bool_], goal: tuple[int, int]) -> NDArray[np.bool_]:
    """Free non-border cells 4-connected to ``goal`` (scipy.ndimage.label, cross structure)."""
    free = ~occupied
    free[0, :] = free[-1, :] = False
    free[:, 0] = free[:, -1] = False
    labels, _ = ndimage.label(free, structure=CROSS)
    return labels == labels[goal]


def _shift(a: NDArray, dr: int, dc: int, fill: float) -> NDArray:
    """out[r, c] = a[r + dr, c + dc], ``fill`` outside."""
    out = np.full_like(a, fill)
    h, w = a.shape
    out[max(0, -dr):h - max(0, dr), max(0, -dc):w - max(0, dc)] = a[
        max(0, dr):h - max(0, -dr), max(0, dc):w - max(0, -dc)
    ]
    return out


def neighbour_sum_ratio(log_u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sum over 4-neighbours of u_n / u (computed as exp differences, no underflow)."""
    with np.errstate(invalid='ignore', over='ignore'):
        total = np.zeros_like(log_u)
        for dr, dc in NEIGHBOURS:
            total += np.exp(_shift(log_u, dr, dc, -np.inf) - log_u)
    return total


def laplace_residual(log_u: NDArray[np.float64], cells: NDArray[np.bool_]) -> NDArray:
    """Relative discrete-Laplacian residual |sum_n u_n - 4 u| / (4 u) on ``cells``."""
    return np.abs(neighbour_sum_ratio(log_u)[cells] - 4.0) / 4.0


def _best_neighbour_key(key: NDArray[np.float64]) -> NDArray[np.float64]:
    best = np.full_like(key, -np.inf)
    for dr, dc in NEIGHBOURS:
        np.maximum(best, _shift(key, dr, dc, -np.inf), out=best)
    return best


def count_stalls(key: NDArray, reachable: NDArray, goal: tuple[int, int]) -> NDArray[np.bool_]:
    """Reachable non-goal cells with no strictly higher 4-neighbour (the robot stalls)."""
    stalled = reachable & ~(_best_neighbour_key(key) > key)
    stalled[goal] = False
    return stalled


_SCRATCH = threading.local()


def _scratch(sizes: tuple[int, int], dtype: type = np.float64
             ) -> tuple[NDArray[np.floating], NDArray[np.float32]]:
    """CG (``dtype``) and V-cycle (float32) work arrays of at least ``sizes``, kept per
    thread and reused, so that a solve does not page-fault fresh memory in (about 1 us per
    4 KiB page here).
    """
    bufs = getattr(_SCRATCH, 'bufs', None)
    if bufs is None:
        bufs = _SCRATCH.bufs = {}
    cg, vc = bufs.get(dtype), bufs.get('v')
    if cg is None or cg.size < sizes[0]:
        cg = bufs[dtype] = np.empty(sizes[0], dtype)
    if vc is None or vc.size < sizes[1]:
        vc = bufs['v'] = np.empty(sizes[1], np.float32)
    return cg, vc


def _mg_solve(
    unknown: NDArray[np.bool_],
    fixed: NDArray[np.float64],
    x0: NDArray[np.float64] | None,
    cfg: SolverConfig,
) -> tuple[NDArray[np.float64], int, NDArray[np.float64]]:
    """U on ``unknown`` cells (Dirichlet values ``fixed`` elsewhere) by multigrid CG.

    :returns: (u as float[H, W], 0 off ``unknown``; CG iterations; relative Laplace
        residual |b - A u| / (4 u) per cell, inf where u <= 0).
    """
    u8 = unknown.view(np.uint8)
    m, off, hh, ww, hw, levels = kernels.build_levels(u8)
    b = kernels.rhs(u8, fixed)
    x = np.zeros(unknown.size) if x0 is None else np.array(x0, dtype=float).ravel()
    it, _ = kernels.pcg(m, off, hh, ww, hw, levels, b, x, cfg.tolerance, cfg.max_iterations,
                        cfg.smoothing_sweeps, cfg.coarse_sweeps,
                        *_scratch(kernels.pcg_work_size(off, levels)))
    rel = kernels.relative_residual(u8, x, b)
    return x.reshape(unknown.shape), int(it), rel.reshape(unknown.shape)


def _reusable(
    region: NDArray[np.bool_],
    known: NDArray[np.bool_],
    log_u: NDArray[np.float64],
    prev: NDArray[np.float64],
    changed: NDArray[np.bool_],
    cfg: SolverConfig,
) -> bool:
    """Whether a deep region's previous solution still holds: no cell changed in or next
    to it, all its cells were resolved and its boundary values moved by a relative amount
    below 1e-3 ``laplace_tolerance`` (which moves a cell's Laplace residual by at most that).
    """
    if changed[region].any() or not np.isfinite(prev[region]).all():
        return False
    with np.errstate(invalid='ignore'):
        delta = np.abs(log_u[known] - prev[known])
    return bool(delta.size) and bool(np.all(delta <= 1e-3 * cfg.laplace_tolerance))


def _accepted(unknown: NDArray[np.bool_], rel: NDArray[np.float64], accept: float
              ) -> NDArray[np.bool_]:
    """Unknown cells whose relative residual and all their unknown 4-neighbours' are at
    most ``accept`` (a red-black sweep zeroes one colour's residual, so one cell alone
    says little).
    """
    ok = unknown & (rel <= accept)
    return ok & kernels.erode_cross(ok | ~unknown)  # unknown cells are never on the border


def _banded(cells: NDArray[np.bool_], unknown: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``cells`` grown by BAND cells (4-connected) inside ``unknown``: the region that is
    re-solved, so that its Dirichlet boundary lies on accurately solved cells.
    """
    if not cells.any():
        return cells
    return ndimage.binary_dilation(cells, CROSS, iterations=BAND) & unknown


def _grown(box: tuple[slice, slice], shape: tuple[int, ...]) -> tuple[slice, slice]:
    """``box`` grown by one cell on each side (cut to the array)."""
    return tuple(slice(max(0, b.start - 1), min(n, b.stop + 1))  # type: ignore[return-value]
                 for b, n in zip(box, shape, strict=False))


def _warm_guess(
    warm: HarmonicField | None, occupied: NDArray[np.bool_], cfg: SolverConfig
) -> NDArray[np.bool_] | None:
    """The cells whose occupancy changed since ``warm`` when few enough did (so that its
    field is worth using), else None.
    """
    if warm is None or warm.method != 'mg' or warm._cache.get('occupied') is None:
        return None
    old = warm._cache['occupied']
    if old.shape != occupied.shape:
        return None
    changed = old != occupied
    if np.count_nonzero(changed) > cfg.warm_fraction * old.size:
        return None
    return changed


def _solve_local(
    occupied: NDArray[np.bool_],
    goal: tuple[int, int],
    reach: NDArray[np.bool_],
    cfg: SolverConfig,
    warm: HarmonicField,
    changed: NDArray[np.bool_],
) -> HarmonicField | None:
    """Re-solve after a small map change (``changed``: the cells whose occupancy changed) by
    a correction solve around the old field.

    Only when the goal is the same and the old field has no fallback cells; cells whose
    reachability changed count as changed. With U_c the largest old u next to a changed cell,
    the correction d = u_new - u_old solves A d = r, r the old field's residual on the new
    map at the cells next to a change, in units of U_c (so its accuracy is relative to the
    cells it moves), by multigrid CG to ``CORRECTION_RTOL``. By the maximum principle
    |d| <= U_c, so only cells with u_old below 10 U_c / laplace_tolerance are solved for;
    cells more than 1e9 below U_c keep their values (CG cannot resolve them relative to
    their own size).
    Then every cell whose value or a neighbour's moved is checked against
    ``laplace_tolerance`` and the ones above half of it are relaxed on log u (work list, at
    most ``local_max_updates`` updates): the check, not the CG rule, is the guarantee.
    Directions are recomputed where log u moved by more than ``DIRECTION_EPS``. None when
    this does not apply, when more than ``SHADOW_FRACTION`` of the domain lies 1e3 below U_c
    (measured: then the check fails), or when the tolerance is not reached (the full solve
    follows).
    """
    if warm.goal != goal or warm.fallback_cells or warm.stalls or warm.method != 'mg':
        return None
    if not changed.any():  # the same problem: the same solution
        out = HarmonicField(**{**warm.__dict__, 'warm_started': True, 'local_updates': 0,
                               'iterations': 0, 'rescales': 0, 'reused_regions': 0})
        out._cache = {'occupied': occupied.copy()}
        return out
    # cells whose occupancy or reachability changed (freeing a wall cell can open a pocket,
    # a new one can cut one off): they start from u = 0 or drop out
    changed = changed | (warm.reachable != reach)
    unknown = reach.copy()
    unknown[goal] = False
    log_u = np.where(reach & ~changed, warm.log_u, -np.inf)
    log_u[goal] = 0.0
    near = kernels.dilate_cross(changed) & unknown  # their equation changed
    ring = kernels.dilate_cross(near) & reach
    top = float(log_u[ring].max()) if ring.any() else -np.inf  # log U_c
    iterations = 0
    dom = np.zeros_like(unknown)
    if np.isfinite(top) and near.any():
        with np.errstate(under='ignore', over='ignore'):
            scaled = np.exp(np.minimum(log_u - top, 700.0))
        # solved for: cells whose u could move by more than a tenth of the tolerance
        dom, r, r0, r1, c0, c1 = kernels.correction_domain(
            log_u, scaled, reach, changed, goal[0], goal[1], top,
            np.log(10.0 / cfg.laplace_tolerance), CORRECTION_DEPTH)
        if np.count_nonzero(dom & (scaled < 1e-3)) > SHADOW_FRACTION * np.count_nonzero(dom):
            # a change high up the field (near the goal) with much of the grid far below
            # U_c: the correction cannot resolve those cells and the check would fail
            return None
        box = (slice(r0 - 1, r1 + 1), slice(c0 - 1, c1 + 1))  # dom avoids the border
        sub = np.ascontiguousarray(dom[box])  # holds the near cell next to the top value
        m, off, hh, ww, hw, levels = kernels.build_levels(sub.view(np.uint8))
        d = np.zeros(sub.size)
        iterations, _ = kernels.pcg(
            m, off, hh, ww, hw, levels, np.ascontiguousarray(r[box]).ravel(), d,
            CORRECTION_RTOL, cfg.correction_iterations, cfg.smoothing_sweeps,
            cfg.coarse_sweeps, *_scratch(kernels.pcg_work_size(off, levels), CORRECTION_DTYPE))
        kernels.apply_correction(log_u, d, sub, r0 - 1, c0 - 1, scaled, top)
    moved = dom | changed
    check = kernels.dilate_cross(moved) & unknown
    with np.errstate(under='ignore'):
        u = np.exp(log_u)
    seeds = kernels.residual_above(log_u, u, check, 0.5 * cfg.laplace_tolerance)
    seeds |= check & ~np.isfinite(log_u)
    updates, touched, ok = kernels.relax_log_local(
        log_u, u, unknown.view(np.uint8), np.flatnonzero(seeds), 0.5 * cfg.laplace_tolerance,
        cfg.local_max_updates)
    if not ok or not np.isfinite(log_u[reach]).all():
        return None
    moved |= touched.reshape(moved.shape).view(bool)
    if kernels.stall_mask(log_u, reach, *goal).any():
        return None
    # the residual of every cell whose value or a neighbour's moved, and the directions
    # where log u moved by more than DIRECTION_EPS (or a neighbour's did); elsewhere the old
    # direction is within ~DIRECTION_EPS of the new one
    vx, vy = warm.vx.copy(), warm.vy.copy()
    residual = float(kernels.refresh_cells(
        log_u, u, warm.log_u, reach, goal[0], goal[1], kernels.dilate_cross(moved),
        DIRECTION_EPS, vx, vy))
    if not residual <= cfg.laplace_tolerance:
        return None
    key = log_u.copy()
    out = HarmonicField(
        log_u=log_u, key=key, vx=vx, vy=vy, reachable=reach, goal=goal, method='mg',
        iterations=int(iterations), residual=max(warm.residual, residual), warm_started=True,
        local_updates=int(updates),
    )
    out._cache = {'occupied': occupied.copy()}
    return out


def _solve_mg(
    occupied: NDArray[np.bool_],
    goal: tuple[int, int],
    reach: NDArray[np.bool_],
    cfg: SolverConfig,
    warm: HarmonicField | None,
) -> HarmonicField:
    shape = occupied.shape
    unknown = reach.copy()
    unknown[goal] = False
    fixed = np.zeros(shape)
    fixed[goal] = 1.0
    occupancy_changed = _warm_guess(warm, occupied, cfg)
    prev = None if occupancy_changed is None or warm is None else warm.log_u
    if prev is not None:
        local = _solve_local(occupied, goal, reach, cfg, warm, occupancy_changed)
        if local is not None:
            return local
    x0 = None  # no warm start of CG (see below)
    changed = None
    reused = 0
    if prev is not None and warm.goal == goal:
        changed = ndimage.binary_dilation(occupancy_changed, CROSS)
    # no warm start of CG: from the previous solution it meets its stopping rule before
    # the cells far down narrow passages are accurate (their small residual misleads)
    u, iterations, rel = _mg_solve(unknown, fixed, x0, cfg)
    log_u = np.full(shape, -np.inf)
    log_u[goal] = 0.0
    # a cell is resolved when its own relative Laplace residual is well inside the
    # tolerance (the solve's absolute residual shrinks with u, so this reaches far deeper
    # than a global floor); the rest, grown by a band of resolved cells, is re-solved
    accept = ACCEPT * cfg.laplace_tolerance
    resolved = _accepted(unknown, rel, accept)
    log_u[resolved] = np.log(u[resolved])
    rescales = 0
    remaining = unknown & ~resolved
    deep = _banded(remaining, unknown)
    before = int(remaining.sum())
    while remaining.any() and rescales < cfg.max_rescales:
        # Dirichlet problem on each connected deep region (cropped to its box), boundary
        # values = the resolved neighbours' u divided by the largest of them (an offset of
        # log u)
        labels, _ = ndimage.label(deep, CROSS)
        small = np.bincount(labels.ravel()) <= SMALL_REGION
        small[0] = False
        if small.any():
            # small regions: Gauss-Seidel on log u itself (exact at any depth, converges in
            # a few sweeps on a small region), all at once
            cells = small[labels]
            log_u[cells & remaining] = -np.inf
            n = int(cells.sum())
            with np.errstate(under='ignore'):
                u_all = np.exp(log_u)
            _, _, ok = kernels.relax_log_local(
                log_u, u_all, cells.view(np.uint8), np.flatnonzero(cells),
                0.5 * accept, SMALL_SWEEPS * n)
            if ok and np.isfinite(log_u[cells]).all():
                remaining &= ~cells
            else:
                log_u[cells & remaining] = -np.inf
                small[:] = False
        for lab, box in enumerate(ndimage.find_objects(labels), start=1):
            if small[lab]:
                continue
            box = _grown(box, shape)
            sub_deep = labels[box] == lab
            sub_log = log_u[box]
            known = (np.isfinite(sub_log) & ndimage.binary_dilation(sub_deep, CROSS)
                     & ~sub_deep)
            offset = float(sub_log[known].max())
            if changed is not None and _reusable(sub_deep, known, sub_log, prev[box],
                                                 changed[box], cfg):
                # same boundary values, no change inside: the previous field's values
                # solve this Dirichlet problem already
                good = sub_deep & np.isfinite(prev[box])
                sub_log[good] = prev[box][good]
                remaining[box] &= ~good
                reused += 1
                continue
            bvals = np.where(known, np.exp(sub_log - offset), 0.0)
            # cold start: a warm guess meets the CG stopping rule early, before the cells
            # next to the new boundary values are accurate
            u2, it2, rel2 = _mg_solve(sub_deep, bvals, None, cfg)
            iterations += it2
            good = _accepted(sub_deep, rel2, accept)
            sub_log[good] = offset + np.log(u2[good])
            sub_log[sub_deep & ~good] = -np.inf
            remaining[box] = (remaining[box] & ~good) | (sub_deep & ~good)
        rescales += 1
        # resolved cells next to a re-solved region whose residual the new values broke
        # (a small residual does not bound the relative error down a narrow corridor):
        # re-solve them too
        edge = ndimage.binary_dilation(deep, CROSS) & ~deep & unknown & np.isfinite(log_u)
        bad = kernels.residual_above(log_u, np.exp(log_u), edge, 0.5 * cfg.laplace_tolerance)
        log_u[bad] = -np.inf
        remaining |= bad
        left = int(remaining.sum())
        if left >= before and not bad.any():
            break
        before = left
        deep = _banded(remaining, unknown)
    # resolved pockets cut off from the goal by unresolved cells join the fallback ordering
    resolved = kernels.flood_fill(~(np.isfinite(log_u) & reach), *goal)
    kernels.keep_climbing(log_u, resolved, *goal)
    residual = np.inf
    for _ in range(20):
        # demote resolved cells that stall numerically or (safety net, not seen) miss the
        # Laplace tolerance, and reorder them by distance
        key, _ = kernels.fallback_keys(log_u, resolved, reach)
        stalled = kernels.stall_mask(key, reach, *goal)
        if stalled.any():
            resolved &= ~stalled
            kernels.keep_climbing(log_u, resolved, *goal)
            continue
        interior = resolved & unknown & kernels.erode_cross(resolved | ~reach)
        interior[goal] = False
        residual = float(kernels.max_laplace_residual(log_u, np.exp(log_u), interior))
        if residual <= cfg.laplace_tolerance:
            break
        bad = np.zeros(shape, bool)
        bad[interior] = laplace_residual(log_u, interior) > cfg.laplace_tolerance
        resolved &= ~bad
        kernels.keep_climbing(log_u, resolved, *goal)
    vx, vy = kernels.directions(key, np.exp(key), reach, *goal)
    out = HarmonicField(
        log_u=np.where(resolved, log_u, -np.inf),
        key=key,
        vx=vx,
        vy=vy,
        reachable=reach,
        goal=goal,
        method='mg',
        iterations=iterations,
        rescales=rescales,
        reused_regions=reused,
        stalls=int(stalled.sum()),
        fallback_cells=int((reach & ~resolved).sum()),
        residual=residual,
        warm_started=reused > 0,
    )
    out._cache = {'occupied': occupied.copy()}
    return out


def sor_phi(
    occupied: NDArray[np.bool_], goal: tuple[int, int], iterations: int, omega: float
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


def _solve_sor(
    occupied: NDArray[np.bool_], goal: tuple[int, int], reach: NDArray[np.bool_], cfg: SolverConfig
) -> HarmonicField:
    phi = sor_phi(occupied, goal, cfg.sor_iterations, cfg.sor_omega)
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
    stalled = count_stalls(key, reach, goal)
    return HarmonicField(
        log_u=log_u,
        key=key,
        vx=vx,
        vy=vy,
        reachable=reach,
        goal=goal,
        method='sor',
        iterations=cfg.sor_iterations,
        stalls=int(stalled.sum()),
    )


def solve(
    occupied: NDArray[np.bool_],
    goal: tuple[int, int],
    method: str | None = None,
    warm: HarmonicField | None = None,
    config: SolverConfig | None = None,
) -> HarmonicField:
    """The harmonic field of eq. (7) toward ``goal`` (row, col) around ``occupied`` cells.

    :param occupied: bool[H, W] in array axes; the array border counts as occupied.
    :param method: 'mg' or 'sor' (overrides ``config.method``; None keeps it).
    :param warm: a previous field on a similar map (at most ``config.warm_fraction`` of the
        cells changed): returned again for an unchanged map, else corrected (toward the
        same goal, when its check meets ``laplace_tolerance``), else its unchanged deep
        regions are reused by the full solve.
    :raises ValueError: goal outside the interior or on an occupied cell, bad method.
    """
    t0 = time.perf_counter()
    occupied = np.ascontiguousarray(occupied, dtype=bool)
    cfg = config or SolverConfig()
    if method is not None and ALIASES.get(method, method) != cfg.method:
        cfg = SolverConfig(**{**cfg.__dict__, 'method': method})
    goal = _check_goal(occupied, goal)
    reach = kernels.flood_fill(occupied, *goal)
    if cfg.method == 'sor':
        out = _solve_sor(occupied, goal, reach, cfg)
    else:
        out = _solve_mg(occupied, goal, reach, cfg, warm)
    out.seconds = time.perf_counter() - t0
    return out


def follow(
    hf: HarmonicField, start: tuple[float, float], max_steps: int | None = None
) -> NDArray[np.float64]:
    """The path of (row, col) points from ``start`` by eq. (10) unit steps along (vy, vx).

    The field is read bilinearly at the sub-cell point (as the controller reads it) and
    renormalised to one cell. A step is taken when it lands on a reachable cell whose
    potential key is strictly higher, or stays in its cell (at most twice in a row), and
    does not cut a blocked corner; otherwise the path moves to the highest 4-neighbour if
    that is strictly higher. It ends at the goal or where the field vanishes (no higher
    neighbour: a stall, or a start outside the goal's component).
    """
    key, reach = hf.key, hf.reachable
    h, w = key.shape
    goal = hf.goal
    pos = np.array(start, dtype=float)
    path = [pos.copy()]
    cell = (int(np.rint(pos[0])), int(np.rint(pos[1])))
    if not (0 <= cell[0] < h and 0 <= cell[1] < w) or not reach[cell]:
        return np.array(path)
    limit = max_steps if max_steps is not None else 3 * int(reach.sum()) + 1
    same = 0  # steps in a row that stayed in one cell: bounded, so the walk must climb
    for _ in range(limit):
        if cell == goal:
            break
        d = np.array([bilinear(hf.vy, *pos), bilinear(hf.vx, *pos)])
        norm = float(np.hypot(*d))
        moved = False
        if norm > 0.05:
            cand = pos + d / norm
            cc = (int(np.rint(cand[0])), int(np.rint(cand[1])))
            stays = cc == cell and same < 2
            if (0 <= cc[0] < h and 0 <= cc[1] < w and reach[cc]
                    and (key[cc] > key[cell] or stays)):
                diagonal = cc[0] != cell[0] and cc[1] != cell[1]
                if not diagonal or reach[cell[0], cc[1]] or reach[cc[0], cell[1]]:
                    same = same + 1 if cc == cell else 0
                    pos, cell, moved = cand, cc, True
        if not moved:
            same = 0
            best, best_key = None, key[cell]
            for dr, dc in NEIGHBOURS:
                n = (cell[0] + dr, cell[1] + dc)
                if 0 <= n[0] < h and 0 <= n[1] < w and reach[n] and key[n] > best_key:
                    best, best_key = n, key[n]
            if best is None:
                break
            pos, cell = np.array(best, dtype=float), best
        path.append(pos.copy())
    if cell == goal and not np.array_equal(path[-1], np.array(goal, dtype=float)):
        path.append(np.array(goal, dtype=float))
    return np.array(path)


def path_length(path: NDArray[np.float64]) -> float:
    """Length of a (row, col) polyline in cell units."""
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel the solver calls, with the argument
    types it calls them with: a full solve with rescaled re-solves and small-region
    relaxation (a maze), an unchanged re-solve, a correction re-solve (a change far from the
    goal) and one that falls back to the full solve (a change next to the goal). Without
    it the first small change on a fresh install would compile for several seconds.
    """
    occ = maze(4, 2, seed=1)
    solve(occ, (1, 1))
    open_map = np.zeros((24, 32), bool)
    goal = (12, 26)
    hf = solve(open_map, goal)
    solve(open_map, goal, warm=hf)
    far = open_map.copy()
    far[12, 3] = True
    solve(far, goal, warm=hf)
    near = open_map.copy()
    near[12, 24] = True
    solve(near, goal, warm=hf)
