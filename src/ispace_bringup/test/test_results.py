"""The results folder and the summary of a run, from a made-up state (no ROS)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from ispace_bringup.config import RunConfig
from ispace_bringup.graph import expand
from ispace_bringup.results import conclude
from ispace_bringup.run_state import RunState, Sample
from ispace_evaluation.latency import latency_figures


def _state() -> RunState:
    state = RunState(goal=(2.0, 0.5), start=(0.5, 0.5), resolution=0.0125)
    for k in range(31):  # along y = 0.52 from x = 0.5 to 2.0, one sample per 0.1 s
        state.samples.append(Sample(0.1 * k, 0.5 + 0.05 * k, 0.52, 0.0, None, (0.5, 0.0)))
    state.ideal = np.array([[0.5, 0.5], [2.0, 0.5]])
    state.first_command_t = 0.5
    state.commands, state.frames, state.collisions = 12, 16, 1
    return state


def test_the_summary_measures_from_the_first_command_to_arrival(tmp_path: Path) -> None:
    lines: list[str] = []
    config = RunConfig(world='default', goal_tolerance=0.1, uplink_delay=0.1)
    summary = conclude(config, _state(), out=tmp_path, reason='arrived', world='default',
                       extra={'wall_time_s': 1.25, 'mode': 'lockstep'}, log=lines.append)
    assert summary['reached'] and not summary['unreachable']
    assert summary['total_time_s'] == pytest.approx(2.9 - 0.5)  # first sample within 0.1 m
    assert summary['mean_error_cm'] == pytest.approx(2.0)
    assert summary['max_error_cm'] == pytest.approx(2.0)
    assert (summary['collisions'], summary['frames'], summary['commands']) == (1, 16, 12)
    assert summary['moved_m'] == pytest.approx(1.5)
    assert list(summary)[-3:] == ['wall_time_s', 'mode', 'out']
    assert json.loads((tmp_path / 'summary.json').read_text()) == summary
    assert lines == [f'default: arrived after 3.0 s sim (1.2 s wall); results in {tmp_path}']
    with open(tmp_path / 'trajectory.csv') as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ['t', 'x', 'y', 'theta'] and rows[0][-1] == 'error_m'
    assert len(rows) == 32 and rows[1][4] == 'nan' and rows[1][-1] == '0.02000'
    for name in ('ideal_path.csv', 'error.png'):
        assert (tmp_path / name).is_file()


def test_a_run_without_an_ideal_path_has_no_error_figures(tmp_path: Path) -> None:
    state = _state()
    state.ideal = None
    summary = conclude(RunConfig(), state, out=tmp_path, reason='time_limit', world='w',
                       extra={'wall_time_s': 0.0}, log=lambda s: None, how=', paced')
    assert summary['mean_error_cm'] is None and summary['max_error_cm'] is None
    assert not summary['reached'] and summary['total_time_s'] is not None


def test_latency_adds_the_work_of_each_stage_and_leaves_the_planner_off_the_command_path(
) -> None:
    stages = [p.stage() for p in expand(['ugv0']) if p.entry.work]
    times = {('/camera', 'timer'): [0.001, 0.003, 0.002],
             ('/ugv0/uplink', 'compressed'): [0.0005], ('/ugv0/uplink', 'timer'): [0.0005],
             ('/ugv0/planner', 'edge_map'): [0.010],
             ('/ugv0/control', 'ugv_pose'): [0.002],
             ('/ugv1/control', 'ugv_pose'): [9.0]}  # another robot's node: not counted
    figures = latency_figures(times, stages, [0.004, 0.02, 0.006])
    median = figures['latency_ms']
    assert median == {'camera': 2.0, 'uplink': 1.0, 'perception': 0.0, 'planner': 10.0,
                      'control': 2.0, 'downlink': 0.0, 'total': 6.0, 'command_path': 5.0,
                      'stages': 15.0}
    assert figures['latency_p90_ms']['camera'] == pytest.approx(2.8)
    assert figures['latency_p90_ms']['total'] == pytest.approx(17.2)
    assert latency_figures(times, stages, [])['latency_ms']['total'] is None


def test_each_frame_counts_from_its_capture_tick_to_its_command_less_the_links_holds(
) -> None:
    from ispace_evaluation.latency import frame_latency, frame_latency_figures

    # frames captured at 1, 2, 3 s (their ticks heard at wall 101, 102, 103 s); 0.1 s links
    ticks, arrivals = {}, {e: {} for e in ('frame', 'image', 'sent', 'delivered')}
    for k in (1, 2, 3):
        ns, wall = k * 1_000_000_000, 100.0 + k
        ticks[ns] = wall
        ticks[ns + 100_000_000] = wall + 0.3  # the uplink's release tick, heard 0.3 s later
        arrivals['frame'][ns] = (k, wall + 0.002)  # rendered, at the uplink's input
        arrivals['image'][ns] = (k + 0.1, wall + 0.301)
        arrivals['sent'][ns] = (k + 0.1, wall + 0.300 + 0.004 * k)  # 4 to 12 ms at the NC
        arrivals['delivered'][ns] = (k + 0.2, wall + 0.6)
    del arrivals['image'][2_000_000_000]  # a frame not seen at the NC: not counted
    held = frame_latency(arrivals, ticks, uplink_holds=True, downlink_holds=True)
    assert held == pytest.approx([0.006, 0.014])
    whole = frame_latency(arrivals, ticks, uplink_holds=False, downlink_holds=False)
    assert whole == pytest.approx([0.6, 0.6, 0.6])
    figures = frame_latency_figures(held)
    assert figures['n'] == 2 and figures['p50'] == pytest.approx(10.0)
    assert figures['halves'] == pytest.approx([6.0, 14.0])
    assert frame_latency_figures([])['p50'] is None


def test_the_planner_keys_from_its_solve_figures() -> None:
    from ispace_evaluation.latency import keep_up, planner_figures

    stats = {'maps_skipped': 4, 'solves': 11, 'maps_unchanged': 2, 'maps_corrected': 7,
             'maps_full': 1, 'maps_sor': 0, 'solve_ms_p50': '3.500', 'solve_ms_p90': '9.250'}
    figures = planner_figures(stats)
    assert figures['planner_incremental_share'] == 0.9
    assert figures['planner_skipped_maps'] == 4 and figures['planner_solves']['full'] == 1
    assert figures['planner_ms'] == {'p50': 3.5, 'p90': 9.25}
    none = planner_figures(None)
    assert none['planner_incremental_share'] is None and none['planner_ms']['p50'] is None
    assert keep_up(200, 199) == 0.995 and keep_up(0, 0) is None and keep_up(5, None) is None
    from ispace_evaluation.latency import stamp_keep_up

    # 30 Hz: stamps on 10 ms ticks 30 or 40 ms apart; 2 of 31 frames not processed
    stamps = [round(k * 1e9 / 30, -7) for k in range(31) if k not in (7, 20)]
    assert stamp_keep_up([int(t) for t in stamps], 30.0) == round(29 / 31, 4)
    assert stamp_keep_up([5], 30.0) is None


def test_stage_figures_and_capture_to_command_from_the_stamps() -> None:
    from ispace_evaluation.latency import capture_to_command, stamp_latency

    # three frames captured at 1, 2, 3 s; 0.1 s links, 10 ms perception, 2 ms control
    arrivals: dict[str, dict[int, tuple[float, float]]] = {
        e: {} for e in ('image', 'pose', 'edges', 'field', 'sent', 'delivered')}
    for k in (1, 2, 3):
        ns, wall = k * 1_000_000_000, 100.0 + k
        arrivals['image'][ns] = (k + 0.11, wall + 0.11)
        arrivals['pose'][ns] = arrivals['edges'][ns] = (k + 0.12, wall + 0.12)
        arrivals['field'][ns] = (k + 0.15, wall + 0.15)
        arrivals['sent'][ns] = (k + 0.122, wall + 0.122)
        arrivals['delivered'][ns] = (k + 0.23, wall + 0.23)
    del arrivals['pose'][3 * 1_000_000_000]  # a pose lost: that stamp has no control figure
    figures = stamp_latency(arrivals, uplink_delay=0.1, downlink_delay=0.1,
                            frames=[0.03])['latency_ms']
    assert figures['uplink'] == pytest.approx(10.0)
    assert figures['perception'] == pytest.approx(10.0)
    assert figures['planner'] == pytest.approx(30.0)
    assert figures['control'] == pytest.approx(2.0)
    assert figures['downlink'] == pytest.approx(8.0)
    assert figures['stages'] == pytest.approx(60.0) and figures['total'] == pytest.approx(30.0)
    assert figures['command_path'] == pytest.approx(30.0)
    c2c = capture_to_command(arrivals)
    assert c2c['n'] == 3 and c2c['p50'] == pytest.approx(230.0)
    empty = stamp_latency({}, uplink_delay=0.0, downlink_delay=0.0, frames=[])['latency_ms']
    assert empty['uplink'] is None and empty['stages'] == 0.0 and empty['total'] is None
    assert capture_to_command({})['n'] == 0


def test_the_summary_has_the_least_clearance_of_the_body_from_the_true_geometry(
        tmp_path: Path) -> None:
    from ispace_sim.world import load_world

    # the samples run along y = 0.52, through the red block (x in [1.15, 1.45], y from 0.5)
    world = load_world('default')
    summary = conclude(RunConfig(), _state(), out=tmp_path, reason='arrived', world='default',
                       extra={'wall_time_s': 0.0}, log=lambda s: None, geometry=world)
    assert summary['min_clearance_cm'] == pytest.approx(-12.0)
    assert list(summary).index('min_clearance_cm') == list(summary).index('collisions') + 1
    below = RunState(goal=(2.0, 0.35), start=(0.5, 0.35), resolution=0.0125)
    for k in range(31):  # 0.15 m below the block's bottom face: 3 cm from the body's rim
        below.samples.append(Sample(0.1 * k, 0.5 + 0.05 * k, 0.35, 0.0, None, (0.5, 0.0)))
    summary = conclude(RunConfig(), below, out=tmp_path, reason='arrived', world='default',
                       extra={'wall_time_s': 0.0}, log=lambda s: None, geometry=world)
    assert summary['min_clearance_cm'] == pytest.approx(3.0)
    no_world = conclude(RunConfig(), _state(), out=tmp_path, reason='arrived', world='w',
                        extra={'wall_time_s': 0.0}, log=lambda s: None)
    assert no_world['min_clearance_cm'] is None
