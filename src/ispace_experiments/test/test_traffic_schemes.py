"""The traffic schemes' table: ratios against the longest single-robot run, per seed."""

from __future__ import annotations

import math
from pathlib import Path

import yaml
from ispace_bringup.config import RunConfig
from ispace_experiments.common import Run
from ispace_experiments.traffic_schemes import alone_world, makespan_ratios, scheme_rows
from ispace_sim.world import load_world


def _run(condition: dict, seed: int, **summary: object) -> Run:
    return Run(condition, seed, RunConfig(), dict(summary))


def test_the_ratio_is_over_the_longest_robot_alone_of_the_same_seed():
    alone = [_run({'world': 'w', 'robot': 'a'}, 0, makespan_s=10.0),
             _run({'world': 'w', 'robot': 'b'}, 0, makespan_s=8.0),
             _run({'world': 'w', 'robot': 'a'}, 1, makespan_s=20.0),
             _run({'world': 'v', 'robot': 'a'}, 0, makespan_s=99.0)]
    fleets = [_run({'world': 'w', 'traffic': 'rules'}, 0, makespan_s=15.0, all_arrived=True,
                   min_robot_distance_cm=40.0, robot_collisions=0, obstacle_collisions=0),
              _run({'world': 'w', 'traffic': 'rules'}, 1, makespan_s=25.0, all_arrived=True,
                   min_robot_distance_cm=35.0, robot_collisions=1, obstacle_collisions=0),
              _run({'world': 'w', 'traffic': 'filter'}, 0, makespan_s=None, all_arrived=False,
                   min_robot_distance_cm=50.0, stalls=2)]
    assert makespan_ratios(fleets[:2], alone) == [1.5, 1.25]
    assert math.isnan(makespan_ratios(fleets[2:], alone)[0])
    rules, filter_ = scheme_rows(fleets, alone)
    assert (rules['traffic'], rules['all arrived'], rules['ratio, worst run']) == (
        'rules', '2/2', '1.50')
    assert rules['<= 1.5'] == 'yes' and rules['D_M least [cm]'] == '35.0'
    assert rules['contacts r-r / r-o'] == '1 / 0'
    assert (filter_['all arrived'], filter_['ratio, worst run'], filter_['<= 1.5']) == (
        '0/1', '-', 'no')
    assert filter_['makespan [s]'] == '-' and filter_['stalls'] == 2


def test_a_robot_alone_keeps_the_world_s_obstacles(tmp_path: Path):
    path = alone_world('corridor2', 'ugv1', tmp_path / 'worlds')
    world = load_world(str(path))
    assert [r.id for r in world.robots] == ['ugv1']
    assert len(world.obstacles) == len(load_world('corridor2').obstacles)
    assert yaml.safe_load(path.read_text())['name'] == 'corridor2_ugv1'
