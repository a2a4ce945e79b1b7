"""README.md stays true: every node parameter and every CLI subcommand is documented."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

README = (Path(__file__).resolve().parents[1] / 'README.md').read_text()
NODES = {'sim': 'ispace_sim.sim_node', 'camera': 'ispace_camera.camera_node',
         'perception': 'ispace_perception.perception_node',
         'planner': 'ispace_planner.planner_node', 'control': 'ispace_control.control_node',
         'delay': 'ispace_delay.delay_node', 'zenoh_bridge': 'ispace_zenoh.bridge_node',
         'edge_decoder': 'ispace_perception.edge_decoder'}
# A node whose console script is not ispace-<node name>.
SCRIPTS = {'zenoh_bridge': 'ispace-bridge', 'edge_decoder': 'ispace-edge-decoder'}


def _section(node: str) -> str:
    """The README text under the heading of a node (up to the next heading)."""
    start = README.index(f'### `{node}` (`{SCRIPTS.get(node, f"ispace-{node}")}`)')
    end = README.find('\n#', start + 1)
    return README[start:end if end > 0 else None]


@pytest.mark.parametrize('node', sorted(NODES))
def test_every_parameter_is_in_the_readme_with_its_default(node: str) -> None:
    module = NODES[node]
    section = _section(node)
    for p in importlib.import_module(module).PARAMS:
        row = re.search(rf'^\| `{re.escape(p.name)}` \| `([^`]*)` \|', section, re.MULTILINE)
        assert row, f'{module}: parameter {p.name} is not in README.md'
        assert row.group(1) == repr(p.default), f'{module}: {p.name} default differs in README'


def test_every_cli_command_is_in_the_readme() -> None:
    from ispace_bringup.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == 'command')
    for name in sub.choices:
        assert f'`ispace {name}' in README, f'ispace {name} is not in README.md'
    run = sub.choices['run']
    for action in run._actions:
        for flag in action.option_strings:
            if flag.startswith('--') and flag != '--help':
                assert flag in README, f'ispace run {flag} is not in README.md'
