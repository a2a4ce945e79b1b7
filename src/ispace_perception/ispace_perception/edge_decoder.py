"""The ``edge_decoder`` node: the NC's end of an edge-only uplink (``--edge-at-site``).

Glue over :mod:`ispace_common.edge_msg`: an encoded edge map in on ``nc/edge_map/compressed``
(sensor_msgs/CompressedImage, ``png`` or ``rle``, the grid's resolution and origin in
``format``), the very OccupancyGrid perception made at the site out on ``edge_map``, so the
planner is the same as when perception runs at the NC. A message that does not decode (an
unknown format, corrupt bytes, a bad grid info or stamp) is refused, counted by the node's
:class:`~ispace_common.input_guard.InputGuard` (on ``diagnostics``) and logged, throttled;
the node goes on serving.
"""

from __future__ import annotations

import sys
from typing import Any

from ispace_common.edge_msg import compressed_to_grid
from ispace_common.input_guard import InputGuard
from ispace_common.node_main import run_node
from ispace_common.params import Param, declare_params
from ispace_common.qos import LATCHED_QOS
from ispace_common.validation import UNDECODABLE, InvalidInputError, check_stamp
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from sensor_msgs.msg import CompressedImage

INPUT = 'nc/edge_map/compressed'

PARAMS = (
    Param('max_bytes', 1 << 22, 'Largest encoded edge map taken [bytes]; a larger one is '
          'refused before decoding.', low=64, high=1 << 30, read_only=True),
)


class EdgeDecoderNode(Node):
    """``edge_map`` (OccupancyGrid) from ``nc/edge_map/compressed``, cell for cell."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('edge_decoder', **kwargs)
        self.values = declare_params(self, PARAMS)
        self.decoded = 0
        self.guard = InputGuard(self, extra=lambda: {'decoded': self.decoded})
        # latched as perception's edge map is: a planner that joins late gets the last one
        self.pub = self.create_publisher(OccupancyGrid, 'edge_map', LATCHED_QOS)
        self.create_subscription(CompressedImage, INPUT, self.on_encoded, LATCHED_QOS)

    def on_encoded(self, msg: CompressedImage) -> None:
        """Decode one edge map and publish it (or refuse it)."""
        try:
            check_stamp('edge map', msg.header.stamp.sec, msg.header.stamp.nanosec)
            if len(msg.data) > int(self.values['max_bytes']):
                raise InvalidInputError(UNDECODABLE, f'{len(msg.data)} bytes: more than '
                                                     f"max_bytes {self.values['max_bytes']}")
            try:
                grid = compressed_to_grid(msg)
            except InvalidInputError:
                raise
            except ValueError as exc:
                raise InvalidInputError(UNDECODABLE, f'edge map (format {msg.format!r}): '
                                                     f'{exc}') from None
        except InvalidInputError as exc:
            self.guard.refuse(INPUT, exc)
            return
        self.pub.publish(grid)
        self.decoded += 1


def main(args: list[str] | None = None) -> None:
    """Console entry point ``ispace-edge-decoder``."""
    sys.exit(run_node(lambda: EdgeDecoderNode(), args))
