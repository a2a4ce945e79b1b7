"""Run options -> world and node parameters; what a run refuses before any node starts."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from ispace_bringup.config import RunConfig, RunError, prepare_world, with_world_camera
from ispace_bringup.run_parameters import node_parameters
from ispace_bringup.system import run
from ispace_sim.world import load_world, world_path


def _world(tmp_path: Path, robots: int) -> Path:
    doc = yaml.safe_load(world_path('default').read_text())
    first = doc['robots'][0]
    doc['robots'] = [dict(first, id=f'ugv{k}', marker_id=k, start=[0.4 + 0.5 * k, 0.3, 0.0],
                          goal=[0.4 + 0.5 * k, 2.7]) for k in range(robots)]
    path = tmp_path / f'robots{robots}.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_the_robot_comes_from_the_world_with_the_runs_start_and_goal(tmp_path: Path) -> None:
    assert 'robot_id' not in {f.name for f in dataclasses.fields(RunConfig)}
    config = RunConfig(goal=(3.0, 2.0), start=(0.4, 0.6, 1.5))
    world, path = prepare_world(config, tmp_path)
    assert path == tmp_path / 'world.yaml'
    robot = world.robots[0]
    assert robot.id == 'ugv0' and robot.goal == (3.0, 2.0) and robot.start == (0.4, 0.6, 1.5)


def test_a_world_without_a_robot_is_refused(tmp_path: Path) -> None:
    config = RunConfig(world=str(_world(tmp_path, 0)), out=tmp_path / 'out')
    with pytest.raises(RunError, match='no robot'):
        run(config, log=lambda s: None)
    assert not (tmp_path / 'out' / 'trajectory.csv').exists()


def test_every_robot_of_a_world_gets_an_nc_of_its_own(tmp_path: Path) -> None:
    config = RunConfig(world=str(_world(tmp_path, 3)), sensing_radius=0.8, start_jitter=0.02,
                       seed=4)
    world, world_file = prepare_world(config, tmp_path)
    params = node_parameters(config, world_file)
    for k, robot in enumerate(world.robots):
        assert params[f'/ugv{k}/perception']['marker_id'] == k
        assert params[f'/ugv{k}/perception']['sensing_radius'] == 0.8
        assert params[f'/ugv{k}/uplink']['output_topic'].startswith(f'/ugv{k}/nc/')
        assert np.hypot(robot.start[0] - (0.4 + 0.5 * k), robot.start[1] - 0.3) <= 0.02
    assert len({r.start for r in world.robots}) == 3  # each robot its own jitter
    assert 'robot_radii' not in params['/ugv0/perception']  # one size: every robot's own


def test_the_traffic_scheme_reaches_every_planner_and_control(tmp_path: Path) -> None:
    doc = yaml.safe_load(_world(tmp_path, 3).read_text())
    doc['robots'][1]['body_radius'] = 0.16
    path = tmp_path / 'sizes.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    config = RunConfig(world=str(path), traffic='filter')
    _, world_file = prepare_world(config, tmp_path)
    params = node_parameters(config, world_file)
    for k, radius in enumerate((0.12, 0.16, 0.12)):
        assert params[f'/ugv{k}/planner']['traffic'] == 'filter'
        assert params[f'/ugv{k}/control']['traffic'] == 'filter'
        assert params[f'/ugv{k}/control']['body_radius'] == radius  # the filter's own size
    assert node_parameters(RunConfig(world=str(path)), world_file)[
        '/ugv0/control']['traffic'] == 'rules'
    with pytest.raises(RunError, match='--traffic'):
        RunConfig(traffic='ballet')


def test_each_perception_knows_the_others_sizes(tmp_path: Path) -> None:
    doc = yaml.safe_load(_world(tmp_path, 3).read_text())
    doc['robots'][2]['body_radius'] = 0.16
    doc['robots'][2]['goal'] = [1.4, 2.6]
    path = tmp_path / 'sizes.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    config = RunConfig(world=str(path))
    _, world_file = prepare_world(config, tmp_path)
    params = node_parameters(config, world_file)
    for k in range(3):  # by marker id (here 0, 1, 2)
        assert params[f'/ugv{k}/perception']['robot_radii'] == [0.12, 0.12, 0.16]


@pytest.mark.parametrize(('change', 'words'), [
    ({'marker_id': 0}, ['robots[1].marker_id', 'ugv1 has marker 0, as ugv0 has']),
    ({'start': [0.5, 0.4, 0.0]}, ['robots[1].start', 'ugv1 starts inside ugv0']),
    ({'start': [1.3, 1.0, 0.0]}, ['robots[1].start', 'ugv1 starts inside obstacles[0]']),
])
def test_the_command_line_exits_2_on_robots_that_cannot_run_together(
        tmp_path: Path, change: dict[str, object], words: list[str]) -> None:
    doc = yaml.safe_load(_world(tmp_path, 2).read_text())
    doc['robots'][1].update(change, goal=[3.5, 0.5])
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(doc))
    ispace = str(Path(sys.executable).parent / 'ispace')
    result = subprocess.run([ispace, 'run', '--world', str(path), '--out',
                             str(tmp_path / 'out')], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result
    for word in words:
        assert word in result.stderr
    assert not (tmp_path / 'out').exists()


def test_the_start_jitter_follows_the_seed_within_its_radius(tmp_path: Path) -> None:
    def start(seed: int, name: str, jitter: float = 0.02) -> tuple[float, float, float]:
        config = RunConfig(start=(1.0, 1.0, 0.5), start_jitter=jitter, seed=seed,
                           camera_noise=4.0)
        (tmp_path / name).mkdir()
        world, _ = prepare_world(config, tmp_path / name)
        return world.robots[0].start

    starts = [start(seed, f's{seed}') for seed in range(8)]
    assert start(3, 'again') == starts[3]  # the same seed: the same start
    assert len(set(starts)) == 8  # different seeds: different starts
    offsets = [np.hypot(x - 1.0, y - 1.0) for x, y, _ in starts]
    assert max(offsets) <= 0.02 and max(offsets) > 0.005
    assert all(theta == 0.5 for _, _, theta in starts)  # the heading is kept
    assert start(3, 'none', jitter=0.0) == (1.0, 1.0, 0.5)
    config = RunConfig(seed=5, camera_noise=4.0)
    _, world_file = prepare_world(config, tmp_path)
    camera = node_parameters(config, world_file)['/camera']
    assert (camera['noise_std'], camera['seed']) == (4.0, 5)


def test_a_goal_outside_the_workspace_is_refused(tmp_path: Path) -> None:
    with pytest.raises(RunError, match='outside'):
        prepare_world(RunConfig(goal=(9.0, 1.0)), tmp_path)


def test_a_parameter_file_changes_any_parameter_but_those_the_run_sets(tmp_path: Path) -> None:
    file = tmp_path / 'p.yaml'
    file.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n'
                    '/*/planner:\n  ros__parameters:\n    occupied_threshold: 80\n'
                    '/ugv0/uplink:\n  ros__parameters:\n    input_topic: /elsewhere\n'
                    '    queue_limit: 7\n')
    config = RunConfig(params_file=file, uplink_delay=0.1)
    _, world_file = prepare_world(config, tmp_path)
    params = node_parameters(config, world_file)
    assert params['/ugv0/planner']['occupied_threshold'] == 80
    assert params['/ugv0/uplink']['queue_limit'] == 7
    assert params['/ugv0/uplink']['input_topic'] == '/camera/image_raw/compressed'
    assert all(p['use_sim_time'] is False for name, p in params.items() if name != '/sim')


def test_controls_watchdog_model_follows_the_sims_from_a_parameter_file(tmp_path: Path) -> None:
    file = tmp_path / 'p.yaml'
    file.write_text('/sim:\n  ros__parameters:\n    cmd_timeout: 0.8\n')
    _, world_file = prepare_world(RunConfig(), tmp_path)
    assert node_parameters(RunConfig(params_file=file), world_file)['/ugv0/control'][
        'cmd_timeout'] == 0.8
    file.write_text(file.read_text() + '/ugv0/control:\n  ros__parameters:\n'
                    '    cmd_timeout: 0.6\n')
    assert node_parameters(RunConfig(params_file=file), world_file)['/ugv0/control'][
        'cmd_timeout'] == 0.6  # control's own setting wins


def test_playout_covers_the_worst_delay_of_the_links() -> None:
    assert RunConfig().playout() == 0.0
    assert RunConfig(uplink_delay=0.2, downlink_delay=0.3, jitter=0.1).playout() == (
        pytest.approx(0.75))
    assert RunConfig(uplink_delay=0.2, stamped_commands=False).playout() == 0.0
    assert RunConfig(uplink_delay=0.2, command_latency=1.0).playout() == 1.0


def test_two_goals_a_parked_robot_would_keep_covered_are_refused(tmp_path: Path) -> None:
    doc = yaml.safe_load(_world(tmp_path, 2).read_text())
    doc['robots'][1]['goal'] = [0.4 + 0.3, 2.7]  # 0.30 m: the bodies fit, a yield would not end
    path = tmp_path / 'close.yaml'
    path.write_text(yaml.safe_dump(doc))
    config = RunConfig(world=str(path))
    _, world_file = prepare_world(config, tmp_path)  # the bodies alone fit
    with pytest.raises(RunError, match=r'goals of ugv0 and ugv1 are 0\.300 m apart'):
        node_parameters(config, world_file)
    doc['robots'][1]['goal'] = [0.4 + 0.5, 2.7]
    path.write_text(yaml.safe_dump(doc))
    (tmp_path / 'far').mkdir()
    _, world_file = prepare_world(config, tmp_path / 'far')
    assert '/ugv1/planner' in node_parameters(config, world_file)


def test_a_world_with_a_lens_needs_tags_and_a_calibration(tmp_path: Path) -> None:
    doc = yaml.safe_load(_world(tmp_path, 1).read_text())
    doc['camera'] = {'width_px': 1280, 'height_px': 960, 'position': [2.0, 0.4, 3.0],
                     'look_at': [2.0, 1.5], 'fov_deg': 75.0, 'distortion': [-0.2, 0, 0, 0, 0],
                     'rate_hz': 10.0, 'noise': 2.0}
    path = tmp_path / 'lens.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(RunError, match=r'markers discs: .*: give the world markers: '
                                       r'aruco_4x4_50 or apriltag_36h11, and run it with '
                                       r'--calibration'):
        prepare_world(RunConfig(world=str(path)), tmp_path)
    doc['markers'] = 'aruco_4x4_50'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(RunError, match=r'camera:, tilted 20\.1 deg, distorted, 1280 x 960 px\) '
                                       r'needs a calibration .* ispace calibrate --world'):
        prepare_world(RunConfig(world=str(path)), tmp_path)
    # the world's camera sets the camera node; --camera-rate and --camera-noise win
    world = load_world(path)
    assert with_world_camera(RunConfig(), world).camera_hz == 10.0
    assert with_world_camera(RunConfig(), world).camera_noise_std == 2.0
    given = with_world_camera(RunConfig(camera_rate=4.0, camera_noise=0.0), world)
    assert (given.camera_hz, given.camera_noise_std) == (4.0, 0.0)
    assert with_world_camera(RunConfig(), load_world('default')).camera_hz == 5.0


def test_a_world_of_tagged_robots_on_the_ideal_camera_gives_perception_its_family(
        tmp_path: Path) -> None:
    doc = yaml.safe_load(_world(tmp_path, 1).read_text())
    doc['markers'] = 'aruco_4x4_50'
    doc['robots'][0]['body_radius'] = 0.5  # a plate the ideal camera resolves
    doc['robots'][0]['start'] = [0.6, 0.6, 0.0]
    doc['obstacles'] = []
    path = tmp_path / 'tags.yaml'
    path.write_text(yaml.safe_dump(doc))
    config = RunConfig(world=str(path))
    _, world_file = prepare_world(config, tmp_path)
    params = node_parameters(config, world_file)
    assert params['/ugv0/perception']['markers'] == 'aruco_4x4_50'
    # an array of ideal views reads tags too (each view resolves the plate)
    prepare_world(dataclasses.replace(config, cameras='2x2'), tmp_path)
    # but it does not replace a world's lens
    doc['camera'] = {'width_px': 1280, 'height_px': 960, 'position': [2.0, 1.5, 3.0],
                     'look_at': [2.0, 1.5], 'fov_deg': 75.0}
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(RunError, match='--cameras: an array of ideal top-down views'):
        prepare_world(dataclasses.replace(config, cameras='2x2'), tmp_path)
