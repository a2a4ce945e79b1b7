"""ROS 2 parameter YAML files (``--params FILE``) applied to in-process nodes.

The format is rcl's: top-level keys are fully qualified node names (``/ugv0/control``), with
the wildcards ``*`` (one name component) and ``**`` (any number), each holding
``ros__parameters``; nested mappings become dotted names. A name without a leading slash
is taken from the root, as rcl does.

:func:`checked_params` holds a file against the run's nodes before any node starts: every
entry must match a node, every parameter must be one a matched node declares, with a value
of its type in its range, so a typo or a bad value is refused with the file's name instead
of failing in a node (or in a node's process) later. An integer is taken for a float.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import yaml

# Parameters every ROS node has (not in a node's specs); the run sets use_sim_time itself.
ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')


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


def _entries(path: Path) -> list[tuple[str, re.Pattern[str], dict[str, Any]]]:
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ParamsFileError(f'parameter file {path}: cannot read: {exc}') from exc
    if not isinstance(doc, dict):
        raise ParamsFileError(f'parameter file {path}: expected node names at the top level')
    entries = []
    for key, body in doc.items():
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters'), dict):
            raise ParamsFileError(f'parameter file {path}: {key}: needs a ros__parameters map')
        params: dict[str, Any] = {}
        _flatten('', body['ros__parameters'], params)
        entries.append((str(key), _pattern(str(key)), params))
    return entries


def load_params_file(path: Path) -> list[tuple[re.Pattern[str], dict[str, Any]]]:
    """The (node-name pattern, parameters) entries of a file, in file order.

    :raises ParamsFileError: unreadable YAML or an entry without ``ros__parameters``.
    """
    return [(pattern, params) for _, pattern, params in _entries(path)]


def params_for(entries: list[tuple[re.Pattern[str], dict[str, Any]]],
               fully_qualified_name: str) -> dict[str, Any]:
    """The parameters the file gives the node ``/ns/name`` (later entries win)."""
    out: dict[str, Any] = {}
    for pattern, params in entries:
        if pattern.match(fully_qualified_name):
            out.update(params)
    return out


class Spec(Protocol):
    """What :func:`checked_params` needs of a parameter spec (``ispace_common.params.Param``)."""

    name: str
    default: Any

    def validate(self, value: Any) -> None:
        """Raise a ValueError naming the parameter when ``value`` is out of range."""


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return 'a boolean'
    if isinstance(value, int):
        return 'an integer'
    if isinstance(value, float):
        return 'a float'
    if isinstance(value, str):
        return 'a string'
    if isinstance(value, (list, tuple)):
        return 'a list'
    return type(value).__name__


def _coerced(spec: Spec, value: Any, where: str) -> Any:
    """``value`` in the spec's type (an integer for a float), or ParamsFileError."""
    want, got = _kind(spec.default), _kind(value)
    if want == 'a float' and got == 'an integer':
        value = float(value)
    elif want != got:
        raise ParamsFileError(f'{where}: {spec.name}: expected {want} (like its default '
                              f'{spec.default!r}), got {value!r}')
    try:
        spec.validate(value)
    except ValueError as exc:
        raise ParamsFileError(f'{where}: {exc}') from exc
    return value


def checked_params(path: Path, specs: Mapping[str, Sequence[Spec]]) -> dict[str, dict[str, Any]]:
    """The parameters the file ``path`` gives each node (by fully qualified name), checked.

    Later entries win, as in :func:`params_for`.

    :param specs: every node of the run -> its parameter specs.
    :raises ParamsFileError: naming the file, the entry and the parameter: what
        :func:`load_params_file` refuses, an entry that matches no node, a parameter no
        matched node declares, a value of the wrong type or out of its range.
    """
    out: dict[str, dict[str, Any]] = {name: {} for name in specs}
    for key, pattern, params in _entries(path):
        matched = [name for name in specs if pattern.match(name)]
        if not matched:
            raise ParamsFileError(f'parameter file {path}: no node of the run matches the '
                                  f'entry {key!r} (nodes: {", ".join(specs)})')
        for pname, value in params.items():
            if pname in ROS_PARAMETERS:
                for node in matched:
                    out[node][pname] = value
                continue
            takers = [n for n in matched if any(s.name == pname for s in specs[n])]
            if not takers:
                names = sorted({s.name for n in matched for s in specs[n]})
                raise ParamsFileError(f'parameter file {path}: {key}: no parameter {pname!r} '
                                      f'(the matched nodes have: {", ".join(names)})')
            for node in takers:
                spec = next(s for s in specs[node] if s.name == pname)
                out[node][pname] = _coerced(spec, value, f'parameter file {path}: {node}')
    return out
