"""What the bridge takes from a Foxglove client: a goal on ``/<id>/goal_pose``, nothing else.

A client advertises a channel (topic, schema name, encoding) before it publishes on it; the
bridge takes a channel only when it names a ``goal_pose`` topic that the ROS graph has (the
planner subscribes it), the schema ``geometry_msgs/msg/PoseStamped`` (or its ROS 1 style
name) and the encoding ``cdr`` or ``json``. A JSON goal is a PoseStamped as a JSON object
(``{"header": {"frame_id": "map"}, "pose": {"position": {"x": 1.0, "y": 2.0}}}``); a field
left out takes the ROS 2 message default (orientation w = 1), an unknown field or a value of
the wrong type is refused. Every goal is checked as the planner checks it (frame ``map`` or
empty, a finite position within the coordinate bound, a unit quaternion, a valid stamp).
Parsing is total: any bytes and any JSON value give a goal or an ``InvalidInputError``,
since a client is a stranger. No ROS imports: the node deserialises CDR and hands the fields
to :func:`checked_goal`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any

from ispace_common.validation import (
    BAD_STAMP,
    NON_FINITE,
    OUT_OF_RANGE,
    UNDECODABLE,
    InvalidInputError,
    check_frame,
    check_point,
    check_stamp,
    unit_quaternion,
)

GOAL_SCHEMAS = ('geometry_msgs/msg/PoseStamped', 'geometry_msgs/PoseStamped')
GOAL_ENCODINGS = ('cdr', 'json')
GOAL_SUFFIX = '/goal_pose'
# The largest JSON goal taken [bytes]: a PoseStamped is ~200 bytes of JSON.
MAX_JSON_BYTES = 4096

# Refusal reasons of client channels (counted per topic like input refusals).
NOT_A_GOAL_TOPIC = 'not_goal_pose'
WRONG_SCHEMA = 'wrong_schema'
WRONG_ENCODING = 'wrong_encoding'


@dataclass(frozen=True)
class Goal:
    """A checked goal pose in frame ``map``; ``sec``/``nanosec`` 0 means "stamp it now"."""

    x: float
    y: float
    z: float
    orientation: tuple[float, float, float, float]  # (x, y, z, w), unit norm
    frame_id: str
    sec: int
    nanosec: int


def absolute(topic: str) -> str:
    """``topic`` with one leading slash."""
    return '/' + topic.lstrip('/')


def shown(name: str, limit: int = 100) -> str:
    """A client-given name cut to ``limit`` characters for a message."""
    return name if len(name) <= limit else f'{name[:limit]}... ({len(name)} characters)'


def channel_refusal(topic: str, schema_name: str, encoding: str,
                    goal_topics: Collection[str]) -> tuple[str, str] | None:
    """Why a client channel is refused, as (reason, sentence); ``None`` when it is taken.

    :param goal_topics: the absolute ``.../goal_pose`` topics the ROS graph has now.
    """
    name = absolute(topic)
    if not name.endswith(GOAL_SUFFIX) or name not in goal_topics:
        return _topic_refusal(name, goal_topics)
    if schema_name not in GOAL_SCHEMAS:
        return WRONG_SCHEMA, (f'{name}: schema {shown(schema_name)!r} is not '
                              f'{GOAL_SCHEMAS[0]}')
    if encoding not in GOAL_ENCODINGS:
        return WRONG_ENCODING, (f'{name}: encoding {shown(encoding)!r} is not one of '
                                f'{list(GOAL_ENCODINGS)}')
    return None


def _topic_refusal(name: str, goal_topics: Collection[str]) -> tuple[str, str]:
    known = ', '.join(sorted(goal_topics)) or 'none yet'
    if not name.endswith(GOAL_SUFFIX):
        return NOT_A_GOAL_TOPIC, (f'{shown(name)}: clients may publish only goal_pose '
                                  f'topics (known: {known})')
    return NOT_A_GOAL_TOPIC, (f'{shown(name)}: no such goal topic in the graph (known: '
                              f'{known})')


def checked_goal(*, x: float, y: float, z: float,
                 orientation: tuple[float, float, float, float], frame_id: str, sec: int,
                 nanosec: int) -> Goal:
    """A :class:`Goal` from PoseStamped fields, checked as the planner checks a goal.

    :raises InvalidInputError: wrong frame, a non-finite or far position, a quaternion that
        is not of unit norm, a stamp with ``nanosec`` outside [0, 1e9) or ``sec`` not int32.
    """
    check_frame('goal_pose', frame_id)
    check_point('goal_pose position', x, y)
    if not math.isfinite(z):
        raise InvalidInputError(NON_FINITE, f'goal_pose position z is not finite: {z}')
    check_stamp('goal_pose', sec, nanosec)
    if not -2**31 <= sec < 2**31:
        raise InvalidInputError(BAD_STAMP, f'goal_pose stamp sec {sec} is not an int32')
    q = unit_quaternion('goal_pose orientation', *orientation)
    return Goal(float(x), float(y), float(z), q, frame_id or 'map', sec, nanosec)


_DEFAULTS: dict[str, dict[str, Any]] = {
    'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': ''},
    'pose': {'position': {'x': 0.0, 'y': 0.0, 'z': 0.0},
             'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}},
}
# Foxglove's names of fields, taken for the ROS 2 ones when those are absent.
_ALIASES = {'nsec': 'nanosec'}


def _number(where: str, value: object, default: float | int) -> float | int:
    """``value`` as the type of ``default``: an int stays exact, a float must fit a double."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidInputError(UNDECODABLE, f'{where} is not a number')
    if isinstance(default, int):
        if not isinstance(value, int):
            raise InvalidInputError(UNDECODABLE, f'{where} is not an integer')
        if not -2**63 <= value < 2**64:  # beyond any stamp field (and too long to print)
            raise InvalidInputError(OUT_OF_RANGE, f'{where} is beyond 64 bits')
        return value
    try:
        return float(value)
    except OverflowError:  # an integer beyond the doubles
        raise InvalidInputError(OUT_OF_RANGE, f'{where} is too large for a float') from None


