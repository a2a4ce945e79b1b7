"""The whole loop through a 2 x 2 camera array (`ispace run --cameras 2x2`), paper Sec. VII.

The camera renders four overlapping 320 x 240 views and tiles them into one stream; each
NC's perception warps each view's edges into one workspace grid and ORs them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import yaml
from ispace_bringup.system import RunConfig, run
from ispace_sim.world import world_path


def test_a_robot_crosses_the_seams_of_a_2x2_array_and_arrives(tmp_path: Path) -> None:
    s = run(RunConfig(world='default', cameras='2x2', camera_noise=4.0, start_jitter=0.02,
                      seed=3, out=tmp_path / 'run'), log=lambda m: None)
    assert s['reached'] and s['collisions'] == 0, s
    assert s['cameras'] == '2x2' and s['min_clearance_cm'] >= 2.0, s
    assert s['max_error_cm'] < 5.0, s
    calibration = yaml.safe_load((tmp_path / 'run' / 'cameras.yaml').read_text())
    assert len(calibration['views']) == 4
    # the pictures are the fused workspace on the edge map's grid, not the tiled views
    overhead = cv2.imread(str(tmp_path / 'run' / 'overhead.png'))
    assert abs(overhead.shape[1] / overhead.shape[0] - 4 / 3) < 0.01
    assert overhead.shape[1] > 2 * 320 * 0.8  # finer than one 320 px camera
    # start (0.45, 0.45) and goal (3.5, 2.55) lie in opposite views: both seams crossed
    xy = np.loadtxt(tmp_path / 'run' / 'trajectory.csv', delimiter=',', skiprows=1,
                    usecols=(1, 2))
    assert xy[:, 0].min() < 1.5 and xy[:, 0].max() > 2.5
    assert xy[:, 1].min() < 1.0 and xy[:, 1].max() > 2.0


def test_tagged_robots_through_a_world_s_array_arrive(tmp_path: Path) -> None:
    doc = yaml.safe_load(world_path('default').read_text())
    doc['markers'] = 'aruco_4x4_50'
    doc['cameras'] = {'grid': [2, 2]}  # the views resolve the plates the one camera cannot
    (tmp_path / 'tags.yaml').write_text(yaml.safe_dump(doc))
    s = run(RunConfig(world=str(tmp_path / 'tags.yaml'), uplink_delay=0.15,
                      downlink_delay=0.15, out=tmp_path / 'run'), log=lambda m: None)
    assert s['reached'] and s['collisions'] == 0, s
    assert s['min_clearance_cm'] >= 2.0 and s['max_error_cm'] < 5.0, s


def test_a_bad_cameras_flag_exits_2_naming_it(tmp_path: Path) -> None:
    ispace = str(Path(sys.executable).parent / 'ispace')
    result = subprocess.run([ispace, 'run', '--cameras', '2x', '--out', str(tmp_path / 'o')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and '--cameras' in result.stderr, result
    assert not (tmp_path / 'o' / 'cameras.yaml').exists()
