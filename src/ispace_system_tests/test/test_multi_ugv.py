"""Several UGVs, each with its own NC, in one workspace (paper Sec. VI.F, Figs. 27 to 29).

Each NC sees the others in its edge map and, with their marker ids, applies the planner's
traffic rules (``ispace_planner.right_of_way``): the other robots as discs swept along their
motion, pass on the right, and a yield waypoint when another robot stands on the goal. The
antipodal worlds are the cases a plain harmonic field cannot do: in a swap and in
``antipodal4`` every goal is another robot's start (phi ~ 1 at every goal), and their exact
symmetry puts a saddle on every straight path. Lockstep runs, a few seeds with camera noise
and start jitter.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from ispace_bringup.system import RunConfig, run
from ispace_evaluation.metrics import obstacle_distance
from ispace_sim.world import parse_world

BODY_RADIUS = 0.12  # [m] of every robot in the antipodal worlds
D_M_FLOOR_CM = 100 * (2 * BODY_RADIUS + 0.05)  # 2 R + 5 cm
TIME_LIMIT = 60.0  # [s] of sim time (the runs below take 10 to 30 s)


def _run(tmp_path: Path, world: str, seed: int, **kw: object) -> dict:
    noisy = {'camera_noise': 4.0, 'start_jitter': 0.02} if seed else {}
    config = RunConfig(world=world, seed=seed, time_limit=TIME_LIMIT,
                       out=tmp_path / f'{world}_{seed}', **noisy, **kw)  # type: ignore[arg-type]
    return run(config, log=lambda s: None)


def _assert_all_arrived_clear(s: dict, n: int) -> None:
    robots = s['robots']
    assert len(robots) == n
    assert s['all_arrived'] and s['arrived'] == n, {k: r['reason'] for k, r in robots.items()}
    assert s['robot_collisions'] == 0 and s['obstacle_collisions'] == 0, s
    assert s['collisions'] == 0
    assert all(r['reached'] and r['collisions'] == 0 for r in robots.values())
    assert s['min_robot_distance_cm'] >= D_M_FLOOR_CM, s['min_robot_distance_cm']
    assert s['makespan_s'] is not None and s['makespan_s'] <= TIME_LIMIT


@pytest.mark.parametrize(('world', 'n', 'seed'), [('antipodal2', 2, 1), ('antipodal4', 4, 2)])
def test_swaps_where_every_goal_is_another_start_arrive(tmp_path: Path, world: str, n: int,
                                                        seed: int) -> None:
    _assert_all_arrived_clear(_run(tmp_path, world, seed), n)


@pytest.mark.parametrize(('uplink_delay', 'seed'), [(0.0, 0), (0.3, 1)])
def test_antipodal5_arrives_without_contact_and_keeps_its_distance(
        tmp_path: Path, uplink_delay: float, seed: int) -> None:
    """At 0.3 s the others are seen where they were 0.3 s ago (27 cm closing head-on)."""
    s = _run(tmp_path, 'antipodal5', seed, uplink_delay=uplink_delay)
    _assert_all_arrived_clear(s, 5)
    assert (tmp_path / f'antipodal5_{seed}' / 'min_distance.csv').is_file()
    for r in s['robots'].values():  # every NC's own commands, each through its own links
        latency = r['capture_to_command_ms']
        assert latency['n'] > 0 and latency['p50'] >= 1000 * uplink_delay, latency
        # and its own nodes' figures: frames, solves, the links' drops
        assert r['frames_processed'] > 0 and r['planner_skipped_maps'] is not None, r
        assert r['dropped_downlink'] == 0 and 'n' in r['frame_latency_ms'], r
    assert s['robots']['ugv0']['frame_latency_ms'] == s['frame_latency_ms']  # the driven one's
    assert s['dropped_uplink'] == sum(r['dropped_uplink'] for r in s['robots'].values())



@pytest.mark.parametrize(('world', 'n', 'uplink_delay', 'seed'),
                         [('antipodal5', 5, 0.3, 1), ('corridor2', 2, 0.0, 2)])
def test_the_safety_filter_brings_every_robot_through_without_contact(
        tmp_path: Path, world: str, n: int, uplink_delay: float, seed: int) -> None:
    """--traffic filter: the field on the static workspace, the barriers on the command.

    antipodal5 meets at the centre (the group circulates); corridor2's one gap takes one
    UGV at a time (the barriers hold them apart, the workspace's keeps them off the walls).
    """
    s = _run(tmp_path, world, seed, uplink_delay=uplink_delay, traffic='filter')
    assert s['traffic'] == 'filter'
    _assert_all_arrived_clear(s, n)
    if world == 'antipodal5':  # open floor: the robots moving about leave the field as it
        solves = s['planner_solves']  # was for many maps (with rules: none, they are in it)
        assert solves['unchanged'] > 0.3 * sum(solves.values()), solves

def _random_world(seed: int, robots: int) -> dict:
    """A 4 m x 3 m floor with 1 to 3 random obstacles and ``robots`` random starts and goals.

    Starts (and goals) 0.55 m apart, 0.3 m clear of every obstacle and wall, each goal 1 m
    or more from its start.
    """
    rng = np.random.default_rng(seed)
    obstacles = [{'type': 'circle', 'radius': float(rng.uniform(0.1, 0.3)), 'color': 'blue',
                  'center': [float(rng.uniform(0.8, 3.2)), float(rng.uniform(0.8, 2.2))]}
                 for _ in range(int(rng.integers(1, 4)))]
    doc: dict = {'workspace': {'width': 4.0, 'height': 3.0}, 'obstacles': obstacles}
    floor = parse_world(doc)
    starts: list[tuple[float, float]] = []
    goals: list[tuple[float, float]] = []
    while len(goals) < robots:
        p = (float(rng.uniform(0.3, 3.7)), float(rng.uniform(0.3, 2.7)))
        if obstacle_distance(np.array([p]), floor)[0] < 0.3:
            continue
        if len(starts) < robots:
            if all(np.hypot(p[0] - q[0], p[1] - q[1]) >= 0.55 for q in starts):
                starts.append(p)
        elif (all(np.hypot(p[0] - q[0], p[1] - q[1]) >= 0.55 for q in goals)
              and np.hypot(p[0] - starts[len(goals)][0], p[1] - starts[len(goals)][1]) >= 1.0):
            goals.append(p)
    doc['robots'] = [{'id': f'ugv{k}', 'marker_id': k, 'goal': list(g),
                      'start': [s[0], s[1], float(rng.uniform(-3.1, 3.1))]}
                     for k, (s, g) in enumerate(zip(starts, goals, strict=True))]
    return doc


@pytest.mark.parametrize('seed', [11])
def test_three_ugvs_on_a_random_floor_arrive_without_contact(tmp_path: Path,
                                                             seed: int) -> None:
    path = tmp_path / f'random{seed}.yaml'
    path.write_text(yaml.safe_dump(_random_world(seed, 3)))
    s = _run(tmp_path, str(path), seed)
    robots = s['robots']
    assert s['all_arrived'] and s['collisions'] == 0, {k: r['reason'] for k, r in robots.items()}
    assert s['min_robot_distance_cm'] > 100 * 2 * BODY_RADIUS  # never touching
