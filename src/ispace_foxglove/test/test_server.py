"""The WebSocket server alone (no ROS): handshakes, the caps on one client, its state."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import struct
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from ispace_foxglove.protocol import Channel
from ispace_foxglove.server import FoxgloveServer
from websockets.exceptions import ConnectionClosed, InvalidStatus

from ispace_foxglove import protocol as fp

WAIT = 10.0  # [s] bound of every wait (a busy machine)


class Recorder:
    """A listener that keeps what the server told it (and can fail once, on purpose)."""

    def __init__(self) -> None:
        self.events: list[tuple[Any, ...]] = []
        self.lock = threading.Lock()
        self.fail_next_subscribe = False
        self.waiting = 0  # what pending() reports: the owner's backlog

    def _add(self, *event: Any) -> None:
        with self.lock:
            self.events.append(event)

    def of(self, kind: str) -> list[tuple[Any, ...]]:
        with self.lock:
            return [e for e in self.events if e[0] == kind]

    def pending(self) -> int:
        return self.waiting

    def on_subscribe(self, client: int, topic: str) -> None:
        if self.fail_next_subscribe:
            self.fail_next_subscribe = False
            raise RuntimeError('a listener bug')
        self._add('subscribe', client, topic)

    def on_unsubscribe(self, client: int, topic: str) -> None:
        self._add('unsubscribe', client, topic)

    def on_client_advertise(self, client: int, channel: fp.ClientChannel) -> None:
        self._add('advertise', client, channel)

    def on_message_data(self, client: int, channel: fp.ClientChannel, payload: bytes) -> None:
        self._add('data', client, channel.id, len(payload))

    def on_refused(self, client: int | None, reason: str, text: str) -> None:
        self._add('refused', client, reason, text)


def _until(condition, timeout: float = WAIT) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


@pytest.fixture
def served() -> Iterator[tuple[FoxgloveServer, Recorder]]:
    recorder = Recorder()
    server = FoxgloveServer(recorder, name='test', port=0)
    server.add_channel(Channel('/a', 'cdr', 'std_msgs/msg/Bool', 'bool data', 'ros2msg'))
    try:
        yield server, recorder
    finally:
        server.stop()


def _closed(client) -> ConnectionClosed:
    """The close of ``client``'s connection (reading whatever comes before it)."""
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        try:
            client.pump(0.1)
        except ConnectionClosed as exc:
            return exc
    raise AssertionError('the connection was not closed')


def test_the_handshake_policy_and_subprotocols(served, foxglove_client, raw_handshake):
    server, recorder = served
    port = server.port
    # a foreign page: 403 before the WebSocket opens, no serverInfo
    with pytest.raises(InvalidStatus) as refused:
        foxglove_client(port, origin='http://evil.example')
    assert refused.value.response.status_code == 403
    status, body = raw_handshake(port, origin='http://evil.example')
    assert status == 403 and b'serverInfo' not in body and b'not allowed' in body
    for host in (f'evil.example:{port}', 'localhost:1', 'localhost'):
        status, body = raw_handshake(port, host=host)
        assert status == 403 and b'serverInfo' not in body, host
    # no Origin, loopback origins, and the loopback names of the Host
    for origin in (None, 'http://localhost:3000', 'https://127.0.0.1', 'http://[::1]:8080'):
        status, body = raw_handshake(port, origin=origin)
        assert status == 101 and b'serverInfo' in body, origin
    for host in (f'localhost:{port}', f'[::1]:{port}', f'LOCALHOST:{port}'):
        assert raw_handshake(port, host=host)[0] == 101, host
    for origin in ('null', 'file://', 'http://localhost.evil.example', 'https://app.foxglove.dev'):
        assert raw_handshake(port, origin=origin)[0] == 403, origin
    # the spec's subprotocol and the SDK's name; none is refused
    client = foxglove_client(port)
    assert client.ws.subprotocol == 'foxglove.websocket.v1'
    assert client.wait(lambda: client.channel('/a') is not None, WAIT)
    assert client.ws.protocol.extensions == []  # no compression: no decompression bombs
    sdk = foxglove_client(port, subprotocols=['foxglove.sdk.v1'])
    assert sdk.ws.subprotocol == 'foxglove.sdk.v1'
    assert raw_handshake(port, protocols=())[0] == 400
    assert raw_handshake(port, protocols=('other.v1',))[0] == 400
    reasons = [e[2] for e in recorder.of('refused')]
    assert reasons.count('origin') == 6 and reasons.count('host') == 3
    assert reasons.count('no_subprotocol') == 2


