"""The request parser is total: any text, bytes or JSON value gives a request or a refusal.

Hypothesis (derandomised) draws arbitrary JSON values, messages shaped like requests with
arbitrary or edge values (NaN, +-Infinity, 1e308, integers of hundreds of digits, bools,
strings that look like numbers, deep nesting), arbitrary text and bytes, and mutations of
valid messages. The parser must not raise; what it returns is a request whose every value
is finite and in range, or a refusal that says why and is strict JSON to send.
"""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from ispace_console.protocol import (
    LINKS,
    MAX_MESSAGE,
    GoalRequest,
    LinkRequest,
    Refusal,
    StopRequest,
    parse_request,
)

N_STRUCTURED = 500
SETTINGS = settings(max_examples=N_STRUCTURED, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))
ROBOTS = ('ugv0', 'ugv1')
LIMITS = {'delay': (0.0, 3600.0), 'jitter': (0.0, 3600.0), 'loss': (0.0, 1.0)}
KINDS = ('message', 'goal', 'link', 'stop')
HUGE = 10 ** 400
EDGE_NUMBERS = (math.nan, math.inf, -math.inf, 1e308, -1e308, -0.0, 5e-324, HUGE, -HUGE,
                2 ** 64, 0, 1, -1, 0.5, 3600.0, 3600.0000001)
WORDS = ('goal', 'link', 'stop', 'all', 'ugv0', 'ugv1', 'ugv9', 'uplink', 'downlink', 'both',
         '0.3', '', 'NaN', 'true')

scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.sampled_from(EDGE_NUMBERS),
                    st.floats(), st.text(max_size=12), st.sampled_from(WORDS))
json_values = st.recursive(
    scalars, lambda kids: st.one_of(st.lists(kids, max_size=4),
                                    st.dictionaries(st.text(max_size=6), kids, max_size=4)),
    max_leaves=20)
numbers = st.one_of(st.sampled_from(EDGE_NUMBERS), st.floats(-2.0, 2.0), st.integers(-5, 5),
                    json_values)
# shaped like requests: a known type mostly, the keys the parser reads, any values
messages = st.fixed_dictionaries(
    {'type': st.one_of(st.sampled_from(('goal', 'link', 'stop', 'dance')), json_values)},
    optional={'robot': st.one_of(st.sampled_from((*ROBOTS, 'all', 'ugv9')), json_values),
              **{k: numbers for k in ('u', 'v', 'x', 'y', 'delay', 'jitter', 'loss')},
              'link': st.one_of(st.sampled_from((*LINKS, 'both', 'sideways')), json_values),
              'hold': st.one_of(st.booleans(), json_values)})


