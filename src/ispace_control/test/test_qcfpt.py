"""Unit tests of the tracker maths (eqs. 10, 11a, 11b) on tiny fields."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from ispace_common.kinematics import wheel_speeds
from ispace_control.qcfpt import (
    GuidanceField,
    TrackerConfig,
    clip_to_limits,
    curve_coefficient,
    lookahead_distance,
    lookahead_steps,
    outgoing_command,
    quadratic_curve_command,
    reference_point,
    robot_frame_error,
    track,
)

RES = 0.0125


def uniform_field(angle: float, h: int = 60, w: int = 80) -> GuidanceField:
    """Every cell points along ``angle`` [rad] in map axes."""
    return GuidanceField(
        np.full((h, w), math.cos(angle), np.float32),
        np.full((h, w), math.sin(angle), np.float32),
        RES,
    )


def test_straight_ahead_gives_alpha_and_no_turn() -> None:
    v, omega = quadratic_curve_command(0.3, 0.0, alpha=0.3)
    assert v == pytest.approx(0.3)
    assert omega == 0.0
    out = track((0.5, 0.375, 0.0), uniform_field(0.0), cfg=TrackerConfig(alpha=0.3),
                prev_abs_a=0.0)
    assert out.status == 'track'
    assert out.v == pytest.approx(0.3)
    assert out.omega == pytest.approx(0.0, abs=1e-6)


def test_reference_to_the_left_turns_left() -> None:
    v, omega = quadratic_curve_command(0.2, 0.05, alpha=0.3)
    assert v > 0.0 and omega > 0.0
    # the field points up (+y) and the robot faces +x: turn left
    out = track((0.5, 0.375, 0.0), uniform_field(math.pi / 2), cfg=TrackerConfig(), prev_abs_a=0.0)
    assert out.omega > 0.0
    assert out.v >= 0.0


def test_reference_to_the_right_turns_right() -> None:
    _, omega = quadratic_curve_command(0.2, -0.05, alpha=0.3)
    assert omega < 0.0


@pytest.mark.parametrize('ex', [1e-3, 1e-5, 1e-7, 0.0, -1e-7, -1e-5])
def test_ex_to_zero_is_a_bounded_turn_in_place(ex: float) -> None:
    alpha = 0.3
    v, omega = quadratic_curve_command(ex, 0.1, alpha=alpha)
    assert abs(omega) <= 2 * alpha + 1e-12
    assert omega > 0.0  # still turning towards the reference: not a dead stop
    assert abs(v) <= alpha * 0.02
    assert abs(omega) > 1.9 * alpha


def test_reference_at_the_robot_is_zero() -> None:
    assert quadratic_curve_command(0.0, 0.0, alpha=0.3) == (0.0, 0.0)


def test_reference_behind_reverses_and_turns_towards_it() -> None:
    v, omega = quadratic_curve_command(-0.2, 0.05, alpha=0.3)
    assert v < 0.0
    assert omega > 0.0  # the paper's reversal manoeuvre: the nose swings to the reference
    # the robot faces -x while the field points +x
    out = track((0.5, 0.375, math.pi), uniform_field(0.0), cfg=TrackerConfig(), prev_abs_a=0.0)
    assert out.v < 0.0


def test_curve_coefficient_sign_and_size() -> None:
    assert curve_coefficient(0.2, 0.04) == pytest.approx(1.0)
    assert curve_coefficient(-0.2, 0.04) == pytest.approx(-1.0)
    assert curve_coefficient(0.0, 0.1) == math.inf


def test_lookahead_shrinks_as_abs_a_grows() -> None:
    d = [lookahead_distance(a, dmax=0.3, beta=0.5) for a in (0.0, 0.5, 2.0, 10.0, 100.0)]
    assert d[0] == pytest.approx(0.3)
    assert all(a > b for a, b in itertools.pairwise(d))
    assert lookahead_steps(0.3, RES) == 24
    assert lookahead_steps(0.001, RES) == 1  # never below the paper's minimum of 1


@pytest.mark.parametrize('angle', [0.0, 0.7, math.pi / 2, 2.5, -2.0])
@pytest.mark.parametrize('steps', [1, 2, 7, 20])
def test_eq10_on_uniform_field_moves_delta_l_cells(angle: float, steps: int) -> None:
    f = uniform_field(angle)
    r, c, taken = reference_point(f, 30.0, 40.0, steps=steps)
    assert taken == steps
    assert math.hypot(r - 30.0, c - 40.0) == pytest.approx(steps, rel=1e-5)
    assert math.atan2(r - 30.0, c - 40.0) == pytest.approx(angle, abs=1e-5)


def test_eq10_stops_where_the_field_vanishes() -> None:
    f = uniform_field(0.0)
    vx = f.vx.copy()
    vx[:, 45:] = 0.0
    g = GuidanceField(vx, f.vy, RES)
    _, c, taken = reference_point(g, 30.0, 40.0, steps=20)
    assert taken < 20
    assert c <= 45.0 + 1e-9  # it walks into the first empty cell, no further


def test_field_cells_follow_the_grid_origin() -> None:
    f = GuidanceField(np.zeros((20, 30), np.float32), np.zeros((20, 30), np.float32), RES,
                      origin=(1.0, -0.5))
    assert f.to_cell(1.0 + 3.5 * RES, -0.5 + 7.5 * RES) == pytest.approx((7.0, 3.0))
    assert f.to_map(7.0, 3.0) == pytest.approx((1.0 + 3.5 * RES, -0.5 + 7.5 * RES))


def test_clipping_keeps_curvature() -> None:
    cfg = TrackerConfig(max_linear_speed=0.2, max_angular_speed=0.5, max_wheel_speed=5.0)
    for v, omega in [(0.4, 0.3), (0.1, 1.5), (-0.3, 0.6), (0.3, -2.0), (0.0, 3.0)]:
        vc, wc = clip_to_limits(v, omega, cfg=cfg)
        assert abs(vc) <= 0.2 + 1e-12 and abs(wc) <= 0.5 + 1e-12
        wr, wl = wheel_speeds(vc, wc, wheel_radius=cfg.wheel_radius,
                              track_width=cfg.track_width)
        assert max(abs(wr), abs(wl)) <= 5.0 + 1e-9
        assert vc * omega == pytest.approx(wc * v, abs=1e-12)  # omega / v unchanged
        assert np.sign(vc) == np.sign(v) and np.sign(wc) == np.sign(omega)
    assert clip_to_limits(0.1, 0.2, cfg=cfg) == (0.1, 0.2)  # within limits: untouched


def test_goal_tolerance_stops() -> None:
    f = uniform_field(0.0)
    cfg = TrackerConfig(goal_tolerance=0.05)
    out = track((0.5, 0.375, 0.0), f, cfg=cfg, goal=(0.53, 0.39), prev_abs_a=0.0)
    assert out.status == 'goal' and out.v == 0.0 and out.omega == 0.0
    out = track((0.5, 0.375, 0.0), f, cfg=cfg, goal=(0.6, 0.375), prev_abs_a=0.0)
    assert out.status == 'track' and out.v > 0.0


def test_zero_field_holds_still() -> None:
    f = GuidanceField(np.zeros((20, 20), np.float32), np.zeros((20, 20), np.float32), RES)
    out = track((0.1, 0.1, 0.3), f, cfg=TrackerConfig(), goal=(0.2, 0.2))
    assert out.status == 'no_field' and out.v == 0.0 and out.omega == 0.0
    out = track((5.0, 5.0, 0.3), uniform_field(0.0), cfg=TrackerConfig())  # off the map
    assert out.status == 'no_field' and out.v == 0.0


def test_robot_frame_error_rotates() -> None:
    ex, ey = robot_frame_error((1.0, 1.0, math.pi / 2), (1.0, 1.5))
    assert ex == pytest.approx(0.5) and ey == pytest.approx(0.0, abs=1e-12)
    ex, ey = robot_frame_error((0.0, 0.0, 0.0), (0.0, 0.2))
    assert ex == pytest.approx(0.0) and ey == pytest.approx(0.2)


def test_lookahead_uses_previous_abs_a() -> None:
    f = uniform_field(0.0)
    cfg = TrackerConfig(dmax=0.3, beta=0.5)
    first = track((0.5, 0.375, 0.0), f, cfg=cfg, prev_abs_a=None)
    assert first.delta_l == 1
    straight = track((0.5, 0.375, 0.0), f, cfg=cfg, prev_abs_a=0.0)
    assert straight.delta_l == 24
    curved = track((0.5, 0.375, 0.0), f, cfg=cfg, prev_abs_a=20.0)
    assert curved.delta_l == lookahead_steps(0.3 / 11.0, RES)
    # a floor on d0: a large |A| and the start keep a look-ahead of min_lookahead
    floor = TrackerConfig(dmax=0.3, beta=0.5, min_lookahead=0.05)
    assert track((0.5, 0.375, 0.0), f, cfg=floor, prev_abs_a=1e4).delta_l == 4
    assert track((0.5, 0.375, 0.0), f, cfg=floor, prev_abs_a=None).delta_l == 4


def test_outgoing_command_passes_zeroes_or_scales_with_its_reason() -> None:
    limits = {'max_linear_speed': 0.5, 'max_angular_speed': 2.0}
    assert outgoing_command(0.2, -1.0, **limits) == (0.2, -1.0, None)
    v, omega, refusal = outgoing_command(1.0, -2.0, **limits)  # v twice over: halved
    assert (v, omega) == pytest.approx((0.5, -1.0)) and refusal[0] == 'over_limit_command'
    assert outgoing_command(math.nan, 0.0, **limits)[:2] == (0.0, 0.0)
    assert outgoing_command(0.0, math.inf, **limits)[2][0] == 'non_finite_command'