def test_an_allowed_origin_and_a_wildcard_bind(foxglove_client, raw_handshake):
    server = FoxgloveServer(Recorder(), name='test', host='0.0.0.0', port=0,
                            allowed_origins=['https://APP.foxglove.dev/'])
    try:
        port = server.port
        client = foxglove_client(port, origin='https://app.foxglove.dev')
        assert client.wait(lambda: client.server_info is not None, WAIT)
        assert raw_handshake(port, origin='https://app.foxglove.dev:443')[0] == 101
        assert raw_handshake(port, host=f'robot.example:{port}')[0] == 101  # any Host
        assert raw_handshake(port, host='robot.example', origin='http://evil.example')[0] == 403
        assert raw_handshake(port, origin='https://app.foxglove.dev:8443')[0] == 403
    finally:
        server.stop()
    with pytest.raises(ValueError, match='not an origin'):
        FoxgloveServer(Recorder(), name='test', port=0, allowed_origins=['app.foxglove.dev'])


def test_at_most_32_clients(served, foxglove_client):
    server, recorder = served
    clients = [foxglove_client(server.port) for _ in range(32)]
    assert all(c.wait(lambda c=c: c.server_info is not None, WAIT) for c in clients)
    extra = foxglove_client(server.port)
    closed = _closed(extra)
    assert closed.rcvd.code == 1013 and 'at most 32' in closed.rcvd.reason
    assert extra.server_info is None and 'too many clients' in extra.statuses[0]['message']
    assert [e[2] for e in recorder.of('refused')] == ['too_many_clients']
    clients[0].ws.close()
    assert _until(lambda: len(server.client_states()) == 31)
    again = foxglove_client(server.port)  # the slot is free again
    assert again.wait(lambda: again.server_info is not None, WAIT)


def test_a_client_that_outruns_the_owner_is_closed_as_busy(served, foxglove_client):
    server, recorder = served
    client = foxglove_client(server.port)
    client.send({'op': 'advertise', 'channels': [
        {'id': 1, 'topic': '/t1', 'encoding': 'json', 'schemaName': 's'}]})
    assert _until(lambda: len(recorder.of('advertise')) == 1)
    recorder.waiting = server.limits.max_pending_events + 1  # the owner fell behind
    client.send({'op': 'advertise', 'channels': [
        {'id': 2, 'topic': '/t2', 'encoding': 'json', 'schemaName': 's'}]})
    closed = _closed(client)
    assert closed.rcvd.code == 1013 and 'busy' in closed.rcvd.reason
    assert [e[2] for e in recorder.of('refused')] == ['busy']
    assert len(recorder.of('advertise')) == 1  # the request was not handed on
    recorder.waiting = 0
    again = foxglove_client(server.port)  # the server serves on
    assert again.wait(lambda: again.server_info is not None, WAIT)


def test_a_client_advertises_at_most_64_channels(served, foxglove_client):
    server, recorder = served
    client = foxglove_client(server.port)
    client.send({'op': 'advertise', 'channels': [
        {'id': i, 'topic': f'/t{i}', 'encoding': 'json', 'schemaName': 's'}
        for i in range(65)]})
    assert client.wait(lambda: client.refusals(), WAIT)
    assert 'at most 64 channels' in client.refusals()[0]
    assert _until(lambda: len(recorder.of('advertise')) == 64)
    assert server.client_states()[0]['channels'] == 64
    client.send({'op': 'unadvertise', 'channelIds': [0]})
    client.send({'op': 'advertise', 'channels': [
        {'id': 64, 'topic': '/t64', 'encoding': 'json', 'schemaName': 's'}]})
    assert _until(lambda: len(recorder.of('advertise')) == 65)
    assert client.refusals() == [client.refusals()[0]]
    # data on a channel it does not advertise is refused; on one it does, handed on
    client.publish(0, b'{}')
    client.publish(5, b'{}')
    assert client.wait(lambda: len(client.refusals()) == 2, WAIT)
    assert 'did not advertise' in client.refusals()[1]
    assert _until(lambda: recorder.of('data') == [('data', 1, 5, 2)])


