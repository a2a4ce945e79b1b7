"""Message <-> numpy conversions for images, occupancy grids, guidance fields and poses.

Reads are zero-copy views of the message buffer (``np.frombuffer``); writes fill the message
from ``array.array`` so rclpy takes the bytes without a per-element check, as
``sensor_msgs_py.point_cloud2`` does. Index conventions are those of
``ispace_common.geometry``: images top row first, grids and fields bottom row first.
Every reader raises ``ValueError`` with one clear sentence on a malformed message.
"""

from __future__ import annotations

import array
import math
from collections.abc import Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import MapMetaData, OccupancyGrid, Path
from numpy.typing import NDArray
from sensor_msgs.msg import Image
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from ispace_common.geometry import quaternion_to_yaw, yaw_to_quaternion
from ispace_common.markers import MARKER_PALETTE_BGR
from ispace_common.validation import (
    BAD_ENCODING,
    InvalidInputError,
    check_encoding,
    check_grid_info,
    check_image_layout,
    check_stamp,
)

# encoding -> (numpy dtype, channels)
IMAGE_ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    'bgr8': (np.dtype(np.uint8), 3),
    'rgb8': (np.dtype(np.uint8), 3),
    'mono8': (np.dtype(np.uint8), 1),
    '32FC1': (np.dtype(np.float32), 1),
    '32FC2': (np.dtype(np.float32), 2),
}


def image_to_array(msg: Image, encoding: str | None = None) -> NDArray:
    """A view of an Image's pixels, shape (H, W) or (H, W, C), top row first.

    Zero-copy unless rows are padded (``step`` > width x pixel size); do not write to it.

    :param encoding: the encoding required; ``None`` accepts any known one.
    :raises InvalidInputError: (a ``ValueError``) unknown or unexpected encoding, big-endian
        data, or a ``step`` or data length that does not match the size.
    """
    check_encoding(msg.encoding, IMAGE_ENCODINGS if encoding is None else (encoding,))
    dtype, channels = IMAGE_ENCODINGS[msg.encoding]
    if msg.is_bigendian and dtype.itemsize > 1:
        raise InvalidInputError(BAD_ENCODING, 'big-endian image data is not supported')
    h, w = int(msg.height), int(msg.width)
    row_bytes = check_image_layout(height=h, width=w, step=msg.step, data_len=len(msg.data),
                                   channels=channels, itemsize=dtype.itemsize)
    raw = np.frombuffer(msg.data, dtype=np.uint8).reshape(h, msg.step)[:, :row_bytes]
    pixels = raw.view(dtype) if msg.step == row_bytes else raw.copy().view(dtype)
    shape = (h, w) if channels == 1 else (h, w, channels)
    return pixels.reshape(shape)


def array_to_image(pixels: NDArray, encoding: str, *, header: Header | None = None) -> Image:
    """An Image message holding ``pixels`` (top row first) in ``encoding``."""
    dtype, channels = IMAGE_ENCODINGS[encoding]
    data = np.ascontiguousarray(pixels, dtype=dtype)
    h, w = data.shape[:2]
    if (data.shape[2] if data.ndim == 3 else 1) != channels:
        raise ValueError(f'{encoding} needs {channels} channel(s), got shape {data.shape}')
    msg = Image()
    if header is not None:
        msg.header = header
    msg.height, msg.width = h, w
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = w * channels * dtype.itemsize
    msg.data = array.array('B', data.tobytes())
    return msg


def occupancy_grid_to_array(msg: OccupancyGrid) -> NDArray[np.int8]:
    """A read-only int8 view (H, W) of a grid: row r is map row r (bottom row first).

    :raises InvalidInputError: (a ``ValueError``) an empty grid, a resolution that is not finite
        and > 0, a non-finite or unbounded origin, or data that is not width x height cells.
    """
    info = msg.info
    h, w = int(info.height), int(info.width)
    check_grid_info(width=w, height=h, resolution=info.resolution,
                    origin_x=info.origin.position.x, origin_y=info.origin.position.y,
                    data_len=len(msg.data))
    return np.frombuffer(msg.data, dtype=np.int8).reshape(h, w)


def array_to_occupancy_grid(
    cells: NDArray, resolution: float, *, header: Header | None = None,
    stamp: Time | None = None,
) -> OccupancyGrid:
    """An OccupancyGrid of ``cells`` (int8-compatible, bottom row first), origin (0, 0)."""
    data = np.ascontiguousarray(cells, dtype=np.int8)
    msg = OccupancyGrid()
    if header is not None:
        msg.header = header
    msg.info = make_map_info(data.shape[0], data.shape[1], resolution, stamp=stamp)
    msg.data = array.array('b', data.tobytes())
    return msg


def make_map_info(
    height: int, width: int, resolution: float, *, stamp: Time | None = None
) -> MapMetaData:
    """MapMetaData of a grid whose bottom-left corner is the map origin."""
    info = MapMetaData()
    info.height, info.width = int(height), int(width)
    info.resolution = float(resolution)
    info.origin.orientation.w = 1.0
    if stamp is not None:
        info.map_load_time = stamp
    return info


def same_grid(a: MapMetaData, b: MapMetaData) -> bool:
    """Whether two MapMetaData describe the same cells (size, resolution and origin)."""
    return (
        a.width == b.width
        and a.height == b.height
        and abs(a.resolution - b.resolution) < 1e-9
        and abs(a.origin.position.x - b.origin.position.x) < 1e-9
        and abs(a.origin.position.y - b.origin.position.y) < 1e-9
    )


