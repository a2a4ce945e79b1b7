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
its client as a warning status; so is a message that fails in any other way
(``internal_error``): no input stops the node. Counter keys stay bounded: a client's topic
name is a key only for the graph's goal topics and the first :data:`MAX_TOPIC_KEYS` other
names, later ones count under ``other``. The server (:mod:`ispace_foxglove.server`) runs on
its own thread: its callbacks only queue events and wake the executor, which does all ROS
work; client messages wait in a bounded queue (the oldest dropped, counted as ``backlog``),
the server's own refusals in counts per reason.
"""

from __future__ import annotations

import re
import threading
import time
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache, partial
from typing import Any

from geometry_msgs.msg import PoseStamped
from ispace_bag.bag import typestore
from ispace_common.conversions import array_to_image, image_to_field
from ispace_common.input_guard import InputGuard
from ispace_common.msg_types import import_message_type
from ispace_common.qos import EVENT_QOS, keep_last, mirrored_policies
from ispace_common.validation import UNDECODABLE, InvalidInputError
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.subscription import Subscription
from sensor_msgs.msg import Image

from ispace_foxglove import protocol as fp
from ispace_foxglove.field_image import field_rgb
from ispace_foxglove.goals import GOAL_SUFFIX, Goal, channel_refusal, checked_goal, goal_from_json
from ispace_foxglove.server import INTERNAL_ERROR, Channel, FoxgloveServer, Limits

FIELD_TYPE = 'sensor_msgs/msg/Image'
FIELD_SUFFIX = '/guidance_field'
FIELD_IMAGE_SUFFIX = '/image'
GOAL_TYPE = 'geometry_msgs/msg/PoseStamped'
# Client messages waiting for the executor; beyond this the oldest are dropped (a flood).
MAX_PENDING_MESSAGES = 1024
# History kept per forwarded topic: latched ones need their last message only.
VOLATILE_DEPTH = 10
# [s] between two looks at the graph for a goal topic a client names and the last scan
# lacks (a flood of such messages costs no graph query each).
GOAL_LOOKUP_PERIOD = 0.1
# Client-named topics counted under their own name (beside the graph's goal topics).
MAX_TOPIC_KEYS = 32
OTHER = 'other'  # the counter key of the client-named topics beyond those
WEBSOCKET = 'websocket'  # the counter key of the server's refusals (handshakes, messages)
BACKLOG = 'backlog'  # the reason of client messages dropped from a full queue
_KEY_RE = re.compile(r'/[A-Za-z0-9_/~]{0,255}')  # a client topic that may be a counter key


class BridgeError(RuntimeError):
    """The server cannot start (port taken, bad host, bad allowed origin)."""


@cache
def ros2msg_schema(msgtype: str) -> str:
    """The ``ros2msg`` schema of ``'pkg/msg/Type'`` (its definition with every nested type)."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return str(text)


def _hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


def _clean(text: str) -> str:
    """``text`` with anything UTF-8 cannot carry (a client's lone surrogates) escaped."""
    return text.encode('utf-8', 'backslashreplace').decode('utf-8')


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


class _Inbox:
    """Client messages (and server refusals) for the executor: the newest ``size`` kept."""

    def __init__(self, size: int) -> None:
        self._size = size
        self._items: deque[tuple[Any, ...]] = deque()
        self._dropped = 0
        self._lock = threading.Lock()

    def put(self, item: tuple[Any, ...]) -> None:
        with self._lock:
            if len(self._items) >= self._size:
                self._items.popleft()
                self._dropped += 1
            self._items.append(item)

    def take(self) -> tuple[list[tuple[Any, ...]], int]:
        """Everything queued, and how many were dropped since the last take."""
        with self._lock:
            items, self._items = list(self._items), deque()
            dropped, self._dropped = self._dropped, 0
        return items, dropped


class _Tally:
    """The server's refusals, counted on its thread per reason (a fixed set): never lost."""

    def __init__(self) -> None:
        self._counts: Counter[str] = Counter()
        self._texts: dict[str, str] = {}  # the latest sentence of each reason
        self._lock = threading.Lock()

    def add(self, reason: str, text: str) -> None:
        with self._lock:
            self._counts[reason] += 1
            self._texts[reason] = text

    def take(self) -> list[tuple[str, int, str]]:
        """(reason, count, latest sentence) of the refusals since the last take."""
        with self._lock:
            out = [(r, n, self._texts[r]) for r, n in self._counts.items()]
            self._counts.clear()
            self._texts.clear()
        return out


class _Listener:
    """The server's callbacks (its thread): queue the event, wake the executor."""

    def __init__(self, bridge: FoxgloveBridge) -> None:
        self._bridge = bridge

    def pending(self) -> int:
        return len(self._bridge._events)

    def on_subscribe(self, client: int, topic: str) -> None:
        self._bridge.post(('subscribe', client, topic))

    def on_unsubscribe(self, client: int, topic: str) -> None:
        self._bridge.post(('unsubscribe', client, topic))

    def on_client_advertise(self, client: int, channel: fp.ClientChannel) -> None:
        self._bridge.post(('advertise', client, channel))

    def on_message_data(self, client: int, channel: fp.ClientChannel, payload: bytes) -> None:
        self._bridge.post(('data', client, channel, payload))

    def on_refused(self, client: int | None, reason: str, text: str) -> None:
        self._bridge.tally(reason, text)


