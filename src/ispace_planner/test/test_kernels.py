"""The compiled kernels: multigrid layout, operator and preconditioner, grid operations, log u."""

from __future__ import annotations

import numpy as np
import pytest
from ispace_planner.gridmaps import random_obstacles
from ispace_planner.kernels import cg, grid_ops, log_field, multigrid, rounds
from scipy import ndimage

CROSS = ndimage.generate_binary_structure(2, 1)


def _unknown(h: int, w: int, seed: int) -> np.ndarray:
    occ = random_obstacles(h, w, count=6, seed=seed)
    unknown = ~occ
    unknown[0, :] = unknown[-1, :] = False
    unknown[:, 0] = unknown[:, -1] = False
    return unknown


def _pcg(lv: multigrid.Levels, b: np.ndarray, x: np.ndarray, rtol: float, maxiter: int):
    n64, n32 = cg.pcg_work_size(lv)
    return cg.pcg(lv, b, x=x, rtol=rtol, maxiter=maxiter, nu=2, coarse_sweeps=8,
                         work=np.empty(n64), work32=np.empty(n32, np.float32))


@pytest.mark.parametrize('shape', [(7, 9), (8, 10), (33, 46), (40, 51)])
def test_red_black_layout_round_trip(shape):
    """Every natural cell lands at its own place in the planes and comes back."""
    h, w = shape
    a = np.arange(h * w, dtype=float)
    lv = multigrid.build_levels(np.ones(shape, np.uint8))
    planes = np.full(lv.off[1], -1.0)
    multigrid.to_planes(a, 0, h, w, lv.hw[0], planes)
    assert np.count_nonzero(planes >= 0) == h * w
    back = np.empty(h * w)
    multigrid.from_planes(planes, 0, h, w, lv.hw[0], back)
    np.testing.assert_array_equal(back, a)


@pytest.mark.parametrize('shape', [(40, 51), (61, 80)])
def test_coarse_masks_keep_walls(shape):
    """A coarse cell is unknown only when its four children are."""
    unknown = _unknown(*shape, seed=3)
    lv = multigrid.build_levels(unknown.view(np.uint8))
    assert lv.levels >= 3
    fine = unknown
    for k in range(1, lv.levels):
        h, w = lv.hh[k], lv.ww[k]
        nat = np.empty(h * w)
        multigrid.from_planes(lv.m, lv.off[k], h, w, lv.hw[k], nat)
        coarse = nat.reshape(h, w) > 0
        for ci, cj in np.argwhere(coarse):
            assert fine[2 * ci:2 * ci + 2, 2 * cj:2 * cj + 2].all()
        fine = coarse


def test_matvec_is_the_five_point_laplacian():
    unknown = _unknown(33, 46, seed=5)
    lv = multigrid.build_levels(unknown.view(np.uint8))
    rng = np.random.default_rng(0)
    x = np.where(unknown, rng.random(unknown.shape), 0.0)
    want = np.zeros_like(x)
    want[1:-1, 1:-1] = 4 * x[1:-1, 1:-1] - x[:-2, 1:-1] - x[2:, 1:-1] - x[1:-1, :-2] - x[1:-1, 2:]
    want[~unknown] = 0.0
    xp = np.zeros(lv.off[1])
    multigrid.to_planes(x.ravel(), 0, *unknown.shape, lv.hw[0], xp)
    q = np.empty(lv.off[1])
    multigrid.matvec(lv, xp, q)
    got = np.empty(x.size)
    multigrid.from_planes(q, 0, *unknown.shape, lv.hw[0], got)
    np.testing.assert_allclose(got.reshape(x.shape), want, atol=1e-12)


def test_v_cycle_is_symmetric_positive_definite():
    """CG needs an SPD preconditioner: <V r1, r2> = <r1, V r2> and <V r, r> > 0.

    The symmetry holds to float32 rounding.
    """
    unknown = _unknown(61, 80, seed=7)
    lv = multigrid.build_levels(unknown.view(np.uint8))
    n = lv.off[1]
    rng = np.random.default_rng(1)
    scratch = [np.zeros(lv.off[lv.levels], np.float32) for _ in range(3)]

    def apply(r: np.ndarray) -> np.ndarray:
        z = np.empty(n)
        multigrid.vcycle(lv, r, z, *scratch, 2, 8)
        return z

    for _ in range(3):
        r1 = rng.standard_normal(n) * lv.m[:n]
        r2 = rng.standard_normal(n) * lv.m[:n]
        a, b = apply(r1) @ r2, r1 @ apply(r2)
        assert abs(a - b) <= 1e-5 * np.sqrt((apply(r1) @ r1) * (apply(r2) @ r2))
        assert apply(r1) @ r1 > 0


