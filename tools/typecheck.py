"""Run ``mypy --strict`` on every package module that imports neither rclpy nor messages.

Those are the algorithms (numpy, OpenCV, pymunk, numba); the node glue imports rclpy, whose
message packages ship no stubs, and is left to review and the tests. The list is found by
reading each module's imports, so a new pure module is checked without being listed.
Usage: ``python tools/typecheck.py [mypy options]`` (``make typecheck``).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Top-level import names that mark a module as ROS glue.
ROS = ('rclpy', 'rosidl_runtime_py', 'builtin_interfaces', 'rcl_interfaces', 'rosgraph_msgs')


def _imports_ros(path: Path) -> bool:
    """Whether the module at ``path`` imports rclpy or a ROS message package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        for name in names:
            top = name.split('.')[0]
            if top in ROS or top.endswith('_msgs'):
                return True
    return False


def pure_modules() -> list[Path]:
    """The package modules (tests and setup.py aside) that import no ROS."""
    found = []
    for path in sorted(ROOT.glob('src/ispace_*/ispace_*/**/*.py')):
        if not _imports_ros(path):
            found.append(path.relative_to(ROOT))
    return found


def main() -> int:
    """Type-check the pure modules; mypy's exit status."""
    files = [str(p) for p in pure_modules()]
    cmd = [sys.executable, '-m', 'mypy', '--strict', *sys.argv[1:], *files]
    return subprocess.call(cmd, cwd=ROOT)


if __name__ == '__main__':
    sys.exit(main())
