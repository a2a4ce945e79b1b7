"""Warm re-solves: which cells changed since a previous field, and its correction.

After a small map change toward the same goal, the previous field is corrected instead of
solved again: with U_c the largest old u next to a changed cell, the correction
d = u_new - u_old solves A d = r, r the old field's residual on the new map at the cells next
to a change, in units of U_c (so its accuracy is relative to the cells it moves), by
multigrid CG to the solver's ``tolerance``. By the maximum principle |d| <= U_c, so only
cells with u_old below 10 U_c / laplace_tolerance, and connected through such cells to a
change, are solved for. CG resolves d relative to U_c, so the cells that end up below
``CORRECTION_CUT`` U_c (a change's shadow deep in the field) are solved again in rescaled
rounds as the full solve's deep regions are. Then every cell whose value or a neighbour's
moved is checked against ``laplace_tolerance`` and the ones above half of it are relaxed on
log u (work list, at most ``local_max_updates`` updates): the check, not the CG rule, is
the guarantee. Directions are recomputed where log u moved by more than ``DIRECTION_EPS``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ispace_planner.field import HarmonicField, SolverConfig
from ispace_planner.full_solve import rescale
from ispace_planner.kernels import cg, correction, grid_ops, log_field, multigrid

CORRECTION_CUT = 1e-9  # cells below this fraction of U_c are re-solved in rescaled rounds
DIRECTION_EPS = 1e-10  # a warm re-solve keeps the directions of cells that moved less
RECENT_FIELDS = 3  # earlier fields a field remembers, besides itself (a flicker back to one)


def recall(warm: HarmonicField, occupied: NDArray[np.bool_], goal: tuple[int, int], *,
           config: SolverConfig) -> HarmonicField | None:
    """An earlier field that ``warm`` remembers on exactly this map, goal and config, or None.

    JPEG flicker toggles edge cells back and forth, so a map often equals the one two frames
    back: its field is returned again (kind 'unchanged'), not corrected.
    """
    for old_occ, old_cfg, old in warm._cache.get('recent', ()):
        if (old.goal == goal and old_cfg == config and old_occ.shape == occupied.shape
                and np.array_equal(old_occ, occupied)):
            out = HarmonicField(**{**old.__dict__, 'warm_started': True, 'local_updates': 0,
                                   'iterations': 0, 'rescales': 0, 'reused_regions': 0,
                                   'kind': 'unchanged'})
            out._cache = {'occupied': old_occ}
            return out
    return None


def remember(field: HarmonicField, warm: HarmonicField | None, *, config: SolverConfig) -> None:
    """Let ``field`` remember ``warm`` and the fields it remembered, RECENT_FIELDS at most.

    The entries share their arrays with those fields (no copies) and remember nothing
    themselves, so at most RECENT_FIELDS + 1 fields are kept alive through the newest one.
    """
    field._cache['config'] = config
    if warm is None or warm.method != 'mg' or warm._cache.get('occupied') is None:
        return
    occupied: NDArray[np.bool_] = field._cache['occupied']
    entries = [(warm._cache['occupied'], warm._cache.get('config'),
                HarmonicField(**{**warm.__dict__, '_cache': {}}))]
    entries += list(warm._cache.get('recent', ()))
    field._cache['recent'] = tuple(
        e for e in entries if not np.array_equal(e[0], occupied))[:RECENT_FIELDS]


def changed_cells(
    warm: HarmonicField | None, occupied: NDArray[np.bool_], *, config: SolverConfig
) -> NDArray[np.bool_] | None:
    """The cells whose occupancy changed since ``warm``, or None when ``warm`` is unusable.

    None also when more than ``warm_fraction`` of the cells changed: then the previous
    field is not worth using.
    """
    if warm is None or warm.method != 'mg' or warm._cache.get('occupied') is None:
        return None
    old: NDArray[np.bool_] = warm._cache['occupied']
    if old.shape != occupied.shape:
        return None
    changed: NDArray[np.bool_] = old != occupied
    if np.count_nonzero(changed) > config.warm_fraction * old.size:
        return None
    return changed


def correct(
    occupied: NDArray[np.bool_],
    goal: tuple[int, int],
    *,
    reach: NDArray[np.bool_],
    config: SolverConfig,
    warm: HarmonicField,
    changed: NDArray[np.bool_],
) -> HarmonicField | None:
    """The field on ``occupied`` as a correction of ``warm`` (see the module text).

    :param reach: the goal's component on the new map.
    :param changed: the cells whose occupancy changed since ``warm``.
    :returns: the corrected field, or None when the correction does not apply (another
        goal, or an old field with fallback cells or stalls), when the rescaled rounds of
        its deep shadow run out (``max_rescales``) or when the tolerance is not reached:
        the full solve follows.
    """
    if warm.goal != goal or warm.fallback_cells or warm.stalls or warm.method != 'mg':
        return None
    if not changed.any():  # the same problem: the same solution
        out = HarmonicField(**{**warm.__dict__, 'warm_started': True, 'local_updates': 0,
                               'iterations': 0, 'rescales': 0, 'reused_regions': 0,
                               'kind': 'unchanged'})
        out._cache = {'occupied': occupied.copy()}
        return out
    # cells whose occupancy or reachability changed (freeing a wall cell can open a pocket,
    # a new one can cut one off): they start from u = 0 or drop out
    changed = changed | (warm.reachable != reach)
    unknown = reach.copy()
    unknown[goal] = False
    log_u = np.where(reach & ~changed, warm.log_u, -np.inf)
    log_u[goal] = 0.0
    solved = _solve_correction(log_u, goal, reach=reach, unknown=unknown, changed=changed,
                               config=config, warm=warm)
    if solved is None:
        return None
    dom, iterations, rounds = solved
    corrected = _relax_and_check(occupied, goal, log_u=log_u, moved=dom | changed,
                                 reach=reach, unknown=unknown, warm=warm, config=config,
                                 iterations=iterations)
    if corrected is not None:
        corrected.rescales = rounds
    return corrected


def _solve_correction(
    log_u: NDArray[np.float64], goal: tuple[int, int], *, reach: NDArray[np.bool_],
    unknown: NDArray[np.bool_], changed: NDArray[np.bool_], config: SolverConfig,
    warm: HarmonicField,
) -> tuple[NDArray[np.bool_], int, int] | None:
    """Add the CG correction to ``log_u`` in place, then re-solve the cells too deep for it.

    :returns: (the cells solved for, CG iterations, rescaled rounds), or None when the
        rescaled re-solves leave cells unresolved.
    """
    near = grid_ops.dilate_cross(changed) & unknown  # their equation changed
    ring = grid_ops.dilate_cross(near) & reach
    top = float(log_u[ring].max()) if ring.any() else -np.inf  # log U_c
    dom = np.zeros_like(unknown)
    if not (np.isfinite(top) and near.any()):
        return dom, 0, 0
    with np.errstate(under='ignore', over='ignore'):
        scaled = np.exp(np.minimum(log_u - top, 700.0))
    # solved for: cells whose u could move by more than a tenth of the tolerance
    dom, r, *_ = correction.correction_domain(
        log_u, scaled, reach=reach, changed=changed, goal=goal, top=top,
        span=np.log(10.0 / config.laplace_tolerance), depth=np.inf)
    # only its parts connected to a change: d is within the tolerance on the others'
    # boundary, so their relative change is too (when dom is every unknown cell, the parts
    # cut off from the changes by the goal get d = 0 from CG exactly: no search needed)
    if np.count_nonzero(dom) < np.count_nonzero(unknown):
        dom = grid_ops.steps_from(dom, near) >= 0
    if not dom.any():
        return dom, 0, 0
    r[~dom] = 0.0
    rows, cols = np.flatnonzero(dom.any(axis=1)), np.flatnonzero(dom.any(axis=0))
    box = (slice(int(rows[0]) - 1, int(rows[-1]) + 2),  # dom avoids the border
           slice(int(cols[0]) - 1, int(cols[-1]) + 2))
    sub = np.ascontiguousarray(dom[box])  # holds the near cell next to the top value
    lv = multigrid.build_levels(sub.view(np.uint8))
    d = np.zeros(sub.size)
    work, work32 = cg.pcg_scratch(lv)
    iterations, _ = cg.pcg(
        lv, np.ascontiguousarray(r[box]).ravel(), x=d, rtol=config.tolerance,
        maxiter=config.correction_iterations, nu=config.smoothing_sweeps,
        coarse_sweeps=config.coarse_sweeps, work=work, work32=work32)
    correction.apply_correction(log_u, d, sub=sub, corner=(box[0].start, box[1].start),
                                scaled=scaled, top=top)
    # below CORRECTION_CUT U_c the correction's absolute error is not small relative to u:
    # those cells are solved again as the full solve's deep regions are (old values
    # reused where nothing changed in or around a region)
    deep = dom & ~(log_u >= top + np.log(CORRECTION_CUT))
    rounds = 0
    if deep.any():
        guess = np.where(deep, log_u, -np.inf)  # CG's start in the rescaled rounds
        log_u[deep] = -np.inf
        rounds, more, _ = rescale(log_u, deep, unknown=unknown, config=config,
                                  reuse=(warm.log_u, grid_ops.dilate_cross(changed)),
                                  guess=guess)
        iterations += more
        if deep.any():
            return None
    return dom, int(iterations), rounds


def _relax_and_check(
    occupied: NDArray[np.bool_], goal: tuple[int, int], *, log_u: NDArray[np.float64],
    moved: NDArray[np.bool_], reach: NDArray[np.bool_], unknown: NDArray[np.bool_],
    warm: HarmonicField, config: SolverConfig, iterations: int,
) -> HarmonicField | None:
    """Relax the ``moved`` cells' neighbourhood on log u, then check it.

    :returns: the corrected field, or None when the relaxation or the tolerance fails or a
        cell stalls.
    """
    tol = config.laplace_tolerance
    check = grid_ops.dilate_cross(moved) & unknown
    with np.errstate(under='ignore'):
        u = np.exp(log_u)
    seeds = log_field.residual_above(log_u, u, cells=check, tol=0.5 * tol)
    seeds |= check & ~np.isfinite(log_u)
    updates, touched, ok = log_field.relax_log_local(
        log_u, u, unknown=unknown.view(np.uint8), seeds=np.flatnonzero(seeds), tol=0.5 * tol,
        max_updates=config.local_max_updates)
    if not ok or not np.isfinite(log_u[reach]).all():
        return None
    moved |= touched.reshape(moved.shape).view(bool)
    if grid_ops.stall_mask(log_u, reach, goal=goal).any():
        return None
    # the residual of every cell whose value or a neighbour's moved, and the directions
    # where log u moved by more than DIRECTION_EPS (or a neighbour's did); elsewhere the old
    # direction is within ~DIRECTION_EPS of the new one
    vx, vy = warm.vx.copy(), warm.vy.copy()
    residual = float(correction.refresh_cells(
        log_u, u, old_log_u=warm.log_u, reach=reach, goal=goal,
        cells=grid_ops.dilate_cross(moved), eps=DIRECTION_EPS, vx=vx, vy=vy))
    if not residual <= tol:
        return None
    out = HarmonicField(
        log_u=log_u, key=log_u.copy(), vx=vx, vy=vy, reachable=reach, goal=goal, method='mg',
        iterations=iterations, residual=max(warm.residual, residual), warm_started=True,
        local_updates=int(updates), kind='corrected',
    )
    out._cache = {'occupied': occupied.copy()}
    return out
