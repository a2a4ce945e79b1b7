"""The full 'mg' solve: multigrid CG on u, rescaled re-solves of the deep cells, fallback order.

CG preconditioned by a geometric multigrid V-cycle solves for u; a cell is resolved when its
value is at least ``DEPTH_CUT`` of the solve's largest Dirichlet value (where CG's absolute
error is small relative to it) and its own relative Laplace residual (and its neighbours')
is within a tenth of ``laplace_tolerance``. Each unresolved region, grown by a band of
resolved cells, is solved again with its boundary values rescaled (small regions by
Gauss-Seidel on log u), in rounds, up to ``max_rescales`` of them, so every resolved cell
satisfies the discrete Laplace equation to the relative tolerance ``laplace_tolerance``
(checked at the end; a cell that misses it is demoted). Any cell still unresolved after that
(deep mazes) is ordered by its breadth-first distance to the resolved region, which keeps a
strictly increasing neighbour chain to the goal; ``HarmonicField.fallback_cells`` counts
them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ispace_planner.field import HarmonicField, SolverConfig
from ispace_planner.kernels import cg, grid_ops, log_field, multigrid, rounds

CROSS = ndimage.generate_binary_structure(2, 1)  # 4-connectivity of the region labels
ACCEPT = 0.1  # a cell is resolved when its relative residual <= ACCEPT * laplace_tolerance
SMALL_REGION = 400  # cells: unresolved regions up to this size are relaxed on log u
SMALL_SWEEPS = 400  # most log-domain Gauss-Seidel updates per cell of those regions
BAND = 1  # resolved cells around an unresolved region that are re-solved with it
DEMOTION_ROUNDS = 20  # most rounds of demoting stalled or inaccurate cells
REACH_FACTOR = 3  # a round solves the deep cells within this many times the last one's
REACH_MIN = 256  # reach (steps from its boundary to its deepest accepted cell), at least this
DEPTH_CUT = 1e-8  # a solve accepts only cells above this fraction of its largest Dirichlet value


def solve_full(
    occupied: NDArray[np.bool_],
    goal: tuple[int, int],
    *,
    reach: NDArray[np.bool_],
    config: SolverConfig,
    warm: HarmonicField | None = None,
    changed: NDArray[np.bool_] | None = None,
) -> HarmonicField:
    """The 'mg' field toward ``goal`` (see the module text).

    :param reach: the goal's component.
    :param warm: a previous field toward the same goal, whose deep regions are reused where
        nothing changed in or next to them and their boundary values still hold.
    :param changed: the cells whose occupancy changed since ``warm`` (no reuse when None).
    """
    shape = occupied.shape
    unknown = reach.copy()
    unknown[goal] = False
    fixed = np.zeros(shape)
    fixed[goal] = 1.0
    reuse = None
    if warm is not None and changed is not None and warm.goal == goal:
        reuse = (warm.log_u, grid_ops.dilate_cross(changed))
    # no warm start of CG: from the previous solution it meets its stopping rule before
    # the cells far down narrow passages are accurate (their small residual misleads)
    # on the box of the goal's component (its CG costs the box's cells, not the free ones)
    box = _margin_box(reach, 1)
    u, rel = np.zeros(shape), np.zeros(shape)
    u[box], iterations, rel[box] = _mg_solve(np.ascontiguousarray(unknown[box]),
                                             np.ascontiguousarray(fixed[box]), config)
    log_u = np.full(shape, -np.inf)
    log_u[goal] = 0.0
    # a cell is resolved when it lies above the depth cut (CG's absolute error is small
    # relative to it) and its relative Laplace residual is well inside the tolerance; the
    # rest, grown by a band of resolved cells, is re-solved in rescaled rounds
    resolved = _accepted(unknown, rel, ACCEPT * config.laplace_tolerance, u)
    log_u[resolved] = np.log(u[resolved])
    with np.errstate(divide='ignore', invalid='ignore'):
        guess = np.where(unknown & (u > 0.0), np.log(u), -np.inf)
    rescales, more, reused = rescale(log_u, unknown & ~resolved, unknown=unknown,
                                      config=config, reuse=reuse, guess=guess)
    resolved, key, stalled, residual = _order(log_u, reach, unknown=unknown, goal=goal,
                                              config=config)
    vx, vy = log_field.directions(key, np.exp(key), reachable=reach, goal=goal)
    out = HarmonicField(
        log_u=np.where(resolved, log_u, -np.inf), key=key, vx=vx, vy=vy, reachable=reach,
        goal=goal, method='mg', iterations=iterations + more, rescales=rescales,
        reused_regions=reused, stalls=int(stalled.sum()),
        fallback_cells=int((reach & ~resolved).sum()), residual=residual,
        warm_started=reused > 0,
    )
    out._cache = {'occupied': occupied.copy()}
    return out


def _mg_solve(
    unknown: NDArray[np.bool_], fixed: NDArray[np.float64], config: SolverConfig,
    x0: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], int, NDArray[np.float64]]:
    """U on ``unknown`` cells (Dirichlet values ``fixed`` elsewhere) by multigrid CG.

    :param x0: the initial guess (flat or [H, W]; 0 when None).

    :returns: (u as float[H, W], 0 off ``unknown``; CG iterations; relative Laplace
        residual |b - A u| / (4 u) per cell, inf where u <= 0).
    """
    u8 = unknown.view(np.uint8)
    lv = multigrid.build_levels(u8)
    b = cg.rhs(u8, fixed)
    x = np.zeros(unknown.size) if x0 is None else np.array(x0, dtype=float).ravel()
    work, work32 = cg.pcg_scratch(lv)
    it, _ = cg.pcg(lv, b, x=x, rtol=config.tolerance, maxiter=config.max_iterations,
                   nu=config.smoothing_sweeps, coarse_sweeps=config.coarse_sweeps, work=work,
                   work32=work32)
    rel = cg.relative_residual(u8, x, b=b)
    return x.reshape(unknown.shape), int(it), rel.reshape(unknown.shape)


def _accepted(unknown: NDArray[np.bool_], rel: NDArray[np.float64], accept: float,
              u: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Unknown cells whose relative residual and their unknown 4-neighbours' are <= accept.

    And whose u, in units of the solve's largest Dirichlet value, is >= ``DEPTH_CUT``: a
    small residual does not bound the error, the cut does. The neighbours count because a
    red-black sweep zeroes one colour's residual, so one cell alone says little.
    """
    ok = unknown & (rel <= accept) & (u >= DEPTH_CUT)
    return ok & grid_ops.erode_cross(ok | ~unknown)  # unknown cells are never on the border


