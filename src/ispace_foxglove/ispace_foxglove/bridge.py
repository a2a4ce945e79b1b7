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

A client may publish goals (capability ``clientPublish``, encodings ``cdr`` and ``json``):
:class:`~ispace_foxglove.goal_input.GoalInput` takes them; no input stops the node.
The server (:mod:`ispace_foxglove.server`) runs on
its own thread: its callbacks only queue events and wake the executor, which does all ROS
work; client messages wait in a bounded queue (the oldest dropped, counted as ``backlog``),
the server's own refusals in counts per reason.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache, partial
from typing import Any

from ispace_bag.bag import typestore
from ispace_common.conversions import array_to_image, image_to_field
from ispace_common.input_guard import InputGuard
from ispace_common.msg_types import import_message_type
from ispace_common.qos import keep_last, mirrored_policies
from ispace_common.validation import InvalidInputError
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.subscription import Subscription
from sensor_msgs.msg import Image

from ispace_foxglove import protocol as fp
from ispace_foxglove.connection import Limits
from ispace_foxglove.field_image import field_rgb
from ispace_foxglove.goal_input import WEBSOCKET, GoalInput, clean, goal_topics
from ispace_foxglove.handoff import Inbox, ServerEvents, Tally
from ispace_foxglove.server import FoxgloveServer

FIELD_TYPE = 'sensor_msgs/msg/Image'
FIELD_SUFFIX = '/guidance_field'
FIELD_IMAGE_SUFFIX = '/image'
# Client messages waiting for the executor; beyond this the oldest are dropped (a flood).
MAX_PENDING_MESSAGES = 1024
# History kept per forwarded topic: latched ones need their last message only.
VOLATILE_DEPTH = 10
BACKLOG = 'backlog'  # the reason of client messages dropped from a full queue


class BridgeError(RuntimeError):
    """The server cannot start (port taken, bad host, bad allowed origin)."""