class FoxgloveBridge(Node):
    """A Foxglove WebSocket server on ``host``:``port`` (0: any free port, see :attr:`port`).

    :param allowed_origins: web origins taken beside none and loopback ones (the node
        parameter ``allowed_origins``, read-only, overrides it), e.g.
        ``https://app.foxglove.dev``.
    :param scan_period: seconds of wall time between graph scans for new topics.
    :param name: the server's name shown by Foxglove.
    :param limits: what one client may cost (:class:`ispace_foxglove.server.Limits`).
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
        self._inbox = _Inbox(MAX_PENDING_MESSAGES)
        self._refusals = _Tally()
        self._closing = False
        self._forwards: dict[str, _Forward] = {}  # by channel topic
        self._skipped: set[str] = set()  # topics of a type that cannot be served
        self._goal_topics: set[str] = set()
        self._keys: set[str] = set()  # client-named topics counted under their own name
        self._goals_looked_up = -GOAL_LOOKUP_PERIOD  # time.monotonic() of the last look-up
        self._goal_pubs: dict[str, Publisher] = {}
        self.goals_sent = 0
        origins = self._allowed_origins(allowed_origins)
        self._wake = self.create_guard_condition(self._drain)
        self.create_timer(scan_period, self.scan, clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            self.server = FoxgloveServer(_Listener(self), name=name, host=host, port=port,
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
                self.guard.reject(WEBSOCKET, reason, _clean(text))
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
            self._refuse(client, WEBSOCKET, INTERNAL_ERROR,
                         f'{kind} failed: {type(exc).__name__}: {exc}')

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
        return self.server.add_channel(Channel(topic, 'cdr', msgtype, schema, 'ros2msg',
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
            self.guard.reject(forward.source, INTERNAL_ERROR, f'not rendered: {exc!r}')
            return
        self._keep(forward, serialize_message(picture))

    # Client channels and goals -----------------------------------------------------------

    def _on_advertise(self, client: int, channel: fp.ClientChannel) -> None:
        topic = _client_topic(channel)
        refusal = self._refusal(channel)
        if refusal is not None:
            self._refuse(client, topic, *refusal)
        else:
            self.get_logger().info(f'client {client} publishes goals on {topic} '
                                   f'({channel.encoding})', throttle_duration_sec=1.0)

    def _refusal(self, channel: fp.ClientChannel) -> tuple[str, str] | None:
        """Why goals of ``channel`` are refused now (the graph may have grown since)."""
        topic = _client_topic(channel)
        now = time.monotonic()
        if (topic.endswith(GOAL_SUFFIX) and topic not in self._goal_topics
                and now - self._goals_looked_up >= GOAL_LOOKUP_PERIOD):
            self._goals_looked_up = now
            self._goal_topics = self._find_goal_topics()
        return channel_refusal(topic, channel.schema_name, channel.encoding, self._goal_topics)

    def _find_goal_topics(self) -> set[str]:
        return {t for t, types in self.get_topic_names_and_types()
                if t.endswith(GOAL_SUFFIX) and GOAL_TYPE in types}

    def _on_data(self, client: int, channel: fp.ClientChannel, data: bytes) -> None:
        topic = _client_topic(channel)
        try:
            self._take_goal(client, channel, topic, data)
        except Exception as exc:  # a bug on one message: that message is dropped
            self._refuse(client, topic, INTERNAL_ERROR,
                         f'a message failed: {type(exc).__name__}: {exc}')

    def _take_goal(self, client: int, channel: fp.ClientChannel, topic: str,
                   data: bytes) -> None:
        refusal = self._refusal(channel)
        if refusal is not None:
            self._refuse(client, topic, refusal[0], f'a message is dropped: {refusal[1]}')
            return
        try:
            goal = (goal_from_json(data) if channel.encoding == 'json'
                    else _goal_from_cdr(data))
        except InvalidInputError as exc:
            self._refuse(client, topic, exc.reason, str(exc))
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
        if topic not in self._goal_pubs:
            # Goals are events: reliable, and nobody wants an old goal on joining.
            self._goal_pubs[topic] = self.create_publisher(PoseStamped, topic, EVENT_QOS)
        self._goal_pubs[topic].publish(msg)
        self.goals_sent += 1
        self.get_logger().info(f'goal ({goal.x:.3f}, {goal.y:.3f}) m from client {client} '
                               f'on {topic}', throttle_duration_sec=1.0)

    def _key(self, topic: str) -> str:
        """The counter key of a client-named topic: bounded in number and in what it holds."""
        if topic in self._goal_topics or topic in self._keys:
            return topic
        if len(self._keys) < MAX_TOPIC_KEYS and _KEY_RE.fullmatch(topic):
            self._keys.add(topic)
            return topic
        return OTHER

    def _refuse(self, client: int | None, topic: str, reason: str, text: str) -> None:
        """Count and log a refusal, and show it to its client as a warning status."""
        text = _clean(text)
        key = topic if topic == WEBSOCKET else self._key(topic)
        self.guard.reject(key, reason, text)
        if client is not None:
            self.server.send_status(client, fp.WARNING, f'refused: {text}')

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


def _client_topic(channel: fp.ClientChannel) -> str:
    """The absolute topic of a client channel, safe to log (lone surrogates escaped)."""
    return _clean('/' + channel.topic.lstrip('/'))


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
