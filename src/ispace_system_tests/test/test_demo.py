"""`ispace snapshot` and `ispace worlds` as a user runs them: separate processes, real files."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

pytestmark = pytest.mark.host

BIN = Path(sys.executable).parent


def _run(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID='57')
    return subprocess.run([str(BIN / 'ispace'), *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_snapshot_writes_the_overhead_frame(tmp_path: Path) -> None:
    result = _run('snapshot', '--out', str(tmp_path))
    assert result.returncode == 0, result.stderr
    img = cv2.imread(str(tmp_path / 'overhead.png'))
    assert img is not None and img.shape == (240, 320, 3)
    assert 'wrote' in result.stdout


def test_snapshot_with_a_bad_world_exits_2_with_a_message(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('workspace: {width: 4.0, height: -3}\n')
    result = _run('snapshot', '--world', str(bad), '--out', str(tmp_path))
    assert result.returncode == 2
    assert 'workspace.height' in result.stderr


def test_worlds_lists_the_packaged_worlds() -> None:
    result = _run('worlds')
    assert result.returncode == 0
    for name in ('default', 'barrier', 'cluttered', 'corridor', 'empty'):
        assert name in result.stdout
