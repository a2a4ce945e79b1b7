"""Checks on what a node takes in: numbers, stamps, quaternions, image and grid layouts, frames.

No ROS imports: every check takes plain values and raises :class:`InvalidInputError`, a
``ValueError`` with a short ``reason`` key (counted per topic on the node's diagnostics, see
``ispace_common.input_guard``) and one sentence for the log. A message may deserialise into
valid-looking garbage (rosidl's field checks are off in Jazzy, and a flipped bit can turn a
size into another valid size), so every node checks every field it uses before using it.
"""

from __future__ import annotations

import math
from collections.abc import Collection

import numpy as np
from numpy.typing import NDArray

# Reasons: the keys a rejection is counted under.
NON_FINITE = 'non_finite'
OUT_OF_RANGE = 'out_of_range'
BAD_STAMP = 'bad_stamp'
BAD_QUATERNION = 'bad_quaternion'
BAD_ENCODING = 'bad_encoding'
BAD_SIZE = 'bad_size'
BAD_RESOLUTION = 'bad_resolution'
WRONG_FRAME = 'wrong_frame'
UNDECODABLE = 'undecodable'

# [m] The largest |coordinate| taken: far beyond any workspace, small enough that products
# with any grid resolution or speed stay finite (1e308 is finite, but 1e308 / 0.0125 is not).
MAX_COORDINATE = 1e6
# |norm - 1| up to this is a rounding error and is normalised away; more is refused.
QUATERNION_TOLERANCE = 0.01
# The frames a map-frame input may carry; '' is a header left at its default.
MAP_FRAMES = ('map', '')


class InvalidInputError(ValueError):
    """A message field a node must not use.

    :param reason: a short key such as :data:`NON_FINITE`, for counting.
    :param text: one sentence naming the field and the problem.
    """

    def __init__(self, reason: str, text: str) -> None:
        super().__init__(text)
        self.reason = reason


def check_finite(what: str, *values: float) -> None:
    """Refuse NaN and +-Inf in ``values`` (the fields of ``what``)."""
    if not all(math.isfinite(v) for v in values):
        raise InvalidInputError(NON_FINITE, f'{what} is not finite: {values}')


def check_bounded(what: str, *values: float, bound: float) -> None:
    """Refuse non-finite values and values with |v| > ``bound``."""
    check_finite(what, *values)
    if not all(abs(v) <= bound for v in values):
        raise InvalidInputError(OUT_OF_RANGE, f'{what} {values} exceeds the bound {bound:g}')


def check_point(what: str, x: float, y: float) -> None:
    """Refuse a map point (x, y) [m] that is not finite or beyond :data:`MAX_COORDINATE`."""
    check_bounded(what, x, y, bound=MAX_COORDINATE)


def check_stamp(what: str, sec: int, nanosec: int) -> None:
    """Refuse a builtin_interfaces/Time whose ``nanosec`` is not below one second."""
    if not 0 <= nanosec < 1_000_000_000:
        raise InvalidInputError(BAD_STAMP, f'{what} stamp has nanosec {nanosec} (>= 1e9)')


def unit_quaternion(
    what: str, x: float, y: float, z: float, w: float
) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) scaled to unit norm.

    :raises InvalidInputError: a component is not finite, or the norm is further than
        :data:`QUATERNION_TOLERANCE` from 1 (a zero quaternion is no rotation at all).
    """
    check_finite(what, x, y, z, w)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not abs(norm - 1.0) <= QUATERNION_TOLERANCE:
        raise InvalidInputError(BAD_QUATERNION, f'{what} quaternion has norm {norm:.6g}, not 1')
    return x / norm, y / norm, z / norm, w / norm


def check_frame(what: str, frame_id: str, expected: Collection[str] = MAP_FRAMES) -> None:
    """Refuse a ``frame_id`` that is not one of ``expected``."""
    if frame_id not in expected:
        raise InvalidInputError(WRONG_FRAME,
                           f'{what} is in frame {frame_id!r}, expected one of {sorted(expected)}')


def check_image_layout(
    *, height: int, width: int, step: int, data_len: int, channels: int, itemsize: int,
) -> int:
    """Check that an image's size, ``step`` and data length agree.

    :returns: the bytes of one row of pixels (width x channels x itemsize).
    :raises InvalidInputError: an empty image, a ``step`` shorter than a row, or data that is
        not ``step`` x ``height`` bytes.
    """
    if height <= 0 or width <= 0:
        raise InvalidInputError(BAD_SIZE, f'empty image ({width} x {height})')
    row_bytes = width * channels * itemsize
    if step < row_bytes:
        raise InvalidInputError(BAD_SIZE,
                           f'image step {step} is less than width x pixel size {row_bytes}')
    if data_len != step * height:
        raise InvalidInputError(BAD_SIZE,
                           f'image data has {data_len} bytes, step x height is {step * height}')
    return row_bytes


def check_image_size(
    width: int, height: int, *, low: int, high: int, aspect: float | None = None,
    aspect_tolerance: float = 0.02,
) -> None:
    """Refuse an image with a side outside [``low``, ``high``] px or the wrong aspect ratio.

    :param aspect: the expected width / height (None: any).
    :param aspect_tolerance: the relative deviation from ``aspect`` allowed.
    """
    if not (low <= width <= high and low <= height <= high):
        raise InvalidInputError(BAD_SIZE, f'image {width} x {height} has a side outside '
                                     f'[{low}, {high}] px')
    if aspect is not None and abs(width / height / aspect - 1.0) > aspect_tolerance:
        raise InvalidInputError(BAD_SIZE, f'image {width} x {height} does not have the aspect '
                                     f'ratio {aspect:.4g} of the workspace')


def check_encoding(encoding: str, accepted: Collection[str]) -> None:
    """Refuse an image ``encoding`` that is not one of ``accepted``."""
    if encoding not in accepted:
        expected = ' or '.join(repr(e) for e in sorted(accepted))
        raise InvalidInputError(BAD_ENCODING,
                           f'image encoding {encoding!r} is not supported; expected {expected}')


def check_grid_info(
    *, width: int, height: int, resolution: float, origin_x: float, origin_y: float,
    data_len: int | None = None,
) -> None:
    """Check a grid's MapMetaData (and its data length, when given).

    :raises InvalidInputError: an empty grid, a resolution that is not finite and > 0, an origin
        that is not a bounded map point, or data that is not width x height cells.
    """
    if width <= 0 or height <= 0:
        raise InvalidInputError(BAD_SIZE, f'empty grid ({width} x {height})')
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise InvalidInputError(BAD_RESOLUTION, f'grid resolution {resolution} is not finite > 0')
    check_point('grid origin', origin_x, origin_y)
    if data_len is not None and data_len != width * height:
        raise InvalidInputError(BAD_SIZE, f'grid data has {data_len} cells, width x height is '
                                     f'{width * height}')


def check_finite_array(what: str, array: NDArray[np.floating]) -> None:
    """Refuse an array with a NaN or an infinity."""
    if not bool(np.isfinite(array).all()):
        raise InvalidInputError(NON_FINITE, f'{what} has {int((~np.isfinite(array)).sum())} '
                                       'non-finite values')
