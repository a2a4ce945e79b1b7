"""An experiment's markdown (its folder's README.md) and the report of them all (REPORT.md)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ispace_experiments.base import Experiment, Result, Table

CLAIM_COLUMNS = ('quantity', 'ours', 'paper', 'paper figure', 'agrees')


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """A markdown table of dicts with the same keys (the first row's order)."""
    if not rows:
        return '(no rows)'
    keys = list(rows[0])
    lines = ['| ' + ' | '.join(keys) + ' |', '|' + '---|' * len(keys)]
    lines += ['| ' + ' | '.join(str(r.get(k, '')) for k in keys) + ' |' for r in rows]
    return '\n'.join(lines)


def _table(table: Table) -> str:
    return f'{table.title}:\n\n{markdown_table(table.rows)}'


def experiment_markdown(exp: Experiment, result: Result, *, prefix: str = '',
                        meta: Mapping[str, Any]) -> str:
    """The markdown of one experiment; ``prefix``: the path of its folder from the page."""
    claims = [{'quantity': c.quantity, 'ours': c.ours, 'paper': c.paper,
               'paper figure': c.figure,
               'agrees': {True: 'yes', False: 'no', None: '-'}[c.agrees]}
              for c in result.claims]
    parts = [f'## `{exp.name}`: {exp.title} (paper {exp.figures})', '',
             f'**{result.verdict}**: {result.summary}', '', markdown_table(claims)]
    parts += ['', *(_table(t) + '\n' for t in result.tables)]
    parts += [f'![{exp.name} {name}]({prefix}{name})' for name in result.figures]
    if result.data:
        parts += ['', 'Data: ' + ', '.join(f'[{d}]({prefix}{d})' for d in result.data)]
    if result.notes:
        parts += ['', result.notes]
    n = int(meta['seeds'])
    seeds = 'seed 0' if n == 1 else f'{n} seeds (0 to {n - 1})'
    parts += ['', f'{meta["runs"]} runs, {seeds} per condition, '
              f'{"quick" if meta["quick"] else "full"}, {meta["wall_s"]:.0f} s wall '
              f'(`{meta["command"]}`).']
    return '\n'.join(parts) + '\n'


def write_experiment(out: Path, exp: Experiment, result: Result,
                     meta: Mapping[str, Any]) -> None:
    """Write ``out/README.md`` and ``out/result.json`` (what the report collects)."""
    (out / 'README.md').write_text(experiment_markdown(exp, result, meta=meta))
    doc = {'name': exp.name, 'figures': exp.figures, 'title': exp.title,
           'verdict': result.verdict, 'summary': result.summary,
           'claims': [c.__dict__ for c in result.claims],
           'tables': [{'title': t.title, 'rows': list(t.rows)} for t in result.tables],
           'files': [*result.figures, *result.data], 'meta': dict(meta),
           'markdown': experiment_markdown(exp, result, prefix=f'{out.name}/', meta=meta)}
    (out / 'result.json').write_text(json.dumps(doc, indent=1, default=str))


def write_report(root: Path, names: Sequence[str]) -> Path:
    """``root/REPORT.md`` from the experiments' ``result.json`` files found under ``root``."""
    docs = [json.loads((root / n / 'result.json').read_text()) for n in names
            if (root / n / 'result.json').exists()]
    lines = ["# The paper's comparisons, regenerated", '',
             'Every number below was computed from runs of this tree by `ispace experiment`; '
             "the paper's values appear only in the `paper` column, with their figure.", '',
             markdown_table([{'experiment': f'`{d["name"]}`', 'paper': d['figures'],
                              'verdict': d['verdict'], 'summary': d['summary']}
                             for d in docs]), '']
    lines += [d['markdown'] for d in docs]
    path = root / 'REPORT.md'
    path.write_text('\n'.join(lines))
    return path