def test_message_size_caps_close_with_a_reason(served, foxglove_client):
    server, recorder = served
    client = foxglove_client(server.port)
    chan = client.advertise('/big', 's', 'cdr')
    client.publish(chan, bytes(1 << 20))  # 1 MiB of payload: taken
    padding = (1 << 16) - len(json.dumps({'op': 'unadvertise', 'channelIds': [], 'x': ''}))
    client.send({'op': 'unadvertise', 'channelIds': [], 'x': 'p' * padding})  # 64 KiB: taken
    assert _until(lambda: recorder.of('data') == [('data', 1, chan, 1 << 20)])
    client.publish(chan, bytes((1 << 20) + 1))
    closed = _closed(client)
    assert closed.rcvd.code == 1009 and 'over the 1048576 byte limit' in closed.rcvd.reason
    text = foxglove_client(server.port)
    text.send({'op': 'unadvertise', 'channelIds': [], 'x': 'p' * (padding + 1)})
    closed = _closed(text)
    assert closed.rcvd.code == 1009 and 'over the 65536 byte limit' in closed.rcvd.reason
    huge = foxglove_client(server.port)  # beyond twice the cap: cut before it is buffered
    with contextlib.suppress(ConnectionClosed):  # the server may close before it is sent
        huge.publish(1, bytes(3 << 20))
    # The server answers 1009 and closes while the client still sends: its kernel then
    # resets the connection, which may overtake the close frame (TCP, not the server).
    rcvd = _closed(huge).rcvd
    assert rcvd is None or rcvd.code == 1009
    assert [e[2] for e in recorder.of('refused')] == ['too_large'] * 3
    assert _until(lambda: server.client_states() == [])


def _raw_client(port: int) -> socket.socket:
    """A socket after a WebSocket handshake, with a small receive buffer (reads nothing)."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.settimeout(WAIT)
    sock.connect(('127.0.0.1', port))
    sock.sendall(f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                 'Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n'
                 'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.websocket.v1'
                 '\r\n\r\n'.encode())
    head = b''
    while b'\r\n\r\n' not in head:
        head += sock.recv(1)
    assert head.startswith(b'HTTP/1.1 101')
    return sock


def _text_frame(text: str) -> bytes:
    """A masked client text frame (short: under 126 bytes)."""
    data = text.encode()
    mask = os.urandom(4)
    return (struct.pack('!BB', 0x81, 0x80 | len(data)) + mask
            + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))


def test_a_client_that_reads_nothing_costs_a_bounded_queue(served):
    server, _ = served
    sock = _raw_client(server.port)
    try:
        sock.sendall(_text_frame('{"op":"subscribe","subscriptions":[{"id":7,"channelId":1}]}'))
        assert _until(lambda: server.client_states()[0]['subscriptions'] == 1)
        payload = bytes(64 << 10)
        for _ in range(600):  # 39 MB: far more than the socket buffers and the queue hold
            server.log(1, payload, 5)
        assert _until(lambda: server.client_states()[0]['dropped'] > 0)
        state = server.client_states()[0]
        assert state['queued_data'] <= 256 and state['queued_bytes'] <= 16 << 20
    finally:
        sock.close()
    assert _until(lambda: server.client_states() == [])


def test_state_goes_with_the_connection_and_a_bug_is_one_refusal(served, foxglove_client):
    server, recorder = served
    client = foxglove_client(server.port)
    assert client.wait(lambda: client.channel('/a') is not None, WAIT)
    recorder.fail_next_subscribe = True
    client.subscribe('/a')
    assert client.wait(lambda: client.refusals(), WAIT)
    assert 'a message failed: RuntimeError' in client.refusals()[0]
    client.send({'op': 'unsubscribe', 'subscriptionIds': [1]})  # failed after being taken
    sub = client.subscribe('/a')
    client.advertise('/g', 's', 'json')
    assert _until(lambda: len(recorder.of('subscribe')) == 1 and recorder.of('advertise'))
    server.log(1, b'\x01', 12)
    assert client.wait(lambda: client.messages(sub) == [b'\x01'], WAIT)
    assert client.received[sub][0][0] == 12
    client.ws.close()
    assert _until(lambda: server.client_states() == [])
    assert recorder.of('unsubscribe')[-1] == ('unsubscribe', 1, '/a')  # told on leaving
    reasons = [e[2] for e in recorder.of('refused')]
    assert reasons == ['internal_error']
