"""A run's camera array: --cameras KxL or the world's cameras, as node parameters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ispace_bringup.camera_array import (
    CameraSpecError,
    array_parameters,
    parse_spec,
    workspace_picture,
)
from ispace_common.camera_array import load_calibration
from ispace_sim.world import load_world, parse_world


def test_cameras_flag_writes_the_calibration_and_both_nodes_parameters(tmp_path: Path) -> None:
    world = load_world('default')
    assert array_parameters(None, world, tmp_path) is None  # one camera
    camera, perception = array_parameters('3x2', world, tmp_path)
    array = load_calibration(camera['calibration'])
    assert Path(camera['calibration']) == (tmp_path / 'cameras.yaml').resolve()
    assert perception['calibration'] == camera['calibration']
    assert len(array.views) == 6 and array.tiled_size == (960, 480)
    assert perception['grid_resolution'] == pytest.approx(
        max(v.resolution() for v in array.views), abs=1e-9)
    frame = np.full((480, 960, 3), 200, np.uint8)
    picture = workspace_picture(frame, camera['calibration'], world,
                                perception['grid_resolution'])
    assert picture.shape[:2] == (round(3.0 / perception['grid_resolution']),
                                 round(4.0 / perception['grid_resolution']))
    assert (picture == 200).all()  # every cell seen by a view
    own = parse_world({'workspace': {'width': 4.0, 'height': 3.0},
                       'cameras': {'grid': [2, 2], 'overlap': 0.3}})
    camera, _ = array_parameters(None, own, tmp_path / 'own')
    assert load_calibration(camera['calibration']) == own.cameras


@pytest.mark.parametrize('spec', ['2', '0x2', '2x9', 'axb', '2x2x2'])
def test_a_bad_cameras_flag_is_refused_naming_it(spec: str) -> None:
    with pytest.raises(CameraSpecError, match='--cameras'):
        parse_spec(spec)
    assert parse_spec(' 2X3 ') == (2, 3)
