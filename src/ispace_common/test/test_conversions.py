"""Message <-> numpy conversions: round trips, zero-copy reads, readers refusing bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Pose
from ispace_common.conversions import (
    array_to_image,
    array_to_occupancy_grid,
    field_to_image,
    image_to_array,
    image_to_field,
    make_map_info,
    make_pose_stamped,
    occupancy_grid_to_array,
    pose_to_xyyaw,
    robots_to_markers,
    same_grid,
    sec_to_stamp,
    stamp_to_sec,
    stamped_robots,
    xyyaw_to_pose,
)
from ispace_common.validation import InvalidInputError
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray


def test_image_round_trip_for_every_encoding() -> None:
    rng = np.random.default_rng(0)
    cases = {'bgr8': rng.integers(0, 256, (4, 5, 3), dtype=np.uint8),
             'mono8': rng.integers(0, 256, (4, 5), dtype=np.uint8),
             '32FC1': rng.random((4, 5), dtype=np.float32),
             '32FC2': rng.random((4, 5, 2), dtype=np.float32)}
    for encoding, pixels in cases.items():
        msg = array_to_image(pixels, encoding, header=Header(frame_id='camera'))
        assert (msg.height, msg.width, msg.header.frame_id) == (4, 5, 'camera')
        np.testing.assert_array_equal(image_to_array(msg, encoding), pixels)


def test_image_read_is_a_view_of_the_buffer_and_honours_a_padded_step() -> None:
    msg = array_to_image(np.arange(12, dtype=np.uint8).reshape(3, 4), 'mono8')
    view = image_to_array(msg)
    assert np.shares_memory(view, np.frombuffer(msg.data, np.uint8))  # zero copy
    padded = Image(height=2, width=3, encoding='mono8', step=4,
                   data=bytes([1, 2, 3, 99, 4, 5, 6, 99]))
    np.testing.assert_array_equal(image_to_array(padded), [[1, 2, 3], [4, 5, 6]])


@pytest.mark.parametrize(('kwargs', 'message'), [
    ({'encoding': 'yuv422'}, "encoding 'yuv422' is not supported"),
    ({'encoding': '32FC1', 'is_bigendian': 1, 'step': 4, 'data': bytes(4)}, 'big-endian'),
    ({'height': 0, 'width': 0, 'step': 0, 'data': b''}, 'empty image'),
    ({'step': 2, 'data': bytes(4)}, 'step 2 is less than'),
    ({'step': 3, 'data': bytes(5)}, 'image data has 5 bytes'),
])
def test_image_reader_refuses_malformed_messages(kwargs: dict, message: str) -> None:
    fields = {'height': 2, 'width': 3, 'encoding': 'mono8', 'step': 3, 'data': bytes(6)}
    fields.update(kwargs)
    with pytest.raises(ValueError, match=message):
        image_to_array(Image(**fields))


def test_image_reader_refuses_an_unexpected_encoding() -> None:
    msg = array_to_image(np.zeros((2, 2, 3), np.uint8), 'bgr8')
    with pytest.raises(ValueError, match="expected '32FC2'"):
        image_to_field(msg)
    with pytest.raises(ValueError, match='channel'):
        array_to_image(np.zeros((2, 2)), 'bgr8')


def test_grid_round_trip_keeps_bottom_row_first_and_the_stamp() -> None:
    cells = np.array([[0, 100, 0], [-1, 0, 100]], dtype=np.int8)  # row 0 is the bottom row
    stamp = sec_to_stamp(12.5)
    msg = array_to_occupancy_grid(cells, 0.05, header=Header(frame_id='map'), stamp=stamp)
    assert (msg.info.width, msg.info.height, msg.info.resolution) == (3, 2, 0.05)
    assert stamp_to_sec(msg.info.map_load_time) == 12.5
    assert msg.info.origin.orientation.w == 1.0
    np.testing.assert_array_equal(occupancy_grid_to_array(msg), cells)


@pytest.mark.parametrize(('width', 'height', 'n'), [(3, 2, 5), (0, 2, 0), (3, 0, 0), (2, 2, 5)])
def test_grid_reader_refuses_a_size_mismatch(width: int, height: int, n: int) -> None:
    msg = array_to_occupancy_grid(np.zeros((1, n or 1), np.int8), 0.05)
    msg.info.width, msg.info.height = width, height
    if n == 0:
        msg.data = []
    with pytest.raises(ValueError, match=r'width x height|empty grid'):
        occupancy_grid_to_array(msg)


def test_same_grid_compares_size_resolution_and_origin() -> None:
    a = make_map_info(4, 5, 0.05)
    assert same_grid(a, make_map_info(4, 5, 0.05))
    assert not same_grid(a, make_map_info(5, 4, 0.05))
    assert not same_grid(a, make_map_info(4, 5, 0.1))
    b = make_map_info(4, 5, 0.05)
    b.origin.position.x = 1.0
    assert not same_grid(a, b)


def test_field_round_trip_keeps_the_channels() -> None:
    vx = np.array([[1.0, 0.0], [0.5, -1.0]], np.float32)
    vy = np.array([[0.0, 1.0], [0.5, 0.0]], np.float32)
    out_x, out_y = image_to_field(field_to_image(vx, vy, header=Header(frame_id='map')))
    np.testing.assert_array_equal(out_x, vx)
    np.testing.assert_array_equal(out_y, vy)


def test_pose_round_trip_and_stamps() -> None:
    for yaw in (0.0, 1.0, -2.5, math.pi - 1e-9):
        x, y, th = pose_to_xyyaw(xyyaw_to_pose(1.5, -0.25, yaw))
        assert (x, y) == (1.5, -0.25) and th == pytest.approx(yaw, abs=1e-9)
    msg = make_pose_stamped(1.0, 2.0, 0.5, Header(frame_id='map'))
    assert msg.header.frame_id == 'map' and pose_to_xyyaw(msg.pose)[:2] == (1.0, 2.0)
    assert pose_to_xyyaw(Pose())[2] == 0.0  # the zero quaternion reads as yaw 0
    for t in (0.0, 1e-9, 3.999999999, 1234.5):
        assert stamp_to_sec(sec_to_stamp(t)) == pytest.approx(t, abs=1e-9)
    assert sec_to_stamp(2.9999999999).sec == 3  # rounded, nanosec never 1e9


def test_stamped_robots_gives_the_list_s_capture_time_and_its_robots():
    header = Header(stamp=sec_to_stamp(12.5), frame_id='map')
    msg = robots_to_markers([(3, 1.0, 2.0, 0.5)], radius=0.12, header=header)
    t, robots = stamped_robots(msg)
    assert t == 12.5 and [(i, x, y, r) for i, x, y, _, r in robots] == [(3, 1.0, 2.0, 0.12)]
    assert stamped_robots(MarkerArray()) == (0.0, [])  # an empty list: no time, no robot
    msg.markers[0].header.stamp.nanosec = 2_000_000_000  # not a stamp
    with pytest.raises(InvalidInputError, match='other_robots'):
        stamped_robots(msg)
