"""The whole loop (sim, camera, links, perception, planner, control) as `ispace run` runs it.

In-process runs use the lockstep driver (the same figures on any machine); a run with one
process per node is in test_faults.py (it arrives through five killed processes). Paper
Sections VI.A to VI.D.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from ispace_bringup.system import RunConfig, run

# A short route on the default world: around the red block, ~5 s of driving.
SHORT = {'goal': (2.0, 0.3), 'start': (0.45, 0.45, 0.0)}
# [s] of sim time for a whole packaged world (they arrive in 36 s at most: 5 s of wall time)
TIME_LIMIT_WORLD = 75.0
# [ms] bound on the median capture-to-command wall time of a lockstep frame: 8 to 14 ms on
# the shared machine, 68 ms with two busy loops beside it and other work (load 5.4 on the 2
# cores); a frame that waited for the previous one (200 ms at 5 Hz) would exceed it.
FRAME_LATENCY_BOUND_MS = 150.0


def _run(tmp_path: Path, name: str, **kw: object) -> dict:
    config = RunConfig(out=tmp_path / name, **kw)
    return run(config, log=lambda s: None)


def test_default_world_without_delay_arrives_without_collision(tmp_path: Path) -> None:
    s = _run(tmp_path, 'nodelay', world='default', time_limit=60.0)
    assert s['reached'], s
    assert s['collisions'] == 0
    assert s['min_clearance_cm'] >= 2.0, s  # the planner's configuration space
    assert s['max_error_cm'] < 5.0
    for name in ('trajectory.csv', 'summary.json', 'overlay.png', 'error.png', 'world.yaml'):
        assert (tmp_path / 'nodelay' / name).is_file(), name
    assert json.loads((tmp_path / 'nodelay' / 'summary.json').read_text())['reached']
    # every frame processed and commanded; each one's own capture-to-command time
    assert s['frames_keep_up'] == 1.0 and s['frame_latency_ms']['n'] >= s['frames'] - 2, s
    assert 0 < s['latency_ms']['total'] < FRAME_LATENCY_BOUND_MS, s['frame_latency_ms']
    assert s['latency_ms']['total'] <= s['latency_p90_ms']['total']
    # the planner's figures: most maps re-solved from the last field or skipped
    solved = sum(s['planner_solves'].values())
    assert solved >= 1 and 0.0 <= s['planner_incremental_share'] <= 1.0, s['planner_solves']
    assert solved + s['planner_skipped_maps'] >= s['frames_processed'] - 2, s
    assert 0 < s['planner_ms']['p50'] <= s['planner_ms']['p90'], s['planner_ms']


@pytest.mark.parametrize('world', ['corridor', 'cluttered', 'empty'])
def test_every_packaged_world_arrives_clear_of_the_obstacles(tmp_path: Path, world: str) -> None:
    """The configuration space keeps 2 cm past wall ends and through narrow gaps.

    `corridor`'s walls have their gaps at alternating ends; `default` is the run above and
    `barrier` the unreachable one below.
    """
    s = _run(tmp_path, world, world=world, time_limit=TIME_LIMIT_WORLD)
    assert s['reached'], s
    assert s['collisions'] == 0 and s['min_clearance_cm'] >= 2.0, s


@pytest.mark.parametrize('delay', [0.3, 1.2])
def test_delayed_lossy_links_still_arrive(tmp_path: Path, delay: float) -> None:
    """With the camera's noise on and a jittered start, as bench_closed_loop measures."""
    s = _run(tmp_path, f'delay{delay}', world='default', uplink_delay=delay / 2,
             downlink_delay=delay / 2, jitter=0.2 if delay > 1 else 0.0,
             loss=0.1 if delay > 1 else 0.0, time_limit=60.0, seed=3, camera_noise=4.0,
             start_jitter=0.02)
    assert s['reached'], s
    assert s['collisions'] == 0
    # generous: the bench's worst run is 5.1 cm; a field re-solve that restarts the
    # look-ahead or a predictor that drops reordered commands gives 6 to 13 cm
    assert s['max_error_cm'] < 7.0, s
    if delay > 1:
        assert s['dropped_uplink'] > 0 and s['dropped_downlink'] > 0


def test_predictor_at_one_second_of_delay_arrives(tmp_path: Path) -> None:
    s = _run(tmp_path, 'predictor1s', world='default', uplink_delay=0.5, downlink_delay=0.5,
             compensation='predictor', time_limit=90.0)
    assert s['reached'] and s['compensation'] == 'predictor', s
    assert s['collisions'] == 0


def test_unreachable_goal_holds_still_and_says_so(tmp_path: Path) -> None:
    s = _run(tmp_path, 'barrier', world='barrier', time_limit=30.0)
    assert not s['reached']
    assert s['unreachable'], s
    assert s['moved_m'] < 0.02
    assert s['collisions'] == 0 and s['min_clearance_cm'] >= 2.0, s


def test_start_facing_away_reverses_and_arrives(tmp_path: Path) -> None:
    s = _run(tmp_path, 'reverse', world='default', start=(0.45, 0.45, math.radians(-135)),
             time_limit=60.0)
    assert s['reached'], s
    assert s['collisions'] == 0


@pytest.mark.host
def test_same_seed_same_figures_and_realtime_agrees(tmp_path: Path) -> None:
    kw = dict(world='default', uplink_delay=0.15, downlink_delay=0.15, jitter=0.05, seed=7,
              time_limit=30.0, **SHORT)
    a = _run(tmp_path, 'a', **kw)
    b = _run(tmp_path, 'b', **kw)
    assert a['reached'] and b['reached']
    assert abs(a['max_error_cm'] - b['max_error_cm']) <= 0.5
    assert a['frames'] == b['frames'] and a['commands'] == b['commands']
    # Lockstep: not just close, the same run sample for sample.
    assert (tmp_path / 'a' / 'trajectory.csv').read_bytes() == (
        tmp_path / 'b' / 'trajectory.csv').read_bytes()
    # Paced by the wall clock, a busy machine's stalls add to the loop's delay, so the paced
    # run is not the lockstep one; it must still do the job as well as the 5 cm the project
    # holds runs to (how close it comes to lockstep is a figure of bench_closed_loop).
    paced = _run(tmp_path, 'paced', realtime=True, **kw)
    assert paced['reached'] and paced['collisions'] == 0, paced
    assert paced['max_error_cm'] < 5.0, paced


def test_bad_options_exit_2_with_a_message(tmp_path: Path) -> None:
    ispace = str(Path(sys.executable).parent / 'ispace')
    for args, text in ((['--goal', '9', '9'], 'outside'), (['--world', 'atlantis'], 'atlantis'),
                       (['--loss', '2'], '--loss')):
        result = subprocess.run([ispace, 'run', '--out', str(tmp_path / 'bad'), *args],
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 2, result
        assert text in result.stderr
