"""JPEG/PNG bytes and files <-> BGR images: round trips; bad bytes and failed writes refused."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest
from ispace_common.image_codec import decode_bgr, encode_jpeg, jpeg_roundtrip, write_image_file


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


def test_an_image_file_that_cannot_be_written_raises(tmp_path) -> None:
    img = np.zeros((8, 8, 3), np.uint8)
    write_image_file(tmp_path / 'a.png', img)
    assert (decode_bgr((tmp_path / 'a.png').read_bytes()) == img).all()
    with pytest.raises(OSError, match='missing'):  # cv2.imwrite alone returns False
        write_image_file(tmp_path / 'missing' / 'a.png', img)


def test_a_full_disk_is_an_oserror_not_a_silent_false(tmp_path) -> None:
    """A file-size limit in a child process stands in for a full disk."""
    code = (
        'import resource, signal, sys, numpy as np\n'
        'from ispace_common.image_codec import write_image_file\n'
        'signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n'
        'resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n'
        'img = np.random.default_rng(0).integers(0, 256, (200, 200, 3), np.uint8)\n'
        'try:\n'
        '    write_image_file(sys.argv[1], img)\n'
        'except OSError as exc:\n'
        '    print(exc)\n'
        '    sys.exit(3)\n'
    )
    out = subprocess.run([sys.executable, '-c', code, str(tmp_path / 'big.png')],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 3, out
    assert 'big.png' in out.stdout
