"""A package's script: from the ament index of a colcon-like prefix, else beside Python."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from ispace_common.scripts import ScriptNotFoundError, script_path


def _prefix(root: Path, package: str, script: str) -> Path:
    """A colcon-like install prefix holding ``package`` and its ``script``."""
    (root / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (root / 'share' / 'ament_index' / 'resource_index' / 'packages' / package).touch()
    lib = root / 'lib' / package
    lib.mkdir(parents=True)
    exe = lib / script
    exe.write_text('#!/bin/sh\nexit 0\n')
    exe.chmod(0o755)
    return exe


def test_the_ament_index_wins_and_the_interpreter_s_folder_is_the_fallback(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    exe = _prefix(tmp_path / 'install', 'ispace_sim', 'ispace-sim')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'install'))
    assert script_path('ispace_sim', 'ispace-sim') == exe
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'elsewhere'))
    venv = tmp_path / 'venv' / 'bin'  # an editable install: the scripts beside Python
    venv.mkdir(parents=True)
    beside = venv / 'ispace-sim'
    beside.write_text('#!/bin/sh\nexit 0\n')
    beside.chmod(0o755)
    monkeypatch.setattr(sys, 'executable', str(venv / 'python'))
    assert script_path('ispace_sim', 'ispace-sim') == beside
    monkeypatch.delenv('AMENT_PREFIX_PATH')  # no ament index at all
    assert script_path('ispace_sim', 'ispace-sim') == beside


def test_a_script_nowhere_is_named_with_the_places_looked_in(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    monkeypatch.setenv('PATH', str(tmp_path))
    monkeypatch.setattr(sys, 'executable', str(tmp_path / 'python'))
    with pytest.raises(ScriptNotFoundError, match='ispace-nothing of ispace_sim'):
        script_path('ispace_sim', 'ispace-nothing')
    exe = _prefix(tmp_path / 'p', 'ispace_sim', 'ispace-nothing')
    exe.chmod(0o644)  # not executable: not taken
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join([str(tmp_path / 'p')]))
    with pytest.raises(ScriptNotFoundError):
        script_path('ispace_sim', 'ispace-nothing')
