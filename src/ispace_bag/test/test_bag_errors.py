"""Corrupt and truncated bags are refused with a message; nothing is overwritten."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from ispace_bag.bag import BagError
from ispace_bag.reader import read_info
from ispace_bag.replay import Player
from ispace_bag.writer import BagWriter
from ispace_common.qos import COMMAND_QOS
from rclpy.serialization import serialize_message

N = 3000  # Twists: ~170 KB, several MCAP chunks and SQLite pages


def _bag(path: Path, storage: str) -> Path:
    bag = BagWriter(path, storage)
    bag.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist', offered=[COMMAND_QOS])
    for i in range(N):
        msg = Twist()
        msg.linear.x = float(i)
        bag.write('/cmd_vel', 1_000 + i * 1_000_000, serialize_message(msg))
    return bag.close()


def _storage_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))


@pytest.fixture(scope='module')
def bags(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('bags')
    return {s: _bag(root / s, s) for s in ('mcap', 'sqlite3')}


def _damaged(bags: dict[str, Path], storage: str, tmp_path: Path, how: str) -> Path:
    bag = tmp_path / f'{how}_{storage}'
    shutil.copytree(bags[storage], bag)
    f = _storage_file(bag)
    data = bytearray(f.read_bytes())
    rng = np.random.default_rng(1)
    if how == 'truncated':
        data = data[:len(data) // 2]
    elif how == 'garbage':  # garbage over a stretch in the middle
        mid = len(data) // 2
        data[mid:mid + 4096] = rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()
    elif how == 'all_garbage':
        data = bytearray(rng.integers(0, 256, len(data), dtype=np.uint8).tobytes())
    f.write_bytes(bytes(data))
    return bag


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_intact_bags_pass_the_check(bags: dict[str, Path], storage: str) -> None:
    info = read_info(bags[storage])
    assert info.storage == storage and info.message_count == N
    assert info.duration_ns == (N - 1) * 1_000_000


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('how', ['truncated', 'garbage', 'all_garbage'])
def test_damaged_bags_are_refused(ros, bags: dict[str, Path], tmp_path: Path, storage: str,
                                  how: str) -> None:
    bag = _damaged(bags, storage, tmp_path, how)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    with pytest.raises(BagError, match=str(bag)):
        read_info(bag)
    with pytest.raises(BagError):
        Player(bag, context=ros.context)
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before  # untouched


def test_a_lost_metadata_count_shows_as_truncated(bags: dict[str, Path], tmp_path: Path) -> None:
    bag = tmp_path / 'meta'
    shutil.copytree(bags['mcap'], bag)
    meta = bag / 'metadata.yaml'
    meta.write_text(meta.read_text().replace(f'message_count: {N}', f'message_count: {N + 5}'))
    with pytest.raises(BagError, match='truncated'):
        read_info(bag)


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='does not exist'):
        read_info(tmp_path / 'nothing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match=r'metadata\.yaml'):
        read_info(tmp_path / 'empty')
    (tmp_path / 'file.mcap').write_bytes(b'x')
    with pytest.raises(BagError, match='not a bag folder'):
        read_info(tmp_path / 'file.mcap')
    (tmp_path / 'badmeta').mkdir()
    (tmp_path / 'badmeta' / 'metadata.yaml').write_text('{{{ not yaml')
    with pytest.raises(BagError, match='cannot read bag'):
        read_info(tmp_path / 'badmeta')
