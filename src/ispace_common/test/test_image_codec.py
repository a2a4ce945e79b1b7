"""JPEG/PNG bytes <-> BGR images: round trips, and bytes that do not decode are refused."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from ispace_common.image_codec import decode_bgr, encode_jpeg, jpeg_roundtrip


def _scene() -> np.ndarray:
    img = np.full((60, 80, 3), 200, np.uint8)
    cv2.rectangle(img, (10, 10), (40, 30), (30, 60, 90), -1)
    return img


def test_jpeg_round_trip_is_close_and_smaller() -> None:
    img = _scene()
    data = encode_jpeg(img, 90)
    assert data[:2] == b'\xff\xd8' and len(data) < img.nbytes
    back = decode_bgr(data)
    assert back.shape == img.shape and back.dtype == np.uint8
    assert np.abs(back.astype(int) - img.astype(int)).mean() < 3.0
    np.testing.assert_array_equal(jpeg_roundtrip(img, 90), back)


def test_png_decodes_exactly_from_any_buffer_type() -> None:
    img = _scene()
    ok, buf = cv2.imencode('.png', img)
    assert ok
    for data in (buf.tobytes(), bytearray(buf.tobytes()), memoryview(buf.tobytes()), buf):
        np.testing.assert_array_equal(decode_bgr(data), img)


@pytest.mark.parametrize('data', [b'', b'\x00' * 10, b'\xff\xd8\xff garbage'])
def test_bytes_that_do_not_decode_are_refused(data: bytes) -> None:
    with pytest.raises(ValueError, match='do not decode'):
        decode_bgr(data)


def test_a_bad_quality_is_refused() -> None:
    with pytest.raises(ValueError, match='quality'):
        encode_jpeg(_scene(), 0)