def test_pcg_reproduces_a_linear_field():
    """U = a + b col + c row is discrete-harmonic: CG must return it on the unknown cells.

    It is the Dirichlet value on every other cell, walls included.
    """
    unknown = _unknown(33, 46, seed=6)
    rows, cols = np.indices(unknown.shape)
    exact = 0.3 + 0.01 * cols - 0.004 * rows
    fixed = np.where(unknown, 0.0, exact)
    lv = multigrid.build_levels(unknown.view(np.uint8))
    b = cg.rhs(unknown.view(np.uint8), fixed)
    x = np.zeros(unknown.size)
    it, res = _pcg(lv, b, x, 1e-14, 200)
    np.testing.assert_allclose(x.reshape(unknown.shape)[unknown], exact[unknown], atol=1e-12)
    assert res < 1e-12 and it < 40


def test_pcg_matches_a_direct_sparse_solve():
    from scipy.sparse import diags, identity
    from scipy.sparse.linalg import spsolve

    unknown = _unknown(40, 51, seed=9)
    fixed = np.zeros(unknown.shape)
    fixed[~unknown] = np.random.default_rng(2).random(int((~unknown).sum()))
    lv = multigrid.build_levels(unknown.view(np.uint8))
    b = cg.rhs(unknown.view(np.uint8), fixed)
    x = np.zeros(unknown.size)
    _pcg(lv, b, x, 1e-13, 500)
    h, w = unknown.shape
    n = h * w
    lap = 4 * identity(n) - diags([1.0, 1.0, 1.0, 1.0], [-1, 1, -w, w], shape=(n, n))
    keep = np.flatnonzero(unknown)
    exact = spsolve(lap.tocsr()[keep][:, keep].tocsc(), b[keep])
    np.testing.assert_allclose(x[keep], exact, rtol=1e-9, atol=1e-12)


def test_dilate_and_erode_cross_match_scipy():
    mask = random_obstacles(37, 52, count=9, seed=4)
    mask[0, 10] = mask[-1, 3] = mask[20, 0] = mask[9, -1] = True  # on every border
    np.testing.assert_array_equal(grid_ops.dilate_cross(mask),
                                  ndimage.binary_dilation(mask, CROSS))
    np.testing.assert_array_equal(grid_ops.dilate_cross(grid_ops.dilate_cross(mask)),
                                  ndimage.binary_dilation(mask, CROSS, iterations=2))
    full = ~random_obstacles(37, 52, count=9, seed=5)
    np.testing.assert_array_equal(grid_ops.erode_cross(full),
                                  ndimage.binary_erosion(full, CROSS))


def test_flood_fill_matches_scipy_labels():
    occ = random_obstacles(50, 70, count=14, seed=3)
    occ[25, 35] = False
    free = ~occ
    free[[0, -1], :] = False
    free[:, [0, -1]] = False
    labels, _ = ndimage.label(free, CROSS)
    np.testing.assert_array_equal(grid_ops.flood_fill(occ, (25, 35)), labels == labels[25, 35])


def test_steps_from_matches_iterated_dilation():
    mask = ~random_obstacles(40, 55, count=12, seed=8)
    seeds = np.zeros_like(mask)
    seeds[20, :3] = seeds[5, 30] = True
    steps = grid_ops.steps_from(mask, seeds)
    reached = mask & seeds
    for k in range(200):  # the cells k steps away: dilated once more, within the mask
        np.testing.assert_array_equal((steps >= 0) & (steps <= k), reached)
        reached = ndimage.binary_dilation(reached, CROSS) & mask
    assert np.all(steps[~mask] == -1)


def test_relax_log_local_keeps_u_in_step_and_meets_its_tolerance():
    """The work-list relaxation on log u meets its tolerance and keeps u = exp(log u).

    Every reached cell is within the tolerance at any depth (a corridor far below float
    range).
    """
    h, w = 5, 1400
    unknown = np.zeros((h, w), np.uint8)
    unknown[1:4, 2:w - 1] = 1
    log_u = np.full((h, w), -np.inf)
    log_u[1:4, 1] = 0.0  # u = 1 on the left end, walls elsewhere
    u = np.exp(log_u)
    seeds = np.flatnonzero(unknown)
    _upd, _touched, ok = log_field.relax_log_local(log_u, u, unknown=unknown, seeds=seeds,
                                                   tol=1e-9, max_updates=10 ** 8)
    assert ok and np.isfinite(log_u[1:4, 2:w - 1]).all()
    assert log_u[2, w - 2] < -1000  # u = 0 in float64: only log u holds it
    cells = unknown.view(bool)
    assert log_field.max_laplace_residual(log_u, np.exp(log_u), cells=cells) <= 1e-9 * 1.01
    finite = np.isfinite(log_u) & (log_u > -700)
    np.testing.assert_allclose(u[finite], np.exp(log_u[finite]), rtol=1e-12)


