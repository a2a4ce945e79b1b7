"""The edge map codecs: lossless on any map, few bytes on real ones, corrupt input refused."""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ispace_common.edge_codec import (
    MAX_SIDE,
    RLE_MAGIC,
    decode_edges_png,
    decode_edges_rle,
    encode_edges_png,
    encode_edges_rle,
)

CODECS = [(encode_edges_png, decode_edges_png), (encode_edges_rle, decode_edges_rle)]


@pytest.mark.parametrize('encode, decode', CODECS)
@pytest.mark.parametrize('shape', [(1, 1), (1, 7), (5, 1), (3, 9), (240, 320), (17, 1000)])
def test_round_trip_is_exact(encode, decode, shape) -> None:
    rng = np.random.default_rng(shape[0] * 1000 + shape[1])
    for density in (0.0, 0.02, 0.5, 1.0):
        edges = rng.random(shape) < density
        back = decode(encode(edges))
        assert back.dtype == np.bool_ and back.shape == shape
        assert np.array_equal(back, edges)
    # a row order is kept as given: a map and its flip decode to each other's flip
    edges = rng.random(shape) < 0.3
    assert np.array_equal(decode(encode(edges[::-1])), edges[::-1])


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(0, 2**32 - 1), st.floats(0, 1))
def test_round_trip_on_random_maps(h: int, w: int, seed: int, density: float) -> None:
    edges = np.random.default_rng(seed).random((h, w)) < density
    for encode, decode in CODECS:
        assert np.array_equal(decode(encode(edges)), edges)


def test_a_real_edge_map_is_a_few_hundred_bytes() -> None:
    # outlines of rectangles one cell thick, as perception draws them, on 320 x 240
    edges = np.zeros((240, 320), bool)
    for r0, c0, r1, c1 in ((40, 50, 90, 140), (150, 200, 210, 300), (100, 20, 130, 60)):
        edges[r0, c0:c1] = edges[r1, c0:c1] = True
        edges[r0:r1 + 1, c0] = edges[r0:r1 + 1, c1] = True
    rle, png = encode_edges_rle(edges), encode_edges_png(edges)
    assert len(rle) < 200 and len(png) < 300  # against 76800 cells of an OccupancyGrid
    # the run-length header: magic, width, height
    assert rle[:4] == RLE_MAGIC and rle[4:8] == (320).to_bytes(2, 'big') + (240).to_bytes(2, 'big')


def _rle(w: int, h: int, varints: bytes) -> bytes:
    return RLE_MAGIC + w.to_bytes(2, 'big') + h.to_bytes(2, 'big') + zlib.compress(varints)


@pytest.mark.parametrize('bad', [b'', b'IRL1', b'XRL1\x00\x01\x00\x01' + zlib.compress(b'\x01'),
                                 _rle(2, 2, b'\x03'),                 # 3 of 4 cells
                                 _rle(2, 2, b'\x04\x01'),             # 5 of 4 cells
                                 _rle(2, 2, b'\x84'),                 # a cut varint
                                 _rle(2, 2, b'\xff' * 9 + b'\x01'),   # a varint too long
                                 _rle(2, 2, b'\x00' * 100),           # longer than 4 cells allow
                                 _rle(2, 2, b'\x04')[:-3],            # a cut stream
                                 RLE_MAGIC + b'\x00\x02\x00\x02not zlib',
                                 _rle(0, 2, b'\x00'),                 # 0 wide
                                 _rle(MAX_SIDE + 1, 1, b'\x01')])
def test_corrupt_run_lengths_are_refused(bad: bytes) -> None:
    with pytest.raises(ValueError):
        decode_edges_rle(bad)


def test_corrupt_png_and_bad_arrays_are_refused() -> None:
    good = encode_edges_png(np.eye(8, dtype=bool))
    for bad in (b'', b'\xff\xd8\xff\xe0 a jpeg', good[:30], good[:8] + b'\x00' * 40):
        with pytest.raises(ValueError):
            decode_edges_png(bad)
    huge = bytearray(good)
    huge[16:20] = (MAX_SIDE + 1).to_bytes(4, 'big')  # the header's width
    with pytest.raises(ValueError, match='each side'):
        decode_edges_png(bytes(huge))
    for encode in (encode_edges_png, encode_edges_rle):
        with pytest.raises(ValueError, match='2-D bool'):
            encode(np.zeros((4, 4), np.uint8))
        with pytest.raises(ValueError, match='2-D bool'):
            encode(np.zeros(4, bool))
        with pytest.raises(ValueError, match='each side'):
            encode(np.zeros((0, 4), bool))
