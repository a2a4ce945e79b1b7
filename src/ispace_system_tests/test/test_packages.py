"""The packages as colcon sees them, and what they may take from each other.

Every package.xml is well formed and declares what its package imports; the packages'
dependencies have no cycle (colcon orders them); no module imports a private (``_name``)
name or module of another ispace package; every ``ispace.commands`` entry point loads; no
package holds more than a fifth of the source lines, and bringup (the graph, configuration,
runners and CLI) no more than 15 %.
"""

from __future__ import annotations

import ast
import importlib
import re
import sys
import xml.etree.ElementTree as ET
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
SRC = ROOT / 'src'
PACKAGES = sorted(p.name for p in SRC.glob('ispace_*'))
# Third-party imports -> their rosdep keys.
ROSDEP = {
    'numpy': 'python3-numpy', 'cv2': 'python3-opencv', 'yaml': 'python3-yaml',
    'scipy': 'python3-scipy', 'numba': 'python3-numba', 'matplotlib': 'python3-matplotlib',
    'pytest': 'python3-pytest', 'hypothesis': 'python3-hypothesis',
    'websockets': 'python3-websockets', 'aiohttp': 'python3-aiohttp',
    'cryptography': 'python3-cryptography',
}
# Third-party imports that rosdep has no key for -> their PyPI distribution: pinned in
# requirements.txt and listed in docs/testing.md, never an invented key in a package.xml.
PIP_ONLY = {
    'pymunk': 'pymunk', 'skfmm': 'scikit-fmm', 'rosbags': 'rosbags', 'mcap': 'mcap',
    'mcap_ros2': 'mcap-ros2-support', 'playwright': 'playwright', 'zenoh': 'eclipse-zenoh',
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
        elif n in PIP_ONLY:
            continue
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


def _depends(package: str) -> set[str]:
    """The ispace packages a package.xml names (exec_depend and test_depend)."""
    root = ET.parse(SRC / package / 'package.xml').getroot()
    return {e.text for tag in ('exec_depend', 'test_depend') for e in root.iter(tag)
            if e.text and e.text.startswith('ispace_')}


def test_the_package_dependencies_have_no_cycle() -> None:
    graph = {package: _depends(package) for package in PACKAGES}
    for package, deps in graph.items():
        assert deps <= set(PACKAGES), f'{package}/package.xml names {sorted(deps - set(PACKAGES))}'
    try:
        order = list(TopologicalSorter(graph).static_order())
    except CycleError as exc:  # colcon refuses a cycle, test_depend included
        pytest.fail(f'the package dependencies have a cycle: {exc.args[1]}')
    assert set(order) == set(PACKAGES)


def _owner(file: Path) -> str | None:
    """The ispace package a file belongs to (src/<package>/...), or None (test/, bench/, ...)."""
    parts = file.relative_to(ROOT).parts
    return parts[1] if parts[0] == 'src' else None


def _private_imports(file: Path) -> list[str]:
    """The imports in ``file`` of a private name or module of another ispace package."""
    own = _owner(file)
    found = []
    for node in ast.walk(ast.parse(file.read_text(), filename=str(file))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            modules, names = [node.module], [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            modules, names = [a.name for a in node.names], []
        else:
            continue
        for module in modules:
            parts = module.split('.')
            if not parts[0].startswith('ispace_') or parts[0] == own:
                continue
            private = [p for p in parts[1:] if p.startswith('_')]
            private += [n for n in names if n.startswith('_')]
            if private:
                found.append(f'{file.relative_to(ROOT)}:{node.lineno}: {module}: '
                             f'{", ".join(private)}')
    return found


def test_no_module_imports_a_private_name_of_another_package() -> None:
    files = [f for folder in ('src', 'bench', 'tools') for f in (ROOT / folder).rglob('*.py')]
    found = [line for f in sorted(files) for line in _private_imports(f)]
    assert not found, 'private names imported across packages:\n' + '\n'.join(found)


def _source_lines(package: str) -> int:
    """The lines of a package's modules (its Python package folder; not tests, not setup.py)."""
    return sum(len(f.read_text().splitlines())
               for f in (SRC / package / package).rglob('*.py'))


def test_no_package_holds_more_than_its_share_of_the_source() -> None:
    lines = {p: _source_lines(p) for p in PACKAGES}
    total = sum(lines.values())
    share = {p: n / total for p, n in lines.items()}
    assert share['ispace_bringup'] <= 0.15, (lines['ispace_bringup'], total)
    assert max(share.values()) <= 0.20, sorted(share.items(), key=lambda kv: -kv[1])[:3]


def _entry_points(package: str) -> dict[str, list[str]]:
    """The ``entry_points`` of a package's setup.py, as written there."""
    tree = ast.parse((SRC / package / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'entry_points':
            found: dict[str, list[str]] = ast.literal_eval(node.value)
            return found
    return {}


COMMANDS = sorted((package, spec) for package in PACKAGES
                  for spec in _entry_points(package).get('ispace.commands', []))


@pytest.mark.parametrize(('package', 'spec'), COMMANDS)
def test_every_ispace_command_entry_point_loads(package: str, spec: str) -> None:
    name, target = (s.strip() for s in spec.split('='))
    module, _, attr = target.partition(':')
    assert module.split('.')[0] == package, f'{package} registers {name} from {module}'
    assert callable(getattr(importlib.import_module(module), attr)), spec


def test_pip_only_dependencies_are_pinned_documented_and_never_invented_keys() -> None:
    requirements = (ROOT / 'requirements.txt').read_text()
    listed = (ROOT / 'docs' / 'testing.md').read_text()
    used = set().union(*(_imports(SRC / p) for p in PACKAGES)) & set(PIP_ONLY)
    assert used == set(PIP_ONLY), set(PIP_ONLY) - used  # the table names what is used
    for dist in PIP_ONLY.values():
        assert re.search(rf'^{re.escape(dist)}==', requirements, re.MULTILINE), dist
        assert f'`{dist}`' in listed, f'docs/testing.md does not list {dist}'
    for package in PACKAGES:
        keys = {e.text for e in ET.parse(SRC / package / 'package.xml').getroot().iter()
                if e.tag.endswith('depend')}
        assert not {k for k in keys if k and k.endswith('-pip')}, package
