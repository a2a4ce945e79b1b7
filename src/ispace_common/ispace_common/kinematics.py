"""Eq. (1) of the paper: a differential drive's (v, omega) <-> wheel speeds (no ROS).

Wheel speeds are the angular speeds [rad/s] of the right and left wheels; ``v`` [m/s] is the
body's forward speed and ``omega`` [rad/s] its yaw rate, counter-clockwise positive.
"""

from __future__ import annotations


def wheel_speeds(
    v: float, omega: float, *, wheel_radius: float, track_width: float
) -> tuple[float, float]:
    """Eq. (1): (omega_R, omega_L) [rad/s] from (v [m/s], omega [rad/s]).

    :param wheel_radius: r [m].
    :param track_width: W [m], the distance between the wheels' contact points.
    """
    half = track_width / 2.0
    return (v + half * omega) / wheel_radius, (v - half * omega) / wheel_radius


def body_velocity(
    w_right: float, w_left: float, *, wheel_radius: float, track_width: float
) -> tuple[float, float]:
    """Inverse of eq. (1): (v [m/s], omega [rad/s]) from wheel speeds [rad/s]."""
    return (wheel_radius * (w_right + w_left) / 2.0,
            wheel_radius * (w_right - w_left) / track_width)


def clip_wheel_speeds(w_right: float, w_left: float, limit: float) -> tuple[float, float]:
    """Scale both wheels down together so neither exceeds ``limit``: the curvature is kept."""
    peak = max(abs(w_right), abs(w_left))
    if peak <= limit:
        return w_right, w_left
    return w_right * limit / peak, w_left * limit / peak
