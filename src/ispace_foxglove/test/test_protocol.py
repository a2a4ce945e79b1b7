"""The protocol: client messages parsed totally, server messages as the spec has them."""

from __future__ import annotations

import json
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ispace_foxglove import protocol as fp

SETTINGS = settings(max_examples=500, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))
# Keys and values of the client messages, so that arbitrary values reach the field checks.
KEYS = ('op', 'subscriptions', 'subscriptionIds', 'channels', 'channelIds', 'id',
        'channelId', 'topic', 'encoding', 'schemaName', 'schema', 'schemaEncoding')
OPS = ('subscribe', 'unsubscribe', 'advertise', 'unadvertise', 'getParameters', 'bogus')
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats()
    | st.sampled_from((10**400, -(10**400), 2**32, 2**32 - 1, -1)) | st.text(max_size=8)
    | st.sampled_from(OPS),
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=4), inner, max_size=5),
    max_leaves=25)


def test_client_messages_are_parsed():
    msg = fp.parse_text('{"op": "subscribe", "subscriptions": [{"id": 0, "channelId": 3}]}')
    assert msg == fp.Subscribe(((0, 3),))
    assert fp.parse_text('{"op": "unsubscribe", "subscriptionIds": [4, 5]}') == \
        fp.Unsubscribe((4, 5))
    msg = fp.parse_text(json.dumps({'op': 'advertise', 'channels': [
        {'id': 2, 'topic': '/g', 'encoding': 'json', 'schemaName': 'P', 'schema': ''}]}))
    assert msg == fp.Advertise((fp.ClientChannel(2, '/g', 'json', 'P'),))
    assert fp.parse_text('{"op": "unadvertise", "channelIds": [2]}') == fp.Unadvertise((2,))
    assert fp.parse_binary(b'\x01' + struct.pack('<I', 9) + b'xyz') == fp.ClientData(9, b'xyz')


@pytest.mark.parametrize(('text', 'reason'), [
    ('', 'bad_message'),
    ('[' * 5000, 'bad_message'),
    ('{"op": ' * 5000, 'bad_message'),
    ('1' * 5000, 'bad_message'),  # more digits than Python converts
    ('null', 'bad_message'),
    ('{"op": 5}', 'bad_message'),
    ('{"op": "bogus"}', 'bad_message'),
    ('{"op": "getParameters", "parameterNames": []}', 'unsupported'),
    ('{"op": "subscribe", "subscriptions": "nonsense"}', 'bad_message'),
    ('{"op": "subscribe", "subscriptions": [{"id": 1e400, "channelId": 1}]}', 'bad_message'),
    ('{"op": "subscribe", "subscriptions": [{"id": ' + '9' * 400 + ', "channelId": 1}]}',
     'bad_message'),
    ('{"op": "subscribe", "subscriptions": [{"id": NaN, "channelId": 1}]}', 'bad_message'),
    ('{"op": "subscribe", "subscriptions": [{"id": true, "channelId": 1}]}', 'bad_message'),
    ('{"op": "unsubscribe", "subscriptionIds": [-1]}', 'bad_message'),
    ('{"op": "unadvertise", "channelIds": [4294967296]}', 'bad_message'),
    ('{"op": "advertise", "channels": [{"id": 1, "topic": 3, "encoding": "json", '
     '"schemaName": "s"}]}', 'bad_message'),
    ('{"op": "advertise", "channels": [{"id": 1, "topic": "' + 'x' * 2000 + '", '
     '"encoding": "json", "schemaName": "s"}]}', 'bad_message'),
    ('{"op": "advertise", "channels": [{"id": 1, "topic": "/t", "encoding": "json", '
     '"schemaName": "s", "schema": 5}]}', 'bad_message'),
])
def test_malformed_client_text_is_refused(text, reason):
    with pytest.raises(fp.ProtocolError) as info:
        fp.parse_text(text)
    assert info.value.reason == reason
    assert len(str(info.value)) < 300


@pytest.mark.parametrize(('data', 'reason'), [
    (b'', 'bad_message'), (b'\x01', 'bad_message'), (b'\x01\x00\x00\x00', 'bad_message'),
    (b'\x02' + bytes(12), 'unsupported'), (b'\x07abcdef', 'bad_message'),
])
def test_malformed_binary_is_refused(data, reason):
    with pytest.raises(fp.ProtocolError) as info:
        fp.parse_binary(data)
    assert info.value.reason == reason


@SETTINGS
@given(value=JSON_VALUES)
def test_any_json_value_gives_a_message_or_a_refusal(value):
    for parse in (fp.parse_object, lambda v: fp.parse_text(json.dumps(v))):
        try:
            msg = parse(value)
        except fp.ProtocolError as exc:
            assert exc.reason in ('bad_message', 'unsupported')
            continue
        assert isinstance(msg, (fp.Subscribe, fp.Unsubscribe, fp.Advertise, fp.Unadvertise))


@SETTINGS
@given(data=st.binary(max_size=64))
def test_any_bytes_give_client_data_or_a_refusal(data):
    try:
        msg = fp.parse_binary(data)
    except fp.ProtocolError:
        return
    assert msg.payload == data[5:]


def test_server_messages():
    info = json.loads(fp.server_info('s', ['clientPublish'], ['cdr', 'json'], '12'))
    assert info == {'op': 'serverInfo', 'name': 's', 'capabilities': ['clientPublish'],
                    'supportedEncodings': ['cdr', 'json'], 'sessionId': '12'}
    chan = fp.channel_json(3, '/a', 'cdr', 'std_msgs/msg/Bool', 'bool data', 'ros2msg',
                           {'k': 'v'})
    assert json.loads(fp.advertise([chan]))['channels'][0] == {
        'id': 3, 'topic': '/a', 'encoding': 'cdr', 'schemaName': 'std_msgs/msg/Bool',
        'schemaEncoding': 'ros2msg', 'schema': 'bool data', 'metadata': {'k': 'v'}}
    assert json.loads(fp.unadvertise([3])) == {'op': 'unadvertise', 'channelIds': [3]}
    status = fp.status(fp.WARNING, 'refused: \ud800')  # a client's lone surrogate, escaped
    assert status.isascii() and json.loads(status)['level'] == 1
    frame = fp.message_data(7, -5, b'ab')
    assert frame == b'\x01' + struct.pack('<IQ', 7, 0) + b'ab'
    assert struct.unpack_from('<Q', fp.message_data(1, 2**70, b''), 5)[0] == 2**64 - 1
