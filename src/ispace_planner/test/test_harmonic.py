"""Invariants, no-stall and benchmark-map tests of ispace_planner.harmonic and fast_marching.

The solver's results are checked with numpy oracles: the compiled kernels' arithmetic
written again independently (exponentials of log-u differences, shifted arrays).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ispace_planner.fast_marching import plan
from ispace_planner.gridmaps import load_map, load_scenarios, maze, random_obstacles
from ispace_planner.harmonic import SolverConfig, follow, solve
from ispace_planner.kernels import grid_ops, log_field
from ispace_planner.testing import count_stalls, laplace_residual, load_packed_grid, reaches
from scipy import ndimage

MOVINGAI = Path(__file__).resolve().parents[3] / '..' / 'shared' / 'benchmarks' / 'movingai'

# the cluttered world's edge map at 320 x 240 grown by 0.13 m (a frame of the loop)
CLUTTERED_CSPACE = Path(__file__).parent / 'data' / 'cluttered_cspace.npz'


def test_boundary_values_and_laplace_residual():
    occ = random_obstacles(40, 50, count=6, seed=4)
    goal = (20, 25)
    occ[goal] = False
    hf = solve(occ, goal)
    assert hf.reachable.sum() > 500
    phi = hf.phi
    assert np.all(phi[occ] == 1.0)
    assert np.all(phi[0] == 1.0) and np.all(phi[:, -1] == 1.0)
    assert phi[goal] == 0.0
    cells = hf.reachable.copy()
    cells[goal] = False
    assert hf.fallback_cells == 0
    res = laplace_residual(hf.log_u, cells)
    assert res.max() <= SolverConfig().laplace_tolerance
    assert hf.residual <= SolverConfig().laplace_tolerance


def test_corridor_solution_is_exact_far_below_float_range():
    # 1-px corridor with phi = 1 on its walls: 4 u_i = u_(i-1) + u_(i+1), u_0 = 1, u_L = 0,
    # so u_i = sinh((L - i) mu) / sinh(L mu) with cosh(mu) = 2: log u is linear in i with
    # slope -mu (u reaches 1e-110 here, phi is exactly 1 in float for i >= 28).
    n = 200
    occ = np.ones((3, n + 2), bool)
    occ[1, 1:n + 1] = False
    hf = solve(occ, (1, 1), config=SolverConfig(max_rescales=64))
    assert hf.fallback_cells == 0 and hf.stalls == 0
    mu = np.arccosh(2.0)
    i = np.arange(0, n - 1)
    length = n
    expected = -i * mu + np.log1p(-np.exp(-2 * (length - i) * mu)) - np.log1p(
        -np.exp(-2 * length * mu))
    np.testing.assert_allclose(hf.log_u[1, 1:n], expected, rtol=1e-6, atol=1e-6)
    assert np.all(hf.phi[1, 40:n] == 1.0)
    assert np.all(hf.vx[1, 2:n + 1] == -1.0) and np.all(hf.vy == 0.0)


def test_reachable_matches_flood_fill():
    occ = random_obstacles(60, 80, count=15, seed=2)
    occ[30, 40] = False
    hf = solve(occ, (30, 40))
    free = ~occ
    free[[0, -1], :] = False
    free[:, [0, -1]] = False
    labels, _ = ndimage.label(free)
    np.testing.assert_array_equal(hf.reachable, labels == labels[30, 40])
    assert np.all(hf.vx[~hf.reachable] == 0) and np.all(hf.vy[~hf.reachable] == 0)


def _check_no_stalls(occ, goal, samples=150, seed=0):
    occ = occ.copy()
    occ[goal] = False
    hf = solve(occ, goal)
    assert hf.stalls == 0
    assert not count_stalls(hf.key, hf.reachable, hf.goal).any()
    cells = np.argwhere(hf.reachable)
    rng = np.random.default_rng(seed)
    pick = cells[rng.choice(len(cells), min(samples, len(cells)), replace=False)]
    failed = [tuple(c) for c in pick if not reaches(hf, tuple(c))]
    assert not failed, f'{len(failed)} starts did not reach the goal, e.g. {failed[:3]}'


@pytest.mark.parametrize('seed', [3, 4, 5])
def test_no_stalls_random_maps(seed):
    _check_no_stalls(random_obstacles(120, 160, count=25, seed=seed), (60, 80), seed=seed)


@pytest.mark.parametrize('corridor', [2, 4, 8, 16])
def test_no_stalls_mazes(corridor):
    occ = maze(max(4, 96 // (corridor + 1)), corridor, seed=corridor)
    _check_no_stalls(occ, (1, 1), seed=corridor)


def test_unreachable_goal_field_is_zero():
    occ = np.zeros((40, 60), bool)
    occ[:, 30] = True  # barrier (paper Fig. 25)
    hf = solve(occ, (20, 45))
    assert not hf.reachable[:, :30].any()
    assert np.all(hf.vx[:, :30] == 0) and np.all(hf.vy[:, :30] == 0)
    path = follow(hf, (20, 10))
    assert path.shape == (1, 2) and tuple(path[0]) == (20, 10)
    assert reaches(hf, (5, 50))


def test_sor_stalls_on_long_corridor_and_default_does_not():
    occ = maze(16, 2, seed=7)
    cfg = SolverConfig(sor_iterations=200)
    sor = solve(occ, (1, 1), method='sor', config=cfg)
    assert sor.stalls > 0.1 * sor.reachable.sum()
    far = tuple(np.argwhere(sor.reachable)[-1])
    assert not reaches(sor, far)
    hf = solve(occ, (1, 1))
    assert hf.stalls == 0 and reaches(hf, far)


def test_bad_goal_raises():
    occ = np.zeros((10, 10), bool)
    occ[5, 5] = True
    for goal in ((5, 5), (0, 3), (12, 2)):
        with pytest.raises(ValueError):
            solve(occ, goal)


def test_fast_marching_reaches_goal():
    occ = random_obstacles(80, 100, count=12, seed=8)
    occ[40, 50] = False
    hf = solve(occ, (40, 50))
    start = tuple(np.argwhere(hf.reachable)[0])
    path = plan(occ, (40, 50), start=start, safety_radius=0.0)
    assert tuple(np.rint(path[-1]).astype(int)) == (40, 50)


@pytest.mark.skipif(not MOVINGAI.is_dir(), reason=f'Moving AI maps absent: {MOVINGAI}')
@pytest.mark.parametrize('name', sorted(p.name for p in MOVINGAI.glob('*.map'))
                         if MOVINGAI.is_dir() else [])
def test_movingai_longest_scenarios(name):
    occ = load_map(MOVINGAI / name)
    scen = sorted(load_scenarios(MOVINGAI / (name + '.scen')), key=lambda s: -s[2])[:10]
    # no rescaled re-solves here (keeps the suite fast): the descent ordering is under test
    cfg = SolverConfig(max_rescales=0)
    for start, goal, _ in scen:
        hf = solve(occ, goal, config=cfg)
        assert hf.stalls == 0
        assert reaches(hf, start), f'{name}: {start} -> {goal} did not arrive'


def test_unknown_method_is_refused():
    occ = np.zeros((10, 10), bool)
    with pytest.raises(ValueError, match="method 'amg' is not one of mg, sor"):
        solve(occ, (5, 5), method='amg')
    with pytest.raises(ValueError, match="method 'multigrid' is not one of mg, sor"):
        solve(occ, (5, 5), config=SolverConfig(method='multigrid'))
    assert solve(occ, (5, 5), method='sor', config=SolverConfig()).method == 'sor'


def _solved_random_field(seed: int):
    occ = random_obstacles(70, 90, count=12, seed=seed)
    occ[35, 45] = False
    return solve(occ, (35, 45))


@pytest.mark.parametrize('seed', [1, 2])
def test_stall_mask_matches_the_numpy_oracle(seed):
    hf = _solved_random_field(seed)
    rng = np.random.default_rng(seed)
    # a key with plateaus and stalls: the solved key, rounded to a coarse step
    key = np.where(hf.reachable, np.round(hf.key * rng.uniform(0.5, 2.0)), -np.inf)
    got = grid_ops.stall_mask(key, hf.reachable, goal=hf.goal)
    np.testing.assert_array_equal(got, count_stalls(key, hf.reachable, hf.goal))
    assert got.any()


@pytest.mark.parametrize('seed', [1, 2])
def test_laplace_residual_kernels_match_the_numpy_oracle(seed):
    """max_laplace_residual and residual_above agree with the oracle.

    On a solved field and on one disturbed so that residuals span many decades.
    """
    hf = _solved_random_field(seed)
    cells = hf.reachable.copy()
    cells[hf.goal] = False
    rng = np.random.default_rng(seed)
    for log_u in (hf.log_u, hf.log_u + np.where(cells, rng.normal(0, 1e-3, cells.shape), 0)):
        want = laplace_residual(log_u, cells)
        got = log_field.max_laplace_residual(log_u, np.exp(log_u), cells=cells)
        assert got == pytest.approx(want.max(), rel=1e-9, abs=1e-14)
        tol = float(np.median(want))
        above = log_field.residual_above(log_u, np.exp(log_u), cells=cells, tol=tol)
        clear = np.abs(want - tol) > 1e-9 * tol + 1e-14  # away from rounding at the threshold
        np.testing.assert_array_equal(above[cells][clear], (want > tol)[clear])


def _rooms(count: int, *, room: int = 14, wall: int = 3, height: int = 30) -> np.ndarray:
    """Rooms in a row, each wall pierced by one 1-cell gap, alternately high and low."""
    occ = np.zeros((height, count * (room + wall) + 2), bool)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    for k in range(count):
        c = 1 + room + k * (room + wall)
        occ[:, c:c + wall] = True
        occ[3 + (k % 2) * (height - 8), c:c + wall] = False
    return occ


def test_deep_rooms_are_all_harmonic_at_the_default_rescales():
    # eight gapped walls: u falls to ~1e-44; every round accepts only cells well above
    # its error floor, so each gains ~8 decades and none is undone by the next
    occ = _rooms(8)
    hf = solve(occ, (15, 5))
    assert hf.fallback_cells == 0 and hf.stalls == 0
    assert hf.log_u[hf.reachable].min() < np.log(1e-40)
    cells = hf.reachable.copy()
    cells[hf.goal] = False
    assert laplace_residual(hf.log_u, cells).max() <= SolverConfig().laplace_tolerance
    assert reaches(hf, (15, occ.shape[1] - 12))


def test_configuration_space_of_a_camera_map_is_all_harmonic():
    # u down to 1e-32; the former residual-only acceptance left 400-1000 cells on the
    # fallback at max_rescales 6
    occ, goal = load_packed_grid(CLUTTERED_CSPACE)
    hf = solve(occ, goal)
    assert hf.fallback_cells == 0 and hf.stalls == 0 and hf.rescales <= 6
    cells = hf.reachable.copy()
    cells[goal] = False
    assert laplace_residual(hf.log_u, cells).max() <= SolverConfig().laplace_tolerance
    far = np.argwhere(hf.reachable)[np.argmin(hf.log_u[hf.reachable])]
    assert reaches(hf, (float(far[0]), float(far[1])))
