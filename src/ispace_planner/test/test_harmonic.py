"""Invariants, no-stall and benchmark-map tests of ispace_planner.harmonic and fast_marching.

The solver's results are checked with numpy oracles: the compiled kernels' arithmetic
written again independently (exponentials of log-u differences, shifted arrays).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ispace_planner.configuration_space import free_disc
from ispace_planner.fast_marching import plan
from ispace_planner.gridmaps import load_map, load_scenarios, maze, random_obstacles
from ispace_planner.harmonic import SolverConfig, follow, solve
from ispace_planner.kernels import grid_ops, log_field
from ispace_planner.warm import RECENT_FIELDS
from scipy import ndimage

MOVINGAI = Path(__file__).resolve().parents[3] / '..' / 'shared' / 'benchmarks' / 'movingai'
CROSS = ndimage.generate_binary_structure(2, 1)  # 4-connectivity
NEIGHBOURS = ((0, 1), (0, -1), (1, 0), (-1, 0))  # (d_row, d_col)


def _shift(a: np.ndarray, dr: int, dc: int, fill: float) -> np.ndarray:
    """out[r, c] = a[r + dr, c + dc], ``fill`` outside."""
    out = np.full_like(a, fill)
    h, w = a.shape
    out[max(0, -dr):h - max(0, dr), max(0, -dc):w - max(0, dc)] = a[
        max(0, dr):h - max(0, -dr), max(0, dc):w - max(0, -dc)
    ]
    return out


def neighbour_sum_ratio(log_u: np.ndarray) -> np.ndarray:
    """Oracle: sum over 4-neighbours of u_n / u (as exp differences, no underflow)."""
    with np.errstate(invalid='ignore', over='ignore'):
        total = np.zeros_like(log_u)
        for dr, dc in NEIGHBOURS:
            total += np.exp(_shift(log_u, dr, dc, -np.inf) - log_u)
    return total


def laplace_residual(log_u: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Oracle: relative discrete-Laplacian residual |sum_n u_n - 4 u| / (4 u) on ``cells``."""
    return np.abs(neighbour_sum_ratio(log_u)[cells] - 4.0) / 4.0


