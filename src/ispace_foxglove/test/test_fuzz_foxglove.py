"""Garbage through a real WebSocket client: the bridge refuses it all and keeps serving.

Over 2000 cases on one running bridge: byte-level variants (``ispace_common.fuzzing``) of a
JSON and of a CDR goal as client message data on advertised goal channels, broken binary
frames, malformed JSON control messages (bad ops, huge numbers, deep nesting, lone
surrogates, fuzzed valid ones) and text frames that are not UTF-8 (which close that
connection: the client connects again). Afterwards a valid goal still reaches ROS, a new
client is still served, the refusals are on diagnostics and the executor still runs.
"""

from __future__ import annotations

import json
import math
import struct
import threading
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from ispace_common.fuzzing import byte_cases
from ispace_common.qos import EVENT_QOS, LATCHED_QOS
from ispace_common.testing import DiagnosticsProbe, RosHarness
from ispace_common.validation import MAX_COORDINATE
from ispace_foxglove.bridge import FoxgloveBridge
from nav_msgs.msg import OccupancyGrid
from rclpy.serialization import serialize_message
from websockets.exceptions import ConnectionClosed

WAIT = 10.0  # [s] bound of every wait (a busy machine)
POSE = 'geometry_msgs/msg/PoseStamped'
N_GOAL_BYTES = 900  # per encoding
N_FRAMES = 150
N_FUZZED_TEXT = 200
N_NOT_UTF8 = 4
JSON_GOAL = json.dumps({'header': {'frame_id': 'map', 'stamp': {'sec': 3, 'nanosec': 7}},
                        'pose': {'position': {'x': 1.5, 'y': 0.75, 'z': 0.0},
                                 'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.6, 'w': 0.8}}})
DEEP = 5000  # nesting depth of the deep cases


def _cdr_goal() -> bytes:
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.pose.position.x, goal.pose.position.y = 1.5, 0.75
    goal.pose.orientation.z, goal.pose.orientation.w = 0.6, 0.8
    return serialize_message(goal)


def _bad_texts() -> list[str]:
    adv = ('{"op": "advertise", "channels": [{"id": 3, "topic": %s, "encoding": "json", '
           '"schemaName": "geometry_msgs/msg/PoseStamped"}]}')
    return [
        '', ' ', 'null', '[]', '{}', '"op"', '3', '{"op": null}', '{"op": "bogus"}',
        '{"op": "subscribe"}', '{"op": "subscribe", "subscriptions": "nonsense"}',
        '{"op": "subscribe", "subscriptions": [{"id": 1' + '0' * 400 + ', "channelId": 1}]}',
        '{"op": "subscribe", "subscriptions": [{"id": 1, "channelId": ' + '9' * 4400 + '}]}',
        '{"op": "unadvertise", "channelIds": [1e400]}', '{"op": "unsubscribe", '
        '"subscriptionIds": [NaN]}', '{"op": "unsubscribe", "subscriptionIds": [Infinity]}',
        '1' * 5000, '[' * DEEP, '{"a": ' * DEEP, '[' * DEEP + ']' * DEEP,
        '{"op": "advertise", "channels": ' + '[' * DEEP + ']' * DEEP + '}',
        adv % '"\\ud800/goal_pose"', adv % '"/r7/goal_pose\\udfff"', adv % json.dumps('x' * 2000),
        adv % '5', adv % 'null', '{"op": "getParameters", "parameterNames": ["x"]}',
        '{"op": "fetchAsset", "uri": "file:///etc/passwd", "requestId": 1}',
        '{"op": "subscribe", "subscriptions": [{"id": 5, "channelId": 99999}]}',
        '{"op": "unsubscribe", "subscriptionIds": [424242]}',
        '{"op": "unadvertise", "channelIds": [31337]}',
        json.dumps({'op': 'advertise', 'channels': [
            {'id': i, 'topic': f'/many{i}', 'encoding': 'json', 'schemaName': 's'}
            for i in range(100, 200)]}),
        json.dumps({'op': 'unadvertise', 'channelIds': list(range(100, 200))}),
    ]


def _cases(rng: np.random.Generator) -> list[tuple[str, bytes | str]]:
    """Every case as (what, payload); ``json``/``cdr``/``frame`` are binary, the rest text."""
    cases: list[tuple[str, bytes | str]] = []
    cases += [('json', b) for _, b in byte_cases(JSON_GOAL.encode(), N_GOAL_BYTES, seed=71)]
    cases += [('cdr', b) for _, b in byte_cases(_cdr_goal(), N_GOAL_BYTES, seed=72)]
    for i in range(N_FRAMES):
        kind = i % 5
        if kind == 0:
            frame = rng.bytes(int(rng.integers(0, 5)))
        elif kind == 1:
            frame = bytes([int(rng.integers(2, 256))]) + rng.bytes(int(rng.integers(0, 40)))
        elif kind == 2:  # client data on a channel nobody advertised
            frame = b'\x01' + struct.pack('<I', int(rng.integers(3, 2**32))) + rng.bytes(9)
        elif kind == 3:  # a large random payload on the JSON goal channel
            frame = b'\x01' + struct.pack('<I', 1) + rng.bytes(int(rng.integers(5000, 60000)))
        else:
            frame = rng.bytes(int(rng.integers(0, 200)))
        cases.append(('frame', frame))
    cases += [('text', t) for t in _bad_texts()]
    valid = [json.dumps({'op': 'subscribe', 'subscriptions': [{'id': 50, 'channelId': 1}]}),
             json.dumps({'op': 'unsubscribe', 'subscriptionIds': [50]}),
             json.dumps({'op': 'advertise', 'channels': [
                 {'id': 60, 'topic': '/r7/goal_pose', 'encoding': 'json', 'schemaName': POSE}]}),
             json.dumps({'op': 'unadvertise', 'channelIds': [60]})]
    for k, text in enumerate(valid):
        cases += [('text', raw.decode('utf-8', 'replace'))
                  for _, raw in byte_cases(text.encode(), N_FUZZED_TEXT // len(valid),
                                           seed=80 + k)]
    order = rng.permutation(len(cases))
    return [cases[int(i)] for i in order]


def _closed(client, timeout: float = WAIT) -> ConnectionClosed | None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            client.pump(0.1)
        except ConnectionClosed as exc:
            return exc
    return None


def _checked(goal: PoseStamped) -> bool:
    p, q = goal.pose.position, goal.pose.orientation
    return (goal.header.frame_id == 'map'
            and all(math.isfinite(v) and abs(v) <= MAX_COORDINATE for v in (p.x, p.y))
            and math.isfinite(p.z) and abs(math.hypot(q.x, q.y, q.z, q.w) - 1.0) < 1e-6)


def test_garbage_from_a_real_client_is_refused_and_serving_goes_on(ros: RosHarness,
                                                                  foxglove_client):
    bridge = ros.add(FoxgloveBridge(port=0, scan_period=0.1, context=ros.context))
    node = ros.node('invented')
    goals: list[PoseStamped] = []
    node.create_subscription(PoseStamped, '/r7/goal_pose', goals.append, EVENT_QOS)
    grid = OccupancyGrid()
    grid.header.frame_id = 'map'
    grid.info.width, grid.info.height, grid.info.resolution = 2, 1, 0.1
    grid.data = [0, 100]
    node.create_publisher(OccupancyGrid, '/r7/edge_map', LATCHED_QOS).publish(grid)
    probe = DiagnosticsProbe(node)
    spinner = threading.Thread(target=ros.executor.spin, daemon=True)
    spinner.start()
    try:
        def connect():
            client = foxglove_client(bridge.port, max_queue=None)
            assert client.wait(lambda: client.channel('/r7/edge_map') is not None, WAIT)
            assert client.advertise('/r7/goal_pose', POSE, 'json') == 1
            assert client.advertise('/r7/goal_pose', POSE, 'cdr') == 2
            return client

        client = connect()
        cases = _cases(np.random.default_rng(70))
        breaks = set(np.linspace(0, len(cases), N_NOT_UTF8 + 2, dtype=int)[1:-1].tolist())
        sent = 0
        for i, (what, payload) in enumerate(cases):
            if i in breaks:  # text that is not UTF-8: the connection is closed (1007)
                client.ws.send(b'{"op": "subscribe\xff\xfe"}', text=True)
                closed = _closed(client)
                assert closed is not None and closed.rcvd.code == 1007
                client = connect()
                sent += 1
            if what == 'text':
                client.ws.send(payload)
            elif what == 'frame':
                client.ws.send(payload)
            else:
                client.publish(1 if what == 'json' else 2, payload)
            sent += 1
            client.pump(0)  # read what came back so far
        assert sent >= 2000
        # still serving: a valid goal from a new client reaches ROS, the grid a subscriber
        fresh = foxglove_client(bridge.port)
        assert fresh.wait(lambda: fresh.channel('/r7/edge_map') is not None, WAIT)
        chan = fresh.advertise('/r7/goal_pose', POSE, 'json')
        fresh.publish(chan, json.dumps({'header': {'frame_id': 'map'}, 'pose': {
            'position': {'x': 0.125, 'y': 0.375}}}).encode())
        assert fresh.wait(lambda: any(g.pose.position.x == 0.125 for g in goals), WAIT)
        sub = fresh.subscribe('/r7/edge_map')
        assert fresh.wait(lambda: fresh.messages(sub), WAIT)
        assert spinner.is_alive()
        assert all(_checked(g) for g in goals)
        guard = bridge.guard
        by_reason = guard.by_reason()
        assert guard.counts_of('/r7/goal_pose') > 100
        assert by_reason['undecodable'] > 100 and by_reason['bad_message'] > 50
        assert guard.counts[('websocket', 'bad_frame')] == N_NOT_UTF8
        assert by_reason['internal_error'] == 0
        assert len(guard.key_values()) < 60  # bounded keys on diagnostics
        name, total = bridge.get_fully_qualified_name(), guard.total
        assert fresh.wait(lambda: probe.rejected(name) >= total, WAIT)
    finally:
        ros.executor.shutdown()
        spinner.join(WAIT)
