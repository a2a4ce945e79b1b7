"""The paper's SOR: the compiled sweeps against a numpy reference, and the stall history."""

from __future__ import annotations

import numpy as np
import pytest
from ispace_planner.gridmaps import maze, random_obstacles
from ispace_planner.harmonic import solve
from ispace_planner.sor import checkpoints, sor_phi, stall_history


def _numpy_sor(occupied: np.ndarray, goal: tuple[int, int], sweeps: int,
               omega: float) -> np.ndarray:
    """Red-black SOR written with whole-colour numpy updates (the reference)."""
    h, w = occupied.shape
    free = ~occupied
    free[0, :] = free[-1, :] = False
    free[:, 0] = free[:, -1] = False
    free[goal] = False
    phi = np.ones((h, w))
    phi[goal] = 0.0
    rows, cols = np.indices((h, w))
    for _ in range(sweeps):
        for k in (0, 1):
            mask = free & ((rows + cols) % 2 == k)
            avg = np.zeros_like(phi)
            avg[1:-1, 1:-1] = 0.25 * (phi[:-2, 1:-1] + phi[2:, 1:-1] + phi[1:-1, :-2]
                                      + phi[1:-1, 2:])
            phi[mask] += omega * (avg[mask] - phi[mask])
    return phi


def test_compiled_sweeps_match_the_numpy_reference():
    occ = random_obstacles(37, 52, count=6, seed=4)
    goal = (18, 40)
    occ[goal] = False
    for omega in (1.0, 1.9):
        ref = _numpy_sor(occ, goal, 60, omega)
        assert np.allclose(sor_phi(occ, goal, iterations=60, omega=omega), ref,
                           rtol=0, atol=1e-14)


def test_stalls_vanish_on_an_open_map_and_the_history_continues_one_relaxation():
    occ = np.zeros((40, 60), bool)
    occ[10:30, 25] = True  # a wall between the goal and the far side
    goal = (20, 50)
    hist = stall_history(occ, goal, omega=1.9, sweeps=checkpoints(1, 2000))
    assert hist.stalls[0] > 0.5 * hist.cells  # after one sweep most of the map is flat
    assert hist.first_clear is not None and hist.first_clear == hist.sweeps[-1]
    assert hist.share() == 0.0
    # the same relaxation run straight to the count that cleared it
    again = stall_history(occ, goal, omega=1.9, sweeps=[hist.first_clear])
    assert again.stalls == (0,)
    before = stall_history(occ, goal, omega=1.9, sweeps=[hist.sweeps[-2]])
    assert before.stalls[0] == hist.stalls[-2] > 0


def test_a_deep_maze_never_clears_where_phi_rounds_to_one():
    occ = maze(6, 3, seed=2)
    goal = (2, 2)
    exact = solve(occ, goal)
    deep = int((exact.reachable & (exact.log_u < np.log(1e-16))).sum())
    assert deep > 0
    hist = stall_history(occ, goal, omega=1.9, sweeps=[100, 3000])
    # the flat interior of the deep region stays flat however long it relaxes
    assert hist.first_clear is None and 0 < hist.stalls[-1] <= deep


def test_bad_counts_raise():
    occ = np.zeros((10, 10), bool)
    with pytest.raises(ValueError):
        stall_history(occ, (5, 5), omega=1.5, sweeps=[10, 10])
    with pytest.raises(ValueError):
        checkpoints(0, 10)
    occ[5, 5] = True
    with pytest.raises(ValueError):
        stall_history(occ, (5, 5), omega=1.5, sweeps=[10])
