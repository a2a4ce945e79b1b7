"""Declare a node's parameters once, with descriptions and ranges, and fail fast.

A node lists its parameters as ``Param`` specs, calls ``declare_params`` in its constructor
and builds the frozen dataclass its algorithm takes from the returned values, again in the
``on_change`` callback whenever a value changes while it runs. A bad value (out of range,
not one of the choices, failing a check) raises ``ParameterError`` naming the parameter at
start, and is refused with the same message when set while the node runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter


class ParameterError(ValueError):
    """A parameter value that the node refuses; the message names the parameter."""


@dataclass(frozen=True)
class Param:
    """One parameter: name, default (its type fixes the parameter's type), meaning, bounds.

    :param low: inclusive lower bound for numbers (``None``: unbounded).
    :param high: inclusive upper bound for numbers (``None``: unbounded).
    :param choices: the allowed values of a string parameter.
    :param check: a predicate on the value, with ``check_text`` saying what it requires.
    :param read_only: cannot be changed after start.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    check: Callable[[Any], bool] | None = None
    check_text: str = ''
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor with the description and range that tools show."""
        desc = ParameterDescriptor(description=self.description, read_only=self.read_only)
        constraints = []
        bounded = self.low is not None or self.high is not None
        if isinstance(self.default, bool) or not bounded:
            pass
        elif isinstance(self.default, int):
            desc.integer_range = [
                IntegerRange(
                    from_value=int(self.low if self.low is not None else -(2**63)),
                    to_value=int(self.high if self.high is not None else 2**63 - 1),
                    step=0,
                )
            ]
        elif isinstance(self.default, float):
            desc.floating_point_range = [
                FloatingPointRange(
                    from_value=float(self.low if self.low is not None else -math.inf),
                    to_value=float(self.high if self.high is not None else math.inf),
                    step=0.0,
                )
            ]
        if self.choices:
            constraints.append('one of: ' + ', '.join(self.choices))
        if self.check_text:
            constraints.append(self.check_text)
        desc.additional_constraints = '; '.join(constraints)
        return desc

    def validate(self, value: Any) -> None:
        """Raise ParameterError when ``value`` is not acceptable."""
        if isinstance(value, float) and math.isnan(value):
            raise ParameterError(f'parameter {self.name!r}: NaN is not a valid value')
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.low is not None and value < self.low:
                raise ParameterError(f'parameter {self.name!r}: {value} is below {self.low}')
            if self.high is not None and value > self.high:
                raise ParameterError(f'parameter {self.name!r}: {value} is above {self.high}')
        if self.choices is not None and value not in self.choices:
            raise ParameterError(
                f'parameter {self.name!r}: {value!r} is not one of {", ".join(self.choices)}'
            )
        if self.check is not None and not self.check(value):
            raise ParameterError(f'parameter {self.name!r}: {value!r}: {self.check_text}')


# The parameter of every managed node (ispace_common.lifecycle.ManagedNode).
AUTOSTART = Param('autostart', True, 'Configure and activate at start-up (false: stay '
                  'unconfigured until a lifecycle manager drives the transitions)',
                  read_only=True)

OnChange = Callable[['NodeParams', frozenset[str]], None]
ExtraCheck = Callable[[Mapping[str, Any]], 'str | None']


class NodeParams(Mapping[str, Any]):
    """A node's declared parameters: the current values, kept in step with every change.

    Built by :func:`declare_params`. Reading ``params[name]`` is a dict look-up, not a
    ``get_parameter`` call; the node rebuilds its algorithm's frozen config in ``on_change``.
    """

    def __init__(self, values: dict[str, Any]) -> None:
        self._values = values

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)


def declare_params(
    node: Node,
    specs: Sequence[Param],
    *,
    on_change: OnChange | None = None,
    extra_check: ExtraCheck | None = None,
) -> NodeParams:
    """Declare every spec on ``node``, validate the values, and watch later changes.

    The one pattern for parameters that change while a node runs: a change that fails a spec
    (or ``extra_check``) is refused at set time with a reason naming the parameter; an
    accepted one updates the returned :class:`NodeParams` and then calls
    ``on_change(params, changed_names)``, on the thread that set it.

    :param on_change: rebuilds what depends on the values; ``None`` when nothing does.
    :param extra_check: at set time, sees the whole would-be set of values and returns a
        reason to refuse a combination, or ``None`` (the start values are checked where the
        node builds its config from them).
    :raises ParameterError: the first bad value at start, with the parameter's name.
    """
    values: dict[str, Any] = {}
    for spec in specs:
        try:
            node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except Exception as exc:  # rclpy's type and range errors, reworded with the name
            raise ParameterError(f'parameter {spec.name!r}: {exc}') from exc
        value = node.get_parameter(spec.name).value
        spec.validate(value)
        values[spec.name] = value
    params = NodeParams(values)
    by_name = {spec.name: spec for spec in specs}

    def on_set(changes: list[Parameter]) -> SetParametersResult:
        for p in changes:
            spec = by_name.get(p.name)
            if spec is None:
                continue
            try:
                spec.validate(p.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if extra_check is not None:
            merged = dict(values)
            merged.update({p.name: p.value for p in changes if p.name in by_name})
            reason = extra_check(merged)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def after_set(changes: list[Parameter]) -> None:
        changed = frozenset(p.name for p in changes if p.name in by_name)
        for p in changes:
            if p.name in by_name:
                values[p.name] = p.value
        if changed and on_change is not None:
            on_change(params, changed)

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)
    return params


def refusal_of(build: Callable[[Mapping[str, Any]], object]) -> ExtraCheck:
    """An ``extra_check`` that refuses the values for which ``build`` raises ValueError.

    ``build`` is the function that makes the node's config from its values (raising
    ``ParameterError``, a ValueError, on a bad combination), so the rule lives in one place.
    """

    def check(values: Mapping[str, Any]) -> str | None:
        try:
            build(values)
        except ValueError as exc:
            return str(exc)
        return None

    return check


def params_table(specs: Iterable[Param]) -> str:
    """A Markdown table of the specs, for README.md (name, default, range, description)."""
    rows = ['| parameter | default | range | description |', '|---|---|---|---|']
    for s in specs:
        if s.choices:
            rng = ', '.join(s.choices)
        elif s.low is not None or s.high is not None:
            rng = f'[{s.low if s.low is not None else "-inf"}, '
            rng += f'{s.high if s.high is not None else "inf"}]'
        else:
            rng = s.check_text
        text = s.description.replace('|', '\\|')  # a bare | would split the table cell
        rows.append(f'| `{s.name}` | `{s.default!r}` | {rng} | {text} |')
    return '\n'.join(rows)
