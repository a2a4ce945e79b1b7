"""Replayed camera frames give fresh perception and planner nodes the recorded outputs.

With the same parameters, the edge maps and guidance fields match byte for byte.
"""

from __future__ import annotations

from pathlib import Path

import cv2
from geometry_msgs.msg import PoseStamped
from ispace_bag.reader import BagMessages
from ispace_bag.record import Recorder
from ispace_bag.replay import Player
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.conversions import array_to_image, make_pose_stamped, sec_to_stamp
from ispace_common.qos import EVENT_QOS, SENSOR_QOS
from ispace_common.testing import spin_for, spin_until
from ispace_perception.perception_node import PerceptionNode
from ispace_planner.planner_node import PlannerNode
from ispace_sim.world import load_world
from nav_msgs.msg import OccupancyGrid
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

FRAMES = 3
IMAGE = '/ugv0/nc/camera/image_raw'
GOAL = '/ugv0/goal_pose'
OUTPUTS = ('/ugv0/edge_map', '/ugv0/guidance_field')


def _frames() -> list[Image]:
    world = load_world('default')
    robot = world.robots[0]
    x, y, theta = robot.start
    out = []
    for i in range(FRAMES):  # the UGV moves 10 cm a frame and a box appears: new edge maps
        img = render_overhead(world, {robot.id: (x + 0.1 * i, y, theta)}, config=RenderConfig())
        u = 120 + 40 * i  # [px] 1.5 m + 0.5 m a frame, 1.25 m up
        cv2.rectangle(img, (u, 130), (u + 16, 146), (40, 40, 40), -1)
        stamp = sec_to_stamp(10.0 + 0.2 * i)
        out.append(array_to_image(img, 'bgr8', header=Header(stamp=stamp, frame_id='camera')))
    return out


class Outputs:
    """Raw edge maps and guidance fields of one namespace, in arrival order."""

    def __init__(self, ros, ns: str) -> None:
        node = ros.node(f'outputs_{ns}')
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.raw: dict[str, list[bytes]] = {'edge_map': [], 'guidance_field': []}
        node.create_subscription(OccupancyGrid, f'/{ns}/edge_map',
                                 self.raw['edge_map'].append, qos, raw=True)
        node.create_subscription(Image, f'/{ns}/guidance_field',
                                 self.raw['guidance_field'].append, qos, raw=True)

    def done(self, n: int) -> bool:
        return all(len(v) >= n for v in self.raw.values())


def test_replay_into_perception_and_planner_reproduces_maps_and_fields(
        ros, tmp_path: Path) -> None:
    world = load_world('default')
    # --- a recorded run: camera frames and a goal into perception and planner -----------
    ros.add(PerceptionNode(context=ros.context, namespace='ugv0'))
    ros.add(PlannerNode(context=ros.context, namespace='ugv0'))
    outputs = Outputs(ros, 'ugv0')
    source = ros.node('source')
    image_pub = source.create_publisher(Image, IMAGE, SENSOR_QOS)
    goal_pub = source.create_publisher(PoseStamped, GOAL, EVENT_QOS)
    recorder = ros.add(Recorder(tmp_path / 'run', topics=[IMAGE, GOAL, *OUTPUTS],
                                context=ros.context))
    assert spin_until(ros.executor, lambda: len(recorder.recording) == 4, 5.0)
    assert spin_until(ros.executor, lambda: image_pub.get_subscription_count() == 2
                      and goal_pub.get_subscription_count() == 2, 5.0)
    spin_for(ros.executor, 0.2)
    goal_pub.publish(make_pose_stamped(*world.robots[0].goal, 0.0, Header(frame_id='map')))
    spin_for(ros.executor, 0.2)
    for i, frame in enumerate(_frames()):
        image_pub.publish(frame)
        assert spin_until(ros.executor, lambda i=i: outputs.done(i + 1)
                          and recorder.counts['/ugv0/guidance_field'] == i + 1, 30.0), (
            i, recorder.counts)
    recorder.close()
    recorded = {t: [raw for _, _, raw in BagMessages(recorder.output, topics=[t]).messages()]
                for t in (IMAGE, GOAL, *OUTPUTS)}
    assert [len(recorded[t]) for t in (IMAGE, GOAL, *OUTPUTS)] == [FRAMES, 1, FRAMES, FRAMES]
    assert recorded['/ugv0/edge_map'] == outputs.raw['edge_map']
    grids = [deserialize_message(raw, OccupancyGrid) for raw in recorded['/ugv0/edge_map']]
    assert len({bytes(g.data) for g in grids}) == FRAMES

    # --- replay the frames and the goal into fresh nodes in another namespace ------------
    ros.add(PerceptionNode(context=ros.context, namespace='replay'))
    ros.add(PlannerNode(context=ros.context, namespace='replay'))
    replayed = Outputs(ros, 'replay')
    # at a quarter of the recorded pace: each frame was recorded as soon as the one before
    # was processed, and perception keeps the newest frame only, so a slower replay under
    # load would drop one
    player = ros.add(Player(recorder.output, topics=[IMAGE, GOAL], context=ros.context,
                            rate=0.25, remap={IMAGE: '/replay/nc/camera/image_raw',
                                              GOAL: '/replay/goal_pose'}))
    assert spin_until(ros.executor, lambda: player.count_subscribers(
        '/replay/nc/camera/image_raw') == 1 and player.count_subscribers(
        '/replay/goal_pose') == 1, 5.0)
    spin_for(ros.executor, 0.2)
    player.start()
    assert spin_until(ros.executor, lambda: replayed.done(FRAMES), 60.0), {
        k: len(v) for k, v in replayed.raw.items()}
    assert player.wait(5.0) and player.error is None
    assert replayed.raw['edge_map'] == recorded['/ugv0/edge_map']
    assert replayed.raw['guidance_field'] == recorded['/ugv0/guidance_field']
