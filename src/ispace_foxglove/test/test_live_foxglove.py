"""The bridge on the live loop: a plain WebSocket client sees the loop and sets a goal."""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest
from ispace_bag.bag import typestore
from ispace_bringup.config import RunConfig
from ispace_bringup.live import LiveLoop, live_loop
from ispace_foxglove.bridge import FoxgloveBridge
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Bool

pytestmark = pytest.mark.host

WAIT = 20.0  # [s] of wall time for the loop's first frames on a busy machine
# What a Foxglove user sees of the loop: topic -> schema
EXPOSED = {
    '/camera/image_raw/compressed': 'sensor_msgs/msg/CompressedImage',
    '/ugv0/nc/camera/image_raw/compressed': 'sensor_msgs/msg/CompressedImage',
    '/ugv0/edge_map': 'nav_msgs/msg/OccupancyGrid',
    '/ugv0/guidance_field': 'sensor_msgs/msg/Image',
    '/ugv0/guidance_field/image': 'sensor_msgs/msg/Image',
    '/ugv0/ugv_pose': 'geometry_msgs/msg/PoseStamped',
    '/ugv0/ground_truth': 'nav_msgs/msg/Odometry',
    '/world_markers': 'visualization_msgs/msg/MarkerArray',
    '/ugv0/other_robots': 'visualization_msgs/msg/MarkerArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/ugv0/goal_reachable': 'std_msgs/msg/Bool',
}


@pytest.fixture(scope='module')
def served() -> Iterator[tuple[LiveLoop, FoxgloveBridge]]:
    graph = live_loop(RunConfig(world='default'))
    try:
        bridge = FoxgloveBridge(port=0, scan_period=0.2, context=graph.context,
                                parameter_overrides=[Parameter('use_sim_time', value=True)])
        graph.add(bridge)
        graph.start()
        yield graph, bridge
    finally:
        graph.close()


def test_a_client_sees_the_loop_and_its_goal_is_taken(served, foxglove_client):
    graph, bridge = served
    client = foxglove_client(bridge.port)
    assert client.wait(lambda: all(client.channel(t) for t in EXPOSED), WAIT), (
        sorted(set(EXPOSED) - set(client.topics())))
    for topic, msgtype in EXPOSED.items():
        chan = client.channel(topic)
        assert (chan['schemaName'], chan['encoding'], chan['schemaEncoding']) == (
            msgtype, 'cdr', 'ros2msg'), topic
    assert client.channel('/ugv0/edge_map')['schema'] == typestore().generate_msgdef(
        'nav_msgs/msg/OccupancyGrid', ros_version=2)[0]

    frames = client.subscribe('/camera/image_raw/compressed')
    grids = client.subscribe('/ugv0/edge_map')
    reachable = client.subscribe('/ugv0/goal_reachable')
    field = client.subscribe('/ugv0/guidance_field/image')
    assert client.wait(lambda: len(client.messages(frames)) >= 2 and client.messages(grids),
                       WAIT)
    frame = deserialize_message(client.messages(frames)[-1], CompressedImage)
    assert frame.format.startswith('jpeg') and bytes(frame.data[:2]) == b'\xff\xd8'
    grid = deserialize_message(client.messages(grids)[0], OccupancyGrid)
    assert grid.info.width * grid.info.height == len(grid.data) > 0
    assert set(grid.data) <= {0, 100} and 100 in set(grid.data)
    assert grid.header.frame_id == 'map'
    # no goal yet: no field, nothing reachable (the operator sets the goal)
    assert not client.messages(field) and not client.messages(reachable)

    gx, gy = graph.world.robots[0].goal
    goal = client.advertise('/ugv0/goal_pose', 'geometry_msgs/msg/PoseStamped', 'json')
    client.publish(goal, json.dumps({'header': {'frame_id': 'map'}, 'pose': {
        'position': {'x': gx, 'y': gy}, 'orientation': {'w': 1.0}}}).encode())
    assert client.wait(lambda: client.messages(reachable) and client.messages(field), WAIT), (
        client.statuses)
    assert deserialize_message(client.messages(reachable)[-1], Bool).data is True
    picture = deserialize_message(client.messages(field)[-1], Image)
    assert picture.encoding == 'rgb8'
    assert (picture.width, picture.height) == (grid.info.width, grid.info.height)
    assert graph.node('planner').goal_xy == pytest.approx((gx, gy))
    assert bridge.goals_sent == 1 and not client.refusals()


def test_a_publish_off_goal_pose_is_refused_on_the_live_loop(served, foxglove_client):
    graph, bridge = served
    client = foxglove_client(bridge.port)
    assert client.wait(lambda: client.channel('/ugv0/edge_map') is not None, WAIT)
    cmd = client.advertise('/ugv0/cmd_vel', 'geometry_msgs/msg/Twist', 'json')
    client.publish(cmd, b'{"linear": {"x": 1.0}}')
    goal = client.advertise('/ugv0/goal_pose', 'geometry_msgs/msg/PoseStamped', 'cdr')
    client.publish(goal, b'\x00\x01junk')
    assert client.wait(lambda: len(client.refusals()) >= 3, WAIT), client.statuses
    text = ' '.join(client.refusals())
    assert '/ugv0/cmd_vel' in text and 'not a CDR PoseStamped' in text
    assert bridge.guard.counts_of('/ugv0/cmd_vel') >= 2
    assert graph.running


def test_hostile_goals_do_not_stop_the_live_loop(served, foxglove_client):
    """The inputs that once ended ``ispace foxglove``: a null header, a 400-digit number."""
    graph, bridge = served
    client = foxglove_client(bridge.port)
    assert client.wait(lambda: client.channel('/ugv0/edge_map') is not None, WAIT)
    goal = client.advertise('/ugv0/goal_pose', 'geometry_msgs/msg/PoseStamped', 'json')
    client.publish(goal, b'{"header": null}')
    client.publish(goal, b'{"pose": {"position": {"x": ' + b'9' * 400 + b'}}}')
    client.publish(goal, b'{"header": {"stamp": {"sec": ' + b'9' * 400 + b'}}}')
    client.send({'op': 'subscribe', 'subscriptions': [{'id': 10**400, 'channelId': 1}]})
    assert client.wait(lambda: len(client.refusals()) >= 4, WAIT), client.statuses
    sent = bridge.goals_sent
    gx, gy = graph.world.robots[0].goal
    client.publish(goal, json.dumps({'header': {'frame_id': 'map'}, 'pose': {
        'position': {'x': gx, 'y': gy}}}).encode())
    assert client.wait(lambda: bridge.goals_sent == sent + 1, WAIT), client.statuses
    assert graph.running and graph.error is None
    assert bridge.guard.counts[('websocket', 'internal_error')] == 0