def _merged(what: str, given: object, defaults: Mapping[str, Any]) -> dict[str, Any]:
    """``defaults`` overlaid with the JSON object ``given``, field names and types checked."""
    if not isinstance(given, dict):
        raise InvalidInputError(UNDECODABLE, f'{what} is not a JSON object')
    fields = dict(given)
    for alias, name in _ALIASES.items():
        if name in defaults and alias in fields and name not in fields:
            fields[name] = fields.pop(alias)
    unknown = sorted(repr(k) for k in set(fields) - set(defaults))
    if unknown:
        listed = ', '.join(shown(k, 40) for k in unknown[:5])
        more = f' and {len(unknown) - 5} more' if len(unknown) > 5 else ''
        raise InvalidInputError(UNDECODABLE, f'{what} has unknown fields {listed}{more}')
    out: dict[str, Any] = {}
    for key, default in defaults.items():
        value = fields.get(key, default)
        where = f'{what}.{key}'
        if isinstance(default, dict):
            out[key] = _merged(where, value, default)
        elif isinstance(default, str):
            if not isinstance(value, str):
                raise InvalidInputError(UNDECODABLE, f'{where} is not a string')
            out[key] = value
        else:
            out[key] = _number(where, value, default)
    return out


def goal_from_object(raw: object) -> Goal:
    """The goal of a decoded JSON value (a PoseStamped as nested objects), checked.

    ``header.stamp.nsec`` (Foxglove's name of the field) is taken for ``nanosec``.

    :raises InvalidInputError: for any value that is not such an object (unknown fields,
        wrong types, numbers beyond a double), or a goal :func:`checked_goal` refuses.
    """
    msg = _merged('goal_pose', raw, _DEFAULTS)
    pos, q = msg['pose']['position'], msg['pose']['orientation']
    return checked_goal(x=pos['x'], y=pos['y'], z=pos['z'],
                        orientation=(q['x'], q['y'], q['z'], q['w']),
                        frame_id=msg['header']['frame_id'],
                        sec=msg['header']['stamp']['sec'],
                        nanosec=msg['header']['stamp']['nanosec'])


def goal_from_json(data: bytes) -> Goal:
    """The goal of a JSON-encoded PoseStamped (UTF-8 bytes), checked.

    :raises InvalidInputError: too long, not UTF-8 JSON (NaN and Infinity included), or
        refused by :func:`goal_from_object`.
    """
    if len(data) > MAX_JSON_BYTES:
        raise InvalidInputError(UNDECODABLE, f'goal_pose JSON of {len(data)} bytes is longer '
                                             f'than {MAX_JSON_BYTES}')
    try:
        raw = json.loads(bytes(data).decode('utf-8'), parse_constant=_no_constant)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        raise InvalidInputError(UNDECODABLE, f'goal_pose is not JSON: {exc}') from exc
    return goal_from_object(raw)


def _no_constant(name: str) -> float:
    """Refuse NaN and Infinity literals (json.loads takes them by default)."""
    raise ValueError(f'{name} is not a number JSON allows')
