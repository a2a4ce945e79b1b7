"""Where a package's console script is: the ament index first, then beside the interpreter.

A colcon install puts an ``ament_python`` package's scripts in ``<prefix>/lib/<package>/``
(what ``ros2 run`` looks in) and its prefix in the ament index (``AMENT_PREFIX_PATH``, set by
``install/setup.bash``); a pip or editable install puts them beside the Python interpreter
(``.venv/bin``). Runs that start nodes as processes find each node's script here, so they work
from either.
"""

from __future__ import annotations

import importlib
import os
import shutil
import sys
from pathlib import Path


class ScriptNotFoundError(FileNotFoundError):
    """No install of the package has the script."""


def _ament_prefix(package: str) -> Path | None:
    """The package's prefix in the ament index, or None (no index, or not in it)."""
    try:
        packages = importlib.import_module('ament_index_python.packages')
        return Path(packages.get_package_prefix(package))
    except (ImportError, LookupError, ValueError, OSError):  # no index: EnvironmentError
        return None


def script_path(package: str, script: str) -> Path:
    """The executable ``script`` of ``package``.

    Looked for in ``<prefix>/lib/<package>/`` of the package's ament index prefix, then
    beside this interpreter, then on ``PATH``.

    :raises ScriptNotFoundError: naming the places looked in.
    """
    tried: list[str] = []
    prefix = _ament_prefix(package)
    candidates = ([prefix / 'lib' / package / script] if prefix is not None else []) + [
        Path(sys.executable).parent / script]
    for candidate in candidates:
        tried.append(str(candidate))
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    found = shutil.which(script)
    if found is not None:
        return Path(found)
    raise ScriptNotFoundError(f'{script} of {package}: not in {", ".join(tried)} nor on PATH '
                              '(install the package: make install, or colcon build and '
                              'source install/setup.bash)')
