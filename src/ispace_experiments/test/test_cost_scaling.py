"""The cost-scaling experiment's fit and its timing of the three solvers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_experiments.cost_scaling import SOLVERS, growth_exponent, solve_times
from ispace_experiments.sor import default_map


def test_the_growth_exponent_of_a_power_law_is_its_power():
    cells = [100, 1000, 10000, 100000]
    assert growth_exponent(cells, [2e-6 * n ** 1.5 for n in cells]) == pytest.approx(1.5)
    assert growth_exponent(cells, [3.0 * n * math.log(n) for n in cells]) > 1.0
    assert math.isnan(growth_exponent([100], [1.0]))


def test_every_solver_is_timed_on_the_same_map():
    occ, goal = default_map(80, 60)
    assert not occ[goal] and occ.any()
    times = solve_times(occ, goal, reps=1)
    assert set(times) == set(SOLVERS)
    assert all(np.isfinite(t) and t > 0 for t in times.values())
