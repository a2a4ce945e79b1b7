"""A frame's edges and robots computed once for every perception node of a process."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.conversions import array_to_image, occupancy_grid_to_array
from ispace_common.image_codec import encode_jpeg
from ispace_common.qos import LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import spin_until
from ispace_perception.edge_map import FrameFeatures, frame_features
from ispace_perception.perception_node import PerceptionNode
from ispace_perception.shared_frames import PROCESS_FRAMES, FrameKey, SharedFrames
from ispace_sim.world import parse_world, world_path
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header

from ispace_perception import shared_frames

RES = 4.0 / 320  # [m/px]
POSES = {'ugv0': (0.8, 1.5, 0.0), 'ugv1': (2.2, 1.2, 2.0), 'ugv2': (3.0, 2.2, -1.0)}


def _frame(seed: int = 0) -> np.ndarray:
    doc = yaml.safe_load(world_path('antipodal4').read_text())
    return render_overhead(parse_world(doc), POSES, config=RenderConfig(noise_std=3.0),
                           rng=np.random.default_rng(seed))


def _features(seed: int = 0) -> FrameFeatures:
    return frame_features(_frame(seed), RES)


def test_a_frame_is_found_by_its_bytes_and_settings_only():
    store = SharedFrames(capacity=2)
    a, b = _features(0), _features(1)
    store.put(FrameKey.of('s', b'frame a'), a)
    assert store.get(FrameKey.of('s', bytearray(b'frame a'))) is a
    assert store.get(FrameKey.of('other settings', b'frame a')) is None
    assert store.get(FrameKey.of('s', b'frame b')) is None
    found, shared = store.get_or_compute(FrameKey.of('s', b'frame b'), lambda: b)
    assert found is b and not shared
    found, shared = store.get_or_compute(FrameKey.of('s', b'frame a'), lambda: b)
    assert found is a and shared
    store.put(FrameKey.of('s', b'frame c'), _features(2))  # the least recent (b) goes
    assert store.get(FrameKey.of('s', b'frame b')) is None
    assert store.get(FrameKey.of('s', b'frame a')) is a
    with pytest.raises(ValueError, match='capacity'):
        SharedFrames(capacity=0)


def test_frames_whose_checksums_collide_are_told_apart_by_their_bytes(monkeypatch):
    monkeypatch.setattr(shared_frames.zlib, 'crc32', lambda data: 7)
    store = SharedFrames()
    a = _features(0)
    store.put(FrameKey.of('s', b'one frame'), a)
    assert FrameKey.of('s', b'one frame').slot == FrameKey.of('s', b'two frame').slot
    assert store.get(FrameKey.of('s', b'two frame')) is None
    assert store.get(FrameKey.of('s', b'one frame')) is a


def test_shared_features_are_read_only():
    f = SharedFrames().put(FrameKey.of('s', b'x'), _features(0))
    with pytest.raises(ValueError, match='read-only'):
        f.edges[0, 0] = True


def _nodes(ros, transport: str):
    """ugv0 and ugv1 sharing, ugv2 (marker 0) computing alone, ugv3 with other settings."""
    PROCESS_FRAMES.clear()  # no frame of an earlier test in this process
    common = [Parameter('transport', value=transport),
              Parameter('image_topic', value='/camera/image_raw')]
    specs = {'ugv0': [Parameter('marker_id', value=0)],
             'ugv1': [Parameter('marker_id', value=1)],
             'ugv2': [Parameter('marker_id', value=0), Parameter('share_frames', value=False)],
             'ugv3': [Parameter('marker_id', value=0), Parameter('contrast', value=12.0)]}
    nodes = {ns: ros.add(PerceptionNode(context=ros.context, namespace=ns,
                                        parameter_overrides=common + extra))
             for ns, extra in specs.items()}
    helper = ros.node('helper')
    grids: dict[str, list[OccupancyGrid]] = {ns: [] for ns in nodes}
    poses: dict[str, list[PoseStamped]] = {ns: [] for ns in nodes}
    for ns in nodes:
        helper.create_subscription(OccupancyGrid, f'/{ns}/edge_map', grids[ns].append,
                                   LATCHED_QOS)
        helper.create_subscription(PoseStamped, f'/{ns}/ugv_pose', poses[ns].append,
                                   SENSOR_QOS)
    kind, topic = ((CompressedImage, '/camera/image_raw/compressed') if transport == 'compressed'
                   else (Image, '/camera/image_raw'))
    pub = helper.create_publisher(kind, topic, SENSOR_QOS)
    assert spin_until(ros.executor, lambda: pub.get_subscription_count() == len(nodes)
                      and all(n.edge_pub.get_subscription_count() for n in nodes.values()),
                      5.0)
    return nodes, pub, grids, poses


@pytest.mark.parametrize('transport', ['raw', 'compressed'])
def test_nodes_of_one_process_share_a_frame_and_give_what_each_gives_alone(ros, transport):
    nodes, pub, grids, poses = _nodes(ros, transport)
    header = Header(frame_id='camera', stamp=Time(sec=9))
    frame = _frame(0)
    msg = (CompressedImage(header=header, format='jpeg', data=encode_jpeg(frame, 65))
           if transport == 'compressed' else array_to_image(frame, 'bgr8', header=header))
    for _ in range(20):  # best effort: again until every node has one
        pub.publish(msg)
        if spin_until(ros.executor, lambda: all(grids.values()) and all(poses.values()), 0.5):
            break
    assert all(grids.values()) and all(poses.values())
    maps = {ns: occupancy_grid_to_array(g[-1]) for ns, g in grids.items()}
    # the frame (sent again and again) computed once by the two sharing nodes together;
    # ugv3's settings differ: once of its own; ugv2 never shares
    def computed(*names: str) -> int:
        return sum(nodes[n].frames_processed - nodes[n].frames_shared for n in names)
    assert computed('ugv0', 'ugv1') == 1 and computed('ugv3') == 1
    assert nodes['ugv0'].frames_shared + nodes['ugv1'].frames_shared >= 1
    assert nodes['ugv2'].frames_shared == 0
    assert np.array_equal(maps['ugv0'], maps['ugv2'])  # bit for bit what it gives alone
    assert not np.array_equal(maps['ugv0'], maps['ugv1'])  # each cleared its own footprint
    assert poses['ugv0'][-1].pose == poses['ugv2'][-1].pose
    for ns, marker in (('ugv0', 'ugv0'), ('ugv1', 'ugv1')):
        p = poses[ns][-1].pose.position
        assert abs(p.x - POSES[marker][0]) < 0.02 and abs(p.y - POSES[marker][1]) < 0.02
