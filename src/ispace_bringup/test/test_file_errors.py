"""Bad input files and taken outputs, as a user meets them on the ``ispace`` command line.

Each case: exit status 2, one message on standard error naming the file and the problem,
and nothing written or overwritten (no results folder appears, no file changes). The many
cases of one kind run through ``cli.main`` in this process (fast); one case of each kind
runs ``ispace`` as a subprocess, for the exit status a shell sees.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import Twist
from ispace_bag.writer import BagWriter
from ispace_bringup.cli import main
from ispace_common.qos import COMMAND_QOS
from rclpy.serialization import serialize_message

pytestmark = pytest.mark.host

ISPACE = str(Path(sys.executable).parent / 'ispace')
DOMAIN = '62'
GOOD_WORLD = {
    'workspace': {'width': 4.0, 'height': 3.0},
    'obstacles': [{'type': 'circle', 'center': [2.0, 1.5], 'radius': 0.2, 'color': 'red'}],
    'robots': [{'id': 'ugv0', 'start': [0.5, 0.5, 0.0], 'goal': [3.5, 2.5]}],
}


def _ispace(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, 'ROS_DOMAIN_ID': DOMAIN, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    return subprocess.run([ISPACE, *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def _main(*args: str) -> subprocess.CompletedProcess[str]:
    """``ispace ARGS`` run by ``cli.main`` in this process, as a CompletedProcess."""
    out, err = io.StringIO(), io.StringIO()
    code: object = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(list(args))
        except SystemExit as exc:
            code = exc.code
    return subprocess.CompletedProcess(['ispace', *args], code, out.getvalue(), err.getvalue())


def _refused(res: subprocess.CompletedProcess[str], *texts: str) -> None:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert res.stderr.startswith('error: '), res.stderr
    assert 'Traceback' not in res.stderr, res.stderr
    for text in texts:
        assert text in res.stderr, (text, res.stderr)


def _tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` with its bytes (what 'nothing overwritten' compares)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob('*'))
            if p.is_file()}


def _with(doc: dict, path: tuple, value: object) -> dict:
    doc = yaml.safe_load(yaml.safe_dump(doc))
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


_DELETE = object()
_RANDOM = np.random.default_rng(3).integers(0, 256, 2000, dtype=np.uint8).tobytes()
WORLD_CASES = {
    'syntax_error': ('workspace: {width: 4.0, height: 3.0\nrobots: [', 'cannot read'),
    'random_bytes': (_RANDOM, 'cannot read'),
    'empty_file': ('', 'workspace: missing'),
    'not_a_mapping': ('- 1\n- 2\n', 'expected a mapping'),
    'missing_workspace': (_with(GOOD_WORLD, ('workspace',), _DELETE), 'workspace: missing'),
    'width_is_a_string': (_with(GOOD_WORLD, ('workspace', 'width'), 'four'),
                          'workspace.width: expected a finite number'),
    'width_nan': ('workspace: {width: .nan, height: 3.0}\n', 'workspace.width'),
    'height_inf': ('workspace: {width: 4.0, height: .inf}\n', 'workspace.height'),
    'huge_workspace': (_with(GOOD_WORLD, ('workspace', 'width'), 1e308), 'workspace.width'),
    'radius_negative': (_with(GOOD_WORLD, ('obstacles', 0, 'radius'), -0.2),
                        'obstacles[0].radius'),
    'start_off_the_map': (_with(GOOD_WORLD, ('robots', 0, 'start'), [9.0, 0.5, 0.0]),
                          'robots[0].start'),
    'goal_off_the_map': (_with(GOOD_WORLD, ('robots', 0, 'goal'), [3.5, -7.0]),
                         'robots[0].goal'),
    'start_nan': (_with(GOOD_WORLD, ('robots', 0, 'start'), [float('nan'), 0.5, 0.0]),
                  'robots[0].start'),
    'robots_not_a_list': (_with(GOOD_WORLD, ('robots',), 'ugv0'), 'robots'),
    'unknown_field': (_with(GOOD_WORLD, ('robots', 0, 'wheel_radiuss'), 0.03),
                      'robots[0].wheel_radiuss: unknown field'),
}


@pytest.mark.parametrize('case', sorted(WORLD_CASES))
def test_a_bad_world_file_is_refused_and_nothing_is_written(tmp_path: Path, case: str) -> None:
    content, text = WORLD_CASES[case]
    world = tmp_path / 'bad.yaml'
    if isinstance(content, dict):
        content = yaml.safe_dump(content)
    if isinstance(content, bytes):
        world.write_bytes(content)
    else:
        world.write_text(content)
    res = _main('run', '--world', str(world), '--out', str(tmp_path / 'out'))
    _refused(res, str(world), text)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bad.yaml']  # no results folder


def test_a_world_that_is_a_folder_or_missing_is_refused(tmp_path: Path) -> None:
    (tmp_path / 'w.yaml').mkdir()
    _refused(_main('run', '--world', str(tmp_path / 'w.yaml'), '--out', str(tmp_path / 'o')),
             str(tmp_path / 'w.yaml'), 'cannot read')
    _refused(_main('run', '--world', str(tmp_path / 'gone.yaml'), '--out',
                   str(tmp_path / 'o')), str(tmp_path / 'gone.yaml'), 'cannot read')
    assert not (tmp_path / 'o').exists()


def test_bad_files_exit_2_from_the_shell(good_bag: Path, tmp_path: Path) -> None:
    """One case of each kind as a subprocess: exit status 2, the message, no traceback."""
    world = tmp_path / 'world.yaml'
    world.write_bytes(_RANDOM)
    _refused(_ispace('run', '--world', str(world), '--out', str(tmp_path / 'o')), str(world))
    _refused(_ispace('snapshot', '--world', str(world), '--out', str(tmp_path / 'o')),
             str(world))
    params = tmp_path / 'params.yaml'
    params.write_text('/camera: {ros__parameters: {widht_px: 640}}\n')
    _refused(_ispace('run', '--params', str(params), '--out', str(tmp_path / 'o')),
             str(params), 'widht_px')
    bag = tmp_path / 'bag'
    shutil.copytree(good_bag, bag)
    (bag / 'metadata.yaml').write_bytes(_RANDOM)
    _refused(_ispace('bag', 'info', str(bag)), str(bag))
    _refused(_ispace('replay', str(bag), '--domain-id', DOMAIN), str(bag))
    assert not (tmp_path / 'o').exists()


PARAMS_CASES = {
    'syntax_error': ('/camera: {ros__parameters: {rate: 30.0}\n', 'cannot read'),
    'random_bytes': (_RANDOM, 'cannot read'),
    'not_a_mapping': ('- rate\n', 'expected node names'),
    'no_ros_parameters': ('/camera: {rate: 30.0}\n', 'needs a ros__parameters'),
    'unknown_node': ('/camra: {ros__parameters: {rate: 30.0}}\n', "'/camra'"),
    'unknown_parameter': ('/camera: {ros__parameters: {widht_px: 640}}\n', "'widht_px'"),
    'wrong_type': ('/camera: {ros__parameters: {width_px: wide}}\n',
                   'width_px: expected an integer'),
    'float_for_int': ('/camera: {ros__parameters: {width_px: 640.5}}\n', 'width_px'),
    'out_of_range': ('/camera: {ros__parameters: {width_px: 99999}}\n', 'above'),
    'nan': ('/**: {ros__parameters: {rate: .nan}}\n', 'NaN'),
    'bool_for_float': ('/camera: {ros__parameters: {rate: true}}\n', 'rate: expected a float'),
}


@pytest.mark.parametrize('case', sorted(PARAMS_CASES))
def test_a_bad_parameter_file_is_refused_and_nothing_is_written(tmp_path: Path,
                                                                case: str) -> None:
    content, text = PARAMS_CASES[case]
    params = tmp_path / 'params.yaml'
    if isinstance(content, bytes):
        params.write_bytes(content)
    else:
        params.write_text(content)
    res = _main('run', '--params', str(params), '--out', str(tmp_path / 'out'))
    _refused(res, f'parameter file {params}', text)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['params.yaml']


N = 400


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = BagWriter(tmp_path_factory.mktemp('bags') / 'good')
    bag.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist', offered=[COMMAND_QOS])
    for i in range(N):
        msg = Twist()
        msg.linear.x = float(i)
        bag.write('/cmd_vel', 1_000_000 + i * 1_000_000, serialize_message(msg))
    return bag.close()


def _metadata(bag: Path) -> dict:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())


def _set_meta(bag: Path, change: object) -> None:
    doc = _metadata(bag)
    info = doc['rosbag2_bagfile_information']
    change(info)  # type: ignore[operator]
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(doc))


def _damage(bag: Path, how: str) -> str:
    """Damage a copy of the good bag; the text the refusal must contain."""
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    rng = np.random.default_rng(5)
    if how == 'truncated':
        mcap.write_bytes(data[:len(data) * 2 // 3])
        return 'truncated'
    if how == 'random_bytes':
        mcap.write_bytes(rng.integers(0, 256, len(data), dtype=np.uint8).tobytes())
        return 'corrupt'
    if how == 'bit_flips_in_the_messages':
        buf = bytearray(data)
        for i in rng.integers(len(buf) // 4, len(buf) // 2, 64):
            buf[i] ^= 0xFF
        mcap.write_bytes(bytes(buf))
        return 'bag'
    if how == 'empty_storage_file':
        mcap.write_bytes(b'')
        return 'bag'
    if how == 'storage_file_missing':
        mcap.unlink()
        return 'bag'
    if how == 'metadata_not_yaml':
        (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: [9\n')
        return 'cannot read'
    if how == 'metadata_random_bytes':
        (bag / 'metadata.yaml').write_bytes(_RANDOM)
        return 'cannot read'
    if how == 'metadata_wrong_version':
        _set_meta(bag, lambda i: i.update(version=999))
        return 'cannot read'
    if how == 'metadata_unknown_storage':
        _set_meta(bag, lambda i: i.update(storage_identifier='tape'))
        return 'cannot read'
    if how == 'metadata_count_too_high':
        _set_meta(bag, lambda i: i['topics_with_message_count'][0].update(message_count=N + 3))
        return 'truncated'
    if how == 'metadata_names_another_file':
        _set_meta(bag, lambda i: i.update(relative_file_paths=['other.mcap']))
        return 'bag'
    if how == 'metadata_missing':
        (bag / 'metadata.yaml').unlink()
        return 'metadata.yaml'
    raise AssertionError(how)


BAG_CASES = ['truncated', 'random_bytes', 'bit_flips_in_the_messages', 'empty_storage_file',
             'storage_file_missing', 'metadata_not_yaml', 'metadata_random_bytes',
             'metadata_wrong_version', 'metadata_unknown_storage', 'metadata_count_too_high',
             'metadata_names_another_file', 'metadata_missing']


@pytest.mark.parametrize('how', BAG_CASES)
def test_a_corrupt_bag_is_refused_by_bag_info_and_replay(good_bag: Path, tmp_path: Path,
                                                         how: str) -> None:
    bag = tmp_path / 'bag'
    shutil.copytree(good_bag, bag)
    text = _damage(bag, how)
    before = _tree(bag)
    _refused(_main('bag', 'info', str(bag)), str(bag), text)
    _refused(_main('replay', str(bag), '--delay', '0', '--domain-id', DOMAIN), str(bag))
    assert _tree(bag) == before  # untouched


def test_the_good_bag_passes(good_bag: Path) -> None:
    res = _ispace('bag', 'info', str(good_bag))
    assert res.returncode == 0 and f'Count: {N}' in res.stdout, res.stderr


def _earlier_result(folder: Path) -> dict[str, bytes]:
    folder.mkdir()
    (folder / 'summary.json').write_text('{"reached": true}\n')
    (folder / 'notes.txt').write_text('mine\n')
    return _tree(folder)


def test_a_results_folder_with_files_is_kept_unless_overwrite(tmp_path: Path) -> None:
    out = tmp_path / 'results'
    before = _earlier_result(out)
    _refused(_ispace('run', '--out', str(out)), str(out), 'not empty', '--overwrite')
    _refused(_ispace('snapshot', '--out', str(out)), str(out), 'not empty')
    assert _tree(out) == before
    # --overwrite passes the folder check (the bad world is what is refused then), and a
    # refused run leaves the earlier files as they were
    bad = tmp_path / 'bad.yaml'
    bad.write_text('workspace: {width: -1, height: 3}\n')
    _refused(_ispace('run', '--out', str(out), '--overwrite', '--world', str(bad)),
             'workspace.width')
    assert _tree(out) == before
    # an existing empty folder is fine, and a refused run leaves it empty
    empty = tmp_path / 'empty'
    empty.mkdir()
    _refused(_ispace('run', '--out', str(empty), '--world', str(bad)), 'workspace.width')
    assert empty.is_dir() and list(empty.iterdir()) == []


def test_an_output_that_is_a_file_or_an_existing_bag_is_refused(tmp_path: Path) -> None:
    file = tmp_path / 'file'
    file.write_text('keep')
    _refused(_ispace('run', '--out', str(file), '--overwrite'), str(file), 'not a folder')
    _refused(_ispace('snapshot', '--out', str(file)), str(file), 'not a folder')
    _refused(_ispace('record', str(file), '--duration', '1'), str(file), 'exists already')
    bag = tmp_path / 'bag'
    before = _earlier_result(bag)
    _refused(_ispace('run', '--out', str(tmp_path / 'run'), '--record', str(bag)),
             str(bag), 'exists already')
    _refused(_ispace('run', '--processes', '--out', str(tmp_path / 'run'), '--record',
                     str(bag)), str(bag))
    assert file.read_text() == 'keep' and _tree(bag) == before
    assert not (tmp_path / 'run').exists()
