"""The compiled multigrid pieces of ispace_planner.kernels: layout, operator, preconditioner."""

from __future__ import annotations

import numpy as np
import pytest
from ispace_planner.gridmaps import random_obstacles
from ispace_planner.harmonic import CROSS
from scipy import ndimage

from ispace_planner import kernels


def _unknown(h: int, w: int, seed: int) -> np.ndarray:
    occ = random_obstacles(h, w, 6, seed=seed)
    unknown = ~occ
    unknown[0, :] = unknown[-1, :] = False
    unknown[:, 0] = unknown[:, -1] = False
    return unknown


def _work(off: np.ndarray, levels: int) -> tuple[np.ndarray, np.ndarray]:
    n64, n32 = kernels.pcg_work_size(off, levels)
    return np.empty(n64), np.empty(n32, np.float32)


@pytest.mark.parametrize('shape', [(7, 9), (8, 10), (33, 46), (40, 51)])
def test_red_black_layout_round_trip(shape):
    """Every natural cell lands at its own place in the planes and comes back."""
    h, w = shape
    a = np.arange(h * w, dtype=float)
    _m, off, _hh, _ww, hw, _levels = kernels.build_levels(np.ones(shape, np.uint8))
    planes = np.full(off[1], -1.0)
    kernels._to_planes(a, 0, h, w, hw[0], planes)
    assert np.count_nonzero(planes >= 0) == h * w
    back = np.empty(h * w)
    kernels._from_planes(planes, 0, h, w, hw[0], back)
    np.testing.assert_array_equal(back, a)


@pytest.mark.parametrize('shape', [(40, 51), (61, 80)])
def test_coarse_masks_keep_walls(shape):
    """A coarse cell is unknown only when its four children are."""
    unknown = _unknown(*shape, seed=3)
    m, off, hh, ww, hw, levels = kernels.build_levels(unknown.view(np.uint8))
    assert levels >= 3
    fine = unknown
    for k in range(1, levels):
        nat = np.empty(hh[k] * ww[k])
        kernels._from_planes(m, off[k], hh[k], ww[k], hw[k], nat)
        coarse = nat.reshape(hh[k], ww[k]) > 0
        for ci, cj in np.argwhere(coarse):
            assert fine[2 * ci:2 * ci + 2, 2 * cj:2 * cj + 2].all()
        fine = coarse


def test_matvec_is_the_five_point_laplacian():
    unknown = _unknown(33, 46, seed=5)
    m, off, _hh, _ww, hw, _levels = kernels.build_levels(unknown.view(np.uint8))
    rng = np.random.default_rng(0)
    x = np.where(unknown, rng.random(unknown.shape), 0.0)
    want = np.zeros_like(x)
    want[1:-1, 1:-1] = 4 * x[1:-1, 1:-1] - x[:-2, 1:-1] - x[2:, 1:-1] - x[1:-1, :-2] - x[1:-1, 2:]
    want[~unknown] = 0.0
    xp = np.zeros(off[1])
    kernels._to_planes(x.ravel(), 0, *unknown.shape, hw[0], xp)
    q = np.empty(off[1])
    kernels._matvec(m, xp, q, *unknown.shape, hw[0])
    got = np.empty(x.size)
    kernels._from_planes(q, 0, *unknown.shape, hw[0], got)
    np.testing.assert_allclose(got.reshape(x.shape), want, atol=1e-12)


def test_v_cycle_is_symmetric_positive_definite():
    """CG needs an SPD preconditioner: <V r1, r2> = <r1, V r2> (to float32 rounding) and
    <V r, r> > 0.
    """
    unknown = _unknown(61, 80, seed=7)
    m, off, hh, ww, hw, levels = kernels.build_levels(unknown.view(np.uint8))
    n = off[1]
    rng = np.random.default_rng(1)
    scratch = [np.zeros(off[levels], np.float32) for _ in range(3)]

    def apply(r: np.ndarray) -> np.ndarray:
        z = np.empty(n)
        kernels.vcycle(m, off, hh, ww, hw, levels, r, z, *scratch, 2, 8)
        return z

    for _ in range(3):
        r1 = rng.standard_normal(n) * m[:n]
        r2 = rng.standard_normal(n) * m[:n]
        a, b = apply(r1) @ r2, r1 @ apply(r2)
        assert abs(a - b) <= 1e-5 * np.sqrt((apply(r1) @ r1) * (apply(r2) @ r2))
        assert apply(r1) @ r1 > 0


