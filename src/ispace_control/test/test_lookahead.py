"""The look-ahead rules of eq. (11a): the paper's one-cell probe with floor(|A|), fixed steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_control.qcfpt import (
    GuidanceField,
    TrackerConfig,
    floored_lookahead_distance,
    lookahead_distance,
    lookahead_steps,
    probe_curve_coefficient,
    track,
)

RES = 0.0125
POSE = (0.5, 0.5, 0.0)  # facing +x, 40 cells in: a 62-cell walk stays on the field


def uniform_field(angle: float, h: int = 80, w: int = 160) -> GuidanceField:
    """Every cell points along ``angle`` [rad] in map axes."""
    return GuidanceField(np.full((h, w), math.cos(angle), np.float32),
                         np.full((h, w), math.sin(angle), np.float32), RES)


def a_of(angle: float, cells: int) -> float:
    """A [1/m] of a reference ``cells`` cells along ``angle`` from a robot facing +x."""
    return math.sin(angle) / (cells * RES * math.cos(angle) ** 2)


def test_floor_of_abs_a_holds_d0_between_whole_values() -> None:
    d = {a: floored_lookahead_distance(a, dmax=0.8, beta=1.0)
         for a in (0.0, 0.99, 1.0, 1.99, 2.0, 7.5)}
    assert d[0.0] == d[0.99] == pytest.approx(0.8)  # floor(|A|) = 0: no shrink below 1 / m
    assert d[1.0] == d[1.99] == pytest.approx(0.4)
    assert d[2.0] == pytest.approx(0.8 / 3) and d[7.5] == pytest.approx(0.1)
    # the unfloored d0 of the 'previous' rule shrinks at once
    assert lookahead_distance(0.99, dmax=0.8, beta=1.0) < d[0.99]
    assert floored_lookahead_distance(math.inf, dmax=0.8, beta=1.0) == 0.0
    assert floored_lookahead_distance(math.nan, dmax=0.8, beta=1.0) == 0.0
    assert floored_lookahead_distance(math.inf, dmax=0.8, beta=0.0) == 0.8
    assert lookahead_steps(0.0, RES) == 1  # d0 = 0 is the paper's minimum delta_L = 1


@pytest.mark.parametrize('angle', [0.0, 0.01, -0.03, 0.2, 1.2])
def test_probe_takes_a_one_cell_ahead_then_tracks_delta_l_cells_ahead(angle: float) -> None:
    f = uniform_field(angle)
    row, col = f.to_cell(POSE[0], POSE[1])
    a1 = probe_curve_coefficient(POSE, f, row, col)
    assert a1 == pytest.approx(a_of(angle, 1), rel=1e-4, abs=1e-6)
    cfg = TrackerConfig(dmax=0.775, beta=1.0, alpha=0.36, lookahead_rule='probe')
    out = track(POSE, f, cfg=cfg, prev_abs_a=123.0)  # the previous |A| plays no part
    steps = max(1, math.floor(0.775 / (1 + math.floor(abs(a_of(angle, 1)))) / RES + 1e-9))
    assert out.delta_l == steps
    assert out.a == pytest.approx(a_of(angle, steps), rel=1e-3, abs=1e-6)
    assert math.copysign(1.0, out.omega) == math.copysign(1.0, angle) or angle == 0.0


def test_probe_step_sizes_match_the_paper_rule() -> None:
    cfg = TrackerConfig(dmax=0.775, beta=1.0, lookahead_rule='probe')
    # 0.5 degrees: |A| = 0.7 < 1, so d0 = d_max (62 cells); 2 degrees: floor 2, 20 cells
    assert track(POSE, uniform_field(math.radians(0.5)), cfg=cfg).delta_l == 62
    assert track(POSE, uniform_field(math.radians(2.0)), cfg=cfg).delta_l == 20
    # a reference beside the robot (|A| = inf) gives the shortest look-ahead, one cell
    assert track(POSE, uniform_field(math.pi / 2), cfg=cfg).delta_l == 1


def test_probe_on_a_zero_field_holds_still() -> None:
    z = np.zeros((60, 80), np.float32)
    out = track(POSE, GuidanceField(z, z, RES), cfg=TrackerConfig(lookahead_rule='probe'))
    assert out.status == 'no_field' and out.v == 0.0 and out.omega == 0.0


@pytest.mark.parametrize('rule', ['previous', 'probe'])
@pytest.mark.parametrize('fixed', [1, 3, 6])
def test_fixed_steps_hold_delta_l_whatever_a_is(rule: str, fixed: int) -> None:
    cfg = TrackerConfig(lookahead_rule=rule, fixed_lookahead_steps=fixed, min_lookahead=0.1)
    for angle in (0.0, 0.3, -1.0):
        for prev in (None, 0.0, 50.0):
            out = track(POSE, uniform_field(angle), cfg=cfg, prev_abs_a=prev)
            assert out.delta_l == fixed and out.d0 == pytest.approx(fixed * RES)
            assert out.a == pytest.approx(a_of(angle, fixed), rel=1e-3, abs=1e-6)


def test_bad_rule_or_steps_are_refused() -> None:
    with pytest.raises(ValueError, match='lookahead_rule'):
        TrackerConfig(lookahead_rule='floor')
    with pytest.raises(ValueError, match='fixed_lookahead_steps'):
        TrackerConfig(fixed_lookahead_steps=-1)
