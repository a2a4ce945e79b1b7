"""Every package.xml is well formed and declares what its package imports (colcon builds)."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = sorted(p.name for p in SRC.glob('ispace_*'))
# Third-party imports -> their rosdep keys.
ROSDEP = {
    'numpy': 'python3-numpy', 'cv2': 'python3-opencv', 'yaml': 'python3-yaml',
    'scipy': 'python3-scipy', 'pymunk': 'python3-pymunk-pip',
    'skfmm': 'python3-scikit-fmm-pip', 'numba': 'python3-numba',
    'rosbags': 'python3-rosbags-pip', 'matplotlib': 'python3-matplotlib',
    'mcap': 'python3-mcap-pip', 'mcap_ros2': 'python3-mcap-ros2-support-pip',
    'pytest': 'python3-pytest',
    'websockets': 'python3-websockets', 'aiohttp': 'python3-aiohttp',
    'playwright': 'python3-playwright-pip',
    'zenoh': 'python3-eclipse-zenoh-pip', 'cryptography': 'python3-cryptography',
}
ROS = ('rclpy', 'builtin_interfaces', 'rcl_interfaces', 'rosgraph_msgs', 'ament_index_python')


def _imports(folder: Path) -> set[str]:
    names: set[str] = set()
    for file in folder.rglob('*.py'):
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.Import):
                names.update(a.name.split('.')[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split('.')[0])
    return names


def _needed(names: set[str], own: str) -> set[str]:
    out = set()
    for n in names - {own} - set(sys.stdlib_module_names):
        if n in ROSDEP:
            out.add(ROSDEP[n])
        elif n.endswith('_msgs') or n in ROS or n.startswith('ispace_'):
            out.add(n)
    return out - {'ament_index_python'}  # optional: looked up only in a colcon install


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_what_the_package_imports(package: str) -> None:
    root = ET.parse(SRC / package / 'package.xml').getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == package
    assert root.findtext('export/build_type') == 'ament_python'
    assert (SRC / package / 'resource' / package).is_file()
    exec_deps = {e.text for e in root.iter('exec_depend')}
    test_deps = {e.text for e in root.iter('test_depend')} | exec_deps
    missing = _needed(_imports(SRC / package / package), package) - exec_deps
    assert not missing, f'{package}/package.xml lacks exec_depend {sorted(missing)}'
    missing = _needed(_imports(SRC / package / 'test'), package) - test_deps
    assert not missing, f'{package}/package.xml lacks test_depend {sorted(missing)}'