@st.composite
def nasty_texts(draw: Any) -> str:
    """Deep nesting, numbers of many digits, JSON's non-standard literals, long texts."""
    kind = draw(st.sampled_from(('nest', 'digits', 'literal', 'long', 'cut')))
    if kind == 'nest':
        opener = draw(st.sampled_from(('[', '{"a":', '[{"type":')))
        return opener * draw(st.integers(1, MAX_MESSAGE // len(opener) + 10))
    if kind == 'digits':
        digits = '9' * draw(st.integers(300, 4100))
        key = draw(st.sampled_from(('u', 'x', 'delay', 'loss', 'robot', 'type')))
        return json.dumps({'type': 'goal', 'robot': 'ugv0', 'u': 0.5, 'v': 0.5, 'x': 1, 'y': 1,
                           'delay': 0.1}).replace(f'"{key}": ', f'"{key}": {digits}, "_": ', 1)
    if kind == 'literal':
        lit = draw(st.sampled_from(('NaN', 'Infinity', '-Infinity', '1e999', '-1e999')))
        key = draw(st.sampled_from(('u', 'v', 'x', 'delay', 'jitter', 'loss', 'hold')))
        kind_of = 'link' if key in LIMITS else 'stop' if key == 'hold' else 'goal'
        return f'{{"type": "{kind_of}", "robot": "ugv0", "v": 0.5, "{key}": {lit}}}'
    if kind == 'long':
        return draw(st.sampled_from(('x', ' ', '\u00e9', '['))) * draw(
            st.integers(MAX_MESSAGE - 2, MAX_MESSAGE + 2))
    text = json.dumps(draw(messages))  # a message cut, with junk put in
    at = draw(st.integers(0, len(text)))
    return text[:at] + draw(st.text(max_size=4)) + text[at + draw(st.integers(0, 3)):]


def check(out: object) -> None:
    """A request with sound values, or a refusal that is strict JSON; nothing else."""
    if isinstance(out, Refusal):
        assert out.request in KINDS and isinstance(out.message, str) and out.message
        json.dumps(out.as_json(), allow_nan=False)
    elif isinstance(out, GoalRequest):
        assert out.robot in ROBOTS and math.isfinite(out.a) and math.isfinite(out.b)
        assert isinstance(out.view, bool)
    elif isinstance(out, LinkRequest):
        assert set(out.robots) <= set(ROBOTS) and set(out.links) <= set(LINKS) and out.values
        for key, value in out.values.items():
            low, high = LIMITS[key]
            assert isinstance(value, float) and low <= value <= high
    else:
        assert isinstance(out, StopRequest) and isinstance(out.hold, bool), out


def parse(text: str | bytes) -> object:
    return parse_request(text, ROBOTS, LIMITS)


@SETTINGS
@given(json_values)
def test_any_json_value_gives_a_request_or_a_refusal(value: Any) -> None:
    check(parse(json.dumps(value)))


@SETTINGS
@given(messages)
@example({'type': 'goal', 'robot': 'ugv0', 'x': HUGE, 'y': 1})
@example({'type': 'link', 'robot': 'all', 'loss': -HUGE})
def test_any_request_shaped_message_gives_a_request_or_a_refusal(msg: dict[str, Any]) -> None:
    check(parse(json.dumps(msg)))


@SETTINGS
@given(st.one_of(st.text(), st.text(max_size=MAX_MESSAGE + 8, min_size=MAX_MESSAGE - 8),
                 nasty_texts()))
@example('[' * 2040)
@example('{"type": "goal", "robot": "ugv0", "x": 1' + '0' * 400 + ', "y": 1}')
def test_any_text_gives_a_request_or_a_refusal(text: str) -> None:
    check(parse(text))


@SETTINGS
@given(st.one_of(st.binary(), st.text().map(lambda t: t.encode('utf-8', 'surrogatepass'))))
@example(b'\xff\xfe{"type": "stop"}')
def test_any_bytes_give_a_request_or_a_refusal(data: bytes) -> None:
    check(parse(data))


@pytest.mark.parametrize(('text', 'words'), [
    ('[' * 2040, 'nested too deep'),
    ('{"a":' * 800, 'not JSON'),  # cut short: within the decoder's depth
    ('{"type": "goal", "robot": "ugv0", "x": 1' + '0' * 400 + ', "y": 1}', 'too large'),
    ('{"type": "goal", "robot": "ugv0", "x": 1e999, "y": 1}', 'finite'),
    ('{"type": "link", "robot": "ugv0", "loss": -Infinity}', 'finite'),
    ('{"type": "goal", "robot": "ugv0", "u": 0.5, "v": NaN}', 'finite'),
    ('{"type": "goal", "robot": ' + '[' * 200 + ']' * 200 + '}', 'unknown robot'),
    ('{"type": "stop", "hold": "' + 'y' * 3000 + '"}', 'true or false'),
    ('9' * 4000, 'object'),
    ('x' * (MAX_MESSAGE + 1), 'at most'),
    ('\u00e9' * (MAX_MESSAGE // 2 + 1), 'at most'),
])
def test_the_nasty_cases_are_refused_with_a_reason(text: str, words: str) -> None:
    out = parse(text)
    assert isinstance(out, Refusal) and words in out.message, out
    assert len(out.message) < 200
    check(out)


def test_bytes_are_utf8_text() -> None:
    assert parse(b'{"type": "stop", "hold": false}') == StopRequest(False)
    out = parse(b'{"type": "stop", "hold": \xff}')
    assert isinstance(out, Refusal) and 'UTF-8' in out.message