def test_round_kernels_match_the_numpy_oracle():
    """A rescaled round's region problem and acceptance equal their numpy definitions.

    (To the last bit but for exp and log, whose compiled and numpy versions may differ by
    an ulp.)
    """
    rng = np.random.default_rng(3)
    unknown = _unknown(30, 40, seed=5)
    log_u = np.where(unknown, rng.uniform(-60.0, -1.0, unknown.shape), -np.inf)
    region = np.zeros_like(unknown)
    region[8:20, 10:30] = True
    region &= unknown
    log_u[region & (rng.random(unknown.shape) < 0.5)] = -np.inf  # some region cells unknown
    guess = np.where(region, rng.uniform(-80.0, -40.0, unknown.shape), -np.inf)
    box = (slice(6, 23), slice(8, 33))  # holds the region with a margin
    sub = np.ascontiguousarray(region[box])
    bvals, x0, known, offset = rounds.region_problem(log_u, guess, region=sub, corner=(6, 8))
    lb = log_u[box]
    want_known = np.isfinite(lb) & grid_ops.dilate_cross(sub) & ~sub
    np.testing.assert_array_equal(known, want_known)
    assert offset == lb[want_known].max()
    np.testing.assert_allclose(bvals[known], np.exp(lb[known] - offset), rtol=1e-15)
    start = np.where(np.isfinite(lb), lb, guess[box])
    np.testing.assert_allclose(x0[sub], np.exp(np.minimum(start[sub] - offset, 0.0)),
                               rtol=1e-15)
    assert not bvals[~known].any() and not x0[~sub].any()
    # acceptance: u above the cut with its own and its region neighbours' residual small
    u = np.where(sub, 10.0 ** rng.uniform(-10.0, 0.0, sub.shape), 0.0)
    rel = np.where(sub, 10.0 ** rng.uniform(-9.0, -6.0, sub.shape), 0.0)
    remaining = region.copy()
    got_log, got_guess = log_u.copy(), guess.copy()
    n = rounds.accept_region(got_log, got_guess, remaining, region=sub, corner=(6, 8), u=u,
                             rel=rel, offset=offset, accept=1e-7, depth_cut=1e-8)
    ok = sub & (rel <= 1e-7) & (u >= 1e-8)
    good = ok & grid_ops.erode_cross(ok | ~sub)
    assert n == good.sum() > 0
    np.testing.assert_allclose(got_log[box][good], offset + np.log(u[good]), rtol=1e-15)
    assert np.all(got_log[box][sub & ~good] == -np.inf)
    np.testing.assert_array_equal(remaining[box], sub & ~good)
    np.testing.assert_allclose(got_guess[box][sub], offset + np.log(u[sub]), rtol=1e-15)
    outside = np.ones_like(unknown)
    outside[box] = ~sub
    np.testing.assert_array_equal(got_log[outside], log_u[outside])


def test_break_edge_resets_the_cells_that_residual_above_finds():
    """The cells next to a region whose residual exceeds the tolerance, and only those."""
    rng = np.random.default_rng(4)
    unknown = _unknown(30, 40, seed=6)
    cols = np.arange(40)[None, :]
    log_u = np.where(unknown, -0.1 * cols + rng.normal(0.0, 0.02, unknown.shape), -np.inf)
    deep = np.zeros_like(unknown)
    deep[8:20, 10:30] = True
    deep &= unknown
    edge = grid_ops.dilate_cross(deep) & ~deep & unknown
    want = log_field.residual_above(log_u, np.exp(log_u), cells=edge, tol=0.02)
    assert 0 < want.sum() < edge.sum()
    got, remaining = log_u.copy(), np.zeros_like(unknown)
    n = rounds.break_edge(got, remaining, deep=deep, unknown=unknown, tol=0.02)
    assert n == want.sum()
    np.testing.assert_array_equal(remaining, want)
    assert np.all(got[want] == -np.inf)
    np.testing.assert_array_equal(got[~want], log_u[~want])
