"""JPEG and PNG bytes <-> BGR images, the one home of the camera stream's codec (no ROS)."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray


def encode_jpeg(bgr: NDArray[np.uint8], quality: int) -> bytes:
    """JPEG bytes of a BGR (or grey) image at ``quality`` (1 to 100).

    :raises ValueError: the quality is out of range or OpenCV cannot encode the array.
    """
    if not 1 <= int(quality) <= 100:
        raise ValueError(f'JPEG quality must be in [1, 100], got {quality}')
    ok, buf = cv2.imencode('.jpg', bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError(f'JPEG encoding of a {bgr.shape} {bgr.dtype} array failed')
    return bytes(buf.tobytes())


def decode_bgr(data: bytes | bytearray | memoryview | NDArray[np.uint8]) -> NDArray[np.uint8]:
    """The BGR image of compressed bytes (JPEG, PNG or any format OpenCV reads).

    :raises ValueError: empty or undecodable bytes, with their length.
    """
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    pixels = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if pixels is None:
        raise ValueError(f'{buf.size} bytes do not decode as an image')
    return np.asarray(pixels, dtype=np.uint8)


def jpeg_roundtrip(bgr: NDArray[np.uint8], quality: int) -> NDArray[np.uint8]:
    """The image as a receiver sees it after JPEG compression at ``quality``."""
    return decode_bgr(encode_jpeg(bgr, quality))
