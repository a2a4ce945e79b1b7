"""The bridge on a few invented publishers: channels, schemas, data, goals and refusals."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, Twist
from ispace_bag.bag import typestore
from ispace_common.conversions import (
    array_to_occupancy_grid,
    field_to_image,
    image_to_array,
)
from ispace_common.qos import EVENT_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import RosHarness, spin_until
from ispace_foxglove.bridge import BridgeError, FoxgloveBridge
from ispace_foxglove.goal_input import MAX_TOPIC_KEYS
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image

WAIT = 10.0  # [s] bound of every wait (a busy machine)


class Graph:
    """A bridge and invented nodes on one Context, spun in a background thread."""

    def __init__(self, ros: RosHarness) -> None:
        self.ros = ros
        self.bridge = ros.add(FoxgloveBridge(port=0, scan_period=0.1, context=ros.context))
        self.node = ros.node('invented')
        self.goals: list[PoseStamped] = []
        self.node.create_subscription(PoseStamped, '/r7/goal_pose', self.goals.append,
                                      EVENT_QOS)
        self.node.create_subscription(Twist, '/r7/cmd_vel', lambda _: None, 10)
        self.grid_pub = self.node.create_publisher(OccupancyGrid, '/r7/edge_map', LATCHED_QOS)
        self.field_pub = self.node.create_publisher(Image, '/r7/guidance_field', LATCHED_QOS)
        self.image_pub = self.node.create_publisher(Image, '/cam/image_raw', SENSOR_QOS)
        rng = np.random.default_rng(7)
        cells = np.where(rng.random((5, 9)) < 0.3, 100, 0).astype(np.int8)
        self.grid = array_to_occupancy_grid(cells, 0.05)
        self.grid.header.frame_id = 'map'
        self.grid.info.origin.position.x = 0.3
        self.grid_pub.publish(self.grid)
        self.thread = threading.Thread(target=ros.executor.spin, daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self.ros.executor.shutdown()
        self.thread.join(timeout=WAIT)


@pytest.fixture
def graph(ros: RosHarness) -> Iterator[Graph]:
    g = Graph(ros)
    try:
        yield g
    finally:
        g.stop()


def _pose_json(x: float, y: float, **extra: Any) -> bytes:
    msg = {'header': {'frame_id': 'map'},
           'pose': {'position': {'x': x, 'y': y, 'z': 0.0},
                    'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}, **extra}
    return json.dumps(msg).encode()


def test_topics_are_advertised_with_their_ros2msg_schemas(graph: Graph, foxglove_client):
    client = foxglove_client(graph.bridge.port)
    want = {'/r7/edge_map': 'nav_msgs/msg/OccupancyGrid',
            '/cam/image_raw': 'sensor_msgs/msg/Image',
            '/r7/guidance_field': 'sensor_msgs/msg/Image',
            '/r7/guidance_field/image': 'sensor_msgs/msg/Image'}
    assert client.wait(lambda: all(client.channel(t) for t in want), WAIT), client.topics()
    assert client.ws.subprotocol == 'foxglove.websocket.v1'
    assert 'clientPublish' in client.server_info['capabilities']
    assert set(client.server_info['supportedEncodings']) == {'cdr', 'json'}
    for topic, msgtype in want.items():
        chan = client.channel(topic)
        assert (chan['schemaName'], chan['encoding'], chan['schemaEncoding']) == (
            msgtype, 'cdr', 'ros2msg')
        assert chan['schema'] == typestore().generate_msgdef(msgtype, ros_version=2)[0]
    # subscriber-only topics (goal_pose) have no channel; a topic made later gets one
    assert client.channel('/r7/goal_pose') is None
    graph.node.create_publisher(OccupancyGrid, '/late/edge_map', LATCHED_QOS)
    assert client.wait(lambda: client.channel('/late/edge_map') is not None, WAIT)


def test_a_latched_grid_reaches_every_subscriber_and_frames_stream(graph: Graph,
                                                                    foxglove_client):
    first, second = foxglove_client(graph.bridge.port), foxglove_client(graph.bridge.port)
    for client in (first, second):
        assert client.wait(lambda c=client: c.channel('/r7/edge_map') is not None
                           and c.channel('/cam/image_raw') is not None, WAIT)
    sub1 = first.subscribe('/r7/edge_map')
    assert first.wait(lambda: first.messages(sub1), WAIT)
    sub2 = second.subscribe('/r7/edge_map')  # the ROS subscription exists: sent again
    assert second.wait(lambda: second.messages(sub2), WAIT)
    for data in (first.messages(sub1)[0], second.messages(sub2)[0]):
        grid = deserialize_message(data, OccupancyGrid)
        assert list(grid.data) == list(graph.grid.data)
        assert (grid.info.width, grid.info.height) == (9, 5)
    # the ROS subscription lasts while some client subscribes the channel
    forward = graph.bridge._forwards['/r7/edge_map']
    first.send({'op': 'unsubscribe', 'subscriptionIds': [sub1]})
    second.send({'op': 'unsubscribe', 'subscriptionIds': [sub2]})
    assert second.wait(lambda: forward.sub is None, WAIT)
    image = Image(height=2, width=3, encoding='bgr8', step=9, data=bytes(range(18)))
    sub = first.subscribe('/cam/image_raw')
    assert first.wait(lambda: (graph.image_pub.publish(image), first.messages(sub))[1], WAIT)
    got = deserialize_message(first.messages(sub)[-1], Image)
    assert bytes(got.data) == bytes(range(18)) and got.encoding == 'bgr8'


def test_the_field_is_served_as_an_rgb_picture(graph: Graph, foxglove_client):
    vx = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], np.float32)  # bottom row first
    vy = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0]], np.float32)
    graph.field_pub.publish(field_to_image(vx, vy))
    client = foxglove_client(graph.bridge.port)
    assert client.wait(lambda: client.channel('/r7/guidance_field/image') is not None, WAIT)
    sub = client.subscribe('/r7/guidance_field/image')
    assert client.wait(lambda: client.messages(sub), WAIT)
    rgb = image_to_array(deserialize_message(client.messages(sub)[0], Image), 'rgb8')
    assert rgb.shape == (2, 3, 3)
    top, bottom = rgb[0], rgb[1]  # image rows: the grid's top row first
    assert bottom[0].tolist() == [255, 0, 0]  # +x: red
    assert bottom[1][2] == 0 and bottom[1][0] > 0 and bottom[1][1] == 255  # +y: 90 deg
    assert bottom[2].tolist() == [0, 0, 0]  # undefined: black
    assert top[1].tolist() == [0, 255, 255]  # -x: cyan
    assert top[2][1] == 0 and top[2][2] == 255  # -y: 270 deg, blue-violet


def test_goals_in_json_and_cdr_reach_ros(graph: Graph, foxglove_client):
    client = foxglove_client(graph.bridge.port)
    assert client.wait(lambda: client.channel('/r7/edge_map') is not None, WAIT)
    json_chan = client.advertise('/r7/goal_pose', 'geometry_msgs/msg/PoseStamped', 'json')
    client.publish(json_chan, _pose_json(1.25, 0.5))
    assert client.wait(lambda: len(graph.goals) == 1, WAIT), client.statuses
    cdr_chan = client.advertise('/r7/goal_pose', 'geometry_msgs/msg/PoseStamped', 'cdr')
    goal = PoseStamped()
    goal.header.frame_id = 'map'
    goal.header.stamp.sec = 12
    goal.pose.position.x, goal.pose.position.y = -0.75, 2.0
    goal.pose.orientation.z, goal.pose.orientation.w = 0.6, 0.8
    client.publish(cdr_chan, serialize_message(goal))
    assert client.wait(lambda: len(graph.goals) == 2, WAIT), client.statuses
    first, second = graph.goals
    assert (first.pose.position.x, first.pose.position.y) == (1.25, 0.5)
    assert first.header.frame_id == 'map'
    assert (second.pose.position.x, second.pose.position.y) == (-0.75, 2.0)
    assert second.header.stamp.sec == 12
    assert second.pose.orientation.z == pytest.approx(0.6)
    assert not client.refusals()


def test_refusals_are_reported_and_serving_goes_on(graph: Graph, foxglove_client):
    client = foxglove_client(graph.bridge.port)
    assert client.wait(lambda: client.channel('/r7/edge_map') is not None, WAIT)
    # a topic that is not goal_pose (here a robot's commands), and a wrong schema
    cmd = client.advertise('/r7/cmd_vel', 'geometry_msgs/msg/Twist', 'json')
    client.publish(cmd, b'{"linear": {"x": 1.0}}')
    wrong = client.advertise('/r7/goal_pose', 'geometry_msgs/msg/Twist', 'json')
    unknown = client.advertise('/nobody/goal_pose', 'geometry_msgs/msg/PoseStamped', 'json')
    assert client.wait(lambda: len(client.refusals()) >= 4, WAIT), client.statuses
    text = ' '.join(client.refusals())
    assert 'only goal_pose' in text and "'geometry_msgs/msg/Twist'" in text
    assert 'no such goal topic' in text and 'a message is dropped' in text
    del wrong, unknown
    # malformed goals on a taken channel: not JSON, unknown field, NaN, off frame, CDR junk
    good = client.advertise('/r7/goal_pose', 'geometry_msgs/msg/PoseStamped', 'json')
    cdr = client.advertise('/r7/goal_pose', 'geometry_msgs/msg/PoseStamped', 'cdr')
    before = len(client.refusals())
    client.publish(good, b'{"pose": ')
    client.publish(good, _pose_json(1.0, 1.0, extra=1))
    client.publish(good, b'{"pose": {"position": {"x": NaN}}}')
    client.publish(good, json.dumps({'header': {'frame_id': 'odom'}}).encode())
    client.publish(cdr, b'\x00\x01\x00\x00\xff\xff')
    client.send({'op': 'subscribe', 'subscriptions': 'nonsense'})
    client.ws.send('not json at all')
    assert client.wait(lambda: len(client.refusals()) >= before + 5, WAIT), client.statuses
    assert graph.goals == []
    # still serving: a good goal and the grid
    client.publish(good, _pose_json(0.5, 0.25))
    assert client.wait(lambda: len(graph.goals) == 1, WAIT)
    sub = client.subscribe('/r7/edge_map')
    assert client.wait(lambda: client.messages(sub), WAIT)
    assert graph.bridge.guard.total >= 9
    assert graph.bridge.guard.counts_of('/r7/goal_pose') >= 5


def test_origins_and_the_allowed_origins_parameter(ros: RosHarness, foxglove_client,
                                                   raw_handshake):
    bridge = ros.add(FoxgloveBridge(
        port=0, context=ros.context, parameter_overrides=[
            Parameter('allowed_origins', value=['https://app.foxglove.dev'])]))
    port = bridge.port
    assert bridge.get_parameter('allowed_origins').value == ['https://app.foxglove.dev']
    for origin in (None, 'http://localhost:5173', 'http://127.0.0.1', 'https://[::1]:8443',
                   'https://app.foxglove.dev'):
        client = foxglove_client(port, origin=origin)
        assert client.wait(lambda c=client: c.server_info is not None, WAIT), origin
    status, body = raw_handshake(port, origin='http://evil.example')
    assert status == 403 and b'serverInfo' not in body
    status, body = raw_handshake(port, host=f'evil.example:{port}')
    assert status == 403 and b'serverInfo' not in body
    assert spin_until(ros.executor, lambda: bridge.guard.counts_of('websocket') == 2, WAIT)
    assert bridge.guard.counts[('websocket', 'origin')] == 1
    assert bridge.guard.counts[('websocket', 'host')] == 1
    default = ros.add(FoxgloveBridge(port=0, context=ros.context, node_name='second',
                                     allowed_origins=['https://studio.example:8443']))
    assert raw_handshake(default.port, origin='https://app.foxglove.dev')[0] == 403
    assert raw_handshake(default.port, origin='https://studio.example:8443')[0] == 101
    with pytest.raises(BridgeError, match='not an origin'):
        FoxgloveBridge(port=0, context=ros.context, node_name='third',
                       allowed_origins=['app.foxglove.dev'])


def test_a_client_state_goes_when_it_leaves(graph: Graph, foxglove_client):
    client = foxglove_client(graph.bridge.port)
    assert client.wait(lambda: client.channel('/r7/edge_map') is not None, WAIT)
    sub = client.subscribe('/r7/edge_map')
    client.advertise('/r7/goal_pose', 'geometry_msgs/msg/PoseStamped', 'json')
    assert client.wait(lambda: client.messages(sub), WAIT)
    forward = graph.bridge._forwards['/r7/edge_map']
    assert forward.clients and forward.sub is not None
    client.ws.close()
    server = graph.bridge.server
    deadline = time.monotonic() + WAIT
    while (server.client_states() or forward.sub is not None) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not server.client_states() and forward.sub is None and not forward.clients


def test_counter_keys_stay_bounded(graph: Graph, foxglove_client):
    """5000 refused topics: at most MAX_TOPIC_KEYS of them as keys, the rest as 'other'."""
    client = foxglove_client(graph.bridge.port, max_queue=None)
    guard = graph.bridge.guard
    for batch in range(100):
        ids = list(range(batch * 50, batch * 50 + 50))
        client.send({'op': 'advertise', 'channels': [
            {'id': i, 'topic': f'/refused{i}/cmd_vel', 'encoding': 'json',
             'schemaName': 'geometry_msgs/msg/Twist'} for i in ids]})
        client.send({'op': 'unadvertise', 'channelIds': ids})
        # one batch at a time: a client that outruns the bridge by thousands of requests is
        # closed as busy (tested on its own), which is not what this test is about
        assert client.wait(lambda n=50 * (batch + 1): guard.total >= n, WAIT), guard.total
    client.send({'op': 'advertise', 'channels': [
        {'id': 9000, 'topic': '/r7/goal_pose\ud800', 'encoding': 'json', 'schemaName': 'x'}]})
    assert client.wait(lambda: guard.total >= 5001, WAIT), guard.total
    topics = {topic for topic, _ in guard.counts}
    assert len(topics) <= MAX_TOPIC_KEYS + 1 and 'other' in topics
    assert guard.counts[('other', 'not_goal_pose')] == 5000 - MAX_TOPIC_KEYS + 1
    assert len(guard.key_values()) <= MAX_TOPIC_KEYS + 3
    assert len(graph.bridge.goals.keys) == MAX_TOPIC_KEYS
    assert graph.thread.is_alive()  # the lone surrogate in a name was logged safely


def test_a_message_that_fails_is_counted_and_dropped(graph: Graph, foxglove_client,
                                                     monkeypatch):
    from ispace_foxglove import goal_input

    def broken(data: bytes):
        raise RuntimeError('a parser bug')

    client = foxglove_client(graph.bridge.port)
    chan = client.advertise('/r7/goal_pose', 'geometry_msgs/msg/PoseStamped', 'json')
    monkeypatch.setattr(goal_input, 'goal_from_json', broken)
    client.publish(chan, _pose_json(1.0, 1.0))
    assert client.wait(lambda: client.refusals(), WAIT)
    assert 'a message failed: RuntimeError: a parser bug' in client.refusals()[0]
    assert graph.bridge.guard.counts[('/r7/goal_pose', 'internal_error')] == 1
    monkeypatch.undo()
    client.publish(chan, _pose_json(0.5, 0.5))
    assert client.wait(lambda: len(graph.goals) == 1, WAIT)
    assert graph.thread.is_alive()
