"""The README and docs/ stay true: parameters, commands, the README's length and every link.

docs/nodes.md lists every node parameter with its default (and no parameter a node lacks),
docs/cli.md every ``ispace`` command and ``ispace run`` option, the README every command and
node script; the README stays short, and every relative link of the README and of docs/
points at a file, and a heading, that exists.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
README = ROOT / 'README.md'
DOCS = ROOT / 'docs'
README_MAX_LINES = 300
NODES = {'sim': 'ispace_sim.sim_node', 'camera': 'ispace_camera.camera_node',
         'perception': 'ispace_perception.perception_node',
         'planner': 'ispace_planner.planner_node', 'control': 'ispace_control.control_node',
         'delay': 'ispace_delay.delay_node', 'zenoh_bridge': 'ispace_zenoh.bridge_node',
         'edge_decoder': 'ispace_perception.edge_decoder',
         'lifecycle_manager': 'ispace_common.lifecycle_manager'}
# A node whose console script is not ispace-<node name>.
SCRIPTS = {'zenoh_bridge': 'ispace-bridge', 'edge_decoder': 'ispace-edge-decoder',
           'lifecycle_manager': 'ispace-lifecycle-manager'}
HEADING = re.compile(r'^(#{1,6}) (.+?)\s*$')
LINK = re.compile(r'\]\(([^()\s]+)\)')
PARAM_ROW = re.compile(r'^\| `([^`]+)` \| `([^`]*)` \|', re.MULTILINE)


def _outside_code(text: str) -> list[str]:
    """The lines of a markdown text outside fenced code blocks (fences included as '')."""
    lines, fenced = [], False
    for line in text.split('\n'):
        if line.startswith('```'):
            fenced = not fenced
            line = ''
        lines.append('' if fenced else line)
    return lines


def _section(text: str, title: str) -> str:
    """The text under the heading ``title`` (any level) up to the next heading."""
    lines = _outside_code(text)
    starts = [i for i, line in enumerate(lines)
              if (m := HEADING.match(line)) and m.group(2) == title]
    assert len(starts) == 1, f'{len(starts)} headings {title!r}'
    end = next((i for i in range(starts[0] + 1, len(lines)) if HEADING.match(lines[i])),
               len(lines))
    return '\n'.join(lines[starts[0]:end])


def _slug(title: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r'[^\w\- ]', '', title.strip().lower()).replace(' ', '-')


def _anchors(text: str) -> set[str]:
    """Every heading anchor of a markdown text (a repeated one gets -1, -2, ...)."""
    seen: dict[str, int] = {}
    out = set()
    for line in _outside_code(text):
        if m := HEADING.match(line):
            slug = _slug(m.group(2))
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            out.add(slug if n == 0 else f'{slug}-{n}')
    return out


def _broken_links(page: Path) -> list[str]:
    """The relative links of a page whose file, or heading, does not exist."""
    prose = re.sub(r'`[^`\n]*`', '', '\n'.join(_outside_code(page.read_text())))
    broken = []
    for target in LINK.findall(prose):
        if re.match(r'[a-z][a-z0-9+.-]*:', target):  # https:, mailto:, ...
            continue
        path, _, anchor = target.partition('#')
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f'{target} (no such file)')
        elif anchor and file.suffix == '.md' and anchor not in _anchors(file.read_text()):
            broken.append(f'{target} (no such heading)')
    return broken


def _pages() -> list[Path]:
    return [README, *sorted(DOCS.glob('*.md'))]


def _console_scripts() -> set[str]:
    """The console scripts the packages declare (setup.py), but the ``ispace`` command."""
    found = set()
    for setup in ROOT.glob('src/*/setup.py'):
        found |= set(re.findall(r"'(ispace-[\w-]+) = [\w.]+:\w+'", setup.read_text()))
    return found


def _commands() -> dict[str, object]:
    from ispace_bringup.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == 'command')
    return dict(sub.choices)  # type: ignore[arg-type]


def _subcommands(parser: object) -> list[str]:
    """The names of a command's own subcommands (``bag info``), none for most."""
    actions = getattr(parser, '_actions', [])
    return [name for a in actions if a.__class__.__name__ == '_SubParsersAction'
            for name in a.choices]


@pytest.mark.parametrize('node', sorted(NODES))
def test_every_parameter_is_in_the_nodes_page_with_its_default(node: str) -> None:
    module = NODES[node]
    section = _section((DOCS / 'nodes.md').read_text(),
                       f'`{node}` (`{SCRIPTS.get(node, f"ispace-{node}")}`)')
    rows = dict(PARAM_ROW.findall(section))
    params = importlib.import_module(module).PARAMS
    for p in params:
        assert p.name in rows, f'{module}: parameter {p.name} is not in docs/nodes.md'
        assert rows[p.name] == repr(p.default), f'{module}: {p.name} default differs in docs'
    stale = set(rows) - {p.name for p in params}
    assert not stale, f'docs/nodes.md lists parameters {module} does not declare: {stale}'


def test_every_cli_command_and_run_option_is_in_the_cli_page() -> None:
    page = (DOCS / 'cli.md').read_text()
    commands = _commands()
    for name, parser in commands.items():
        assert f'`ispace {name}' in page, f'ispace {name} is not in docs/cli.md'
        for sub in _subcommands(parser):
            assert f'`ispace {name} {sub}' in page, f'ispace {name} {sub} is not in docs/cli.md'
    for action in commands['run']._actions:  # type: ignore[attr-defined]
        for flag in action.option_strings:
            if flag.startswith('--') and flag != '--help':
                assert f'`{flag}' in page, f'ispace run {flag} is not in docs/cli.md'


def test_the_readme_lists_every_command_and_node_script() -> None:
    text = README.read_text()
    for name in _commands():
        assert f'`ispace {name}' in text, f'ispace {name} is not in README.md'
    scripts = _console_scripts()
    assert 'ispace-sim' in scripts and 'ispace-bridge' in scripts, scripts
    for script in sorted(scripts):
        assert f'`{script}`' in text, f'{script} is not in README.md'


def test_the_readme_is_short() -> None:
    lines = README.read_text().count('\n')
    assert lines <= README_MAX_LINES, f'README.md has {lines} lines (at most {README_MAX_LINES})'


@pytest.mark.parametrize('page', _pages(), ids=lambda p: p.name)
def test_every_relative_link_points_at_a_file_that_exists(page: Path) -> None:
    assert not _broken_links(page), f'{page.relative_to(ROOT)}: {_broken_links(page)}'


def test_every_docs_page_is_linked_from_the_readme() -> None:
    text = README.read_text()
    for page in DOCS.glob('*.md'):
        assert f'](docs/{page.name}' in text, f'README.md links no docs/{page.name}'


def test_the_link_check_finds_a_missing_file_and_a_missing_heading(tmp_path: Path) -> None:
    (tmp_path / 'other.md').write_text('# Other page\n\n## `ispace run` (options)\n')
    page = tmp_path / 'page.md'
    page.write_text('# Page\n\n[ok](other.md#ispace-run-options) [self](#page) '
                    '[web](https://example.org) `[code](nowhere.md)`\n'
                    '[gone](missing.md) [no heading](other.md#nothing)\n'
                    '```\n[in a block](missing2.md)\n```\n')
    assert _broken_links(page) == ['missing.md (no such file)',
                                   'other.md#nothing (no such heading)']
