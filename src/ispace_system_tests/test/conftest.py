"""Fixtures shared by the system tests."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from geometry_msgs.msg import PoseStamped
from ispace_common.qos import LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import spin_until
from ispace_perception.perception_node import PerceptionNode
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image

# (the node, a publisher of raw frames to it, the edge maps and the poses it published)
PerceptionIO = tuple[PerceptionNode, Any, list[OccupancyGrid], list[PoseStamped]]


@pytest.fixture
def perception_io(ros: Any) -> Callable[[list[Parameter]], PerceptionIO]:
    """Start a perception node with these parameters, its raw-frame input and its outputs."""
    def start(params: list[Parameter]) -> PerceptionIO:
        node = ros.add(PerceptionNode(context=ros.context, parameter_overrides=params))
        helper = ros.node('helper')
        grids: list[OccupancyGrid] = []
        poses: list[PoseStamped] = []
        helper.create_subscription(OccupancyGrid, 'edge_map', grids.append, LATCHED_QOS)
        helper.create_subscription(PoseStamped, 'ugv_pose', poses.append, SENSOR_QOS)
        pub = helper.create_publisher(Image, 'nc/camera/image_raw', SENSOR_QOS)
        assert spin_until(ros.executor, lambda: pub.get_subscription_count() > 0
                          and node.edge_pub.get_subscription_count() > 0, 5.0)
        return node, pub, grids, poses

    return start
