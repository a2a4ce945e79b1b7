"""Parameters declared once: ranges, refusals at start and at set time, one change callback."""

from __future__ import annotations

import math

import pytest
from ispace_common.params import (
    Param,
    ParameterError,
    declare_params,
    params_table,
    refusal_of,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

SPECS = (
    Param('gain', 1.0, 'A gain [1]', low=0.0, high=10.0),
    Param('count', 3, 'How many', low=1, high=5),
    Param('mode', 'a', 'Which mode', choices=('a', 'b')),
    Param('name', 'x', 'A name', check=lambda v: v.isidentifier(), check_text='an identifier'),
    Param('fixed', 2.0, 'Set at start only', read_only=True),
)


def _node(ros, **overrides: object) -> Node:
    return ros.node('params_under_test', parameter_overrides=[
        Parameter(k, value=v) for k, v in overrides.items()])


def test_values_and_descriptors(ros) -> None:
    node = _node(ros, gain=2.5)
    params = declare_params(node, SPECS)
    assert dict(params) == {'gain': 2.5, 'count': 3, 'mode': 'a', 'name': 'x', 'fixed': 2.0}
    desc = node.describe_parameter('gain')
    assert desc.description == 'A gain [1]'
    assert (desc.floating_point_range[0].from_value, desc.floating_point_range[0].to_value) == (
        0.0, 10.0)
    assert node.describe_parameter('count').integer_range[0].to_value == 5
    assert 'one of: a, b' in node.describe_parameter('mode').additional_constraints
    assert node.describe_parameter('fixed').read_only


@pytest.mark.parametrize(('name', 'value', 'message'), [
    ('gain', 11.0, "'gain'"), ('gain', math.nan, "'gain'"), ('count', 0, "'count'"),
    ('mode', 'c', "'mode'"), ('name', 'not one', "'name'"), ('gain', 'text', "'gain'"),
])
def test_a_bad_start_value_names_the_parameter(ros, name: str, value: object,
                                               message: str) -> None:
    node = _node(ros, **{name: value})
    with pytest.raises(ParameterError, match=message):
        declare_params(node, SPECS)


def test_changes_are_validated_then_seen_through_on_change(ros) -> None:
    node = _node(ros)
    seen: list[tuple[dict, frozenset[str]]] = []
    params = declare_params(node, SPECS, on_change=lambda p, names: seen.append((dict(p),
                                                                                  names)))
    result = node.set_parameters([Parameter('gain', value=20.0)])[0]
    assert not result.successful and 'gain' in result.reason and '10.0' in result.reason
    assert params['gain'] == 1.0 and seen == []
    result = node.set_parameters_atomically([Parameter('gain', value=4.0),
                                             Parameter('mode', value='b')])
    assert result.successful
    assert params['gain'] == 4.0 and params['mode'] == 'b'
    assert seen == [({**dict(params)}, frozenset({'gain', 'mode'}))]
    assert not node.set_parameters([Parameter('fixed', value=3.0)])[0].successful
    result = node.set_parameters([Parameter('name', value='two words')])[0]
    assert not result.successful and "'name'" in result.reason  # our check, not rclpy's


def test_extra_check_refuses_a_combination(ros) -> None:
    node = _node(ros)

    def check(values: object) -> str | None:
        assert isinstance(values, dict)
        return 'count 5 needs mode b' if values['count'] == 5 and values['mode'] != 'b' else None

    params = declare_params(node, SPECS, extra_check=check)
    result = node.set_parameters([Parameter('count', value=5)])[0]
    assert not result.successful and result.reason == 'count 5 needs mode b'
    assert node.set_parameters_atomically([Parameter('count', value=5),
                                           Parameter('mode', value='b')]).successful
    assert params['count'] == 5


def test_the_readme_table_has_a_row_per_parameter() -> None:
    table = params_table(SPECS).splitlines()
    assert table[0] == '| parameter | default | range | description |'
    assert table[2] == '| `gain` | `1.0` | [0.0, 10.0] | A gain [1] |'
    assert table[4] == "| `mode` | `'a'` | a, b | Which mode |"
    assert table[5] == "| `name` | `'x'` | an identifier | A name |"
    assert len(table) == 2 + len(SPECS)


def test_refusal_of_turns_a_config_builder_into_an_extra_check() -> None:
    def build(values: object) -> int:
        assert isinstance(values, dict)
        if values['low'] > values['high']:
            raise ParameterError("parameter 'low': above 'high'")
        return 1

    check = refusal_of(build)
    assert check({'low': 1, 'high': 2}) is None
    assert check({'low': 3, 'high': 2}) == "parameter 'low': above 'high'"