@cache
def ros2msg_schema(msgtype: str) -> str:
    """The ``ros2msg`` schema of ``'pkg/msg/Type'`` (its definition with every nested type)."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return str(text)


def _hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


@dataclass
class _Forward:
    """One server channel fed from one ROS topic (raw bytes, or the rendered field)."""

    channel: int  # the server's channel id
    source: str  # the ROS topic
    msgtype: str  # of the source
    render: bool = False  # the field picture of a guidance field, not the bytes
    clients: set[int] = field(default_factory=set)
    sub: Subscription | None = None
    last: bytes | None = None  # of a latched source, for a client that subscribes later


class FoxgloveBridge(Node):
    """A Foxglove WebSocket server on ``host``:``port`` (0: any free port, see :attr:`port`).

    :param allowed_origins: web origins taken beside none and loopback ones (the node
        parameter ``allowed_origins``, read-only, overrides it), e.g.
        ``https://app.foxglove.dev``.
    :param scan_period: seconds of wall time between graph scans for new topics.
    :param name: the server's name shown by Foxglove.
    :param limits: what one client may cost (:class:`ispace_foxglove.connection.Limits`).
    :param node_kwargs: for ``Node`` (``context=``, ``parameter_overrides=``).
    :raises BridgeError: the server cannot listen there, or an allowed origin is bad.
    """

    def __init__(self, *, host: str = '127.0.0.1', port: int = 8765,
                 allowed_origins: Sequence[str] = (), scan_period: float = 0.5,
                 name: str = 'ispace', node_name: str = 'foxglove_bridge',
                 limits: Limits | None = None, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.guard = InputGuard(self)
        self._events: deque[tuple[Any, ...]] = deque()  # subscriptions and client channels
        self._inbox = Inbox(MAX_PENDING_MESSAGES)
        self._refusals = Tally()
        self._closing = False
        self._forwards: dict[str, _Forward] = {}  # by channel topic
        self._skipped: set[str] = set()  # topics of a type that cannot be served
        self.goals = GoalInput(self, self.guard,
                               lambda client, level, text: self.server.send_status(
                                   client, level, text))
        origins = self._allowed_origins(allowed_origins)
        self._wake = self.create_guard_condition(self._drain)
        self.create_timer(scan_period, self.scan, clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            events = ServerEvents(self.post, self.tally, lambda: len(self._events))
            self.server = FoxgloveServer(events, name=name, host=host, port=port,
                                         allowed_origins=origins, limits=limits)
        except (OSError, ValueError) as exc:
            super().destroy_node()
            raise BridgeError(f'cannot serve Foxglove on {host}:{port}: {exc}') from exc
        self.scan()

    def _allowed_origins(self, default: Sequence[str]) -> list[str]:
        desc = ParameterDescriptor(
            read_only=True, description='web origins (scheme://host[:port]) whose pages may '
                                        'connect, beside native clients and loopback pages')
        param = self.declare_parameter('allowed_origins', list(default) if default
                                       else Parameter.Type.STRING_ARRAY, desc)
        return list(param.value or [])

    @property
    def goals_sent(self) -> int:
        """Goals published from clients' messages so far."""
        return self.goals.sent

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return self.server.port

    @property
    def channels(self) -> list[str]:
        """The channel topics advertised now."""
        return sorted(self._forwards)

    # The server's thread -------------------------------------------------------------

    def post(self, event: tuple[Any, ...]) -> None:
        """Queue a server event for the executor (thread-safe)."""
        if self._closing:
            return
        if event[0] == 'data':
            self._inbox.put(event)
        else:
            self._events.append(event)
        self._wake.trigger()

    def tally(self, reason: str, text: str) -> None:
        """Count a refusal of the server (which told its client already; thread-safe)."""
        if not self._closing:
            self._refusals.add(reason, text)
            self._wake.trigger()

    # The executor ---------------------------------------------------------------------

    def _drain(self) -> None:
        while self._events:
            self._handle(self._events.popleft())
        for reason, count, text in self._refusals.take():
            for _ in range(count):
                self.guard.reject(WEBSOCKET, reason, clean(text))
        items, dropped = self._inbox.take()
        for _ in range(dropped):
            self.guard.reject(WEBSOCKET, BACKLOG, 'a client message was dropped: more came '
                                                  'than the bridge could take')
        for item in items:
            self._handle(item)

    def _handle(self, event: tuple[Any, ...]) -> None:
        """Run one event; a failure is counted and dropped, never raised to the executor."""
        kind, *args = event
        try:
            getattr(self, f'_on_{kind}')(*args)
        except Exception as exc:
            client = args[0] if args and isinstance(args[0], int) else None
            self.goals.refuse(client, WEBSOCKET, fp.INTERNAL_ERROR,
                         f'{kind} failed: {type(exc).__name__}: {exc}')

    def scan(self) -> None:
        """Advertise the topics that appeared since the last scan; drop the vanished ones."""
        names = dict(self.get_topic_names_and_types())
        self.goals.topics = goal_topics(names.items())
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
        self._forwards[topic] = _Forward(self._channel(topic, msgtype, schema), topic, msgtype)
        if topic.endswith(FIELD_SUFFIX) and msgtype == FIELD_TYPE:
            image = topic + FIELD_IMAGE_SUFFIX
            self._forwards[image] = _Forward(
                self._channel(image, FIELD_TYPE, ros2msg_schema(FIELD_TYPE),
                              {'rendered_from': topic}),
                topic, msgtype, render=True)
        self.get_logger().info(f'serving {topic} ({msgtype})')

    def _channel(self, topic: str, msgtype: str, schema: str,
                 metadata: dict[str, str] | None = None) -> int:
        return self.server.add_channel(fp.Channel(topic, 'cdr', msgtype, schema, 'ros2msg',
                                               metadata))

    def _unadvertise(self, topic: str) -> None:
        forward = self._forwards.pop(topic)
        self._unsubscribe_ros(forward)
        self.server.remove_channel(forward.channel)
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
            self.server.log(forward.channel, forward.last, self._now(), client=client)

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
        self.server.log(forward.channel, data, self._now())

    def _on_raw(self, forward: _Forward, data: bytes) -> None:
        self._keep(forward, data)

    def _on_field(self, forward: _Forward, msg: Image) -> None:
        try:
            vx, vy = image_to_field(msg)
            picture = array_to_image(field_rgb(vx, vy), 'rgb8', header=msg.header)
        except InvalidInputError as exc:
            self.guard.refuse(forward.source, exc)
            return
        except Exception as exc:  # a field that validates but does not render: skipped
            self.guard.reject(forward.source, fp.INTERNAL_ERROR, f'not rendered: {exc!r}')
            return
        self._keep(forward, serialize_message(picture))

    # Client channels and goals (:class:`~ispace_foxglove.goal_input.GoalInput`) ------------

    def _on_advertise(self, client: int, channel: fp.ClientChannel) -> None:
        self.goals.on_advertise(client, channel)

    def _on_data(self, client: int, channel: fp.ClientChannel, data: bytes) -> None:
        self.goals.on_data(client, channel, data)

    # Shutdown ---------------------------------------------------------------------------

    def stop_server(self) -> None:
        """Stop serving (idempotent); the node stays until destroyed."""
        if not self._closing:
            self._closing = True
            self.server.stop()

    def destroy_node(self) -> None:
        """Stop the server, then destroy the node."""
        self.stop_server()
        super().destroy_node()
