"""Parameter files: rcl's node-name matching with wildcards."""

from pathlib import Path

import pytest
from ispace_bringup.params_file import ParamsFileError, load_params_file, params_for


def test_names_wildcards_and_nesting(tmp_path: Path) -> None:
    f = tmp_path / 'p.yaml'
    f.write_text(
        '/**:\n  ros__parameters:\n    use_sim_time: true\n'
        '/ugv0/control:\n  ros__parameters:\n    alpha: 0.2\n    gsm: {gain: 0.5}\n'
        '/*/planner:\n  ros__parameters:\n    method: sor\n'
        'camera:\n  ros__parameters:\n    rate: 30.0\n')
    entries = load_params_file(f)
    assert params_for(entries, '/ugv0/control') == {
        'use_sim_time': True, 'alpha': 0.2, 'gsm.gain': 0.5}
    assert params_for(entries, '/ugv0/planner')['method'] == 'sor'
    assert 'method' not in params_for(entries, '/a/b/planner')
    assert params_for(entries, '/camera') == {'use_sim_time': True, 'rate': 30.0}


def test_entry_without_ros_parameters_is_refused(tmp_path: Path) -> None:
    f = tmp_path / 'p.yaml'
    f.write_text('/control:\n  alpha: 0.2\n')
    with pytest.raises(ParamsFileError, match='/control: needs a ros__parameters'):
        load_params_file(f)
