"""The measures of the lookahead, reversal, lighting and cost experiments, on known inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_experiments.cost import interleaved_cpu_times, operation_counts
from ispace_experiments.lighting import score
from ispace_experiments.lookahead import rank_correlation
from ispace_experiments.reversal import reversal_figures
from ispace_sim.world import load_world


def test_rank_correlation_follows_the_order_not_the_values():
    assert rank_correlation([1, 2, 3, 4], [0.1, 5.0, 5.1, 90.0]) == pytest.approx(1.0)
    assert rank_correlation([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert rank_correlation([1, 2, 3, 4, 5, 6], [1, 3, 2, 4, 5, 6]) > 0.9
    assert math.isnan(rank_correlation([1], [2]))
    assert math.isnan(rank_correlation([1, 2, 3], [5, 5, 5]))


def test_reversal_figures_count_backwards_motion_and_the_turn():
    t = np.arange(0, 4.0, 0.02)
    theta = np.where(t < 2.0, math.pi, math.pi - (t - 2.0) * math.pi / 2)  # turns after 2 s
    # backs up 0.1 m/s along +x while facing -x, then stands still turning
    x = np.where(t < 2.0, 0.1 * t, 0.2)
    tr = {'t': t, 'x': x, 'y': np.zeros_like(t), 'theta': theta}
    fig = reversal_figures(tr, field_heading=0.0)
    assert fig['reversed_m'] == pytest.approx(0.2, abs=0.003)
    assert fig['turned_s'] == pytest.approx(3.0, abs=0.05)  # within 90 deg of +x at 3 s
    forward = {**tr, 'theta': np.zeros_like(t)}
    assert reversal_figures(forward, field_heading=0.0)['reversed_m'] == 0.0


def test_lighting_score_at_nominal_recalls_the_boundaries_and_plans_to_the_goal():
    nominal = score(load_world('default'), 1.0, 1.0, 'gray', frames=1)
    assert nominal['recall'] > 0.95 and nominal['false_share'] < 0.05
    assert nominal['plan_reaches_goal'] and nominal['plan_clearance_cm'] > 0
    dark = score(load_world('default'), 0.5, 0.6, 'gray', frames=1)
    assert dark['recall'] < nominal['recall']  # grey contrast lost: the orange box's edges


def test_operation_counts_and_interleaved_times():
    rows = operation_counts()
    assert rows[0]['C_TM'] == 26_400_000 and rows[0]['C_ED'] == 3_573_521
    assert all(r['k'] > 1 for r in rows)
    times = interleaved_cpu_times({'a': lambda: sum(range(20000)), 'b': lambda: None}, 3)
    assert len(times['a']) == len(times['b']) == 3
    assert np.median(times['a']) > np.median(times['b'])
