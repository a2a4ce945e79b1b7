"""The traffic schemes' table: ratios against the longest single-robot run, per seed."""

from __future__ import annotations

import math
from pathlib import Path

import yaml
from ispace_bringup.config import RunConfig
from ispace_experiments.common import Run
from ispace_experiments.traffic_schemes import (
    alone_world,
    makespan_ratios,
    scheme_rows,
    scheme_runs,
)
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


class _Pool:
    """The part of an experiment's Context that scheme_runs uses; runs are recorded."""

    def __init__(self, out: Path) -> None:
        self.seeds = (0, 1)
        self.out = out
        self.ran: list[RunConfig] = []

    def config(self, label: str, *, seed: int, **options: object) -> RunConfig:
        return RunConfig(out=self.out / label, seed=seed, **options)  # type: ignore[arg-type]

    def runs(self, configs: list[RunConfig]) -> list[dict]:
        self.ran += configs
        return [{'makespan_s': 10.0 + c.seed} for c in configs]


def test_scheme_runs_reuse_the_runs_made_and_run_the_rest(tmp_path: Path):
    pool = _Pool(tmp_path)
    made = [Run({'figure': 'Fig. 27', 'world': 'crossing'}, seed,
                RunConfig(world='crossing', seed=seed, time_limit=60.0), {'makespan_s': 5.0})
            for seed in (0, 1)]
    near = Run({'world': 'crossing'}, 0, RunConfig(world='crossing', sensing_radius=1.0,
                                                   time_limit=60.0), {})
    fleets, alone = scheme_runs(pool, ['crossing'], limit=60.0, reuse=[*made, near])
    ran = [(c.world, c.traffic, c.seed) for c in pool.ran if 'alone' not in str(c.out)]
    assert ran == [('crossing', 'filter', 0), ('crossing', 'filter', 1)]  # rules reused
    assert [(r.condition['traffic'], r.seed, r.value('makespan_s')) for r in fleets] == [
        ('rules', 0, 5.0), ('rules', 1, 5.0), ('filter', 0, 10.0), ('filter', 1, 11.0)]
    assert sorted((r.condition['robot'], r.seed) for r in alone) == [
        ('ugv0', 0), ('ugv0', 1), ('ugv1', 0), ('ugv1', 1)]
    pool.ran.clear()
    _, none = scheme_runs(pool, ['crossing'], limit=4.0, reuse=made, alone=False)
    assert none == [] and len(pool.ran) == 4  # another limit: nothing reused, no one alone
