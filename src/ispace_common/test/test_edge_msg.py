"""An edge map's OccupancyGrid through a CompressedImage and back: the same grid, or refused."""

from __future__ import annotations

import array

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from ispace_common.conversions import array_to_occupancy_grid
from ispace_common.edge_msg import ENCODINGS, compressed_to_grid, grid_to_compressed
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import CompressedImage
from std_msgs.msg import Header


def _grid(seed: int = 0, h: int = 37, w: int = 53) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    cells = np.where(rng.random((h, w)) < 0.2, 100, 0).astype(np.int8)
    stamp = Time(sec=12, nanosec=345)
    grid = array_to_occupancy_grid(cells, 0.03125, header=Header(frame_id='map', stamp=stamp),
                                   stamp=stamp)
    grid.info.origin.position.x, grid.info.origin.position.y = -1.0 / 7, 2.5
    return grid


@pytest.mark.parametrize('encoding', ENCODINGS)
def test_a_grid_comes_back_cell_for_cell_with_its_info_and_header(encoding: str) -> None:
    grid = _grid()
    msg = grid_to_compressed(grid, encoding)
    assert len(msg.data) < len(grid.data)
    assert compressed_to_grid(msg) == grid  # every field: data, info (origin, time), header


@pytest.mark.parametrize('cells', [np.zeros((1, 1)), np.full((3, 4), 100), np.zeros((240, 320))])
def test_uniform_and_tiny_grids_come_back(cells: np.ndarray) -> None:
    grid = array_to_occupancy_grid(cells.astype(np.int8), 0.015625)
    for encoding in ENCODINGS:
        assert compressed_to_grid(grid_to_compressed(grid, encoding)) == grid


def test_grids_that_are_no_edge_map_are_refused() -> None:
    grid = _grid()
    with pytest.raises(ValueError, match='encoding'):
        grid_to_compressed(grid, 'jpeg')
    unknown = _grid()
    unknown.data = array.array('b', [-1] * len(unknown.data))
    with pytest.raises(ValueError, match='only 0 and 100'):
        grid_to_compressed(unknown, 'png')
    turned = _grid()
    turned.info.origin.orientation.z, turned.info.origin.orientation.w = 0.6, 0.8
    with pytest.raises(ValueError, match='rotated'):
        grid_to_compressed(turned, 'rle')


@pytest.mark.parametrize('fmt, data', [
    ('jpeg', None), ('ispace/edges-png', None),
    ('ispace/edges-rle; resolution=x; origin=0 0', None),
    ('ispace/edges-rle; resolution=0; origin=0 0', None),
    ('ispace/edges-png; resolution=0.1; origin=nan 0', None),
    ('ispace/edges-png; resolution=0.1; origin=0 0', b'\x89PNG\r\n\x1a\n garbage'),
    ('ispace/edges-rle; resolution=0.1; origin=0 0', b'IRL1\x00\x02\x00\x02xx'),
])
def test_messages_that_do_not_decode_are_refused(fmt: str, data: bytes | None) -> None:
    good = grid_to_compressed(_grid(), 'rle' if 'rle' in fmt else 'png')
    msg = CompressedImage(header=good.header, format=fmt)
    msg.data = data if data is not None else good.data
    with pytest.raises(ValueError):
        compressed_to_grid(msg)


def test_the_resolution_comes_back_as_the_wire_holds_it() -> None:
    """OccupancyGrid's resolution is a float32: 0.0125 returns as its float32, as DDS gives."""
    grid = array_to_occupancy_grid(np.zeros((2, 2), np.int8), 0.0125)
    back = compressed_to_grid(grid_to_compressed(grid, 'png'))
    assert back.info.resolution == float(np.float32(0.0125))