def test_pcg_reproduces_a_linear_field():
    """U = a + b col + c row is discrete-harmonic: with it on every Dirichlet cell (walls
    included), CG must return it on the unknown cells.
    """
    unknown = _unknown(33, 46, seed=6)
    rows, cols = np.indices(unknown.shape)
    exact = 0.3 + 0.01 * cols - 0.004 * rows
    fixed = np.where(unknown, 0.0, exact)
    m, off, hh, ww, hw, levels = kernels.build_levels(unknown.view(np.uint8))
    b = kernels.rhs(unknown.view(np.uint8), fixed)
    x = np.zeros(unknown.size)
    it, res = kernels.pcg(m, off, hh, ww, hw, levels, b, x, 1e-14, 200, 2, 8,
                          *_work(off, levels))
    np.testing.assert_allclose(x.reshape(unknown.shape)[unknown], exact[unknown], atol=1e-12)
    assert res < 1e-12 and it < 40


def test_pcg_matches_a_direct_sparse_solve():
    from scipy.sparse import diags, identity
    from scipy.sparse.linalg import spsolve

    unknown = _unknown(40, 51, seed=9)
    fixed = np.zeros(unknown.shape)
    fixed[~unknown] = np.random.default_rng(2).random(int((~unknown).sum()))
    m, off, hh, ww, hw, levels = kernels.build_levels(unknown.view(np.uint8))
    b = kernels.rhs(unknown.view(np.uint8), fixed)
    x = np.zeros(unknown.size)
    kernels.pcg(m, off, hh, ww, hw, levels, b, x, 1e-13, 500, 2, 8, *_work(off, levels))
    h, w = unknown.shape
    n = h * w
    lap = 4 * identity(n) - diags([1.0, 1.0, 1.0, 1.0], [-1, 1, -w, w], shape=(n, n))
    keep = np.flatnonzero(unknown)
    exact = spsolve(lap.tocsr()[keep][:, keep].tocsc(), b[keep])
    np.testing.assert_allclose(x[keep], exact, rtol=1e-9, atol=1e-12)


def test_dilate_cross_matches_scipy():
    mask = random_obstacles(37, 52, 9, seed=4)
    np.testing.assert_array_equal(kernels.dilate_cross(mask),
                                  ndimage.binary_dilation(mask, CROSS))


def test_relax_log_local_keeps_u_in_step_and_meets_its_tolerance():
    """The work-list relaxation on log u: every reached cell within the tolerance, u kept
    equal to exp(log u), at any depth (a corridor far below float range).
    """
    h, w = 5, 1400
    unknown = np.zeros((h, w), np.uint8)
    unknown[1:4, 2:w - 1] = 1
    log_u = np.full((h, w), -np.inf)
    log_u[1:4, 1] = 0.0  # u = 1 on the left end, walls elsewhere
    u = np.exp(log_u)
    seeds = np.flatnonzero(unknown)
    _upd, _touched, ok = kernels.relax_log_local(log_u, u, unknown, seeds, 1e-9, 10 ** 8)
    assert ok and np.isfinite(log_u[1:4, 2:w - 1]).all()
    assert log_u[2, w - 2] < -1000  # u = 0 in float64: only log u holds it
    cells = unknown.view(bool)
    assert kernels.max_laplace_residual(log_u, np.exp(log_u), cells) <= 1e-9 * 1.01
    finite = np.isfinite(log_u) & (log_u > -700)
    np.testing.assert_allclose(u[finite], np.exp(log_u[finite]), rtol=1e-12)
