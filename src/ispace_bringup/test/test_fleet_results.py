"""The results of a run of several robots, from made-up states (no ROS)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from ispace_bringup.config import RunConfig
from ispace_bringup.results import conclude
from ispace_bringup.run_state import RunState, Sample, finished_all
from ispace_evaluation.metrics import aligned_positions, stall_spans
from ispace_sim.world import load_world


def _straight(y: float, *, x0: float, x1: float, stop: float | None = None,
              t_end: float = 10.0) -> RunState:
    """A robot driving along y from x0 to x1 at 0.2 m/s (standing still after ``stop`` s)."""
    state = RunState(goal=(x1, y), start=(x0, y), resolution=0.0125, max_speed=0.45)
    step = 1.0 if x1 > x0 else -1.0
    for k in range(int(t_end / 0.05) + 1):
        t = 0.05 * k
        moving = t if stop is None else min(t, stop)
        x = x0 + step * min(0.2 * moving, abs(x1 - x0))
        state.samples.append(Sample(t, x, y, 0.0, None, (0.2, 0.0)))
    state.ideal = np.array([[x0, y], [x1, y]])
    state.first_command_t = 0.0
    state.commands = 50
    return state


def test_a_stall_is_three_seconds_below_a_fifth_of_the_top_speed_away_from_the_goal() -> None:
    t = np.arange(0.0, 12.0, 0.05)
    x = np.minimum(0.2 * t, 1.0)  # drives 5 s, then stands 1 m short of a goal 2 m away
    xy = np.column_stack([x, np.zeros_like(x)])
    spans = stall_spans(t, xy, goal=(2.0, 0.0), tolerance=0.1, max_speed=0.45, after=0.0)
    assert len(spans) == 1
    begin, end = spans[0]
    assert 5.0 <= begin <= 5.5 and end == pytest.approx(t[-1])
    # the same stop at the goal is no stall, nor a stop shorter than 3 s
    assert stall_spans(t, xy, goal=(1.0, 0.0), tolerance=0.1, max_speed=0.45, after=0.0) == []
    short = stall_spans(t[t < 7.5], xy[t < 7.5], goal=(2.0, 0.0), tolerance=0.1,
                        max_speed=0.45, after=0.0)
    assert short == []
    # slow driving (0.1 m/s, above a fifth of 0.45) never stalls
    slow = np.column_stack([0.1 * t, np.zeros_like(t)])
    assert stall_spans(t, slow, goal=(5.0, 0.0), tolerance=0.1, max_speed=0.45,
                       after=0.0) == []


def test_positions_are_aligned_on_the_times_every_robot_has() -> None:
    a = np.array([[0.0, 1, 1], [0.1, 2, 2], [0.2, 3, 3]])
    b = np.array([[0.1, 5, 5], [0.2, 6, 6], [0.3, 7, 7]])
    times, pos = aligned_positions({'a': a, 'b': b})
    assert times.tolist() == pytest.approx([0.1, 0.2])
    assert pos['a'].tolist() == [[2, 2], [3, 3]] and pos['b'].tolist() == [[5, 5], [6, 6]]


def test_a_fleet_run_ends_when_every_robot_has_arrived_once() -> None:
    config = RunConfig(goal_tolerance=0.1, time_limit=30.0)
    early = _straight(0.5, x0=0.5, x1=1.0, t_end=3.0)  # arrives at 2.5 s
    late = _straight(1.5, x0=0.5, x1=2.5, t_end=3.0)
    states = {'ugv0': early, 'ugv1': late}
    assert finished_all(states, config, now=3.0) is None
    assert early.arrived_at == 3.0  # within 0.1 m of the goal at the check
    early.samples.append(Sample(3.05, 0.5, 0.5, 0.0, None, (0.0, 0.0)))  # pushed away again
    late.samples.append(Sample(3.05, 2.45, 1.5, 0.0, None, (0.0, 0.0)))
    assert finished_all(states, config, now=3.05) == 'arrived'
    assert finished_all({'ugv0': _straight(0.5, x0=0.5, x1=3.0, t_end=1.0)}, config,
                        now=31.0) == 'time_limit'
    # the limit counts from the goals (sent once every NC of a processes run is up)
    slow_start = {'ugv0': _straight(0.5, x0=0.5, x1=3.0, t_end=1.0)}
    assert finished_all(slow_start, config, now=31.0, goals_at=20.0) is None
    assert finished_all(slow_start, config, now=50.0, goals_at=20.0) == 'time_limit'
    blocked = _straight(1.5, x0=0.5, x1=2.5, t_end=3.0)
    blocked.unreachable_since = 0.5
    states = {'ugv0': _straight(0.5, x0=0.5, x1=1.0, t_end=3.0), 'ugv1': blocked}
    assert finished_all(states, config, now=3.0) is None  # held 2.5 s < 3 s
    assert finished_all(states, config, now=3.6) == 'unreachable'


def test_the_fleet_summary_has_each_robot_the_makespan_and_d_m(tmp_path: Path) -> None:
    world = load_world('default')
    states = {'ugv0': _straight(1.0, x0=0.5, x1=1.5, t_end=8.0),
              'ugv1': _straight(1.4, x0=2.5, x1=1.5, stop=2.5, t_end=8.0)}
    states['ugv1'].first_command_t = 0.5
    states['ugv1'].collisions, states['ugv1'].robot_collisions = 3, 1
    states['ugv0'].collisions, states['ugv0'].robot_collisions = 1, 1
    states['ugv0'].arrived_at = 4.6
    config = RunConfig(goal_tolerance=0.1, sensing_radius=0.8)
    lines: list[str] = []
    summary = conclude(config, states, out=tmp_path, reason='time_limit', world='w',
                       extra={'wall_time_s': 1.0}, log=lines.append, geometry=world)
    r0, r1 = summary['robots']['ugv0'], summary['robots']['ugv1']
    assert r0['reached'] and r0['reason'] == 'arrived' and r0['stalls'] == 0
    assert not r1['reached'] and r1['reason'] == 'time_limit'
    assert r1['stalls'] == 1 and r1['stalled_s'] >= 3.0  # stood 0.5 m short from 2.5 s on
    assert not summary['reached'] and summary['arrived'] == 1
    assert summary['makespan_s'] is None and summary['total_time_s'] is None
    assert summary['robot_collisions'] == 1 and summary['obstacle_collisions'] == 2
    assert summary['collisions'] == 3 and summary['stalls'] == 1
    # D_M: ugv1 stops at x = 2.0, y = 1.4; ugv0 passes x = 1.5 at y = 1.0 -> 0.640 m
    assert summary['min_robot_distance_cm'] == pytest.approx(
        100 * math.hypot(2.0 - 1.5, 0.4), abs=0.01)
    assert summary['sensing_radius_m'] == 0.8
    assert json.loads((tmp_path / 'summary.json').read_text()) == summary
    with open(tmp_path / 'min_distance.csv') as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ['t', 'd_m'] and len(rows) == len(states['ugv0'].samples) + 1
    for rid in states:
        for name in ('trajectory.csv', 'ideal_path.csv', 'error.png'):
            assert (tmp_path / rid / name).is_file()
    assert (tmp_path / 'min_distance.png').is_file()
    assert lines[0].startswith('w: time_limit (1 of 2 arrived) after 8.0 s sim')


def test_the_makespan_runs_from_the_first_command_to_the_last_arrival(tmp_path: Path) -> None:
    states = {'ugv0': _straight(1.0, x0=0.5, x1=1.5, t_end=8.0),
              'ugv1': _straight(2.0, x0=3.0, x1=1.5, t_end=9.0)}
    states['ugv1'].first_command_t = 1.0
    for s in states.values():
        s.arrived_at = 1.0
    summary = conclude(RunConfig(goal_tolerance=0.1), states, out=tmp_path, reason='arrived',
                       world='w', extra={'wall_time_s': 1.0}, log=lambda s: None,
                       geometry=load_world('default'))
    assert summary['reached'] and summary['all_arrived'] and summary['arrived'] == 2
    # ugv1 is within 0.1 m of x = 1.5 after 1.4 / 0.2 = 7 s; the first command is at 0
    assert summary['makespan_s'] == pytest.approx(7.0, abs=0.06)
    assert summary['robots']['ugv1']['total_time_s'] == pytest.approx(6.0, abs=0.06)
    assert summary['max_error_cm'] == pytest.approx(0.0)
