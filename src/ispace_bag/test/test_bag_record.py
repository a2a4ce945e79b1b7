"""Recorder round trip: topics of a live graph -> bag -> rosbags AnyReader and the mcap reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Twist, Vector3
from ispace_bag.bag import BagError, typestore
from ispace_bag.reader import read_info
from ispace_bag.record import Recorder
from ispace_bag.writer import BagWriter
from ispace_common.conversions import array_to_image, array_to_occupancy_grid
from ispace_common.qos import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import spin_for, spin_until
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from sensor_msgs.msg import Image
from std_msgs.msg import Header

N_IMAGES = 6
N_TWISTS = 15


def _publish_run(ros, out: Path, storage: str) -> tuple[Recorder, OccupancyGrid]:
    """A latched grid published before the recorder starts, then images and twists."""
    pub = ros.node('publisher')
    grid_pub = pub.create_publisher(OccupancyGrid, 'edge_map', LATCHED_QOS)
    image_pub = pub.create_publisher(Image, 'camera/image_raw', SENSOR_QOS)
    twist_pub = pub.create_publisher(Twist, 'cmd_vel', COMMAND_QOS)
    cells = np.zeros((4, 5), np.int8)
    cells[1, 2] = 100
    grid = array_to_occupancy_grid(cells, 0.0125, header=Header(frame_id='map'))
    grid_pub.publish(grid)
    recorder = ros.add(Recorder(out, topics=['camera/image_raw', 'cmd_vel', '/edge_map'],
                                exclude=[], storage=storage, context=ros.context))
    assert spin_until(ros.executor, lambda: len(recorder.recording) == 3, 5.0)
    assert spin_until(ros.executor, lambda: recorder.counts['/edge_map'] == 1, 5.0)
    spin_for(ros.executor, 0.3)  # best-effort image subscription matched
    for i in range(N_IMAGES):
        img = np.full((24, 32, 3), i * 10, np.uint8)
        image_pub.publish(array_to_image(img, 'bgr8', header=Header(frame_id='camera')))
        spin_for(ros.executor, 0.02)
    for i in range(N_TWISTS):
        msg = Twist()
        msg.linear.x = float(i)
        twist_pub.publish(msg)
        spin_for(ros.executor, 0.005)
    assert spin_until(ros.executor, lambda: recorder.counts['/cmd_vel'] == N_TWISTS
                      and recorder.counts['/camera/image_raw'] == N_IMAGES, 5.0), \
        recorder.counts
    return recorder, grid


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_reads_back_with_anyreader(ros, tmp_path: Path, storage: str) -> None:
    out = tmp_path / 'run'
    recorder, grid = _publish_run(ros, out, storage)
    assert not out.exists()  # written into a hidden sibling until closed
    assert recorder.close() == out
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run']  # no partial folder left
    suffix = '.mcap' if storage == 'mcap' else '.db3'
    assert sorted(p.suffix for p in out.iterdir()) == sorted([suffix, '.yaml'])

    types = {'/camera/image_raw': Image, '/cmd_vel': Twist, '/edge_map': OccupancyGrid}
    got: dict[str, list] = {t: [] for t in types}
    with AnyReader([out], default_typestore=typestore()) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            '/camera/image_raw': 'sensor_msgs/msg/Image', '/cmd_vel': 'geometry_msgs/msg/Twist',
            '/edge_map': 'nav_msgs/msg/OccupancyGrid'}
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        stamps = []
        for conn, t, raw in reader.messages():
            got[conn.topic].append(deserialize_message(bytes(raw), types[conn.topic]))
            stamps.append(t)
    assert stamps == sorted(stamps) and stamps[0] > 0
    assert [len(got[t]) for t in types] == [N_IMAGES, N_TWISTS, 1]
    assert [m.linear.x for m in got['/cmd_vel']] == [float(i) for i in range(N_TWISTS)]
    assert [m.data[0] for m in got['/camera/image_raw']] == [i * 10 for i in range(N_IMAGES)]
    assert bytes(got['/edge_map'][0].data) == bytes(grid.data)
    assert qos['/edge_map'][0].durability == QosDurability.TRANSIENT_LOCAL
    assert qos['/edge_map'][0].reliability == QosReliability.RELIABLE
    assert qos['/camera/image_raw'][0].durability == QosDurability.VOLATILE
    assert qos['/camera/image_raw'][0].reliability == QosReliability.BEST_EFFORT
    info = read_info(out)
    assert {t.name: t.count for t in info.topics} == {
        '/camera/image_raw': N_IMAGES, '/cmd_vel': N_TWISTS, '/edge_map': 1}
    assert (out / 'metadata.yaml').read_text().count('version: 9') == 1


def test_mcap_bag_is_read_by_the_mcap_library(ros, tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = tmp_path / 'run'
    recorder, grid = _publish_run(ros, out, 'mcap')
    recorder.close()
    decoded: dict[str, list] = {}
    with open(next(out.glob('*.mcap')), 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == N_IMAGES + N_TWISTS + 1
        for schema, channel, _, msg in reader.iter_decoded_messages():
            assert channel.message_encoding == 'cdr' and schema.encoding == 'ros2msg'
            decoded.setdefault(channel.topic, []).append(msg)
    assert {t: len(m) for t, m in decoded.items()} == {
        '/camera/image_raw': N_IMAGES, '/cmd_vel': N_TWISTS, '/edge_map': 1}
    assert [m.linear.x for m in decoded['/cmd_vel']] == [float(i) for i in range(N_TWISTS)]
    assert decoded['/camera/image_raw'][2].encoding == 'bgr8'
    assert decoded['/camera/image_raw'][2].data[0] == 20
    assert list(decoded['/edge_map'][0].data) == list(grid.data)


def test_recorder_picks_up_new_topics_and_uses_sim_time(ros, tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock

    pub = ros.node('publisher')
    clock_pub = pub.create_publisher(Clock, '/clock', 10)
    recorder = ros.add(Recorder(tmp_path / 'b', topics=None, exclude=['^/clock$', 'rosout',
                                                                     'parameter_events'],
                                scan_period=0.1, context=ros.context,
                                parameter_overrides=[Parameter('use_sim_time', value=True)]))
    late = pub.create_publisher(Twist, 'late/cmd_vel', COMMAND_QOS)
    assert spin_until(ros.executor, lambda: '/late/cmd_vel' in recorder.recording, 5.0)
    assert spin_until(ros.executor, lambda: late.get_subscription_count() > 0, 5.0)
    clock = Clock()
    clock.clock.sec = 123
    for _ in range(5):
        clock_pub.publish(clock)
        spin_for(ros.executor, 0.02)
    assert spin_until(ros.executor,
                      lambda: recorder.get_clock().now().nanoseconds == 123_000_000_000, 5.0)
    late.publish(Twist())
    assert spin_until(ros.executor, lambda: recorder.counts.get('/late/cmd_vel') == 1, 5.0)
    assert recorder.recording == ['/late/cmd_vel']
    recorder.close()
    with AnyReader([tmp_path / 'b'], default_typestore=typestore()) as reader:
        assert [t for _, t, _ in reader.messages()] == [123_000_000_000]


def test_a_best_effort_publisher_after_a_reliable_one_is_still_recorded(
        ros, tmp_path: Path) -> None:
    """As the uplink relay does: reliable until it sees its source, then best effort."""
    node = ros.node('publisher')
    recorder = ros.add(Recorder(tmp_path / 'b', topics=['/relayed'], scan_period=0.1,
                                context=ros.context))
    reliable = node.create_publisher(Twist, '/relayed', COMMAND_QOS)
    assert spin_until(ros.executor, lambda: reliable.get_subscription_count() > 0, 5.0)
    reliable.publish(Twist())
    assert spin_until(ros.executor, lambda: recorder.counts.get('/relayed') == 1, 5.0)
    node.destroy_publisher(reliable)
    best_effort = node.create_publisher(Twist, '/relayed', SENSOR_QOS)
    # a reliable subscription would never match it: the recorder subscribes again
    assert spin_until(ros.executor, lambda: best_effort.get_subscription_count() > 0, 5.0)
    for i in range(3):
        best_effort.publish(Twist(linear=Vector3(x=float(i))))
        spin_for(ros.executor, 0.02)
    assert spin_until(ros.executor, lambda: recorder.counts.get('/relayed') == 4, 5.0)
    recorder.close()
    with AnyReader([tmp_path / 'b'], default_typestore=typestore()) as reader:
        xs = [reader.deserialize(raw, c.msgtype).linear.x for c, _, raw in reader.messages()]
    assert xs == [0.0, 0.0, 1.0, 2.0]


def test_existing_output_is_refused_and_aborts_leave_nothing(ros, tmp_path: Path) -> None:
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    with pytest.raises(BagError, match='exists already'):
        Recorder(out, context=ros.context)
    assert [p.name for p in out.iterdir()] == ['keep.txt']
    writer = BagWriter(tmp_path / 'other')
    writer.add_topic('/x', 'geometry_msgs/msg/Twist')
    writer.write('/x', 1, b'\x00\x01\x00\x00' + bytes(48))
    writer.abort()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag']
    third = BagWriter(tmp_path / 'third')
    with pytest.raises(BagError, match='no message definition'):
        third.add_topic('/y', 'my_pkg/msg/Unknown')
    third.abort()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag']