def _banded(cells: NDArray[np.bool_], unknown: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``cells`` grown by BAND cells (4-connected) inside ``unknown``.

    That is the region re-solved, so that its Dirichlet boundary lies on accurately solved
    cells.
    """
    if not cells.any():
        return cells
    grown = cells
    for _ in range(BAND):
        grown = grid_ops.dilate_cross(grown)
    return grown & unknown


def rescale(
    log_u: NDArray[np.float64], remaining: NDArray[np.bool_], *, unknown: NDArray[np.bool_],
    config: SolverConfig, reuse: tuple[NDArray[np.float64], NDArray[np.bool_]] | None,
    guess: NDArray[np.float64] | None = None,
) -> tuple[int, int, int]:
    """Re-solve the unresolved cells ``remaining`` in rounds, in place (with ``log_u``).

    Each round solves the Dirichlet problem on each connected deep region (cropped to its
    box) with boundary values = the resolved neighbours' u divided by the largest of them
    (an offset of log u) and accepts the cells above ``DEPTH_CUT`` of that largest value;
    resolved cells next to a re-solved region whose residual the new values broke join the
    next round (a safety net: the depth cut keeps a round's boundary on accurate cells).
    A round works on the box of the remaining cells grown by a margin (its stencils reach
    no further).

    :param reuse: the previous field's log u and its changed cells grown by one, or None.
    :param guess: log u estimates of the unresolved cells (-inf: none), updated in place
        by each round: a region's CG starts from them.
    :returns: (rounds, CG iterations, regions reused from the previous field).
    """
    if guess is None:
        guess = np.full(log_u.shape, -np.inf)
    rescales = iterations = reused = 0
    before = int(remaining.sum())
    reach: int | None = None  # the first round solves every deep cell
    while remaining.any() and rescales < config.max_rescales:
        deep = _banded(remaining, unknown)
        seeds = grid_ops.dilate_cross(np.isfinite(log_u) & ~deep)
        steps = None  # breadth-first steps from the boundary: searched when needed
        if reach is not None:
            steps = grid_ops.steps_from(deep, seeds)
            # this round's region: the deep cells within REACH_FACTOR times the last
            # round's reach of its boundary; beyond, u lies far below the depth cut (0 here)
            deep &= steps <= reach
        box = _margin_box(deep, 3)
        sub_log, sub_left = np.ascontiguousarray(log_u[box]), remaining[box].copy()
        sub_guess = np.ascontiguousarray(guess[box])
        sub_reuse = None if reuse is None else (np.ascontiguousarray(reuse[0][box]),
                                                 np.ascontiguousarray(reuse[1][box]))
        it, n_reused, demoted = _round(sub_log, sub_left, deep[box].copy(),
                                       unknown=np.ascontiguousarray(unknown[box]),
                                       guess=sub_guess, reuse=sub_reuse, config=config)
        newly = deep[box] & remaining[box] & ~sub_left  # resolved in this round
        log_u[box], remaining[box], guess[box] = sub_log, sub_left, sub_guess
        iterations += it
        reused += n_reused
        rescales += 1
        left = int(remaining.sum())
        if left >= before and not demoted:
            break
        before = left
        if left and rescales < config.max_rescales:  # another round follows: its reach
            if steps is None:  # the first round's deep cells were not cut
                steps = grid_ops.steps_from(deep, seeds)
            far = int(steps[box][newly].max()) if newly.any() else 0
            reach = max(REACH_MIN, REACH_FACTOR * far)
    return rescales, iterations, reused


def _margin_box(cells: NDArray[np.bool_], margin: int) -> tuple[slice, slice]:
    """The bounding box of ``cells`` (not empty) grown by ``margin``, cut to the array."""
    rows, cols = np.flatnonzero(cells.any(axis=1)), np.flatnonzero(cells.any(axis=0))
    h, w = cells.shape
    return (slice(max(0, int(rows[0]) - margin), min(h, int(rows[-1]) + margin + 1)),
            slice(max(0, int(cols[0]) - margin), min(w, int(cols[-1]) + margin + 1)))


def _round(
    log_u: NDArray[np.float64], remaining: NDArray[np.bool_], deep: NDArray[np.bool_], *,
    unknown: NDArray[np.bool_],
    guess: NDArray[np.float64], reuse: tuple[NDArray[np.float64], NDArray[np.bool_]] | None,
    config: SolverConfig,
) -> tuple[int, int, bool]:
    """One round of ``rescale`` on (a box of) the grid, in place.

    :returns: (CG iterations, regions reused, whether resolved cells were demoted).
    """
    accept = ACCEPT * config.laplace_tolerance
    iterations = reused = 0
    labels, _ = ndimage.label(deep, CROSS)
    small = np.bincount(labels.ravel()) <= SMALL_REGION
    small[0] = False
    # a region cut short of the remaining cells is solved with the depth cut, not relaxed
    small[labels[grid_ops.dilate_cross(remaining & ~deep) & deep]] = False
    if small.any() and not _relax_small(log_u, small[labels], remaining, accept):
        small[:] = False
    for lab, box in enumerate(ndimage.find_objects(labels), start=1):
        if not small[lab]:
            it, was_reused = _resolve_region(log_u, labels, lab, box, remaining=remaining,
                                             accept=accept, config=config, reuse=reuse,
                                             guess=guess)
            iterations += it
            reused += was_reused
    demoted = rounds.break_edge(log_u, remaining, deep=deep, unknown=unknown,
                                tol=0.5 * config.laplace_tolerance)
    return iterations, reused, demoted > 0


def _relax_small(log_u: NDArray[np.float64], cells: NDArray[np.bool_],
                 remaining: NDArray[np.bool_], accept: float) -> bool:
    """Relax the small regions ``cells`` at once by Gauss-Seidel on log u, in place.

    Log u is exact at any depth and converges in a few sweeps on a small region; False (and
    the regions' unresolved cells reset) when it does not.
    """
    log_u[cells & remaining] = -np.inf
    n = int(cells.sum())
    with np.errstate(under='ignore'):
        u_all = np.exp(log_u)
    _, _, ok = log_field.relax_log_local(
        log_u, u_all, unknown=cells.view(np.uint8), seeds=np.flatnonzero(cells),
        tol=0.5 * accept, max_updates=SMALL_SWEEPS * n)
    if ok and np.isfinite(log_u[cells]).all():
        remaining &= ~cells
        return True
    log_u[cells & remaining] = -np.inf
    return False


def _resolve_region(
    log_u: NDArray[np.float64], labels: NDArray[np.int32], lab: int,
    box: tuple[slice, slice], *, remaining: NDArray[np.bool_], accept: float,
    config: SolverConfig, reuse: tuple[NDArray[np.float64], NDArray[np.bool_]] | None,
    guess: NDArray[np.float64],
) -> tuple[int, bool]:
    """Solve deep region ``lab`` of ``labels`` (found in ``box``) again, in place.

    :returns: (CG iterations, whether the previous field's values were reused instead).
    """
    box = _grown(box, log_u.shape)
    corner = (box[0].start, box[1].start)
    sub_deep = labels[box] == lab
    bvals, x0, known, offset = rounds.region_problem(log_u, guess, region=sub_deep,
                                                     corner=corner)
    if offset == -np.inf:  # no boundary value: nothing to scale by (cannot happen)
        remaining[box] |= sub_deep
        return 0, False
    if reuse is not None and _reusable(sub_deep, known, log_u[box], reuse[0][box],
                                       reuse[1][box], config):
        # same boundary values, no change inside: the previous field's values solve this
        # Dirichlet problem already
        prev = reuse[0][box]
        good = sub_deep & np.isfinite(prev)
        log_u[box][good] = prev[good]
        remaining[box] &= ~good
        return 0, True
    # CG starts from the last round's values (accurate down to ~1e-9 of its top, so it has
    # ~9 decades less to go); its stopping rule is absolute, as is the depth cut
    u2, it2, rel2 = _mg_solve(sub_deep, bvals, config, x0)
    rounds.accept_region(log_u, guess, remaining, region=sub_deep, corner=corner, u=u2,
                         rel=rel2, offset=offset, accept=accept, depth_cut=DEPTH_CUT)
    return it2, False


def _grown(box: tuple[slice, slice], shape: tuple[int, ...]) -> tuple[slice, slice]:
    """``box`` grown by one cell on each side (cut to the array)."""
    rows, cols = box
    return (slice(max(0, rows.start - 1), min(shape[0], rows.stop + 1)),
            slice(max(0, cols.start - 1), min(shape[1], cols.stop + 1)))


def _reusable(
    region: NDArray[np.bool_],
    known: NDArray[np.bool_],
    log_u: NDArray[np.float64],
    prev: NDArray[np.float64],
    changed: NDArray[np.bool_],
    config: SolverConfig,
) -> bool:
    """Whether a deep region's previous solution still holds.

    It does when no cell changed in or next to it, all its cells were resolved and its
    boundary values moved by a relative amount below 1e-3 ``laplace_tolerance`` (which moves
    a cell's Laplace residual by at most that).
    """
    if changed[region].any() or not np.isfinite(prev[region]).all():
        return False
    with np.errstate(invalid='ignore'):
        delta = np.abs(log_u[known] - prev[known])
    return bool(delta.size) and bool(np.all(delta <= 1e-3 * config.laplace_tolerance))


def _order(
    log_u: NDArray[np.float64], reach: NDArray[np.bool_], *, unknown: NDArray[np.bool_],
    goal: tuple[int, int], config: SolverConfig,
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.bool_], float]:
    """The resolved cells that keep a strictly rising chain to the goal, and the key.

    Resolved pockets cut off from the goal by unresolved cells, cells that stall
    numerically and (a safety net) cells that miss the Laplace tolerance are demoted and
    join the fallback ordering by distance.

    :returns: (resolved, key, stalled cells, max relative Laplace residual of the resolved
        interior).
    """
    resolved = grid_ops.flood_fill(~(np.isfinite(log_u) & reach), goal)
    grid_ops.keep_climbing(log_u, resolved, goal=goal)
    residual = np.inf
    for _ in range(DEMOTION_ROUNDS):
        key, _ = grid_ops.fallback_keys(log_u, resolved, reachable=reach)
        stalled = grid_ops.stall_mask(key, reach, goal=goal)
        if stalled.any():
            resolved &= ~stalled
            grid_ops.keep_climbing(log_u, resolved, goal=goal)
            continue
        interior = resolved & unknown & grid_ops.erode_cross(resolved | ~reach)
        interior[goal] = False
        u = np.exp(log_u)
        residual = float(log_field.max_laplace_residual(log_u, u, cells=interior))
        if residual <= config.laplace_tolerance:
            break
        resolved &= ~log_field.residual_above(log_u, u, cells=interior,
                                              tol=config.laplace_tolerance)
        grid_ops.keep_climbing(log_u, resolved, goal=goal)
    return resolved, key, stalled, residual