def points_to_path(xy: NDArray, header: Header) -> Path:
    """A nav_msgs/Path of map points (N, 2) [m]: each pose heads to the next point.

    Every pose carries ``header``; the last keeps the heading before it.
    """
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    step = np.diff(pts, axis=0)
    yaw = np.arctan2(step[:, 1], step[:, 0]) if len(step) else np.zeros(0)
    yaw = np.append(yaw, yaw[-1] if len(yaw) else 0.0)
    msg = Path(header=header)
    msg.poses = [PoseStamped(header=header, pose=xyyaw_to_pose(float(x), float(y), float(t)))
                 for (x, y), t in zip(pts, yaw, strict=True)]
    return msg


def path_to_points(msg: Path) -> NDArray[np.float64]:
    """The (N, 2) map points [m] of a nav_msgs/Path's poses (not checked)."""
    return np.array([(p.pose.position.x, p.pose.position.y) for p in msg.poses],
                    dtype=np.float64).reshape(-1, 2)


def field_to_image(vx: NDArray, vy: NDArray, *, header: Header | None = None) -> Image:
    """A ``32FC2`` Image of a guidance field: channel 0 along map x, 1 along map y.

    ``vx``, ``vy`` are (H, W) and stored as given: bottom row first, like the grid.
    """
    return array_to_image(np.stack([vx, vy], axis=-1), '32FC2', header=header)


def image_to_field(msg: Image) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(vx, vy) views of a ``32FC2`` guidance field, bottom row first like its grid."""
    data = image_to_array(msg, '32FC2')
    return data[..., 0], data[..., 1]


def pose_to_xyyaw(pose: Pose) -> tuple[float, float, float]:
    """(x [m], y [m], yaw [rad]) of a Pose."""
    q = pose.orientation
    return pose.position.x, pose.position.y, quaternion_to_yaw(q.x, q.y, q.z, q.w)


def xyyaw_to_pose(x: float, y: float, yaw: float) -> Pose:
    """A Pose at (x, y) [m] with heading ``yaw`` [rad] about +z."""
    pose = Pose()
    pose.position.x, pose.position.y = float(x), float(y)
    q = yaw_to_quaternion(yaw)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
    return pose


def make_pose_stamped(x: float, y: float, yaw: float, header: Header) -> PoseStamped:
    """A PoseStamped in ``header``'s frame at (x, y, yaw)."""
    msg = PoseStamped()
    msg.header = header
    msg.pose = xyyaw_to_pose(x, y, yaw)
    return msg


def stamp_to_sec(stamp: Time) -> float:
    """A builtin_interfaces/Time in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(t: float) -> Time:
    """Seconds as a builtin_interfaces/Time (rounded to the nanosecond)."""
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


ROBOTS_NS = 'robots'  # Marker namespace of robot discs (the sim's world_markers use it too)
ROBOT_HEIGHT = 0.1  # [m] height of a robot's cylinder (display only)


def robots_to_markers(robots: Sequence[tuple[int, float, float, float]], *, radius: float,
                      header: Header, radii: Mapping[int, float] | None = None) -> MarkerArray:
    """Robots (marker id, x [m], y [m], yaw [rad]) as cylinders a viewer draws.

    The first marker is a DELETEALL, so a viewer forgets robots no longer listed; each robot
    is a CYLINDER in namespace ``robots`` with id = its marker id, scale.x = scale.y = its
    diameter (2 x its body radius: ``radii[id]``, else ``radius`` [m]) and its marker colour.
    """
    out = MarkerArray()
    out.markers.append(Marker(header=header, ns=ROBOTS_NS, action=Marker.DELETEALL))
    for marker_id, x, y, yaw in robots:
        m = Marker(header=header, ns=ROBOTS_NS, id=int(marker_id), type=Marker.CYLINDER,
                   action=Marker.ADD, pose=xyyaw_to_pose(x, y, yaw))
        m.pose.position.z = ROBOT_HEIGHT / 2
        m.scale.x = m.scale.y = 2.0 * float((radii or {}).get(int(marker_id), radius))
        m.scale.z = ROBOT_HEIGHT
        b, g, r = MARKER_PALETTE_BGR[int(marker_id) % len(MARKER_PALETTE_BGR)]
        m.color = ColorRGBA(r=r / 255.0, g=g / 255.0, b=b / 255.0, a=1.0)
        out.markers.append(m)
    return out


def markers_to_robots(msg: MarkerArray) -> list[tuple[int, float, float, float, float]]:
    """(marker id, x [m], y [m], yaw [rad], radius [m]) of each robot cylinder in ``msg``.

    Markers of other namespaces and DELETE/DELETEALL markers are skipped; a robot with a
    non-finite pose or a radius that is not positive raises ``ValueError``.
    """
    out: list[tuple[int, float, float, float, float]] = []
    for m in msg.markers:
        if m.ns != ROBOTS_NS or m.action != Marker.ADD:
            continue
        x, y, yaw = pose_to_xyyaw(m.pose)
        radius = m.scale.x / 2.0
        if not all(math.isfinite(v) for v in (x, y, yaw, radius)) or radius <= 0:
            raise ValueError(f'robot marker {m.id}: pose ({x}, {y}, {yaw}) or radius {radius} '
                             'is not a finite pose with a positive radius')
        out.append((int(m.id), x, y, yaw, radius))
    return out


def stamped_robots(msg: MarkerArray, *, topic: str = 'other_robots'
                   ) -> tuple[float, list[tuple[int, float, float, float, float]]]:
    """The capture time [s] of a robot list and its robots (:func:`markers_to_robots`).

    The list's time is its first marker's stamp (an empty list's is 0).

    :raises InvalidInputError: a bad stamp (named by ``topic``).
    :raises ValueError: a robot marker with a bad pose or radius.
    """
    stamp = msg.markers[0].header.stamp if msg.markers else Time()
    check_stamp(topic, stamp.sec, stamp.nanosec)
    return stamp_to_sec(stamp), markers_to_robots(msg)
