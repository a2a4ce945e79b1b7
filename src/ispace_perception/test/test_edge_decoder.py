"""Edge-only uplink nodes in-process: perception encoding at the site, edge_decoder at the NC."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from ispace_camera.render import RenderConfig, render_overhead
from ispace_common.conversions import array_to_image, array_to_occupancy_grid
from ispace_common.edge_msg import compressed_to_grid, grid_to_compressed
from ispace_common.qos import LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import publish_until, spin_until
from ispace_perception.edge_decoder import EdgeDecoderNode
from ispace_perception.perception_node import PerceptionNode
from ispace_sim.world import load_world
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header


def _grid(sec: int) -> OccupancyGrid:
    cells = np.zeros((24, 32), np.int8)
    cells[5:9, 3:20] = 100
    cells[0, sec % 32] = 100
    stamp = Time(sec=sec)
    return array_to_occupancy_grid(cells, 0.125, header=Header(frame_id='map', stamp=stamp),
                                   stamp=stamp)


def test_decoder_gives_the_grid_back_and_refuses_bad_input_still_serving(ros):
    node = ros.add(EdgeDecoderNode(context=ros.context, namespace='ugv0'))
    helper = ros.node('helper')
    grids: list[OccupancyGrid] = []
    helper.create_subscription(OccupancyGrid, '/ugv0/edge_map', grids.append, LATCHED_QOS)
    pub = helper.create_publisher(CompressedImage, '/ugv0/nc/edge_map/compressed', LATCHED_QOS)
    assert spin_until(ros.executor, lambda: pub.get_subscription_count() > 0
                      and node.pub.get_subscription_count() > 0, 5.0)
    sent = _grid(1)
    pub.publish(grid_to_compressed(sent, 'png'))
    assert spin_until(ros.executor, lambda: len(grids) == 1, 5.0)
    assert grids[0] == sent
    bad = grid_to_compressed(_grid(2), 'rle')
    corrupt = CompressedImage(header=bad.header, format=bad.format, data=bad.data[:-3])
    for k, msg in enumerate((CompressedImage(format='jpeg', data=b'\xff\xd8'), corrupt,
                             CompressedImage(format=bad.format, data=b'x' * 64))):
        pub.publish(msg)  # one at a time: the latched queue holds one
        assert spin_until(ros.executor, lambda k=k: node.guard.total == k + 1, 5.0)
    assert node.guard.by_reason() == {'undecodable': 3} and len(grids) == 1
    good = _grid(3)
    pub.publish(grid_to_compressed(good, 'rle'))
    assert spin_until(ros.executor, lambda: len(grids) == 2, 5.0)
    assert grids[1] == good and node.decoded == 2


def test_perception_at_the_site_sends_the_grid_it_would_publish_at_the_nc(ros):
    """Same frame: the encoded edge map decodes to the plain node's OccupancyGrid exactly."""
    common = [Parameter('transport', value='raw'),
              Parameter('image_topic', value='/camera/image_raw')]
    ros.add(PerceptionNode(context=ros.context, namespace='nc', parameter_overrides=common))
    site = ros.add(PerceptionNode(context=ros.context, namespace='ugv0', parameter_overrides=[
        *common, Parameter('output_namespace', value='site'),
        Parameter('edge_map_encoding', value='rle')]))
    helper = ros.node('helper')
    grids: list[OccupancyGrid] = []
    encoded: list[CompressedImage] = []
    poses: list[PoseStamped] = []
    helper.create_subscription(OccupancyGrid, '/nc/edge_map', grids.append, LATCHED_QOS)
    helper.create_subscription(CompressedImage, '/ugv0/site/edge_map/compressed',
                               encoded.append, LATCHED_QOS)
    helper.create_subscription(PoseStamped, '/ugv0/site/ugv_pose', poses.append, SENSOR_QOS)
    pub = helper.create_publisher(Image, '/camera/image_raw', SENSOR_QOS)
    assert spin_until(ros.executor, lambda: pub.get_subscription_count() == 2
                      and site.edge_pub.get_subscription_count() > 0, 5.0)
    frame = render_overhead(load_world('default'), {'ugv0': (1.0, 1.0, 0.5)},
                            config=RenderConfig(noise_std=2.0))
    msg = array_to_image(frame, 'bgr8', header=Header(frame_id='camera', stamp=Time(sec=7)))
    assert publish_until(ros.executor, pub, msg, lambda: bool(grids and encoded and poses))
    assert encoded[-1].format.startswith('ispace/edges-rle')
    assert len(encoded[-1].data) < len(grids[-1].data) / 20
    assert compressed_to_grid(encoded[-1]) == grids[-1]
