"""The Zenoh bridge node: linked ROS topics as raw CDR samples on Zenoh keys, and back.

Outgoing: each topic is subscribed raw (``raw=True``: the CDR bytes, stamps and all, go out
untouched) once a publisher of it is in the graph, with the reliability and durability its
publishers offer (:func:`ispace_common.qos.mirrored_policies`), and put on its key with the
type and QoS as the sample's attachment (:mod:`ispace_zenoh.metadata`). A latched topic's
Zenoh publisher keeps its last samples (an advanced publisher's cache, announced by
liveliness), so a far bridge that starts later still gets the grid sent before it existed.

Incoming: each key is subscribed with history (late publishers are queried for their
cache); a sample is republished raw on its ROS topic by a publisher of the topic's
configured type (``TOPIC=pkg/msg/Type``) with the carried QoS, made on the first sample and
again when the QoS changes. A sample without valid metadata, whose metadata names another
type than the configured one, larger than ``max_sample_bytes``, or whose bytes are not that
type's CDR is refused, counted on the node's diagnostics (``ispace_common.input_guard``)
and logged; the bridge keeps serving. Zenoh's callbacks run on Zenoh's threads: they only
queue the sample (the queue bounded in samples and in bytes) and wake the executor, which
does all ROS work.

Secured (``tls_dir``), the session is TLS only with mutual authentication, and its access
control lets only the ``peer_names`` certificates send on the incoming keys and get the
outgoing ones (:mod:`ispace_zenoh.tls`); unsecured, it reaches loopback addresses only.
"""

from __future__ import annotations

import sys
import threading
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import zenoh
from ispace_common.input_guard import InputGuard
from ispace_common.msg_types import import_message_type
from ispace_common.node_main import run_node
from ispace_common.params import ParameterError, declare_params
from ispace_common.qos import keep_last, mirrored_policies
from ispace_common.validation import BAD_ENCODING, UNDECODABLE, InvalidInputError
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from zenoh import ext

from ispace_zenoh.metadata import SampleMeta, carried_depth, decode, encode
from ispace_zenoh.parameters import PARAMS, BridgeSettings, bridge_settings
from ispace_zenoh.session import SessionError, open_session, session_config
from ispace_zenoh.tls import Grant, TlsFiles

__all__ = ['PARAMS', 'ZenohBridge', 'main']

CDR = str(zenoh.Encoding.APPLICATION_CDR)
UNKNOWN_TYPE = 'unknown_type'
WRONG_TYPE = 'wrong_type'
TOO_LARGE = 'too_large'
UNPUBLISHABLE = 'unpublishable'
# Frames never block the link: a reliable ROS publisher's samples go out reliable, and block
# the session when it is congested (zenoh-bridge-ros2dds's rule), except frames, which are
# dropped (a late frame is worthless; a command or a latched grid is not).
FRAME_TYPES = frozenset({'sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage'})
GRAPH_PERIOD = 0.25  # [s] of steady time between looks at the outgoing topics' publishers
# Samples waiting for the executor; beyond this many, or MAX_PENDING_SAMPLES_BYTES times the
# sample cap in bytes, the oldest are dropped (counted).
MAX_PENDING = 256
MAX_PENDING_SAMPLES_BYTES = 4
# [bytes] Zenoh's cap on one message: a sample, its key and its attachment.
MESSAGE_OVERHEAD = 64 * 1024


@dataclass
class _Outgoing:
    """One ROS topic put on one key."""

    topic: str
    key: str
    meta: SampleMeta | None = None
    attachment: bytes = b''
    sub: Subscription | None = None
    pub: Any = None  # zenoh.Publisher, or ext.AdvancedPublisher of a latched topic
    sent: int = 0


@dataclass
class _Incoming:
    """One key republished on one ROS topic."""

    topic: str
    key: str
    sub: Any = None  # ext.AdvancedSubscriber
    meta: SampleMeta | None = None
    pub: Publisher | None = None
    published: int = 0


