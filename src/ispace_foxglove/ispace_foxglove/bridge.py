"""The bridge node: the ROS graph's topics as Foxglove channels, and goals from Foxglove.

Every topic with a publisher (hidden ``_`` topics aside) is advertised as a channel of the
same name with schema encoding ``ros2msg`` (its definition from the ROS 2 Jazzy type store)
and message encoding ``cdr``; the graph is scanned every ``scan_period`` seconds, so topics
that appear later are advertised then, and a topic gone from the graph is unadvertised.
A topic is subscribed (``raw=True``: the CDR bytes go out untouched) only while a client
subscribes its channel, with the profile :func:`ispace_common.qos.mirrored_policies` gives
for its publishers, so latched grids and fields arrive at once; a new client of a latched
channel is sent its last message again. Each ``.../guidance_field`` (``32FC2``) also gets a
channel ``.../guidance_field/image``: an ``rgb8`` sensor_msgs/Image rendered by
:func:`ispace_foxglove.field_image.field_rgb`.

A client may publish goals (capability ``clientPublish``, encodings ``cdr`` and ``json``) on
a ``goal_pose`` topic the graph has; :mod:`ispace_foxglove.goals` decides what is taken.
A refused channel or message is counted on the node's diagnostics, logged and reported to
the clients as a warning status; the server keeps serving. The server's callbacks run on
its own threads: they only queue events and wake the executor, which does all ROS work.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from functools import cache, partial
from typing import Any

import foxglove
from foxglove.websocket import Capability, ChannelView, Client, ClientChannel
from geometry_msgs.msg import PoseStamped
from ispace_bringup.bag import typestore
from ispace_common.conversions import array_to_image, image_to_field
from ispace_common.input_guard import InputGuard
from ispace_common.msg_types import import_message_type
from ispace_common.qos import EVENT_QOS, keep_last, mirrored_policies
from ispace_common.validation import UNDECODABLE, InvalidInputError
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.subscription import Subscription
from sensor_msgs.msg import Image

from ispace_foxglove.field_image import field_rgb
from ispace_foxglove.goals import GOAL_SUFFIX, Goal, channel_refusal, checked_goal, goal_from_json

FIELD_TYPE = 'sensor_msgs/msg/Image'
FIELD_SUFFIX = '/guidance_field'
FIELD_IMAGE_SUFFIX = '/image'
GOAL_TYPE = 'geometry_msgs/msg/PoseStamped'
# Client messages waiting for the executor; beyond this the oldest are dropped (a flood).
MAX_PENDING_MESSAGES = 256
# History kept per forwarded topic: latched ones need their last message only.
VOLATILE_DEPTH = 10


class BridgeError(RuntimeError):
    """The server cannot start (port taken, bad host)."""


@cache
def ros2msg_schema(msgtype: str) -> foxglove.Schema:
    """The ``ros2msg`` schema of ``'pkg/msg/Type'`` (its definition with every nested type)."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return foxglove.Schema(name=msgtype, encoding='ros2msg', data=text.encode())


def _hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


@dataclass
class _Forward:
    """One server channel fed from one ROS topic (raw bytes, or the rendered field)."""

    channel: foxglove.Channel
    source: str  # the ROS topic
    msgtype: str  # of the source
    render: bool = False  # the field picture of a guidance field, not the bytes
    clients: set[int] = field(default_factory=set)
    sub: Subscription | None = None
    last: bytes | None = None  # of a latched source, for a client that subscribes later


@dataclass(frozen=True)
class _Advertised:
    """A channel a client advertised (taken or not: checked again at each message)."""

    topic: str
    schema_name: str
    encoding: str


