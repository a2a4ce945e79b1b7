"""Path tracking on a stored path (the baseline NC, paper Sec. V.C), on analytic paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_control.path_tracking import (
    TrackPath,
    closest_point,
    path_lookahead,
    path_reference,
    point_at,
    track_path,
)
from ispace_control.qcfpt import TrackerConfig

SPACING = 0.0125  # [m] one grid cell, as the planner's paths


def straight(length: float = 2.0) -> TrackPath:
    """The x axis from 0 to ``length`` [m], a point every SPACING."""
    x = np.arange(0.0, length + 1e-9, SPACING)
    return TrackPath.of(np.column_stack([x, np.zeros_like(x)]))


def test_straight_line_reference_is_d0_ahead_of_the_foot_point() -> None:
    path = straight()
    assert path.spacing == pytest.approx(SPACING) and path.length == pytest.approx(2.0)
    ref = path_reference(path, 0.503, 0.07, 0.3)
    # the closest of all N_p points (every one checked), then 0.3 m along the path
    assert ref.checks == len(path.points) == 161 and ref.closest == 40
    assert (ref.x, ref.y, ref.at_end) == (pytest.approx(0.8), 0.0, False)
    assert point_at(path, 0.31) == (pytest.approx(0.31), 0.0, False)


def test_closest_point_of_a_path_that_turns_back() -> None:
    # a U: out along y = 0, back along y = 0.4; the robot near the return leg
    out = np.column_stack([np.arange(0, 1.0, SPACING), np.zeros(80)])
    back = out[::-1] + np.array([0.0, 0.4])
    path = TrackPath.of(np.vstack([out, back]))
    k, checks = closest_point(path, 0.2, 0.35)
    assert checks == 160 and k == 80 + 63 and path.points[k][1] == pytest.approx(0.4)


def test_end_of_the_path_and_goal_stop() -> None:
    path = straight(1.0)
    ref = path_reference(path, 0.9, 0.0, 0.3)
    assert ref.at_end and (ref.x, ref.y) == (pytest.approx(1.0), 0.0)
    cfg = TrackerConfig(dmax=0.3, beta=0.5, alpha=0.3, goal_tolerance=0.05)
    out = track_path((0.97, 0.01, 0.0), path, cfg=cfg, goal=(1.0, 0.0))
    assert out.status == 'goal' and (out.v, out.omega) == (0.0, 0.0)


def test_steering_law_on_the_reference() -> None:
    path = straight()
    cfg = TrackerConfig(dmax=0.3, beta=0.5, alpha=0.3)
    # on the line heading along it, with |A| = 0 before: d0 = d_max, straight ahead at alpha
    out = track_path((0.5, 0.0, 0.0), path, cfg=cfg, prev_abs_a=0.0)
    assert out.status == 'track' and out.d0 == pytest.approx(0.3)
    assert (out.ref_x, out.ref_y) == (pytest.approx(0.8), 0.0)
    assert out.v == pytest.approx(0.3) and out.omega == pytest.approx(0.0)
    assert out.delta_l == 24
    # left of the line: the reference is to the right, so it turns right (omega < 0)
    out = track_path((0.5, 0.05, 0.0), path, cfg=cfg, prev_abs_a=0.0)
    a = -0.05 / 0.3**2
    assert out.a == pytest.approx(a) and out.v == pytest.approx(0.3 / (1 + abs(a)))
    assert out.omega == pytest.approx(2 * a * out.v)
    # the reference behind (facing back): it backs up, eq. (11b) with sign(ex)
    assert track_path((0.5, 0.0, math.pi), path, cfg=cfg, prev_abs_a=0.0).v < 0


def test_lookahead_rules() -> None:
    path = straight()
    pose = (0.5, 0.05, 0.0)
    prev = TrackerConfig(dmax=0.3, beta=0.5)
    assert path_lookahead(pose, path, cfg=prev, prev_abs_a=None) == pytest.approx(SPACING)
    assert path_lookahead(pose, path, cfg=prev, prev_abs_a=2.0) == pytest.approx(0.15)
    # the probe at d_max: A = -0.05 / 0.3^2 = -0.56, floor(|A|) = 0, so d0 = d_max
    probe = TrackerConfig(dmax=0.3, beta=1.0, lookahead_rule='probe')
    assert path_lookahead(pose, path, cfg=probe, prev_abs_a=None) == pytest.approx(0.3)
    far = (0.5, 0.2, 0.0)  # A = -2.2: floor 2, d0 = 0.3 / 3
    assert path_lookahead(far, path, cfg=probe, prev_abs_a=None) == pytest.approx(0.1)
    fixed = TrackerConfig(fixed_lookahead_steps=4)
    assert path_lookahead(pose, path, cfg=fixed, prev_abs_a=9.0) == pytest.approx(4 * SPACING)


def test_a_path_needs_finite_points() -> None:
    with pytest.raises(ValueError):
        TrackPath.of(np.zeros((0, 2)))
    with pytest.raises(ValueError):
        TrackPath.of(np.array([[0.0, 0.0], [math.nan, 1.0]]))
    one = TrackPath.of(np.array([[1.0, 1.0]]))
    assert one.length == 0.0 and path_reference(one, 0.0, 0.0, 0.3).at_end