class ZenohBridge(Node):
    """Bridges ``outgoing`` ROS topics to Zenoh and Zenoh keys to ``incoming`` ROS topics."""

    def __init__(self, node_name: str = 'zenoh_bridge', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        values = declare_params(self, PARAMS)
        self.settings: BridgeSettings = bridge_settings(
            values, namespace=self.get_namespace(), resolve=self.resolve_topic_name)
        s = self.settings
        grants = [Grant(name, receive=tuple(s.incoming), send=tuple(s.outgoing.values()))
                  for name in s.peer_names]
        try:
            config = session_config(s.mode, s.listen, s.connect, self._tls_files(), grants,
                                    max_message_bytes=s.max_sample_bytes + MESSAGE_OVERHEAD)
        except ValueError as exc:  # the mode, endpoints and TLS files do not go together
            raise ParameterError(f"parameters 'mode', 'listen', 'connect', 'tls_dir': {exc}") \
                from exc
        self.guard = InputGuard(self, extra=self.counts)
        self._pending: deque[tuple[str, bytes, bytes | None, str]] = deque()
        self._pending_bytes = 0
        self._max_pending_bytes = MAX_PENDING_SAMPLES_BYTES * s.max_sample_bytes
        self._too_large: dict[str, int] = {}
        self._overflow = 0
        self._lock = threading.Lock()  # the closing flag against Zenoh's threads
        self._closing = False
        self._types: dict[str, type] = {}
        self._wake = self.create_guard_condition(self._drain)
        try:
            self._session = open_session(config)
        except SessionError as exc:
            super().destroy_node()
            raise ParameterError(f"parameters 'listen', 'connect': {exc}") from exc
        self._out = {topic: _Outgoing(topic, key) for topic, key in s.outgoing.items()}
        self._in = {key: _Incoming(topic, key) for key, topic in s.incoming.items()}
        for incoming in self._in.values():
            incoming.sub = ext.declare_advanced_subscriber(
                self._session, incoming.key, partial(self._on_sample, incoming.key),
                history=ext.HistoryConfig(detect_late_publishers=True))
        self.create_timer(GRAPH_PERIOD, self._check_graph,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._check_graph()
        self.get_logger().info(
            f'Zenoh {s.mode} (listen {list(s.listen)}, connect {list(s.connect)}, '
            f'{"TLS, taking " + ", ".join(s.peer_names) if s.tls_dir else "plain, loopback"}): '
            f'out {s.outgoing}, in {s.incoming}')

    def _tls_files(self) -> TlsFiles | None:
        s = self.settings
        if not s.tls_dir:
            return None
        try:
            return TlsFiles.in_dir(s.tls_dir, s.tls_name or None)
        except (OSError, ValueError) as exc:
            raise ParameterError(f"parameter 'tls_dir': {exc}") from exc

    def counts(self) -> dict[str, object]:
        """Samples sent and republished per topic, and dropped from a full queue."""
        out: dict[str, object] = {f'sent/{o.topic}': o.sent for o in self._out.values()}
        out.update({f'republished/{i.topic}': i.published for i in self._in.values()})
        out['queue_overflow'] = self._overflow
        out.update({f'too_large/{k}': n for k, n in self._too_large.items()})
        out['zenoh_peers'] = len(list(self._session.info.peers_zid()))
        return out

    # --- outgoing: the ROS graph -> Zenoh -----------------------------------------------

    def _check_graph(self) -> None:
        for out in self._out.values():
            infos = self.get_publishers_info_by_topic(out.topic)
            if not infos:
                continue  # keep what there is: the publisher may come back
            types = sorted({i.topic_type for i in infos})
            wanted = self.settings.types.get(out.topic)
            if wanted is not None:
                if wanted not in types:
                    self.get_logger().warning(
                        f'{out.topic} has publishers of {types}, not of its configured '
                        f'{wanted}: not bridged', throttle_duration_sec=5.0)
                    if out.meta is not None:
                        self._disconnect(out)
                    continue
                types = [wanted]
            if len(types) > 1:
                self.get_logger().warning(f'{out.topic} has publishers of types {types}; '
                                          f'bridging {types[0]}', throttle_duration_sec=5.0)
            reliable, latched = mirrored_policies([i.qos_profile for i in infos])
            depth = carried_depth(max(i.qos_profile.depth for i in infos), latched=latched)
            meta = SampleMeta(types[0], reliable, latched, depth)
            if meta != out.meta:
                self._connect(out, meta)

    def _connect(self, out: _Outgoing, meta: SampleMeta) -> None:
        """(Re)make the ROS subscription and the Zenoh publisher of ``out`` for ``meta``."""
        try:
            msg_type = self._type(meta.msgtype)
        except LookupError as exc:
            self.get_logger().error(f'not bridging {out.topic}: {exc}',
                                    throttle_duration_sec=5.0)
            return
        self._disconnect(out)
        qos = dict(
            encoding=zenoh.Encoding.APPLICATION_CDR, express=True,
            reliability=(zenoh.Reliability.RELIABLE if meta.reliable
                         else zenoh.Reliability.BEST_EFFORT),
            congestion_control=(zenoh.CongestionControl.BLOCK
                                if meta.reliable and meta.msgtype not in FRAME_TYPES
                                else zenoh.CongestionControl.DROP))
        if meta.latched:
            out.pub = ext.declare_advanced_publisher(
                self._session, out.key, cache=ext.CacheConfig(meta.depth),
                publisher_detection=True, **qos)
        else:
            out.pub = self._session.declare_publisher(out.key, **qos)
        out.meta, out.attachment = meta, encode(meta)
        out.sub = self.create_subscription(
            msg_type, out.topic, partial(self._on_ros, out),
            keep_last(meta.depth, reliable=meta.reliable, latched=meta.latched), raw=True)
        self.get_logger().info(f'{out.topic} -> {out.key}: {meta}')

    def _disconnect(self, out: _Outgoing) -> None:
        if out.sub is not None:
            self.destroy_subscription(out.sub)
        if out.pub is not None:
            out.pub.undeclare()
        out.sub, out.pub, out.meta = None, None, None

    def _on_ros(self, out: _Outgoing, data: bytes) -> None:
        try:
            out.pub.put(data, attachment=out.attachment)
        except zenoh.ZError as exc:
            self.guard.reject(out.topic, UNPUBLISHABLE, f'{len(data)} bytes not put: {exc}')
            return
        out.sent += 1

    # --- incoming: Zenoh -> the ROS graph -----------------------------------------------

    def _on_sample(self, key: str, sample: zenoh.Sample) -> None:
        """Zenoh's thread: copy the sample out (unless too large), queue it, wake the executor."""
        size = len(sample.payload)
        if size > self.settings.max_sample_bytes:
            with self._lock:
                self._too_large[key] = self._too_large.get(key, 0) + 1
            return
        attachment = sample.attachment
        item = (key, sample.payload.to_bytes(),
                None if attachment is None else attachment.to_bytes(), str(sample.encoding))
        with self._lock:
            if self._closing:
                return
            self._pending.append(item)
            self._pending_bytes += size
            while (len(self._pending) > MAX_PENDING
                   or self._pending_bytes > self._max_pending_bytes):
                self._pending_bytes -= len(self._pending.popleft()[1])
                self._overflow += 1
            self._wake.trigger()

    def _drain(self) -> None:
        while True:
            with self._lock:
                try:
                    key, payload, attachment, encoding = self._pending.popleft()
                except IndexError:
                    return
                self._pending_bytes -= len(payload)
            incoming = self._in[key]
            try:
                self._republish(incoming, payload, attachment, encoding)
            except InvalidInputError as exc:
                self.guard.refuse(incoming.topic, exc)

    def _republish(self, incoming: _Incoming, payload: bytes, attachment: bytes | None,
                   encoding: str) -> None:
        if encoding != CDR:
            raise InvalidInputError(BAD_ENCODING, f'encoding {encoding[:60]!r} is not {CDR}')
        meta = decode(attachment)
        wanted = self.settings.types[incoming.topic]
        if meta.msgtype != wanted:
            raise InvalidInputError(WRONG_TYPE, f'sample of {meta.msgtype!r}, the topic is '
                                                f'configured as {wanted}')
        try:
            msg_type = self._type(wanted)
        except LookupError as exc:
            raise InvalidInputError(UNKNOWN_TYPE, str(exc)) from exc
        try:
            deserialize_message(payload, msg_type)
        except Exception as exc:  # rclpy's RMWError, or a TypeError, on bytes of another type
            raise InvalidInputError(UNDECODABLE, f'{len(payload)} bytes are not a CDR '
                                                 f'{meta.msgtype}') from exc
        if meta != incoming.meta:
            if incoming.pub is not None:
                self.destroy_publisher(incoming.pub)
            incoming.pub = self.create_publisher(
                msg_type, incoming.topic,
                keep_last(meta.depth, reliable=meta.reliable, latched=meta.latched))
            incoming.meta = meta
            self.get_logger().info(f'{incoming.key} -> {incoming.topic}: {meta}')
        assert incoming.pub is not None
        incoming.pub.publish(payload)
        incoming.published += 1

    def _type(self, name: str) -> type:
        """The message class of ``name`` (:raises LookupError: not installed)."""
        if name not in self._types:
            self._types[name] = import_message_type(name)
        return self._types[name]

    # --- shutdown -----------------------------------------------------------------------

    def destroy_node(self) -> None:
        """Close the Zenoh session (no more callbacks), then destroy the node."""
        with self._lock:
            closing, self._closing = self._closing, True
        if not closing:
            for incoming in self._in.values():
                if incoming.sub is not None:
                    incoming.sub.undeclare()
            for out in self._out.values():
                if out.pub is not None:
                    out.pub.undeclare()
            self._session.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> None:
    """The ``ispace-bridge`` entry point."""
    sys.exit(run_node(ZenohBridge, args))