class _Listener(foxglove.ServerListener):
    """The server's callbacks (its threads): queue the event, wake the executor."""

    def __init__(self, bridge: FoxgloveBridge) -> None:
        self._bridge = bridge

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self._bridge.post(('subscribe', client.id, channel.topic))

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self._bridge.post(('unsubscribe', client.id, channel.topic))

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        self._bridge.post(('advertise', client.id, channel.id, channel.topic,
                           channel.schema_name, channel.encoding))

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        self._bridge.post(('unadvertise', client.id, client_channel_id))

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        self._bridge.post(('data', client.id, client_channel_id, bytes(data)))


class FoxgloveBridge(Node):
    """A Foxglove WebSocket server on ``host``:``port`` (0: any free port, see :attr:`port`).

    :param scan_period: seconds of wall time between graph scans for new topics.
    :param name: the server's name shown by Foxglove.
    :param node_kwargs: for ``Node`` (``context=``, ``parameter_overrides=``).
    :raises BridgeError: the server cannot listen there.
    """

    def __init__(self, *, host: str = '127.0.0.1', port: int = 8765, scan_period: float = 0.5,
                 name: str = 'ispace', node_name: str = 'foxglove_bridge',
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.guard = InputGuard(self)
        self._fox = foxglove.Context()
        self._events: deque[tuple[Any, ...]] = deque()  # subscriptions and client channels
        self._messages: deque[tuple[Any, ...]] = deque(maxlen=MAX_PENDING_MESSAGES)
        self._closing = False
        self._forwards: dict[str, _Forward] = {}  # by channel topic
        self._skipped: set[str] = set()  # topics of a type that cannot be served
        self._goal_topics: set[str] = set()
        self._client_channels: dict[tuple[int, int], _Advertised] = {}
        self._goal_pubs: dict[str, Publisher] = {}
        self.goals_sent = 0
        self._wake = self.create_guard_condition(self._drain)
        self.create_timer(scan_period, self.scan, clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, context=self._fox,
                capabilities=[Capability.ClientPublish], supported_encodings=['cdr', 'json'],
                server_listener=_Listener(self))
        except Exception as exc:
            super().destroy_node()
            raise BridgeError(f'cannot serve Foxglove on {host}:{port}: {exc}') from exc
        self.scan()

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self.server.port)

    @property
    def channels(self) -> list[str]:
        """The channel topics advertised now."""
        return sorted(self._forwards)

    # The server's threads -------------------------------------------------------------

    def post(self, event: tuple[Any, ...]) -> None:
        """Queue a server event for the executor (thread-safe)."""
        if self._closing:
            return
        (self._messages if event[0] == 'data' else self._events).append(event)
        self._wake.trigger()

    # The executor ---------------------------------------------------------------------

    def _drain(self) -> None:
        while self._events:
            kind, *args = self._events.popleft()
            getattr(self, f'_on_{kind}')(*args)
        while self._messages:
            _, *args = self._messages.popleft()
            self._on_data(*args)

    def scan(self) -> None:
        """Advertise the topics that appeared since the last scan; drop the vanished ones."""
        names = dict(self.get_topic_names_and_types())
        self._goal_topics = {t for t, types in names.items()
                             if t.endswith(GOAL_SUFFIX) and GOAL_TYPE in types}
        for topic in [t for t, f in self._forwards.items() if f.source not in names]:
            self._unadvertise(topic)
        for topic in names:
            if _hidden(topic):
                continue
            if topic in self._forwards:
                self._follow_qos(self._forwards[topic])
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if infos and topic not in self._skipped:
                self._advertise(topic, infos[0].topic_type)

    def _advertise(self, topic: str, msgtype: str) -> None:
        try:
            import_message_type(msgtype)
            schema = ros2msg_schema(msgtype)
        except Exception as exc:  # a type this install or the type store lacks
            self._skipped.add(topic)
            self.get_logger().warning(f'not serving {topic} ({msgtype}): {exc}')
            return
        self._forwards[topic] = _Forward(self._channel(topic, schema), topic, msgtype)
        if topic.endswith(FIELD_SUFFIX) and msgtype == FIELD_TYPE:
            image = topic + FIELD_IMAGE_SUFFIX
            self._forwards[image] = _Forward(
                self._channel(image, ros2msg_schema(FIELD_TYPE), {'rendered_from': topic}),
                topic, msgtype, render=True)
        self.get_logger().info(f'serving {topic} ({msgtype})')

    def _channel(self, topic: str, schema: foxglove.Schema,
                 metadata: dict[str, str] | None = None) -> foxglove.Channel:
        return foxglove.Channel(topic, schema=schema, message_encoding='cdr',
                                context=self._fox, metadata=metadata)

    def _unadvertise(self, topic: str) -> None:
        forward = self._forwards.pop(topic)
        self._unsubscribe_ros(forward)
        forward.channel.close()
        self.get_logger().info(f'{topic} left the graph: no longer served')

    def _profile(self, source: str) -> QoSProfile:
        offered = [i.qos_profile for i in self.get_publishers_info_by_topic(source)]
        reliable, latched = mirrored_policies(offered)
        return keep_last(1 if latched else VOLATILE_DEPTH, reliable=reliable, latched=latched)

    def _subscribe_ros(self, forward: _Forward) -> None:
        qos = self._profile(forward.source)
        if forward.render:
            forward.sub = self.create_subscription(
                Image, forward.source, partial(self._on_field, forward), qos)
        else:
            forward.sub = self.create_subscription(
                import_message_type(forward.msgtype), forward.source,
                partial(self._on_raw, forward), qos, raw=True)

    def _unsubscribe_ros(self, forward: _Forward) -> None:
        if forward.sub is not None:
            self.destroy_subscription(forward.sub)
        forward.sub, forward.last = None, None

    def _follow_qos(self, forward: _Forward) -> None:
        """Subscribe again when a publisher offers less than the subscription asks."""
        if forward.sub is None:
            return
        have = forward.sub.qos_profile
        want = self._profile(forward.source)
        if ((have.reliability == ReliabilityPolicy.RELIABLE
             and want.reliability == ReliabilityPolicy.BEST_EFFORT)
                or (have.durability == DurabilityPolicy.TRANSIENT_LOCAL
                    and want.durability == DurabilityPolicy.VOLATILE)):
            self._unsubscribe_ros(forward)
            self._subscribe_ros(forward)

    def _on_subscribe(self, client: int, topic: str) -> None:
        forward = self._forwards.get(topic)
        if forward is None:
            return
        forward.clients.add(client)
        if forward.sub is None:
            self._subscribe_ros(forward)
        elif forward.last is not None:
            forward.channel.log(forward.last, log_time=self._now())

    def _on_unsubscribe(self, client: int, topic: str) -> None:
        forward = self._forwards.get(topic)
        if forward is None:
            return
        forward.clients.discard(client)
        if not forward.clients:
            self._unsubscribe_ros(forward)

    def _now(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _keep(self, forward: _Forward, data: bytes) -> None:
        if forward.sub is not None and (forward.sub.qos_profile.durability
                                        == DurabilityPolicy.TRANSIENT_LOCAL):
            forward.last = data
        forward.channel.log(data, log_time=self._now())

    def _on_raw(self, forward: _Forward, data: bytes) -> None:
        self._keep(forward, data)

    def _on_field(self, forward: _Forward, msg: Image) -> None:
        try:
            vx, vy = image_to_field(msg)
        except InvalidInputError as exc:
            self.guard.refuse(forward.source, exc)
            return
        picture = array_to_image(field_rgb(vx, vy), 'rgb8', header=msg.header)
        self._keep(forward, serialize_message(picture))

    # Client channels and goals -----------------------------------------------------------

    def _on_advertise(self, client: int, channel: int, topic: str, schema_name: str,
                      encoding: str) -> None:
        advertised = _Advertised('/' + topic.lstrip('/'), schema_name, encoding)
        self._client_channels[(client, channel)] = advertised
        refusal = self._refusal(advertised)
        if refusal is not None:
            self._refuse(advertised.topic, *refusal)
        else:
            self.get_logger().info(f'client {client} publishes goals on {advertised.topic} '
                                   f'({encoding})')

    def _refusal(self, advertised: _Advertised) -> tuple[str, str] | None:
        """Why goals of ``advertised`` are refused now (the graph may have grown since)."""
        if (advertised.topic.endswith(GOAL_SUFFIX)
                and advertised.topic not in self._goal_topics):
            self._goal_topics = self._find_goal_topics()
        return channel_refusal(advertised.topic, advertised.schema_name,
                               advertised.encoding, self._goal_topics)

    def _find_goal_topics(self) -> set[str]:
        return {t for t, types in self.get_topic_names_and_types()
                if t.endswith(GOAL_SUFFIX) and GOAL_TYPE in types}

    def _on_unadvertise(self, client: int, channel: int) -> None:
        self._client_channels.pop((client, channel), None)

    def _on_data(self, client: int, channel: int, data: bytes) -> None:
        taken = self._client_channels.get((client, channel))
        if taken is None:
            self._refuse(f'client channel {channel}', 'unknown_channel',
                         f'a message on channel {channel}, which client {client} did not '
                         'advertise, is dropped')
            return
        refusal = self._refusal(taken)
        if refusal is not None:
            self._refuse(taken.topic, refusal[0], f'a message is dropped: {refusal[1]}')
            return
        try:
            goal = (goal_from_json(data) if taken.encoding == 'json'
                    else _goal_from_cdr(data))
        except InvalidInputError as exc:
            self._refuse(taken.topic, exc.reason, str(exc))
            return
        msg = PoseStamped()
        msg.header.frame_id = goal.frame_id
        if goal.sec or goal.nanosec:
            msg.header.stamp.sec, msg.header.stamp.nanosec = goal.sec, goal.nanosec
        else:
            msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = goal.x, goal.y, goal.z
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = goal.orientation
        if taken.topic not in self._goal_pubs:
            # Goals are events: reliable, and nobody wants an old goal on joining.
            self._goal_pubs[taken.topic] = self.create_publisher(PoseStamped, taken.topic,
                                                                 EVENT_QOS)
        self._goal_pubs[taken.topic].publish(msg)
        self.goals_sent += 1
        self.get_logger().info(f'goal ({goal.x:.3f}, {goal.y:.3f}) m from client {client} '
                               f'on {taken.topic}')

    def _refuse(self, topic: str, reason: str, text: str) -> None:
        """Count and log a refusal, and show it to the clients as a warning status."""
        self.guard.reject(topic, reason, text)
        self.server.publish_status(f'refused: {text}', foxglove.StatusLevel.Warning)

    # Shutdown ---------------------------------------------------------------------------

    def stop_server(self) -> None:
        """Stop serving (idempotent); the node stays until destroyed."""
        if not self._closing:
            self._closing = True
            self.server.stop()

    def destroy_node(self) -> None:
        """Stop the server, then destroy the node."""
        self.stop_server()
        for forward in self._forwards.values():
            forward.channel.close()
        super().destroy_node()


def _goal_from_cdr(data: bytes) -> Goal:
    """The checked goal of a CDR-encoded PoseStamped."""
    try:
        msg = deserialize_message(data, PoseStamped)
    except Exception as exc:  # rclpy raises its RMWError (or a TypeError) on garbage
        raise InvalidInputError(UNDECODABLE, f'goal_pose is not a CDR PoseStamped: '
                                             f'{type(exc).__name__}') from exc
    p, o, stamp = msg.pose.position, msg.pose.orientation, msg.header.stamp
    return checked_goal(x=p.x, y=p.y, z=p.z, orientation=(o.x, o.y, o.z, o.w),
                        frame_id=msg.header.frame_id, sec=stamp.sec, nanosec=stamp.nanosec)
