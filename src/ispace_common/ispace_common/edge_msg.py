"""An edge map's OccupancyGrid as a CompressedImage and back, exactly (Sec. VII uplink).

The cells go through :mod:`ispace_common.edge_codec` (``png``: a 1-bit PNG, ``rle``: deflated
run lengths), grid rows in the grid's order (bottom row first). The grid's info rides in
``format``: ``ispace/edges-png`` or ``ispace/edges-rle``, then ``; resolution=R; origin=X Y``
with each float written by ``repr`` (exact; the resolution as the field's float32). The
header (stamp, frame_id) is the grid's; the decoded grid's ``map_load_time`` is the stamp,
as perception sets it. Only edge maps travel this way: cells 0 (free) or 100 (edge), an
origin without rotation.
"""

from __future__ import annotations

import array

import numpy as np
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import CompressedImage

from ispace_common.conversions import make_map_info, occupancy_grid_to_array
from ispace_common.edge_codec import (
    decode_edges_png,
    decode_edges_rle,
    encode_edges_png,
    encode_edges_rle,
)
from ispace_common.validation import check_grid_info

FREE, OCCUPIED = 0, 100  # the cell values of an edge map
ENCODINGS = ('png', 'rle')
_FORMATS = {'png': 'ispace/edges-png', 'rle': 'ispace/edges-rle'}
_CODECS = {'png': (encode_edges_png, decode_edges_png),
           'rle': (encode_edges_rle, decode_edges_rle)}


def _encoding_of(prefix: str) -> str:
    for name, fmt in _FORMATS.items():
        if fmt == prefix:
            return name
    raise ValueError(f'format {prefix!r} is not an edge map ({", ".join(_FORMATS.values())})')


def grid_to_compressed(grid: OccupancyGrid, encoding: str) -> CompressedImage:
    """The CompressedImage of an edge map ``grid`` in ``encoding`` (``png`` or ``rle``).

    :raises ValueError: an unknown encoding, a malformed grid, a rotated origin or a cell
        that is neither 0 nor 100.
    """
    if encoding not in _CODECS:
        raise ValueError(f'edge map encoding {encoding!r}: one of {", ".join(ENCODINGS)}')
    cells = occupancy_grid_to_array(grid)
    q = grid.info.origin.orientation
    if (q.x, q.y, q.z) != (0.0, 0.0, 0.0) or abs(q.w) != 1.0:
        raise ValueError('an edge map with a rotated origin cannot be encoded')
    edges = cells == OCCUPIED
    if not np.all(edges | (cells == FREE)):
        raise ValueError(f'an edge map holds only {FREE} and {OCCUPIED}')
    pos = grid.info.origin.position
    msg = CompressedImage(header=grid.header)
    # the resolution as the message's float32 holds it, so a grid read off the wire matches
    resolution = float(np.float32(grid.info.resolution))
    msg.format = (f'{_FORMATS[encoding]}; resolution={resolution!r}; '
                  f'origin={float(pos.x)!r} {float(pos.y)!r}')
    msg.data = _CODECS[encoding][0](edges)
    return msg


def compressed_to_grid(msg: CompressedImage) -> OccupancyGrid:
    """The edge map OccupancyGrid of :func:`grid_to_compressed`'s message.

    :raises ValueError: a format that is not an edge map's or lacks its resolution or
        origin, bytes that do not decode, or a grid info out of range.
    """
    parts = [p.strip() for p in str(msg.format).split(';')]
    encoding = _encoding_of(parts[0])
    fields = dict(p.split('=', 1) for p in parts[1:] if '=' in p)
    try:
        resolution = float(fields['resolution'])
        ox, oy = (float(v) for v in fields['origin'].split())
    except (KeyError, ValueError):
        raise ValueError(f'format {msg.format!r}: needs resolution=R and origin=X Y') from None
    edges = _CODECS[encoding][1](bytes(msg.data))
    h, w = edges.shape
    check_grid_info(width=w, height=h, resolution=resolution, origin_x=ox, origin_y=oy,
                    data_len=w * h)
    grid = OccupancyGrid(header=msg.header)
    grid.info = make_map_info(h, w, resolution, stamp=msg.header.stamp)
    grid.info.origin.position.x, grid.info.origin.position.y = ox, oy
    cells = np.where(edges, np.int8(OCCUPIED), np.int8(FREE)).astype(np.int8)
    grid.data = array.array('b', cells.tobytes())
    return grid
