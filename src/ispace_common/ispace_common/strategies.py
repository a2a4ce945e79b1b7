"""Hypothesis strategies of malformed messages: the structured half of the fuzz tests.

Each strategy mixes plausible values with the edge values a corrupt or hostile message may
carry (NaN, +-Inf, 1e308, -0.0, sizes and lengths that disagree, unknown encodings, bad
grid resolutions, foreign frames, quaternions that are not unit), so that a test drawing a
few hundred examples meets each of them many times.
"""

from __future__ import annotations

import array
import math
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from hypothesis import strategies as st
from nav_msgs.msg import MapMetaData, OccupancyGrid
from sensor_msgs.msg import Image

EDGE_FLOATS = (math.nan, math.inf, -math.inf, 1e308, -1e308, -0.0, 0.0, 5e-324, 1e6 + 1.0)
FRAMES = ('map', '', 'odom', 'base_link', 'm\u00e4p')
ENCODINGS = ('bgr8', 'rgb8', 'mono8', '32FC1', '32FC2', 'yuv422', '', 'bgr8; jpeg', '16UC1')
_PIXEL_BYTES = {'bgr8': 3, 'rgb8': 3, 'mono8': 1, '32FC1': 4, '32FC2': 8}


def floats(low: float = -10.0, high: float = 10.0) -> st.SearchStrategy[float]:
    """An edge value one time in three, else a float in [``low``, ``high``]."""
    return st.one_of(st.sampled_from(EDGE_FLOATS), st.floats(low, high),
                     st.floats(low, high))


def stamps(now: float) -> st.SearchStrategy[tuple[int, int]]:
    """(sec, nanosec) near ``now`` [s] mostly; else zero, far ones or nanosec >= 1e9."""
    near = st.floats(now - 3.0, now + 0.5).map(lambda t: (int(t), int((t % 1.0) * 1e9)))
    odd = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))
    return st.one_of(near, near, st.just((0, 0)), odd)


@st.composite
def quaternions(draw: Any) -> tuple[float, float, float, float]:
    """A yaw quaternion, scaled off unit norm sometimes, or zero, or with an edge value."""
    yaw = draw(st.floats(-4.0, 4.0))
    q = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
    kind = draw(st.sampled_from(('unit', 'unit', 'scaled', 'zero', 'edge')))
    if kind == 'scaled':
        k = draw(st.one_of(st.floats(0.0, 3.0), st.sampled_from((0.995, 1.005, 1e308))))
        q = [c * k for c in q]
    elif kind == 'zero':
        q = [0.0] * 4
    elif kind == 'edge':
        q[draw(st.integers(0, 3))] = draw(st.sampled_from(EDGE_FLOATS))
    return q[0], q[1], q[2], q[3]


@st.composite
def pose_stamped(draw: Any, *, now: float, low: float = -1.0,
                 high: float = 5.0) -> PoseStamped:
    """A PoseStamped with edge positions, stamps, frames and quaternions."""
    msg = PoseStamped()
    msg.header.frame_id = draw(st.sampled_from(FRAMES))
    msg.header.stamp.sec, msg.header.stamp.nanosec = draw(stamps(now))
    p = msg.pose.position
    p.x, p.y, p.z = draw(floats(low, high)), draw(floats(low, high)), draw(floats())
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = draw(quaternions())
    return msg


@st.composite
def twists(draw: Any, *, stamped: bool = False, now: float = 0.0) -> Twist | TwistStamped:
    """A Twist (or TwistStamped) with edge speeds and, stamped, edge stamps."""
    twist = Twist()
    twist.linear.x, twist.angular.z = draw(floats(-1.0, 1.0)), draw(floats(-5.0, 5.0))
    twist.linear.y, twist.angular.x = draw(floats()), draw(floats())
    if not stamped:
        return twist
    msg = TwistStamped(twist=twist)
    msg.header.stamp.sec, msg.header.stamp.nanosec = draw(stamps(now))
    return msg


@st.composite
def images(draw: Any, *, encodings: tuple[str, ...] = ENCODINGS, max_side: int = 48,
           finite: bool = False) -> Image:
    """An Image whose size, step, data length and encoding may disagree.

    :param finite: float pixels free of NaN and Inf (else some carry edge values).
    """
    msg = Image()
    msg.encoding = draw(st.sampled_from(encodings))
    msg.height = draw(st.one_of(st.integers(0, max_side), st.sampled_from((0, 1, 2**32 - 1))))
    msg.width = draw(st.one_of(st.integers(0, max_side), st.sampled_from((0, 1, 2**31))))
    pixel = _PIXEL_BYTES.get(msg.encoding, draw(st.integers(1, 4)))
    row = min(msg.width, 4096) * pixel
    msg.step = draw(st.sampled_from((row, row, row + 4, max(0, row - 1), 0, 2**32 - 1)))
    length = min(msg.step, 1 << 16) * min(msg.height, 4096)
    length = min(1 << 18, max(0, length + draw(st.sampled_from((0, 0, 0, 1, -1, -pixel)))))
    msg.is_bigendian = draw(st.sampled_from((0, 0, 0, 1)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if msg.encoding.startswith('32F'):
        values = rng.uniform(-1.0, 1.0, size=length // 4).astype(np.float32)
        if values.size and not finite:
            at = rng.integers(0, values.size, size=draw(st.integers(0, 3)))
            values[at] = draw(st.sampled_from((np.nan, np.inf, -np.inf, 3.4e38)))
        data = values.tobytes() + bytes(length % 4)
    else:
        data = rng.integers(0, 256, size=length, dtype=np.uint8).tobytes()
    msg.data = data
    return msg


@st.composite
def map_infos(draw: Any, *, width: int = 40, height: int = 30,
              resolution: float = 0.1) -> MapMetaData:
    """MapMetaData near (``width``, ``height``, ``resolution``) with edge values mixed in."""
    info = MapMetaData()
    info.width = draw(st.sampled_from((width, width, width, 0, 1, width + 1, 2**32 - 1)))
    info.height = draw(st.sampled_from((height, height, height, 0, 1, height - 1)))
    info.resolution = draw(st.one_of(
        st.just(resolution), st.just(resolution),
        st.sampled_from((0.0, -0.1, math.nan, math.inf, 1e-45, 3.4e38))))
    info.origin.position.x = draw(st.one_of(st.just(0.0), floats()))
    info.origin.position.y = draw(st.one_of(st.just(0.0), floats()))
    o = info.origin.orientation
    o.x, o.y, o.z, o.w = draw(quaternions())
    info.map_load_time.sec, info.map_load_time.nanosec = draw(stamps(0.0))
    return info


@st.composite
def occupancy_grids(draw: Any, *, width: int = 40, height: int = 30,
                    resolution: float = 0.1) -> OccupancyGrid:
    """An OccupancyGrid whose info, data length and frame may be wrong."""
    msg = OccupancyGrid()
    msg.header.frame_id = draw(st.sampled_from(('map', 'map', 'map', '', 'odom')))
    msg.info = draw(map_infos(width=width, height=height, resolution=resolution))
    n = min(msg.info.width * msg.info.height, 1 << 16)
    n = max(0, n + draw(st.sampled_from((0, 0, 0, 1, -1))))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    cells = rng.choice(np.array([0, 0, 0, 0, 100, -1, 50, 127, -128], np.int8), size=n)
    msg.data = array.array('b', cells.tobytes())
    return msg
