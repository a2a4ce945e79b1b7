"""An edge map as few bytes, and back exactly: 1-bit PNG or run lengths (no ROS imports).

For sending the edge map over a link instead of camera frames (the paper's Sec. VII,
edge-only transmission). Both codecs are lossless: decoding gives the very cells encoded.
The array is taken as it is stored (an OccupancyGrid's bottom row first, or an image's top
row first): the codecs keep the row order, the caller's convention stays its own.

Run lengths: the magic ``b'IRL1'``, width and height as unsigned 16-bit big-endian, then,
deflated (zlib), the lengths of the alternating runs of the row-major cells, starting with a
run of free cells (0 when the first cell is an edge), each an unsigned LEB128 varint.
"""

from __future__ import annotations

import zlib

import cv2
import numpy as np
from numpy.typing import NDArray

from ispace_common.image_codec import peek_size

RLE_MAGIC = b'IRL1'
# The largest side [cells] either codec takes: a corrupt header must not allocate gigabytes.
MAX_SIDE = 8192
_HEADER = len(RLE_MAGIC) + 4


def _check_edges(edges: NDArray[np.bool_]) -> NDArray[np.bool_]:
    grid = np.asarray(edges)
    if grid.ndim != 2 or grid.dtype != np.bool_:
        raise ValueError(f'an edge map is a 2-D bool array, got {grid.dtype} {grid.shape}')
    h, w = grid.shape
    if not (1 <= h <= MAX_SIDE and 1 <= w <= MAX_SIDE):
        raise ValueError(f'an edge map of {w} x {h} cells: each side must be 1 to {MAX_SIDE}')
    return grid


def _check_side(w: int, h: int) -> None:
    if not (1 <= h <= MAX_SIDE and 1 <= w <= MAX_SIDE):
        raise ValueError(f'{w} x {h} cells declared: each side must be 1 to {MAX_SIDE}')


def encode_edges_png(edges: NDArray[np.bool_]) -> bytes:
    """A 1-bit greyscale PNG of ``edges`` (white = edge), rows in the array's order.

    :raises ValueError: not a 2-D bool array, or a side out of range.
    """
    grid = _check_edges(edges)
    pixels = np.where(grid, 255, 0).astype(np.uint8)
    ok, buf = cv2.imencode('.png', pixels, [cv2.IMWRITE_PNG_BILEVEL, 1,
                                            cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise ValueError(f'PNG encoding of a {grid.shape} edge map failed')
    return bytes(buf.tobytes())


def decode_edges_png(data: bytes | bytearray | memoryview) -> NDArray[np.bool_]:
    """The edge map of :func:`encode_edges_png`'s bytes (any greyscale PNG: > 127 is an edge).

    :raises ValueError: not a PNG, a side out of range, or bytes OpenCV cannot decode.
    """
    w, h = peek_size(data)  # before the decoder allocates anything
    if not bytes(data[:4]) == b'\x89PNG':
        raise ValueError('an edge map PNG was expected')
    _check_side(w, h)
    pixels = cv2.imdecode(np.frombuffer(bytes(data), np.uint8), cv2.IMREAD_GRAYSCALE)
    if pixels is None or pixels.shape != (h, w):
        raise ValueError(f'{len(data)} bytes: a PNG that does not decode to {w} x {h}')
    return np.asarray(pixels > 127)


def _varint(n: int, out: bytearray) -> None:
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)


def encode_edges_rle(edges: NDArray[np.bool_]) -> bytes:
    """The run lengths of ``edges`` (see the module), rows in the array's order.

    :raises ValueError: not a 2-D bool array, or a side out of range.
    """
    grid = _check_edges(edges)
    h, w = grid.shape
    flat = grid.ravel()
    # where a run starts: the first cell, then every change; a leading edge run gets a
    # zero-length free run before it
    changes = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    bounds = np.concatenate(([0], changes, [flat.size]))
    runs = np.diff(bounds)
    varints = bytearray([0]) if flat[0] else bytearray()
    for n in runs.tolist():
        _varint(int(n), varints)
    packed: bytes = zlib.compress(bytes(varints), 9)
    return RLE_MAGIC + int(w).to_bytes(2, 'big') + int(h).to_bytes(2, 'big') + packed


def decode_edges_rle(data: bytes | bytearray | memoryview) -> NDArray[np.bool_]:
    """The edge map of :func:`encode_edges_rle`'s bytes.

    :raises ValueError: a wrong magic, a side out of range, a stream that does not inflate,
        a varint cut short or too long, or runs that do not add up to the declared cells.
    """
    buf = bytes(data)
    if len(buf) < _HEADER or not buf.startswith(RLE_MAGIC):
        raise ValueError(f'{len(buf)} bytes: not an edge map run-length block')
    w = int.from_bytes(buf[4:6], 'big')
    h = int.from_bytes(buf[6:8], 'big')
    _check_side(w, h)
    total = w * h
    # at most one run per cell, each at most 5 bytes: more is not an edge map (a bomb)
    inflate = zlib.decompressobj()
    try:
        varints = inflate.decompress(buf[_HEADER:], 5 * total + 1)
    except zlib.error as exc:
        raise ValueError(f'the run lengths do not inflate: {exc}') from None
    if len(varints) > 5 * total or inflate.unconsumed_tail or not inflate.eof:
        raise ValueError('the run lengths are cut short or longer than the cells allow')
    runs: list[int] = []
    value, shift = 0, 0
    for byte in varints:
        value |= (byte & 0x7F) << shift
        if byte & 0x80:
            shift += 7
            if shift > 35:  # more than any side allows
                raise ValueError('a run length varint is too long')
            continue
        runs.append(value)
        value, shift = 0, 0
    if shift:
        raise ValueError('the last run length is cut short')
    if sum(runs) != total:
        raise ValueError(f'the runs add up to {sum(runs)} cells, not {w} x {h} = {total}')
    values = np.arange(len(runs)) % 2 == 1  # free, edge, free, ...
    return np.repeat(values, runs).reshape(h, w)
