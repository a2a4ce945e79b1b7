"""ROS 2 parameter YAML files (``--params FILE``) applied to in-process nodes.

The format is rcl's: top-level keys are fully qualified node names (``/ugv0/control``), with
the wildcards ``*`` (one name component) and ``**`` (any number), each holding
``ros__parameters``; nested mappings become dotted names. A name without a leading slash
is taken from the root, as rcl does.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml


class ParamsFileError(ValueError):
    """A parameter file that cannot be used; the message names the file and the key."""


def _pattern(key: str) -> re.Pattern[str]:
    key = key if key.startswith('/') else '/' + key
    out = ''
    for part in re.split(r'(\*\*|\*)', key):
        out += {'**': '.*', '*': '[^/]*'}.get(part, re.escape(part))
    return re.compile(out + '$')


def _flatten(prefix: str, value: Any, into: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f'{prefix}.{k}' if prefix else str(k), v, into)
    else:
        into[prefix] = value


def load_params_file(path: Path) -> list[tuple[re.Pattern[str], dict[str, Any]]]:
    """The (node-name pattern, parameters) entries of a file, in file order.

    :raises ParamsFileError: unreadable YAML or an entry without ``ros__parameters``.
    """
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ParamsFileError(f'parameter file {path}: {exc}') from exc
    if not isinstance(doc, dict):
        raise ParamsFileError(f'parameter file {path}: expected node names at the top level')
    entries = []
    for key, body in doc.items():
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters'), dict):
            raise ParamsFileError(f'parameter file {path}: {key}: needs a ros__parameters map')
        params: dict[str, Any] = {}
        _flatten('', body['ros__parameters'], params)
        entries.append((_pattern(str(key)), params))
    return entries


def params_for(entries: list[tuple[re.Pattern[str], dict[str, Any]]],
               fully_qualified_name: str) -> dict[str, Any]:
    """The parameters the file gives the node ``/ns/name`` (later entries win)."""
    out: dict[str, Any] = {}
    for pattern, params in entries:
        if pattern.match(fully_qualified_name):
            out.update(params)
    return out