def count_stalls(key: np.ndarray, reachable: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """Oracle: reachable non-goal cells with no strictly higher 4-neighbour."""
    best = np.full_like(key, -np.inf)
    for dr, dc in NEIGHBOURS:
        np.maximum(best, _shift(key, dr, dc, -np.inf), out=best)
    stalled = reachable & ~(best > key)
    stalled[goal] = False
    return stalled


def reaches(hf, start) -> bool:
    path = follow(hf, start)
    return tuple(np.rint(path[-1]).astype(int)) == hf.goal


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


def test_warm_re_solve_after_a_small_change_meets_the_tolerance():
    occ = random_obstacles(60, 80, count=10, seed=6)
    goal = (30, 40)
    occ[goal] = False
    hf = solve(occ, goal)
    free = ~ndimage.binary_dilation(occ, np.ones((3, 3), bool)) & hf.reachable
    cell = tuple(np.argwhere(free)[len(np.argwhere(free)) // 3])
    occ2 = occ.copy()
    occ2[cell] = True  # one new obstacle cell with free surroundings
    hf2 = solve(occ2, goal, warm=hf)
    full = solve(occ2, goal)
    assert hf2.stalls == 0 and hf2.fallback_cells == 0
    np.testing.assert_array_equal(hf2.reachable, full.reachable)
    cells = hf2.reachable.copy()
    cells[goal] = False
    tol = SolverConfig().laplace_tolerance
    assert laplace_residual(hf2.log_u, cells).max() <= tol and hf2.residual <= tol
    ok = hf2.reachable
    assert np.abs(hf2.log_u[ok] - full.log_u[ok]).max() < 1e-3
    assert reaches(hf2, tuple(np.argwhere(ok)[0]))


def test_warm_re_solve_of_an_unchanged_map_returns_the_same_field():
    occ = random_obstacles(40, 50, count=6, seed=9)
    occ[20, 25] = False
    hf = solve(occ, (20, 25))
    again = solve(occ.copy(), (20, 25), warm=hf)
    assert again.warm_started and again.iterations == 0
    np.testing.assert_array_equal(again.log_u, hf.log_u)
    np.testing.assert_array_equal(again.vx, hf.vx)


def test_a_flicker_back_to_an_earlier_map_returns_that_maps_field():
    occ = random_obstacles(40, 50, count=6, seed=9)
    goal = (20, 25)
    occ[goal] = False
    first = solve(occ, goal)
    maps = [occ]
    for k in range(RECENT_FIELDS + 1):  # free cells far from the goal become edges, one a map
        nxt = maps[-1].copy()
        nxt[tuple(np.argwhere(first.reachable & (np.arange(50) < 10))[k * 7 + 3])] = True
        maps.append(nxt)
    fields = [first]
    for m in maps[1:]:
        fields.append(solve(m, goal, warm=fields[-1]))
        assert fields[-1].kind != 'unchanged'
    back = solve(maps[-3].copy(), goal, warm=fields[-1])  # two maps back: remembered
    assert back.kind == 'unchanged' and back.iterations == 0
    for name in ('log_u', 'key', 'vx', 'vy', 'reachable'):
        np.testing.assert_array_equal(getattr(back, name), getattr(fields[-3], name))
    after = solve(maps[-1], goal, warm=back)  # and the newest again, through the flicker
    assert after.kind == 'unchanged'
    np.testing.assert_array_equal(after.log_u, fields[-1].log_u)
    # bounded: the first map is more than RECENT_FIELDS fields back, so it is solved again
    assert len(fields[-1]._cache['recent']) == RECENT_FIELDS
    assert solve(maps[0], goal, warm=fields[-1]).kind != 'unchanged'
    # another config does not take a remembered field
    other = SolverConfig(laplace_tolerance=1e-7)
    assert solve(maps[-3], goal, warm=fields[-1], config=other).kind != 'unchanged'


def _small_changes(occ: np.ndarray, hf, rng: np.random.Generator) -> list[np.ndarray]:
    """Maps with 1-2 cells flipped.

    A new obstacle in open space far from the goal (where the robot is, early in a run), a
    2-cell blob anywhere in open space (JPEG flicker), a wall cell freed next to reachable
    space.
    """
    goal = hf.goal
    open_mask = ~ndimage.binary_dilation(occ, np.ones((3, 3), bool)) & hf.reachable
    open_cells = np.argwhere(open_mask)
    open_cells = open_cells[np.hypot(*(open_cells - goal).T) > 3]
    deep = hf.log_u[tuple(open_cells.T)]
    far = open_cells[deep <= np.quantile(deep, 0.1)]
    wall_next = np.argwhere(occ & ndimage.binary_dilation(hf.reachable, CROSS))
    wall_next = wall_next[(wall_next.min(1) > 1) & (wall_next[:, 0] < occ.shape[0] - 2)
                          & (wall_next[:, 1] < occ.shape[1] - 2)]
    a = occ.copy()
    a[tuple(far[rng.integers(len(far))])] = True
    r, c = open_cells[rng.integers(len(open_cells))]
    b = occ.copy()
    b[r, c:c + 2] = True
    c3 = occ.copy()
    c3[tuple(wall_next[rng.integers(len(wall_next))])] = False
    return [a, b, c3]


@pytest.mark.parametrize('seed', [11, 12, 13])
def test_warm_re_solves_after_small_changes_match_a_cold_solve(seed):
    """Every warm re-solve (the correction, or the full solve it falls back to) holds.

    The Laplace tolerance on every cell, the cold solve's reachability and (to the
    conditioning of a 1e-6 residual) its field and directions, no stall; a change far from
    the goal takes the correction path.
    """
    occ = random_obstacles(90, 120, count=14, seed=seed)
    goal = (45, 60)
    occ[goal] = False
    cfg = SolverConfig()
    hf = solve(occ, goal)
    assert hf.fallback_cells == 0
    rng = np.random.default_rng(seed)
    for k, occ2 in enumerate(_small_changes(occ, hf, rng)):
        warm = solve(occ2, goal, warm=hf)
        cold = solve(occ2, goal)
        if k == 0:
            assert warm.warm_started and 0 < warm.iterations <= cfg.correction_iterations, (
                'the correction path was not taken')
        np.testing.assert_array_equal(warm.reachable, cold.reachable)
        assert warm.stalls == 0 and warm.fallback_cells == 0
        cells = warm.reachable.copy()
        cells[goal] = False
        assert laplace_residual(warm.log_u, cells).max() <= cfg.laplace_tolerance
        assert warm.residual <= cfg.laplace_tolerance
        ok = warm.reachable
        assert np.abs(warm.log_u[ok] - cold.log_u[ok]).max() < 1e-4
        angle = np.hypot(warm.vx - cold.vx, warm.vy - cold.vy)[ok]
        assert np.percentile(angle, 99) < 1e-4
        starts = np.argwhere(ok)[rng.choice(int(ok.sum()), 40, replace=False)]
        assert all(reaches(warm, tuple(s)) for s in starts)


def test_warm_correction_keeps_directions_of_its_own_field():
    """vx, vy of a corrected field are the unit gradient of its own log u.

    They are recomputed where log u moved by more than DIRECTION_EPS and kept within
    ~DIRECTION_EPS elsewhere.
    """
    occ = random_obstacles(90, 120, count=14, seed=21)
    goal = (45, 60)
    occ[goal] = False
    hf = solve(occ, goal)
    occ2 = _small_changes(occ, hf, np.random.default_rng(21))[0]
    warm = solve(occ2, goal, warm=hf)
    assert 0 < warm.iterations <= SolverConfig().correction_iterations
    vx, vy = log_field.directions(warm.key, np.exp(warm.key), reachable=warm.reachable,
                                  goal=goal)
    assert np.abs(vx - warm.vx).max() < 1e-6 and np.abs(vy - warm.vy).max() < 1e-6


def test_warm_re_solve_of_a_maze_change_meets_the_tolerance():
    """A change deep in a maze still ends within the tolerance.

    There the correction cannot resolve the cells relative to their size, or the old field
    has fallback cells.
    """
    occ = maze(12, 4, seed=3)
    goal = (1, 1)
    hf = solve(occ, goal)
    free = np.argwhere(hf.reachable)
    far = free[np.argmax(np.abs(free - goal).sum(1))]
    occ2 = occ.copy()
    occ2[tuple(far)] = True
    warm = solve(occ2, goal, warm=hf)
    cold = solve(occ2, goal)
    np.testing.assert_array_equal(warm.reachable, cold.reachable)
    assert warm.stalls == 0
    cells = warm.reachable & np.isfinite(warm.log_u) & (warm.key == warm.log_u)
    cells[goal] = False
    interior = cells & ndimage.binary_erosion(cells | ~warm.reachable, CROSS)
    assert laplace_residual(warm.log_u, interior).max() <= SolverConfig().laplace_tolerance
    assert reaches(warm, tuple(free[len(free) // 2]))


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


def _cluttered_cspace() -> tuple[np.ndarray, tuple[int, int]]:
    """The cluttered world's edge map at 320 x 240 grown by 0.13 m (a frame of the loop)."""
    data = np.load(Path(__file__).parent / 'data' / 'cluttered_cspace.npz')
    occ = np.unpackbits(data['bits'])[:int(np.prod(data['shape']))].reshape(
        data['shape']).astype(bool)
    return occ, (int(data['goal'][0]), int(data['goal'][1]))


def test_configuration_space_of_a_camera_map_is_all_harmonic():
    # u down to 1e-32; the former residual-only acceptance left 400-1000 cells on the
    # fallback at max_rescales 6
    occ, goal = _cluttered_cspace()
    hf = solve(occ, goal)
    assert hf.fallback_cells == 0 and hf.stalls == 0 and hf.rescales <= 6
    cells = hf.reachable.copy()
    cells[goal] = False
    assert laplace_residual(hf.log_u, cells).max() <= SolverConfig().laplace_tolerance
    far = np.argwhere(hf.reachable)[np.argmin(hf.log_u[hf.reachable])]
    assert reaches(hf, (float(far[0]), float(far[1])))


@pytest.mark.parametrize('depth', [0.2, 0.8])
def test_correction_after_a_footprint_move_is_taken_and_meets_the_tolerance(depth):
    # the UGV's footprint (a freed disc of 9 cells) moves by 2 cells next to the grown
    # edges, deep in the field (its shadow far below U_c) or high up in it
    occ, goal = _cluttered_cspace()
    hf = solve(occ, goal)
    edge = hf.reachable & grid_ops.dilate_cross(occ)
    cells = np.argwhere(edge)[np.argsort(hf.log_u[edge])]
    r, c = cells[int(depth * len(cells))]
    before = free_disc(occ, (float(r), float(c)), radius=9.0)
    after = free_disc(occ, (float(r), float(c) + 2.0), radius=9.0)
    assert 0 < np.count_nonzero(before != after) <= 0.02 * occ.size
    warm = solve(after, goal, warm=solve(before, goal))
    assert warm.kind == 'corrected' and warm.fallback_cells == 0 and warm.stalls == 0
    inner = warm.reachable.copy()
    inner[goal] = False
    assert laplace_residual(warm.log_u, inner).max() <= SolverConfig().laplace_tolerance
    cold = solve(after, goal)
    np.testing.assert_allclose(warm.log_u[cold.reachable], cold.log_u[cold.reachable],
                               atol=1e-4)
