"""The console's WebSocket protocol: client requests parsed and checked, frames packed.

Client -> server text messages are JSON objects with a ``type``: ``goal`` (``robot`` and
either view fractions ``u``, ``v`` or map ``x``, ``y`` [m]), ``link`` (``robot`` or
``all``; ``link`` ``uplink``, ``downlink`` or ``both``, default both; any of ``delay``,
``jitter`` [s], ``loss``), ``stop`` (``hold`` true or false). Anything else is a
:class:`Refusal` whose text the page shows: longer than :data:`MAX_MESSAGE` bytes, not
UTF-8, not JSON (nested too deep for the decoder too), not an object, an unknown type, an
unknown robot, a value that is not a JSON number (or a bool, NaN, +-Infinity, or too large
for a float) or out of its range. :func:`parse_request` is total: whatever it is given, it
returns a request or a refusal. Server -> client binary messages: a 4-byte big-endian
header length, the JSON header, the payload (:func:`pack_binary`). No ROS imports.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

LINKS = ('uplink', 'downlink')
LINK_VALUES = ('delay', 'jitter', 'loss')
MAX_MESSAGE = 4096  # [bytes] a longer client message is refused unread
_SHOWN = 40  # [characters] of a refused value quoted back


@dataclass(frozen=True)
class Refusal:
    """A request that is not taken: its kind (``goal``, ``link``, ``stop``, ``message``)."""

    request: str
    message: str

    def as_json(self) -> dict[str, Any]:
        """The ``refused`` message to the client."""
        return {'type': 'refused', 'request': self.request, 'message': self.message}


@dataclass(frozen=True)
class GoalRequest:
    """A goal for ``robot``: view fractions (``view`` true) or a map point [m] in (a, b)."""

    robot: str
    a: float
    b: float
    view: bool


@dataclass(frozen=True)
class LinkRequest:
    """New settings of the links of ``robots``: {value name: value}."""

    robots: tuple[str, ...]
    links: tuple[str, ...]
    values: dict[str, float]


@dataclass(frozen=True)
class StopRequest:
    """Stop every robot (``hold`` true) or release them."""

    hold: bool


Request = GoalRequest | LinkRequest | StopRequest
# name -> (low, high) of each link value, inclusive (the relay's declared ranges)
Limits = Mapping[str, tuple[float, float]]


def _show(value: Any) -> str:
    """A value as JSON, cut short; never raises (any value the decoder made)."""
    try:
        text = json.dumps(value)
    except (ValueError, TypeError, RecursionError):
        text = type(value).__name__
    return text[:_SHOWN] + ('…' if len(text) > _SHOWN else '')


def _number(msg: Mapping[str, Any], key: str, kind: str) -> float | Refusal:
    value = msg[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return Refusal(kind, f'{key} must be a number, got {_show(value)}')
    try:
        number = float(value)
    except OverflowError:  # an integer of hundreds of digits
        return Refusal(kind, f'{key} must be a finite number, got an integer too large '
                             'for a float')
    if not math.isfinite(number):
        return Refusal(kind, f'{key} must be a finite number, got {number}')
    return number


def _robot(msg: Mapping[str, Any], kind: str, robots: Sequence[str],
           allow_all: bool = False) -> str | Refusal:
    rid = msg.get('robot')
    if allow_all and rid == 'all':
        return 'all'
    if not isinstance(rid, str) or rid not in robots:
        known = ', '.join(robots) + (', all' if allow_all else '')
        return Refusal(kind, f'unknown robot {_show(rid)} (known: {known})')
    return rid


def _goal(msg: Mapping[str, Any], robots: Sequence[str]) -> Request | Refusal:
    rid = _robot(msg, 'goal', robots)
    if isinstance(rid, Refusal):
        return rid
    if 'u' in msg or 'v' in msg:
        keys, view = ('u', 'v'), True
    elif 'x' in msg or 'y' in msg:
        keys, view = ('x', 'y'), False
    else:
        return Refusal('goal', 'a goal needs u and v (view fractions) or x and y (map, m)')
    missing = [k for k in keys if k not in msg]
    if missing:
        return Refusal('goal', f'a goal with {keys[0]}, {keys[1]} lacks {missing[0]}')
    a, b = _number(msg, keys[0], 'goal'), _number(msg, keys[1], 'goal')
    for value in (a, b):
        if isinstance(value, Refusal):
            return value
    assert isinstance(a, float) and isinstance(b, float)
    return GoalRequest(rid, a, b, view)


def _link(msg: Mapping[str, Any], robots: Sequence[str], limits: Limits) -> Request | Refusal:
    rid = _robot(msg, 'link', robots, allow_all=True)
    if isinstance(rid, Refusal):
        return rid
    link = msg.get('link', 'both')
    if link not in (*LINKS, 'both'):
        return Refusal('link', f'link must be uplink, downlink or both, got {_show(link)}')
    values: dict[str, float] = {}
    for key in LINK_VALUES:
        if key not in msg:
            continue
        value = _number(msg, key, 'link')
        if isinstance(value, Refusal):
            return value
        low, high = limits.get(key, (-math.inf, math.inf))
        if not low <= value <= high:
            unit = '' if key == 'loss' else ' s'
            return Refusal('link', f'{key} {value:g}{unit} is out of range '
                                   f'[{low:g}, {high:g}]{unit}')
        values[key] = value
    if not values:
        return Refusal('link', 'a link change needs delay, jitter or loss')
    return LinkRequest(tuple(robots) if rid == 'all' else (rid,),
                       LINKS if link == 'both' else (link,), values)


def _stop(msg: Mapping[str, Any]) -> Request | Refusal:
    hold = msg.get('hold', True)
    if not isinstance(hold, bool):
        return Refusal('stop', f'hold must be true or false, got {_show(hold)}')
    return StopRequest(hold)


def parse_request(text: str | bytes, robots: Sequence[str], limits: Limits) -> Request | Refusal:
    """The request of one client message, or why it is refused; never raises.

    :param text: the message (bytes: UTF-8 text).
    :param robots: the robot ids a request may name.
    :param limits: the ranges of the link values.
    """
    size = len(text if isinstance(text, bytes) else text.encode('utf-8', 'surrogatepass'))
    if size > MAX_MESSAGE:
        return Refusal('message', f'message of {size} bytes refused (at most {MAX_MESSAGE})')
    if isinstance(text, bytes):
        try:
            text = text.decode('utf-8')
        except UnicodeDecodeError as exc:
            return Refusal('message', f'not UTF-8 text: {exc.reason} at byte {exc.start}')
    try:
        msg = json.loads(text)
    except RecursionError:
        return Refusal('message', 'not JSON this server reads: nested too deep')
    except ValueError as exc:  # JSONDecodeError; an integer of more digits than Python takes
        return Refusal('message', f'not JSON: {exc}')
    if not isinstance(msg, dict):
        return Refusal('message', 'a message must be a JSON object with a "type"')
    kind = msg.get('type')
    if kind == 'goal':
        return _goal(msg, robots)
    if kind == 'link':
        return _link(msg, robots, limits)
    if kind == 'stop':
        return _stop(msg)
    return Refusal('message', f'unknown message type {_show(kind)} (goal, link, '
                              'stop)')


def pack_binary(header: Mapping[str, Any], payload: bytes) -> bytes:
    """A binary message: 4-byte big-endian header length, the JSON header, the payload."""
    head = json.dumps(header, separators=(',', ':')).encode()
    return struct.pack('>I', len(head)) + head + payload


def unpack_binary(data: bytes) -> tuple[dict[str, Any], bytes]:
    """(header, payload) of a :func:`pack_binary` message; :raises ValueError: malformed."""
    if len(data) < 4:
        raise ValueError('binary message shorter than its length prefix')
    (n,) = struct.unpack('>I', data[:4])
    if 4 + n > len(data):
        raise ValueError(f'header of {n} bytes runs past the message ({len(data)} bytes)')
    header = json.loads(data[4:4 + n])
    if not isinstance(header, dict):
        raise ValueError('binary header is not a JSON object')
    return header, data[4 + n:]
