"""Bad camera frames on perception's inputs: refused, counted, and the next good one works."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ispace_common.conversions import array_to_image
from ispace_common.fuzzing import FuzzStats
from ispace_common.image_codec import encode_jpeg
from ispace_common.qos import LATCHED_QOS
from ispace_common.testing import DiagnosticsProbe, fuzz_callback, spin_until
from ispace_perception.perception_node import PerceptionNode
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage
from std_msgs.msg import Header

from ispace_common import strategies

H, W = 30, 40  # small frames of the 4 m x 3 m workspace
N_BYTES, N_STRUCTURED = 2000, 500
SETTINGS = settings(max_examples=N_STRUCTURED, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))


def _frame() -> np.ndarray:
    bgr = np.full((H, W, 3), 200, np.uint8)
    bgr[10:20, 25:28] = 30  # an obstacle edge
    return bgr


def _header(sec: int = 7) -> Header:
    header = Header(frame_id='overhead_camera')
    header.stamp.sec = sec
    return header


def _node(ros, transport: str) -> PerceptionNode:
    return ros.add(PerceptionNode(context=ros.context, parameter_overrides=[
        Parameter('transport', value=transport), Parameter('stats_period', value=0.0)]))


def _assert_still_works(ros, node: PerceptionNode, callback, good) -> None:
    maps: list[OccupancyGrid] = []
    ros.node('listener').create_subscription(OccupancyGrid, 'edge_map', maps.append,
                                             LATCHED_QOS)
    processed = node.frames_processed
    callback(good)
    assert node.frames_processed == processed + 1
    assert spin_until(ros.executor, lambda: any(m.header.stamp.sec == 99 for m in maps), 3.0)
    grid = next(m for m in maps if m.header.stamp.sec == 99)
    assert (grid.info.width, grid.info.height) == (W, H)
    assert (np.frombuffer(grid.data, np.int8) == 100).any()  # the obstacle's edges
    probe = DiagnosticsProbe(ros.node('probe'))
    assert spin_until(ros.executor,
                      lambda: probe.rejected('/perception') >= node.guard.total > 0, 3.0)


def test_raw_frames(ros) -> None:
    node = _node(ros, 'raw')
    base = array_to_image(_frame(), 'bgr8', header=_header())
    stats = fuzz_callback(node.on_image, base, n=N_BYTES, seed=20)
    assert not stats.problems(min_called=N_BYTES // 2), stats.problems()
    structured = FuzzStats()

    @SETTINGS
    @given(msg=strategies.images(max_side=48))
    def run(msg) -> None:
        msg.header.stamp.sec = 7
        structured.timed(node.on_image, msg)

    run()
    structured.sample_rss()
    assert not structured.problems(), structured.problems()
    for reason in ('bad_encoding', 'bad_size'):
        assert node.guard.by_reason()[reason] > 0
    assert node.frames_bad == node.guard.total
    _assert_still_works(ros, node, node.on_image,
                        array_to_image(_frame(), 'bgr8', header=_header(99)))


def test_compressed_frames(ros) -> None:
    node = _node(ros, 'compressed')
    base = CompressedImage(header=_header(), format='jpeg', data=encode_jpeg(_frame(), 65))
    stats = fuzz_callback(node.on_compressed, base, n=N_BYTES, seed=21)
    assert not stats.problems(min_called=N_BYTES // 2), stats.problems()
    structured = FuzzStats()
    jpeg = encode_jpeg(_frame(), 65)

    @SETTINGS
    @given(cut=st.integers(0, len(jpeg)), side=st.sampled_from(((W, H), (16, 12), (30, 30),
                                                               (8, 6), (4100, 3075))),
           junk=st.binary(max_size=64), fmt=st.sampled_from(('jpeg', 'png', '', 'rgb8')))
    def run(cut, side, junk, fmt) -> None:
        if side in ((W, H), (4100, 3075)):
            data = jpeg[:cut] + junk
            if side != (W, H) and len(data) > 170:  # a header that claims a huge frame
                data = bytearray(jpeg)
                at = data.index(b'\xff\xc0') + 5
                data[at:at + 4] = side[1].to_bytes(2, 'big') + side[0].to_bytes(2, 'big')
        else:
            data = encode_jpeg(np.zeros((side[1], side[0], 3), np.uint8), 50)
        msg = CompressedImage(header=_header(), format=fmt, data=bytes(data))
        structured.timed(node.on_compressed, msg)

    run()
    structured.sample_rss()
    assert not structured.problems(), structured.problems()
    for reason in ('undecodable', 'bad_size'):
        assert node.guard.by_reason()[reason] > 0
    good = CompressedImage(header=_header(99), format='jpeg', data=encode_jpeg(_frame(), 90))
    _assert_still_works(ros, node, node.on_compressed, good)
