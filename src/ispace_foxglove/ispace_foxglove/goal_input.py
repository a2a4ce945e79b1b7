"""Goals that Foxglove clients publish, taken onto the graph's ``goal_pose`` topics.

A client may publish goals (encodings ``cdr`` and ``json``) on a ``goal_pose`` topic the
graph has; :mod:`ispace_foxglove.goals` decides what is taken. A refused channel or message
is counted on the bridge's diagnostics, logged and reported to its client as a warning
status. Counter keys stay bounded: a client's topic name is a key only for the graph's goal
topics and the first :data:`MAX_TOPIC_KEYS` other names; later ones count under ``other``.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterable

from geometry_msgs.msg import PoseStamped
from ispace_common.input_guard import InputGuard
from ispace_common.qos import EVENT_QOS
from ispace_common.validation import UNDECODABLE, InvalidInputError
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message

from ispace_foxglove import protocol as fp
from ispace_foxglove.goals import (
    GOAL_SUFFIX,
    Goal,
    absolute,
    channel_refusal,
    checked_goal,
    goal_from_json,
)

GOAL_TYPE = 'geometry_msgs/msg/PoseStamped'
# [s] between two looks at the graph for a goal topic a client names and the last scan
# lacks (a flood of such messages costs no graph query each).
GOAL_LOOKUP_PERIOD = 0.1
# Client-named topics counted under their own name (beside the graph's goal topics).
MAX_TOPIC_KEYS = 32
OTHER = 'other'  # the counter key of the client-named topics beyond those
WEBSOCKET = 'websocket'  # the counter key of the server's refusals (handshakes, messages)
_KEY_RE = re.compile(r'/[A-Za-z0-9_/~]{0,255}')  # a client topic that may be a counter key

# (client, level, text): a status to one client
SendStatus = Callable[[int, int, str], None]


def clean(text: str) -> str:
    """``text`` with anything UTF-8 cannot carry (a client's lone surrogates) escaped."""
    return text.encode('utf-8', 'backslashreplace').decode('utf-8')


def goal_topics(names_and_types: Iterable[tuple[str, list[str]]]) -> set[str]:
    """The goal topics of the graph's (topic, types) pairs."""
    return {t for t, types in names_and_types if t.endswith(GOAL_SUFFIX) and GOAL_TYPE in types}


class GoalInput:
    """The goals of the bridge's clients, published on the node's goal topics.

    :param node: the bridge node (the graph, the publishers, the clock, the log).
    :param guard: where refusals are counted.
    :param send_status: tells a client of its refusal.
    """

    def __init__(self, node: Node, guard: InputGuard, send_status: SendStatus) -> None:
        self._node, self._guard, self._send_status = node, guard, send_status
        self.topics: set[str] = set()  # the graph's goal topics, as last looked up
        self.keys: set[str] = set()  # client-named topics counted under their own name
        self._looked_up = -GOAL_LOOKUP_PERIOD  # time.monotonic() of the last look-up
        self._pubs: dict[str, Publisher] = {}
        self.sent = 0

    def on_advertise(self, client: int, channel: fp.ClientChannel) -> None:
        """A client channel: refused unless goals may come on it."""
        topic = _client_topic(channel)
        refusal = self._refusal(channel)
        if refusal is not None:
            self.refuse(client, topic, *refusal)
        else:
            self._node.get_logger().info(f'client {client} publishes goals on {topic} '
                                         f'({channel.encoding})', throttle_duration_sec=1.0)

    def on_data(self, client: int, channel: fp.ClientChannel, data: bytes) -> None:
        """A client message: a goal published, or a refusal; never an exception."""
        topic = _client_topic(channel)
        try:
            self._take(client, channel, topic, data)
        except Exception as exc:  # a bug on one message: that message is dropped
            self.refuse(client, topic, fp.INTERNAL_ERROR,
                        f'a message failed: {type(exc).__name__}: {exc}')

    def refuse(self, client: int | None, topic: str, reason: str, text: str) -> None:
        """Count and log a refusal, and show it to its client as a warning status."""
        text = clean(text)
        key = topic if topic == WEBSOCKET else self._key(topic)
        self._guard.reject(key, reason, text)
        if client is not None:
            self._send_status(client, fp.WARNING, f'refused: {text}')

    def _refusal(self, channel: fp.ClientChannel) -> tuple[str, str] | None:
        """Why goals of ``channel`` are refused now (the graph may have grown since)."""
        topic = _client_topic(channel)
        now = time.monotonic()
        if (topic.endswith(GOAL_SUFFIX) and topic not in self.topics
                and now - self._looked_up >= GOAL_LOOKUP_PERIOD):
            self._looked_up = now
            self.topics = goal_topics(self._node.get_topic_names_and_types())
        return channel_refusal(topic, channel.schema_name, channel.encoding, self.topics)

    def _take(self, client: int, channel: fp.ClientChannel, topic: str, data: bytes) -> None:
        refusal = self._refusal(channel)
        if refusal is not None:
            self.refuse(client, topic, refusal[0], f'a message is dropped: {refusal[1]}')
            return
        try:
            goal = goal_from_json(data) if channel.encoding == 'json' else _goal_from_cdr(data)
        except InvalidInputError as exc:
            self.refuse(client, topic, exc.reason, str(exc))
            return
        msg = PoseStamped()
        msg.header.frame_id = goal.frame_id
        if goal.sec or goal.nanosec:
            msg.header.stamp.sec, msg.header.stamp.nanosec = goal.sec, goal.nanosec
        else:
            msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = goal.x, goal.y, goal.z
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = goal.orientation
        if topic not in self._pubs:
            # Goals are events: reliable, and nobody wants an old goal on joining.
            self._pubs[topic] = self._node.create_publisher(PoseStamped, topic, EVENT_QOS)
        self._pubs[topic].publish(msg)
        self.sent += 1
        self._node.get_logger().info(f'goal ({goal.x:.3f}, {goal.y:.3f}) m from client '
                                     f'{client} on {topic}', throttle_duration_sec=1.0)

    def _key(self, topic: str) -> str:
        """The counter key of a client-named topic: bounded in number and in what it holds."""
        if topic in self.topics or topic in self.keys:
            return topic
        if len(self.keys) < MAX_TOPIC_KEYS and _KEY_RE.fullmatch(topic):
            self.keys.add(topic)
            return topic
        return OTHER


def _client_topic(channel: fp.ClientChannel) -> str:
    """The absolute topic of a client channel, safe to log (lone surrogates escaped)."""
    return clean(absolute(channel.topic))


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
