"""``ispace calibrate``: a tilted, distorted sim camera calibrated from its own board frames.

The camera of the checks: 1280 x 960, 20 degrees of tilt, k1 = -0.25, with noise, blur,
vignetting and flicker; the calibration is checked against the camera model the sim renders
with, which the calibration never sees.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from ispace_bringup.config import RunConfig
from ispace_bringup.system import run
from ispace_camera.calibrate_cli import sim_frames
from ispace_camera.calibration import BoardSpec
from ispace_camera.perspective import render_camera
from ispace_camera.render import RenderConfig
from ispace_common.calibration import load_calibration_file
from ispace_perception.tags import ToFloor, tag_detector, tag_poses
from ispace_sim.world import World, load_world, world_path

ISPACE = str(Path(sys.executable).parent / 'ispace')
# the module's tests share one calibration: one worker runs them all
pytestmark = pytest.mark.xdist_group('calibrate')
CAMERA = {'width_px': 1280, 'height_px': 960, 'position': [2.0, 0.41, 3.0],
          'look_at': [2.0, 1.5], 'fov_deg': 75.0, 'distortion': [-0.25, 0.05, 0.0, 0.0, 0.0],
          'noise': 3.0, 'blur_px': 0.8, 'vignetting': 0.2, 'exposure_flicker': 0.05}


def _world(tmp_path: Path) -> Path:
    """The default world seen by the tilted camera, its robot carrying a tag."""
    doc = yaml.safe_load(world_path('default').read_text())
    doc['camera'] = CAMERA
    doc['markers'] = 'aruco_4x4_50'
    path = tmp_path / 'tilted.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def _calibrate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([ISPACE, 'calibrate', *args], capture_output=True, text=True,
                          timeout=300)


def _floor_errors(cal_file: Path, world_file: Path, z: float) -> np.ndarray:
    """[m] between map points and where the calibration puts their true pixels."""
    model = load_world(world_file).camera.model
    cal = load_calibration_file(cal_file)
    rng = np.random.default_rng(5)
    pts = np.column_stack([rng.uniform(0, 4, 400), rng.uniform(0, 3, 400), np.full(400, z)])
    back = cal.to_plane(model.project(pts), z)
    return np.hypot(*(back - pts[:, :2]).T)


@pytest.fixture(scope='module')
def calibrated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp('calibrate')
    world = _world(tmp)
    out = tmp / 'cal.yaml'
    done = _calibrate('--world', str(world), '--out', str(out))
    assert done.returncode == 0, done.stderr
    assert 'RMS reprojection' in done.stdout
    return world, out


def test_the_sim_camera_is_calibrated_to_a_fraction_of_a_pixel_and_a_millimetre(
        calibrated: tuple[Path, Path]) -> None:
    world, out = calibrated
    cal = load_calibration_file(out)
    assert (cal.width_px, cal.height_px) == (1280, 960) and cal.views >= 15
    assert cal.rms_px <= 0.5
    for z in (0.0, cal.marker_height):  # the floor and the markers' plane
        err = _floor_errors(out, world, z)
        assert math.sqrt(np.mean(err ** 2)) <= 0.005, (z, err.max())  # [m] RMS
    doc = yaml.safe_load(out.read_text())
    assert {'camera_matrix', 'distortion', 'floor_homography', 'marker_homography',
            'cell_size', 'rms_px'} <= set(doc)
    assert doc['cell_size'] == pytest.approx(4.0 / 320)


def _twelve_tagged(kind: str, tmp_path: Path) -> World:
    """The tilted camera's workspace, empty but for twelve robots carrying ``kind`` tags."""
    doc = yaml.safe_load(_world(tmp_path).read_text())
    doc['markers'] = kind
    doc['obstacles'] = []
    doc['robots'] = [{'id': f'ugv{k}', 'marker_id': k, 'start': [0.5 + i, 0.5 + j, 0.0]}
                     for k, (j, i) in enumerate((j, i) for j in range(3) for i in range(4))]
    path = tmp_path / f'{kind}.yaml'
    path.write_text(yaml.safe_dump(doc))
    return load_world(path)


def _assert_tags_give_the_poses(world: World, to_floor: ToFloor, seed: int) -> None:
    """Tags give the poses of 204 random poses (12 robots, 17 frames) through the camera.

    Noise, blur and flicker on: every id found in every frame, none confused; position and
    heading within 1 cm and 1 degree RMS.
    """
    spec = world.camera
    assert spec is not None
    config = RenderConfig(width_px=1280, height_px=960, noise_std=spec.noise,
                          blur_sigma=spec.blur_px)
    detector = tag_detector(world.markers)
    rng = np.random.default_rng(seed)
    errors, headings = [], []
    for _ in range(17):
        poses = {r.id: (r.start[0] + rng.uniform(-0.3, 0.3), r.start[1] + rng.uniform(-0.3, 0.3),
                        rng.uniform(-math.pi, math.pi)) for r in world.robots}
        grey = cv2.cvtColor(render_camera(world, spec, poses, config=config, rng=rng),
                            cv2.COLOR_BGR2GRAY)
        found = tag_poses(grey, detector, to_floor)
        assert set(found) == {r.marker_id for r in world.robots}
        for r in world.robots:
            x, y, theta = poses[r.id]
            gx, gy, gt = found[r.marker_id]
            errors.append(math.hypot(gx - x, gy - y))
            headings.append((gt - theta + math.pi) % (2 * math.pi) - math.pi)
    assert math.sqrt(np.mean(np.square(errors))) <= 0.01  # [m] RMS
    assert math.degrees(math.sqrt(np.mean(np.square(headings)))) <= 1.0  # RMS


