"""``ispace experiment``: each experiment's quick version writes its files and its verdict.

Every experiment of the registry runs here in its ``--quick`` form, through the command
line's own code, into a folder of the test: one of them through the run pool's two worker
processes, the others one run after another in the test's process (the suite's workers keep
both cores busy already, and a pool's fresh processes cost their imports each time).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from ispace_bringup.cli import build_parser

from ispace_experiments import NAMES, experiment

# [s] the bound on a quick experiment (on the 2-core machine)
QUICK_BOUND = 120.0
POOLED = 'case1'  # the experiment run through the pool (three runs on two workers)


def _cli(*argv: str) -> int:
    args = build_parser().parse_args(['experiment', *argv])
    status: int = args.func(args)
    return status


@pytest.mark.parametrize('name', NAMES)
def test_quick_experiment_writes_its_table_plots_and_verdict(tmp_path: Path, name: str) -> None:
    workers = 2 if name == POOLED else 1
    assert _cli(name, '--quick', '--workers', str(workers), '--out', str(tmp_path)) == 0
    folder = tmp_path / name
    doc = json.loads((folder / 'result.json').read_text())
    assert doc['meta']['quick'] and doc['meta']['wall_s'] < QUICK_BOUND, doc['meta']
    assert doc['meta']['workers'] == workers
    for file in doc['files']:
        assert (folder / file).is_file(), file
    assert any(f.endswith('.csv') for f in doc['files']), doc['files']
    assert doc['claims'], "an experiment checks at least one of the paper's claims"
    for claim in doc['claims']:
        assert claim['paper'] and claim['figure'] and claim['ours'], claim
    page = (folder / 'README.md').read_text()
    assert '| quantity | ours | paper | paper figure | agrees |' in page
    assert f'**{doc["verdict"]}**: ' in page
    assert doc['verdict'] in ('Agrees', 'Partly agrees', 'Disagrees', 'Not comparable')
    report = (tmp_path / 'REPORT.md').read_text()
    assert f'`{name}`' in report and doc['summary'] in report


def test_experiment_list_and_refusals(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _cli('--list') == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in NAMES)
    assert _cli('no-such-experiment', '--out', str(tmp_path)) == 2
    assert 'no experiment' in capsys.readouterr().err
    assert _cli(NAMES[0], '--seeds', '0', '--out', str(tmp_path)) == 2
    # a folder that holds something else is never replaced
    (tmp_path / NAMES[0]).mkdir()
    (tmp_path / NAMES[0] / 'mine.txt').write_text('keep')
    assert _cli(NAMES[0], '--quick', '--out', str(tmp_path)) == 2
    assert (tmp_path / NAMES[0] / 'mine.txt').read_text() == 'keep'
    with pytest.raises(ValueError, match='no experiment'):
        experiment('nope')
