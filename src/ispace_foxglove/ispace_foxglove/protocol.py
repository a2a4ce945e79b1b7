"""The Foxglove WebSocket protocol (``foxglove.websocket.v1``): what clients send, what we send.

The messages of https://github.com/foxglove/ws-protocol (docs/spec.md) that the bridge
serves: from a client, JSON ``subscribe``, ``unsubscribe``, ``advertise`` and
``unadvertise`` and binary client message data (opcode 1: uint32 channel id, payload); from
the server, JSON ``serverInfo``, ``status``, ``advertise`` and ``unadvertise`` and binary
message data (opcode 1: uint32 subscription id, uint64 time [ns], payload), all integers
little endian. Parsing is total: any text or bytes give a message or a
:class:`ProtocolError` with a short reason, so a hostile client costs a refusal, never an
exception elsewhere. No I/O here: :mod:`ispace_foxglove.server` moves the messages.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Any

# Subprotocol names taken: the spec's (Foxglove's app, Studio and bridges offer it) and the
# name foxglove-sdk gives the same protocol.
SUBPROTOCOLS = ('foxglove.websocket.v1', 'foxglove.sdk.v1')
CLIENT_DATA = 0x01  # binary opcode of client message data
SERVICE_CALL = 0x02  # binary opcode of a service call request (no services are served)
MESSAGE_DATA = 0x01  # binary opcode of server message data
CLIENT_DATA_HEADER = 5  # opcode + uint32 channel id
MESSAGE_DATA_HEADER = 13  # opcode + uint32 subscription id + uint64 time
# Status levels.
INFO, WARNING, ERROR = 0, 1, 2
# Bounds of the fields of one client message (a client message is at most 64 KiB of JSON).
MAX_TOPIC = 1024  # characters of a topic name
MAX_NAME = 256  # characters of a schema name or an encoding
MAX_UINT32 = 2**32 - 1
# Ops of the spec that need a capability the server does not advertise.
UNSERVED_OPS = ('getParameters', 'setParameters', 'subscribeParameterUpdates',
                'unsubscribeParameterUpdates', 'subscribeConnectionGraph',
                'unsubscribeConnectionGraph', 'fetchAsset')

# Refusal reasons (counted on diagnostics): of a message, and of the server's own bounds.
BAD_MESSAGE = 'bad_message'
UNSUPPORTED = 'unsupported'
TOO_MANY_CLIENTS = 'too_many_clients'
TOO_MANY_CHANNELS = 'too_many_channels'
TOO_LARGE = 'too_large'
BAD_FRAME = 'bad_frame'
TOO_SLOW = 'too_slow'
BUSY = 'busy'
UNKNOWN_CHANNEL = 'unknown_channel'
BAD_SUBSCRIPTION = 'bad_subscription'
INTERNAL_ERROR = 'internal_error'
NO_SUBPROTOCOL = 'no_subprotocol'


class ProtocolError(ValueError):
    """A client message the protocol does not allow; ``reason`` is a short counter key."""

    def __init__(self, reason: str, text: str) -> None:
        super().__init__(text)
        self.reason = reason


@dataclass(frozen=True)
class ClientChannel:
    """A channel a client advertises to publish on."""

    id: int
    topic: str
    encoding: str
    schema_name: str


@dataclass(frozen=True)
class Subscribe:
    """``subscribe``: (subscription id, channel id) pairs."""

    subscriptions: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class Unsubscribe:
    """``unsubscribe``: subscription ids."""

    ids: tuple[int, ...]


@dataclass(frozen=True)
class Advertise:
    """A client's ``advertise``."""

    channels: tuple[ClientChannel, ...]


@dataclass(frozen=True)
class Unadvertise:
    """A client's ``unadvertise``: its channel ids."""

    ids: tuple[int, ...]


@dataclass(frozen=True)
class ClientData:
    """Binary client message data on one of the client's channels."""

    channel: int
    payload: bytes


ClientMessage = Subscribe | Unsubscribe | Advertise | Unadvertise | ClientData


def short(text: str, limit: int = 80) -> str:
    """``repr`` of ``text`` cut to about ``limit`` characters (client strings in messages)."""
    if len(text) <= limit:
        return repr(text)
    return repr(text[:limit]) + f'... ({len(text)} characters)'


def _no_constant(name: str) -> float:
    raise ValueError(f'{name} is not a number JSON allows')


