"""JPEG and PNG bytes and files <-> BGR images: the one home of the image codecs (no ROS)."""

from __future__ import annotations

from pathlib import Path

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


_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # start-of-frame markers
_PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def peek_size(data: bytes | bytearray | memoryview) -> tuple[int, int]:
    """(width, height) [px] a JPEG or PNG header declares, without decoding the pixels.

    A check of the size before decoding keeps a corrupt header from making the decoder
    allocate gigabytes.

    :raises ValueError: the bytes are neither JPEG nor PNG, or the header is cut short.
    """
    buf = bytes(data[:65536]) if len(data) > 65536 else bytes(data)
    if buf.startswith(_PNG_MAGIC) and len(buf) >= 24 and buf[12:16] == b'IHDR':
        return int.from_bytes(buf[16:20], 'big'), int.from_bytes(buf[20:24], 'big')
    if buf[:2] == b'\xff\xd8':
        i = 2
        while i + 4 <= len(buf):
            if buf[i] != 0xFF:
                break
            marker = buf[i + 1]
            if marker == 0xFF:  # fill byte
                i += 1
                continue
            if marker in _JPEG_SOF and i + 9 <= len(buf):
                height = int.from_bytes(buf[i + 5:i + 7], 'big')
                return int.from_bytes(buf[i + 7:i + 9], 'big'), height
            if marker == 0xDA:  # start of scan: no frame header before the pixels
                break
            i += 2 + int.from_bytes(buf[i + 2:i + 4], 'big')
        raise ValueError(f'{len(data)} bytes: a JPEG without a readable frame header')
    raise ValueError(f'{len(data)} bytes are neither JPEG nor PNG')


def decode_bgr(data: bytes | bytearray | memoryview | NDArray[np.uint8]) -> NDArray[np.uint8]:
    """The BGR image of compressed bytes (JPEG, PNG or any format OpenCV reads).

    :raises ValueError: empty or undecodable bytes, with their length.
    """
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    pixels = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if pixels is None:
        raise ValueError(f'{buf.size} bytes do not decode as an image')
    return np.asarray(pixels, dtype=np.uint8)


def write_image_file(path: str | Path, image: NDArray[np.uint8]) -> None:
    """Write ``image`` (BGR or grey) to ``path``, its format from the suffix (``.png``, ...).

    :raises OSError: when the file cannot be written (``cv2.imwrite`` only returns False, on
        a full disk too).
    """
    try:
        ok = cv2.imwrite(str(path), image)
    except cv2.error as exc:
        raise OSError(f'cannot write {path}: {exc}') from exc
    if not ok:
        raise OSError(f'cannot write {path} (a full disk, a missing folder or no permission?)')


def jpeg_roundtrip(bgr: NDArray[np.uint8], quality: int) -> NDArray[np.uint8]:
    """The image as a receiver sees it after JPEG compression at ``quality``."""
    return decode_bgr(encode_jpeg(bgr, quality))
