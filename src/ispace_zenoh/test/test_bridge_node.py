"""Two bridges in one process, each on its own rclpy Context, joined by Zenoh on loopback only.

Automatic discovery is off (``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``): the two Contexts' DDS
participants never meet, so whatever crosses went through Zenoh.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
import zenoh
from geometry_msgs.msg import Twist, TwistStamped
from ispace_common.params import ParameterError
from ispace_common.qos import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import RosHarness
from ispace_zenoh.bridge_node import WRONG_TYPE, ZenohBridge
from ispace_zenoh.metadata import BAD_METADATA, SampleMeta, encode
from ispace_zenoh.session import open_session, session_config
from nav_msgs.msg import OccupancyGrid
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

pytestmark = pytest.mark.host

WAIT = 10.0  # [s] bound of every wait (a busy machine)
SITE_OUT = '/camera/image_raw,twist,edge_map'
# what the NC republishes them as: its own configuration's types, never the sender's
NC_IN = ('/camera/image_raw=sensor_msgs/msg/Image,twist=geometry_msgs/msg/Twist,'
         'edge_map=nav_msgs/msg/OccupancyGrid')
SITE_IN = 'cmd_vel=geometry_msgs/msg/TwistStamped'


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


class Side:
    """One ROS graph (a Context), its bridge and what the test hears on it."""

    def __init__(self) -> None:
        self.ros = RosHarness()
        self.node = self.ros.node('probe', namespace='ugv0')
        self.bridge: ZenohBridge | None = None
        self.heard: dict[str, list[bytes]] = {}

    def start_bridge(self, **params: Any) -> ZenohBridge:
        self.bridge = ZenohBridge(context=self.ros.context, namespace='ugv0',
                                  parameter_overrides=_overrides(params))
        self.ros.add(self.bridge)
        return self.bridge

    def listen(self, msg_type: type, topic: str, qos: Any) -> list[bytes]:
        heard = self.heard.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, heard.append, qos, raw=True)
        return heard

    def publisher_qos(self, topic: str) -> Any:
        infos = self.node.get_publishers_info_by_topic(topic)
        return infos[0].qos_profile if infos else None


def _overrides(params: dict[str, Any]) -> list[Any]:
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in params.items()]


class Link:
    """The site and NC sides; spins both."""

    def __init__(self) -> None:
        self.port = free_port()
        self.endpoint = f'tcp/127.0.0.1:{self.port}'
        self.site = Side()
        self.nc = Side()

    def start_site(self) -> ZenohBridge:
        return self.site.start_bridge(site='lab', outgoing=SITE_OUT, incoming=SITE_IN,
                                      listen=self.endpoint)

    def start_nc(self, **extra: Any) -> ZenohBridge:
        params = dict(site='lab', outgoing='cmd_vel', incoming=NC_IN, connect=self.endpoint)
        return self.nc.start_bridge(**{**params, **extra})

    def spin_until(self, condition: Callable[[], bool], timeout: float = WAIT) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.site.ros.executor.spin_once(timeout_sec=0.005)
            self.nc.ros.executor.spin_once(timeout_sec=0.005)
        return True

    def keep_sending(self, pub: Any, raw: bytes, heard: list[bytes]) -> bool:
        """Publish ``raw`` until the far side heard it (discovery takes a moment)."""
        deadline = time.monotonic() + WAIT
        while not heard:
            if time.monotonic() > deadline:
                return False
            pub.publish(raw)
            self.spin_until(lambda: bool(heard), timeout=0.1)
        return True

    def close(self) -> None:
        self.nc.ros.close()
        self.site.ros.close()


@pytest.fixture
def link(monkeypatch: pytest.MonkeyPatch) -> Iterator[Link]:
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    made = Link()
    yield made
    made.close()


def _image() -> Image:
    rng = np.random.default_rng(7)
    msg = Image(height=24, width=32, encoding='bgr8', step=96,
                data=rng.integers(0, 256, 24 * 96, dtype=np.uint8).tobytes())
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345_678_901
    msg.header.frame_id = 'camera'
    return msg


def test_discovery_off_keeps_the_two_graphs_apart(link: Link) -> None:
    pub = link.site.node.create_publisher(Twist, 'twist', COMMAND_QOS)
    heard = link.nc.listen(Twist, 'twist', COMMAND_QOS)
    for _ in range(20):
        pub.publish(Twist())
        link.spin_until(lambda: bool(heard), timeout=0.02)
    assert not heard and not link.nc.node.get_publishers_info_by_topic('/ugv0/twist')


def test_an_image_and_a_twist_cross_untouched_with_their_qos(link: Link) -> None:
    image_pub = link.site.node.create_publisher(Image, '/camera/image_raw', SENSOR_QOS)
    twist_pub = link.site.node.create_publisher(Twist, 'twist', COMMAND_QOS)
    link.start_site()
    link.start_nc()
    images = link.nc.listen(Image, '/camera/image_raw', SENSOR_QOS)
    twists = link.nc.listen(Twist, 'twist', COMMAND_QOS)
    image, twist = _image(), Twist()
    twist.linear.x, twist.angular.z = 0.25, -0.5
    # sent as bytes: a serialisation's padding bytes are not always the same
    raw_image, raw_twist = serialize_message(image), serialize_message(twist)
    assert link.keep_sending(image_pub, raw_image, images)
    assert link.keep_sending(twist_pub, raw_twist, twists)
    assert set(images) == {raw_image}  # bytes, stamp and all
    assert set(twists) == {raw_twist}
    # the far publishers mirror the near ones: best effort images, reliable commands
    image_qos = link.nc.publisher_qos('/camera/image_raw')
    twist_qos = link.nc.publisher_qos('/ugv0/twist')
    assert image_qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert twist_qos.reliability == ReliabilityPolicy.RELIABLE
    assert image_qos.durability == twist_qos.durability == DurabilityPolicy.VOLATILE


def test_a_stamped_command_goes_the_other_way(link: Link) -> None:
    link.start_site()
    link.start_nc(mode='client')  # a client of the site's peer, as of a router
    pub = link.nc.node.create_publisher(TwistStamped, 'cmd_vel', COMMAND_QOS)
    heard = link.site.listen(TwistStamped, 'cmd_vel', COMMAND_QOS)
    cmd = TwistStamped()
    cmd.header.stamp.sec, cmd.header.stamp.nanosec = 3, 5
    cmd.twist.linear.x = 0.1
    raw = serialize_message(cmd)
    assert link.keep_sending(pub, raw, heard)
    assert set(heard) == {raw}
    assert link.site.publisher_qos('/ugv0/cmd_vel').reliability == ReliabilityPolicy.RELIABLE


@pytest.mark.parametrize('far_first', [False, True])
def test_a_latched_grid_reaches_a_far_side_that_started_later(link: Link,
                                                               far_first: bool) -> None:
    grid = OccupancyGrid()
    grid.header.stamp.sec = 42
    grid.info.width, grid.info.height, grid.info.resolution = 4, 3, 0.0125
    grid.data = [0, 100] * 6
    raw = serialize_message(grid)
    if far_first:  # the site's bridge comes later: the NC's asks it for its cache
        link.start_nc()
    link.site.node.create_publisher(OccupancyGrid, 'edge_map', LATCHED_QOS).publish(raw)
    site = link.start_site()
    assert link.spin_until(lambda: site._out['/ugv0/edge_map'].sent == 1)
    if not far_first:  # published on Zenoh before the NC's bridge existed
        link.start_nc()
    # a late subscriber of the far graph: only latching on both sides can give it the grid
    assert link.spin_until(lambda: bool(link.nc.publisher_qos('/ugv0/edge_map')))
    assert link.nc.publisher_qos('/ugv0/edge_map').durability == \
        DurabilityPolicy.TRANSIENT_LOCAL
    heard = link.nc.listen(OccupancyGrid, 'edge_map', LATCHED_QOS)
    assert link.spin_until(lambda: bool(heard))
    assert heard == [raw]


def test_bad_samples_are_refused_and_the_bridge_keeps_serving(link: Link) -> None:
    nc = link.start_nc(listen=f'tcp/127.0.0.1:{free_port()}', connect='')
    rogue = open_session(session_config('peer', [], nc.settings.listen))
    try:
        key = 'ispace/lab/ugv0/twist'
        twist = serialize_message(Twist())
        good = encode(SampleMeta('geometry_msgs/msg/Twist', True, False, 10))
        cdr = zenoh.Encoding.APPLICATION_CDR
        bad = [(twist, None, cdr), (twist, b'ispace/0;type=x', cdr),
               (twist, encode(SampleMeta('nope_msgs/msg/Nothing', True, False, 1)), cdr),
               (twist, encode(SampleMeta('sensor_msgs/msg/Image', True, False, 1)), cdr),
               (b'\x00\x01\x00\x00\x07', good, cdr),
               (twist, good, zenoh.Encoding.TEXT_PLAIN)]
        pub = rogue.declare_publisher(key)
        heard = link.nc.listen(Twist, 'twist', COMMAND_QOS)
        assert link.spin_until(lambda: pub.matching_status.matching)
        for payload, attachment, encoding in bad:
            pub.put(payload, attachment=attachment, encoding=encoding)
        assert link.spin_until(lambda: nc.guard.total >= len(bad))
        assert dict(nc.guard.by_reason()) == {BAD_METADATA: 2, WRONG_TYPE: 2,
                                              'undecodable': 1, 'bad_encoding': 1}
        assert not heard
        pub.put(twist, attachment=good, encoding=cdr)
        assert link.spin_until(lambda: bool(heard))
        assert heard == [twist]
    finally:
        rogue.close()


@pytest.mark.parametrize(('params', 'named'), [
    ({'outgoing': 'cmd_vel', 'incoming': '/ugv0/cmd_vel=geometry_msgs/msg/Twist',
      'listen': 'tcp/127.0.0.1:1'}, 'incoming'),
    ({'outgoing': 'a,/a/b,a', 'listen': 'tcp/127.0.0.1:1'}, 'outgoing'),
    ({'outgoing': 'a', 'site': 'no/slash', 'listen': 'tcp/127.0.0.1:1'}, 'site'),
    ({'outgoing': 'a'}, 'listen'),
    ({'outgoing': 'a', 'listen': 'tls/127.0.0.1:1'}, 'tls_dir'),
    ({'outgoing': 'a', 'listen': 'tcp/127.0.0.1:1', 'tls_dir': '/nonexistent',
      'peer_names': 'nc'}, 'tls_dir'),
    ({'outgoing': 'a', 'listen': 'tls/127.0.0.1:1', 'tls_dir': '/nonexistent'}, 'peer_names'),
    ({'outgoing': 'a', 'listen': 'tcp/127.0.0.1:1', 'peer_names': 'a/b'}, 'peer_names'),
    ({'incoming': 'cmd_vel', 'listen': 'tcp/127.0.0.1:1'}, 'incoming'),
    ({'incoming': 'cmd_vel=this/msg/Zen', 'listen': 'tcp/127.0.0.1:1'}, 'incoming'),
    ({'incoming': 'cmd_vel=geometry_msgs/srv/Twist', 'listen': 'tcp/127.0.0.1:1'}, 'incoming'),
    ({'outgoing': 'a', 'listen': 'tcp/0.0.0.0:7447'}, 'listen'),
    ({'outgoing': 'a', 'connect': 'tcp/10.1.2.3:7447'}, 'connect'),
    ({'outgoing': 'a', 'listen': 'tcp/127.0.0.1:1', 'max_sample_bytes': 10}, 'max_sample'),
    ({}, 'outgoing'),
])
def test_bad_parameters_are_refused_by_name(params: dict[str, Any], named: str) -> None:
    ros = RosHarness()
    try:
        with pytest.raises(ParameterError, match=named):
            ZenohBridge(context=ros.context, namespace='ugv0',
                        parameter_overrides=_overrides(params))
    finally:
        ros.close()


def test_an_outgoing_topic_of_another_type_than_configured_is_not_bridged(link: Link) -> None:
    site = link.site.start_bridge(site='lab', outgoing='twist=geometry_msgs/msg/TwistStamped',
                                  incoming=SITE_IN, listen=link.endpoint)
    plain = link.site.node.create_publisher(Twist, 'twist', COMMAND_QOS)
    assert link.spin_until(lambda: bool(link.site.node.get_publishers_info_by_topic(
        '/ugv0/twist')))
    link.spin_until(lambda: False, timeout=3 * 0.25)  # several looks at the graph
    assert site._out['/ugv0/twist'].sub is None  # the Twist publisher is not taken
    link.site.node.destroy_publisher(plain)  # a participant has one type per topic
    assert link.spin_until(lambda: not link.site.node.get_publishers_info_by_topic(
        '/ugv0/twist'))
    link.site.node.create_publisher(TwistStamped, 'twist', COMMAND_QOS)
    assert link.spin_until(lambda: site._out['/ugv0/twist'].sub is not None)
    assert site._out['/ugv0/twist'].meta.msgtype == 'geometry_msgs/msg/TwistStamped'
