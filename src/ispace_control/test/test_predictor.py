"""The predictor integrates the commands already sent (analytic arcs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ispace_control.predictor import (
    CommandHistory,
    Drive,
    integrate_unicycle,
    predict_pose,
    predict_with_history,
)


def test_arc_is_analytic() -> None:
    v, omega, t = 0.2, 0.5, 2.0
    x, y, yaw = integrate_unicycle((1.0, 1.0, 0.0), v=v, omega=omega, dt=t)
    r = v / omega
    assert x == pytest.approx(1.0 + r * math.sin(omega * t))
    assert y == pytest.approx(1.0 + r * (1.0 - math.cos(omega * t)))
    assert yaw == pytest.approx(omega * t)


def test_straight_line_and_turn_in_place() -> None:
    got = integrate_unicycle((0, 0, math.pi / 2), v=0.3, omega=0.0, dt=2.0)
    assert got == pytest.approx((0, 0.6, math.pi / 2))
    x, y, yaw = integrate_unicycle((0, 0, 0.0), v=0.0, omega=1.0, dt=1.0)
    assert (x, y) == pytest.approx((0.0, 0.0)) and yaw == pytest.approx(1.0)


def test_piecewise_commands_compose() -> None:
    # straight 0.2 m/s from t=1 to t=2, then an arc from t=2 to t=3.5; stands still before
    effects = [(1.0, 0.2, 0.0), (2.0, 0.2, 0.4)]
    got = predict_pose((0.0, 0.0, 0.0), t_from=0.0, t_to=3.5, effects=effects)
    mid = integrate_unicycle((0.0, 0.0, 0.0), v=0.2, omega=0.0, dt=1.0)
    want = integrate_unicycle(mid, v=0.2, omega=0.4, dt=1.5)
    assert got == pytest.approx(want)
    # starting within the first segment uses the command active at t_from
    got = predict_pose((0.0, 0.0, 0.0), t_from=1.5, t_to=2.0, effects=effects)
    assert got == pytest.approx((0.1, 0.0, 0.0))


def test_history_applies_downlink_delay() -> None:
    h = CommandHistory()
    for k in range(10):  # 5 Hz commands, v = 0.1, omega = 0.2, from t = 10
        h.add(10.0 + 0.2 * k, v=0.1, omega=0.2)
    # pose captured at t=11.0, now t=11.8, downlink 0.3 s: predict to 12.1
    got = predict_with_history((0.0, 0.0, 0.0), capture_time=11.0, now=11.8, history=h,
                               downlink_delay=0.3)
    want = integrate_unicycle((0.0, 0.0, 0.0), v=0.1, omega=0.2, dt=1.1)  # all identical
    assert got == pytest.approx(want)
    # the first command takes effect at 10.3: from 10.0 the robot stood still for 0.3 s
    got = predict_with_history((0.0, 0.0, 0.0), capture_time=10.0, now=10.4, history=h,
                               downlink_delay=0.3)
    assert got == pytest.approx(integrate_unicycle((0.0, 0.0, 0.0), v=0.1, omega=0.2, dt=0.4))


def test_history_prunes_but_keeps_the_active_command() -> None:
    h = CommandHistory(horizon=1.0)
    for k in range(100):
        h.add(0.1 * k, v=0.1, omega=0.0)
    assert len(h) <= 13
    eff = h.effects(0.0)
    assert eff[0][0] <= 9.9 - 1.0


def test_scheduled_commands_predict_to_their_own_effect_time() -> None:
    """With a playout buffer, command k acts at capture_k + latency: the predictor knows."""
    from ispace_control.controller import Controller, ControllerConfig
    from ispace_control.qcfpt import GuidanceField

    field = GuidanceField(np.ones((60, 80)), np.zeros((60, 80)), 0.0125)  # all along +x
    ctl = Controller(ControllerConfig(compensation='predictor', command_latency=1.0))
    first = ctl.step((0.2, 0.375, 0.0), 0.0, now=0.4, guidance=field, goal=None)
    assert first.pose_used == pytest.approx((0.2, 0.375, 0.0))  # nothing sent yet
    second = ctl.step((0.2, 0.375, 0.0), 0.2, now=0.6, guidance=field, goal=None)
    # The first command acts from 1.0 s, the second from 1.2 s: 0.2 s of the first.
    assert second.pose_used[0] == pytest.approx(0.2 + first.v * 0.2)
    # A pose older than the last one (a reordering uplink), its effect time between the
    # two: the second command was predicted with the first holding through 1.1 s, so the
    # first is sent again for it (the robot's playout buffer applies it at its own time).
    third = ctl.step((0.5, 0.375, 0.5), 0.1, now=0.7, guidance=field, goal=None)
    assert (third.v, third.omega) == (first.v, first.omega)
    assert [e[0] for e in ctl.history.effects(0.0)] == pytest.approx([1.0, 1.1, 1.2])


def test_wheel_acceleration_ramps_the_speed_up() -> None:
    """A drive with bounded wheel acceleration reaches a command over a ramp."""
    drive = Drive(wheel_radius=0.03, track_width=0.2, max_wheel_accel=40.0,
                  max_wheel_speed=15.0)
    # 0.3 m/s from rest: 10 rad/s at 40 rad/s^2 takes 0.25 s, so 1 s covers 0.3 - 0.0375 m.
    x, y, yaw = predict_pose((0.0, 0.0, 0.0), t_from=0.0, t_to=1.0,
                             effects=[(0.0, 0.3, 0.0)], drive=drive)
    assert x == pytest.approx(0.3 - 0.5 * 0.3 * 0.25, abs=1e-3) and y == yaw == 0.0
    # A command that took effect long before t_from: the wheels have settled, exact arcs.
    eff = [(-5.0, 0.2, 0.4)]
    got = predict_pose((1.0, 2.0, 0.3), t_from=0.0, t_to=1.5, effects=eff, drive=drive)
    want = predict_pose((1.0, 2.0, 0.3), t_from=0.0, t_to=1.5, effects=eff)
    assert got == pytest.approx(want, abs=1e-6)
    # A reversal at 0.5 s ramps over 0.5 s (through 0 m of travel), then 0.5 s backwards:
    # back at the start, where commands acting at once would be 0.15 m behind it.
    eff = [(-5.0, 0.3, 0.0), (0.5, -0.3, 0.0)]
    got = predict_pose((0.0, 0.0, 0.0), t_from=0.0, t_to=1.5, effects=eff, drive=drive)
    assert got[0] == pytest.approx(0.0, abs=3e-3)
    assert predict_pose((0.0, 0.0, 0.0), t_from=0.0, t_to=1.5, effects=eff)[0] == (
        pytest.approx(-0.15))


def test_history_inserts_by_effect_time() -> None:
    h = CommandHistory()
    h.insert(1.0, v=0.1, omega=0.0)
    h.insert(1.4, v=0.3, omega=0.0)
    h.insert(1.2, v=0.2, omega=0.0)
    h.insert(1.2, v=0.25, omega=0.0)  # the same time: replaced
    assert h.effects(0.0) == [(1.0, 0.1, 0.0), (1.2, 0.25, 0.0), (1.4, 0.3, 0.0)]
