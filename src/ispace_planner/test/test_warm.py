"""Warm re-solves of the harmonic field: corrections, unchanged maps, remembered fields."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ispace_planner.configuration_space import free_disc
from ispace_planner.gridmaps import maze, random_obstacles
from ispace_planner.harmonic import SolverConfig, solve
from ispace_planner.kernels import grid_ops, log_field
from ispace_planner.testing import CROSS, laplace_residual, load_packed_grid, reaches
from ispace_planner.warm import RECENT_FIELDS
from scipy import ndimage

# the cluttered world's edge map at 320 x 240 grown by 0.13 m (a frame of the loop)
CLUTTERED_CSPACE = Path(__file__).parent / 'data' / 'cluttered_cspace.npz'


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


@pytest.mark.parametrize('depth', [0.2, 0.8])
def test_correction_after_a_footprint_move_is_taken_and_meets_the_tolerance(depth):
    # the UGV's footprint (a freed disc of 9 cells) moves by 2 cells next to the grown
    # edges, deep in the field (its shadow far below U_c) or high up in it
    occ, goal = load_packed_grid(CLUTTERED_CSPACE)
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
