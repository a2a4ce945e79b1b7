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

import pytest
from ispace_bringup.system import RunConfig, run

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