def _uint32(value: object, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_UINT32:
        raise ProtocolError(BAD_MESSAGE, f'{what} is not an integer in [0, 2^32)')
    return value


def _string(obj: dict[str, Any], key: str, what: str, limit: int, *,
            required: bool = True) -> str:
    value = obj.get(key)
    if value is None and not required:
        return ''
    if not isinstance(value, str):
        raise ProtocolError(BAD_MESSAGE, f'{what}.{key} is not a string')
    if len(value) > limit:
        raise ProtocolError(BAD_MESSAGE, f'{what}.{key} is longer than {limit} characters')
    return value


def _list(msg: dict[str, Any], key: str, op: str) -> list[Any]:
    value = msg.get(key)
    if not isinstance(value, list):
        raise ProtocolError(BAD_MESSAGE, f'{op}.{key} is not an array')
    return value


def _object(value: object, what: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ProtocolError(BAD_MESSAGE, f'{what} is not a JSON object')
    return value


def _client_channel(value: object, at: int) -> ClientChannel:
    what = f'advertise.channels[{at}]'
    chan = _object(value, what)
    for key in ('schema', 'schemaEncoding'):  # optional, not used: only their type checked
        if chan.get(key) is not None and not isinstance(chan[key], str):
            raise ProtocolError(BAD_MESSAGE, f'{what}.{key} is not a string')
    return ClientChannel(id=_uint32(chan.get('id'), f'{what}.id'),
                         topic=_string(chan, 'topic', what, MAX_TOPIC),
                         encoding=_string(chan, 'encoding', what, MAX_NAME),
                         schema_name=_string(chan, 'schemaName', what, MAX_NAME))


def parse_object(msg: object) -> ClientMessage:
    """The client message of a decoded JSON value.

    :raises ProtocolError: not an object with a known ``op`` and well-formed fields.
    """
    obj = _object(msg, 'a client message')
    op = obj.get('op')
    if op == 'subscribe':
        subs = []
        for at, item in enumerate(_list(obj, 'subscriptions', op)):
            sub = _object(item, f'subscribe.subscriptions[{at}]')
            subs.append((_uint32(sub.get('id'), f'subscriptions[{at}].id'),
                         _uint32(sub.get('channelId'), f'subscriptions[{at}].channelId')))
        return Subscribe(tuple(subs))
    if op == 'unsubscribe':
        return Unsubscribe(tuple(_uint32(v, f'subscriptionIds[{at}]')
                                 for at, v in enumerate(_list(obj, 'subscriptionIds', op))))
    if op == 'advertise':
        return Advertise(tuple(_client_channel(v, at)
                               for at, v in enumerate(_list(obj, 'channels', op))))
    if op == 'unadvertise':
        return Unadvertise(tuple(_uint32(v, f'channelIds[{at}]')
                                 for at, v in enumerate(_list(obj, 'channelIds', op))))
    if isinstance(op, str) and op in UNSERVED_OPS:
        raise ProtocolError(UNSUPPORTED, f'op {op!r} needs a capability this server lacks')
    shown = short(op) if isinstance(op, str) else type(op).__name__
    raise ProtocolError(BAD_MESSAGE, f'unknown op {shown}')


def parse_text(text: str) -> ClientMessage:
    """The client message of one text (JSON) WebSocket message.

    :raises ProtocolError: not JSON (NaN and Infinity included), or :func:`parse_object`'s.
    """
    try:
        value = json.loads(text, parse_constant=_no_constant)
    except (ValueError, RecursionError) as exc:  # ValueError: also too many digits
        raise ProtocolError(BAD_MESSAGE, f'not JSON: {short(str(exc), 60)}') from exc
    return parse_object(value)


def parse_binary(data: bytes) -> ClientData:
    """The client message data of one binary WebSocket message.

    :raises ProtocolError: empty, another opcode, or shorter than its header.
    """
    if not data:
        raise ProtocolError(BAD_MESSAGE, 'an empty binary message')
    if data[0] == SERVICE_CALL:
        raise ProtocolError(UNSUPPORTED, 'a service call: this server offers no services')
    if data[0] != CLIENT_DATA:
        raise ProtocolError(BAD_MESSAGE, f'unknown binary opcode {data[0]}')
    if len(data) < CLIENT_DATA_HEADER:
        raise ProtocolError(BAD_MESSAGE, f'client message data of {len(data)} bytes has no '
                                         'channel id')
    (channel,) = struct.unpack_from('<I', data, 1)
    return ClientData(channel, bytes(data[CLIENT_DATA_HEADER:]))


# What the server sends --------------------------------------------------------------------

def _json(msg: dict[str, Any]) -> str:
    # ASCII only: a client's lone surrogate (valid in JSON text) escaped, never sent raw.
    return json.dumps(msg, separators=(',', ':'))


def server_info(name: str, capabilities: list[str], encodings: list[str],
                session_id: str, metadata: dict[str, str] | None = None) -> str:
    """The ``serverInfo`` message."""
    msg: dict[str, Any] = {'op': 'serverInfo', 'name': name, 'capabilities': capabilities,
                           'supportedEncodings': encodings, 'sessionId': session_id}
    if metadata:
        msg['metadata'] = metadata
    return _json(msg)


@dataclass(frozen=True)
class Channel:
    """A channel the server advertises (schema text as the ``schema`` field carries it)."""

    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str
    metadata: dict[str, str] | None = None


def channel_json(channel_id: int, topic: str, encoding: str, schema_name: str, schema: str,
                 schema_encoding: str, metadata: dict[str, str] | None = None
                 ) -> dict[str, Any]:
    """One channel of an ``advertise`` message."""
    out: dict[str, Any] = {'id': channel_id, 'topic': topic, 'encoding': encoding,
                           'schemaName': schema_name, 'schemaEncoding': schema_encoding,
                           'schema': schema}
    if metadata:
        out['metadata'] = metadata
    return out


def advertise(channels: list[dict[str, Any]]) -> str:
    """The ``advertise`` message of channels made by :func:`channel_json`."""
    return _json({'op': 'advertise', 'channels': channels})


def unadvertise(ids: list[int]) -> str:
    """The ``unadvertise`` message."""
    return _json({'op': 'unadvertise', 'channelIds': ids})


def status(level: int, message: str) -> str:
    """A ``status`` message (``level`` :data:`INFO`, :data:`WARNING` or :data:`ERROR`)."""
    return _json({'op': 'status', 'level': level, 'message': message})


def message_data(subscription: int, time_ns: int, payload: bytes) -> bytes:
    """Binary message data; ``time_ns`` is clamped to the uint64 range."""
    stamp = min(max(int(time_ns), 0), 2**64 - 1)
    return struct.pack('<BIQ', MESSAGE_DATA, subscription, stamp) + payload
