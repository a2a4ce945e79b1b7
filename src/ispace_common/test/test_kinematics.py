"""Eq. (1): wheel speeds and body velocity are inverses; clipping keeps the curvature."""

from __future__ import annotations

import pytest
from ispace_common.kinematics import body_velocity, clip_wheel_speeds, wheel_speeds

R, W = 0.03, 0.2  # [m]


@pytest.mark.parametrize(('v', 'omega'), [(0.2, 0.0), (0.0, 1.5), (-0.1, 0.7), (0.3, -2.0)])
def test_wheel_speeds_and_body_velocity_are_inverses(v: float, omega: float) -> None:
    wr, wl = wheel_speeds(v, omega, wheel_radius=R, track_width=W)
    assert body_velocity(wr, wl, wheel_radius=R, track_width=W) == pytest.approx((v, omega))


def test_straight_and_turning_in_place() -> None:
    assert wheel_speeds(0.3, 0.0, wheel_radius=R, track_width=W) == pytest.approx((10.0, 10.0))
    wr, wl = wheel_speeds(0.0, 1.0, wheel_radius=R, track_width=W)
    assert wr == pytest.approx(W / 2 / R) and wl == pytest.approx(-W / 2 / R)  # CCW: right fwd


def test_clipping_scales_both_wheels_by_one_factor() -> None:
    assert clip_wheel_speeds(5.0, -3.0, 10.0) == (5.0, -3.0)
    wr, wl = clip_wheel_speeds(20.0, 10.0, 10.0)
    assert (wr, wl) == pytest.approx((10.0, 5.0))
    wr, wl = clip_wheel_speeds(-4.0, 30.0, 15.0)
    assert (wr, wl) == pytest.approx((-2.0, 15.0))
