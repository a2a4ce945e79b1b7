"""Kinematic closed loop: unicycle, camera sampling, delays, the controller on the HPF.

The field is the planner's harmonic potential around two discs; the robot is an ideal
unicycle, so this checks the controller and its delay compensation.
"""

from __future__ import annotations

import math

import numpy as np
from ispace_control.controller import Controller, ControllerConfig
from ispace_control.kinematic_sim import (
    LoopConfig,
    collided,
    default_scenario,
    follow_field,
    simulate,
)

NOISE = {'pose_noise_xy': 0.002, 'pose_noise_yaw': 0.01, 'jitter': 0.1}


def run(compensation: str, delay: float, reverse: bool = False):
    cfg = ControllerConfig(compensation=compensation, downlink_delay=delay / 2.0)
    loop = LoopConfig(uplink_delay=delay / 2.0, downlink_delay=delay / 2.0, time_limit=60.0,
                      seed=3, **NOISE)
    scenario = default_scenario(reverse_start=reverse)
    return scenario, simulate(Controller(cfg), scenario, loop=loop)


def test_ideal_path_reaches_the_goal() -> None:
    sc = default_scenario()
    path = follow_field(sc.field, sc.start[:2], goal=sc.goal)
    assert np.hypot(*(path[-1] - sc.goal)) < 0.02
    assert len(path) * sc.field.resolution > 3.0  # longer than the straight line: it detours


def test_no_delay_reaches_goal_closely_without_collision() -> None:
    sc, r = run('none', 0.0)
    assert r.arrived
    assert r.mean_error < 0.02 and r.max_error < 0.05
    assert not collided(sc, r.trajectory)


def test_reversal_manoeuvre_from_a_start_facing_away() -> None:
    sc, r = run('none', 0.0, reverse=True)
    assert r.arrived and not collided(sc, r.trajectory)
    # it first backs up while turning round: early displacement only against the initial
    # heading (Fig. 24; with the default short look-ahead the back-up is about 1 mm)
    t, x, y = r.trajectory[:, 0], r.trajectory[:, 1], r.trajectory[:, 2]
    early = t <= 1.5
    heading = np.array([math.cos(sc.start[2]), math.sin(sc.start[2])])
    along = (x[early] - sc.start[0]) * heading[0] + (y[early] - sc.start[1]) * heading[1]
    assert along.max() < 1e-9 and along.min() < -2e-4


def test_predictor_beats_none_at_one_second_delay() -> None:
    sc, pred = run('predictor', 1.0)
    _, plain = run('none', 1.0)
    assert pred.arrived
    assert not collided(sc, pred.trajectory)
    assert pred.mean_error < 0.02
    assert pred.mean_error < plain.mean_error
    assert pred.max_error < plain.max_error
    if plain.arrived:
        assert pred.total_time <= plain.total_time


def test_gsm_arrives_at_one_second() -> None:
    from ispace_control.gsm import load_gain_table

    cfg = ControllerConfig(compensation='gsm', downlink_delay=0.5)
    loop = LoopConfig(uplink_delay=0.5, downlink_delay=0.5, time_limit=90.0, seed=3, **NOISE)
    sc = default_scenario()
    r = simulate(Controller(cfg, load_gain_table(None, 'gsm')), sc, loop=loop)
    assert r.arrived and not collided(sc, r.trajectory)