@pytest.mark.parametrize('kind', ['aruco_4x4_50', 'apriltag_36h11'])
def test_twelve_tagged_robots_are_found_through_the_true_lens(kind: str,
                                                                tmp_path: Path) -> None:
    world = _twelve_tagged(kind, tmp_path)
    assert world.camera is not None
    model = world.camera.model
    assert model.tilt_deg == pytest.approx(20.0, abs=0.1)
    _assert_tags_give_the_poses(world, lambda c: model.to_plane(c, 0.10), seed=28)


def test_tags_through_the_calibrated_camera_give_the_poses(
        calibrated: tuple[Path, Path], tmp_path: Path) -> None:
    cal = load_calibration_file(calibrated[1])
    _assert_tags_give_the_poses(_twelve_tagged('aruco_4x4_50', tmp_path),
                                lambda c: cal.to_plane(c, cal.marker_height), seed=17)


def test_a_real_camera_s_images_calibrate_the_same_way(tmp_path: Path) -> None:
    world_file = _world(tmp_path)
    world = load_world(world_file)
    views, floors = sim_frames(world, world.camera, BoardSpec(), views=14, seed=3)
    folder = tmp_path / 'frames'
    folder.mkdir()
    for i, frame in enumerate(views):
        cv2.imwrite(str(folder / f'view_{i:02d}.png'), frame)
    frame, (x, y, yaw) = floors[0]
    cv2.imwrite(str(folder / 'floor.png'), frame)
    out = tmp_path / 'real.yaml'
    done = _calibrate('--images', str(folder), '--floor-pose', str(x), str(y), str(yaw),
                      '--out', str(out))
    assert done.returncode == 0, done.stderr
    assert load_calibration_file(out).rms_px <= 0.5
    err = _floor_errors(out, world_file, 0.0)  # one board on the floor: less exact far off
    assert math.sqrt(np.mean(err ** 2)) <= 0.015


def test_bad_calibrations_exit_2_with_the_reason(tmp_path: Path) -> None:
    out = tmp_path / 'cal.yaml'
    done = _calibrate('--world', 'default', '--out', str(out))
    assert done.returncode == 2 and 'no camera:' in done.stderr and not out.exists()
    world = _world(tmp_path)
    done = _calibrate('--world', str(world), '--out', str(out), '--views', '5')
    assert done.returncode == 2 and '5 usable board views of 5' in done.stderr
    out.write_text('mine')
    done = _calibrate('--world', str(world), '--out', str(out))
    assert done.returncode == 2 and '--overwrite' in done.stderr
    assert out.read_text() == 'mine'
    empty = tmp_path / 'empty'
    empty.mkdir()
    cv2.imwrite(str(empty / 'floor.png'), np.full((960, 1280), 128, np.uint8))
    done = _calibrate('--images', str(empty), '--floor-pose', '2', '1.5', '0', '--out',
                      str(tmp_path / 'x.yaml'))
    assert done.returncode == 2 and '0 usable board views of 0' in done.stderr
    done = _calibrate('--world', str(world), '--board', 'chess:7x5', '--out',
                      str(tmp_path / 'y.yaml'))
    assert done.returncode == 2 and 'charuco:COLSxROWS' in done.stderr


def test_the_loop_through_the_calibrated_camera_arrives_on_its_ideal_path(
        calibrated: tuple[Path, Path], tmp_path: Path) -> None:
    # default, seen by the tilted, distorted, noisy camera, at 0.3 s of delay: perception maps
    # every frame onto the floor through the calibration ispace calibrate made of it
    world, cal = calibrated
    s = run(RunConfig(world=str(world), calibration=cal, uplink_delay=0.15,
                      downlink_delay=0.15, seed=4, out=tmp_path / 'run'), log=lambda m: None)
    assert s['reached'] and s['collisions'] == 0, s
    assert s['max_error_cm'] <= 3.0, s
    print('calibrated loop:', {k: s[k] for k in ('max_error_cm', 'mean_error_cm',
                                                  'min_clearance_cm', 'total_time_s')})
    assert s['calibration'] == str(cal)
    # the pictures are the floor grid's, not the tilted frame
    overhead = cv2.imread(str(tmp_path / 'run' / 'overhead.png'))
    assert overhead.shape[:2] == (240, 320)


def test_a_run_refuses_a_lens_it_cannot_read(calibrated: tuple[Path, Path],
                                             tmp_path: Path) -> None:
    world, cal = calibrated
    larger = yaml.safe_load(world.read_text())
    larger['camera'].update(width_px=1600, height_px=1200)
    other = tmp_path / 'larger.yaml'
    other.write_text(yaml.safe_dump(larger))
    refusals = [
        (['--world', str(world)], 'ispace calibrate --world'),
        (['--world', str(world), '--calibration', str(cal), '--cameras', '2x2'],
         'not with --cameras'),
        (['--world', 'default', '--calibration', str(cal)],
         'perception reads disc markers on the ideal top-down camera only'),
        (['--world', str(other), '--calibration', str(cal)],
         "it is of a 1280 x 960 px camera, the world's sends 1600 x 1200"),
        (['--world', str(world), '--calibration', str(world)], "not a camera's calibration"),
        (['--world', str(world), '--calibration', str(tmp_path / 'none.yaml')], 'cannot read'),
    ]
    for args, text in refusals:
        done = subprocess.run([ISPACE, 'run', *args, '--out', str(tmp_path / 'o')],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and text in done.stderr, (args, done.stderr)
        assert not (tmp_path / 'o').exists()
