"""The delay relay node: one topic in, the same bytes out, impaired like a network link.

Glue around ``ispace_delay.link``: subscribes raw CDR bytes, asks the model when (and
whether) each copy is released, and publishes the untouched bytes at that ROS time (sim
time when ``use_sim_time`` is true). By default the input is taken by a thread of the relay
that waits on that one subscription (``input_thread``) and, unless ROS time follows /clock,
also releases the queue at the earliest release time; otherwise a single one-shot timer is
re-armed for the earliest queued release, so each release is served by one executor
wake-up at the right time. A zero-delay message is published by whoever took it.
"""

from __future__ import annotations

import gc
import heapq
import importlib
import re
import sys
import threading
from collections import Counter, deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ispace_common.node_main import run_node
from ispace_common.params import Param, ParameterError, declare_params, reject_bad_changes
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ispace_delay.link import (
    DISTRIBUTIONS,
    DROP_CAUSES,
    LOSS_MODELS,
    TRACE_MODES,
    Link,
    LinkConfig,
    LinkConfigError,
    load_trace,
)

_TYPE_RE = re.compile(r'[A-Za-z]\w*/(msg/)?[A-Za-z]\w*')
_PROB = dict(low=0.0, high=1.0)

PARAMS = (
    Param('input_topic', 'input', 'topic to relay from', check=bool, check_text='not empty',
          read_only=True),
    Param('output_topic', 'output', 'topic to relay to', check=bool, check_text='not empty',
          read_only=True),
    Param('message_type', '', "message type, e.g. 'sensor_msgs/msg/Image'; empty: taken from "
          'the first publisher seen on input_topic', read_only=True,
          check=lambda v: v == '' or bool(_TYPE_RE.fullmatch(v)),
          check_text="empty or 'package/msg/Type'"),
    Param('delay', 0.0, 'fixed one-way delay [s]', low=0.0, high=3600.0),
    Param('jitter', 0.0, 'delay variation [s]: half-range (uniform) or sigma (others)',
          low=0.0, high=3600.0),
    Param('distribution', 'uniform', 'jitter distribution (netem tables, closed form)',
          choices=DISTRIBUTIONS),
    Param('correlation', 0.0, 'delay correlation with the previous message (netem rho)',
          **_PROB),
    Param('loss_model', 'random', 'random: loss/loss_correlation; gemodel: ge_*; state: p13..',
          choices=LOSS_MODELS),
    Param('loss', 0.0, 'random loss probability', **_PROB),
    Param('loss_correlation', 0.0, 'random loss correlation (netem rho)', **_PROB),
    Param('ge_p', 0.0, 'Gilbert-Elliott: good -> bad transition probability', **_PROB),
    Param('ge_r', 1.0, 'Gilbert-Elliott: bad -> good transition probability', **_PROB),
    Param('ge_1_h', 1.0, 'Gilbert-Elliott: loss probability in the bad state', **_PROB),
    Param('ge_1_k', 0.0, 'Gilbert-Elliott: loss probability in the good state', **_PROB),
    Param('p13', 0.0, '4-state Markov: gap (received) -> burst loss', **_PROB),
    Param('p31', 1.0, '4-state Markov: burst loss -> gap (received)', **_PROB),
    Param('p32', 0.0, '4-state Markov: burst loss -> burst (received)', **_PROB),
    Param('p23', 1.0, '4-state Markov: burst (received) -> burst loss', **_PROB),
    Param('p14', 0.0, '4-state Markov: gap (received) -> isolated loss', **_PROB),
    Param('duplicate', 0.0, 'probability that a message is sent twice', **_PROB),
    Param('duplicate_correlation', 0.0, 'duplication correlation (netem rho)', **_PROB),
    Param('reorder', 0.0, 'probability that a message skips the delay (sent at once)', **_PROB),
    Param('reorder_correlation', 0.0, 'reorder correlation (netem rho)', **_PROB),
    Param('reorder_gap', 1, 'only every reorder_gap-th message may skip the delay', low=1,
          high=1_000_000),
    Param('preserve_order', False, 'never release a message before the one sent before it'),
    Param('rate', 0.0, 'link rate [bytes/s] (serialisation delay); 0: unlimited', low=0.0),
    Param('queue_limit', 1000, 'messages in flight at most (tail drop); 0: unlimited', low=0,
          high=1_000_000),
    Param('deadline', 0.0, 'drop a message whose delay would exceed this [s]; 0: none',
          low=0.0, high=3600.0),
    Param('trace_file', '', 'file of measured one-way delays [s], one per line; replaces '
          'delay and jitter'),
    Param('trace_mode', 'replay', 'replay the trace in order (cycling) or sample it',
          choices=TRACE_MODES),
    Param('seed', 0, 'random seed; -1: from the OS (not reproducible)', low=-1,
          high=2**62),
    Param('input_domain', -1, "ROS domain of input_topic; -1: the node's own", low=-1,
          high=232, read_only=True),
    Param('output_domain', -1, "ROS domain of output_topic; -1: the node's own", low=-1,
          high=232, read_only=True),
    Param('diagnostics_period', 1.0, 'period of the statistics on diagnostics [s]',
          low=0.01, high=3600.0, read_only=True),
    Param('input_thread', True, 'take input_topic on a thread of its own that waits on that '
          "subscription alone; false: in the node's executor, ordered with its other "
          'callbacks (lockstep runs)', read_only=True),
)
# LinkConfig fields that are parameters of the same name
_MODEL_FIELDS = tuple(f for f in LinkConfig.__dataclass_fields__ if f != 'trace')
_RELOAD = set(_MODEL_FIELDS) | {'trace_file', 'seed'}

_IN_DEPTH = 50  # input history: absorbs executor hiccups at kHz rates
_OUT_DEPTH = 10  # output history (1 when transient local: the latched pattern)
_MAX_BATCH = 100  # messages taken per executor wake-up at most
_DELAY_WINDOW = 1000  # released messages the delay percentiles are taken over
_INPUT_WAIT_NS = 100_000_000  # the input thread looks at its stop flag at least this often


def import_message_type(name: str) -> type:
    """The message class for ``'pkg/msg/Type'`` (or ``'pkg/Type'``).

    :raises ParameterError: naming ``message_type`` when it cannot be imported.
    """
    parts = name.split('/')
    package, kind, type_name = (parts[0], 'msg', parts[1]) if len(parts) == 2 else parts
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), type_name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise ParameterError(f"parameter 'message_type': cannot import {name!r}: {exc}") from exc


def link_config(values: dict[str, Any]) -> LinkConfig:
    """The LinkConfig from parameter values (the trace file is read here).

    :raises ParameterError: naming the parameter of the first bad value.
    """
    try:
        trace = load_trace(values['trace_file']) if values['trace_file'] else ()
        return LinkConfig(trace=trace, **{f: values[f] for f in _MODEL_FIELDS})
    except LinkConfigError as exc:
        field = 'trace_file' if exc.field == 'trace' else exc.field
        raise ParameterError(f'parameter {field!r}: {exc.text}') from exc


def _check_combination(values: dict[str, Any]) -> str | None:
    try:
        link_config(values)
    except ParameterError as exc:
        return str(exc)
    return None


class _Side:
    """A Context on another ROS domain with a helper node (spun in a thread if ``spin``)."""

    def __init__(self, domain_id: int, name: str, namespace: str, spin: bool) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context, namespace=namespace,
                         start_parameter_services=False, enable_rosout=False)
        self._executor: SingleThreadedExecutor | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        if spin:
            self._executor = SingleThreadedExecutor(context=self.context)
            self._executor.add_node(self.node)
            self._thread = threading.Thread(target=self._spin, name=name, daemon=True)
            self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.context.ok():
                self._executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _mirrored_qos(infos: Sequence[Any]) -> tuple[bool, bool]:
    """(reliable, transient_local) that match every publisher in ``infos``."""
    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return reliable, latched


class DelayNode(Node):
    """Relays ``input_topic`` to ``output_topic`` through the impairment model."""

    def __init__(self, node_name: str = 'delay', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._sides: list[_Side] = []
        values = declare_params(self, PARAMS)
        config = link_config(values)
        own = self.context.get_domain_id()
        in_domain = own if values['input_domain'] < 0 else values['input_domain']
        out_domain = own if values['output_domain'] < 0 else values['output_domain']
        self._input_topic = self.resolve_topic_name(values['input_topic'])
        self._output_topic = self.resolve_topic_name(values['output_topic'])
        if self._input_topic == self._output_topic and in_domain == out_domain:
            raise ParameterError(
                f"parameter 'output_topic': {self._output_topic!r} is input_topic on the same "
                'domain: the relay would feed itself'
            )
        self._type_name: str = values['message_type']
        self._msg_type = import_message_type(self._type_name) if self._type_name else None
        reject_bad_changes(self, PARAMS, extra_check=_check_combination)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._lock = threading.Lock()
        seed = values['seed']
        self._link = Link(config, None if seed < 0 else seed)
        # heap of (release [ns], sequence, CDR bytes, received [ns])
        self._queue: list[tuple[int, int, bytes, int]] = []
        self._sequence = 0
        self._epoch_ns: int | None = None  # ROS time the model's t = 0 stands for
        self._last_now_ns = -1
        self._armed_ns: int | None = None
        self._count_in = 0
        self._count_out = 0
        self._dropped: Counter[str] = Counter({c: 0 for c in (*DROP_CAUSES, 'clock_reset')})
        self._delays: deque[float] = deque(maxlen=_DELAY_WINDOW)  # [s] measured
        self._late_max = 0.0  # [s] worst release after the scheduled time, this period

        self._in_node: Node = self
        self._out_node: Node = self
        threaded = values['input_thread']
        if in_domain != own:
            side = _Side(in_domain, f'{node_name}_input', self.get_namespace(),
                         spin=not threaded)
            self._sides.append(side)
            self._in_node = side.node
        elif threaded:
            # a node of its own that no executor spins: the input thread takes its messages
            self._in_node = Node(f'{node_name}_input', context=self.context,
                                 namespace=self.get_namespace(),
                                 start_parameter_services=False, enable_rosout=False)
        if out_domain != own:
            side = _Side(out_domain, f'{node_name}_output', self.get_namespace(), spin=False)
            self._sides.append(side)
            self._out_node = side.node
        self._threaded_input = self._in_node is not self
        # wakes the node's executor when the input side's thread queued an earlier release
        self._wake = self.create_guard_condition(self._on_wake) if self._threaded_input else None
        self._input_stop = threading.Event()
        self._input_wake = None  # wakes the input thread (new subscription, shutdown)
        self._input_thread: threading.Thread | None = None
        if threaded:
            self._input_wake = self._in_node.create_guard_condition(lambda: None)
        self._sub = None
        self._pub = None
        self._qos: tuple[bool, bool] | None = None  # (reliable, transient_local) in use
        # One-shot release timer on the ROS clock, re-armed for the earliest release.
        self._timer = self.create_timer(1.0, self._on_timer, autostart=False)
        # Under sim time a timer becomes ready one /clock message after its due time; a
        # callback on every forward step of ROS time releases exactly at the due tick.
        self._jump = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None,
                          on_clock_change=False),
            post_callback=self._on_time_jump)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Diagnostics go on the relative 'diagnostics' (= /diagnostics in the root namespace,
        # what rqt_robot_monitor reads); the status name is this node's full name.
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self._diag_timer = self.create_timer(
            values['diagnostics_period'], self._publish_diagnostics, clock=steady
        )
        self._graph_timer = self.create_timer(0.2, self._check_graph, clock=steady)
        self._check_graph()
        if threaded:
            self._input_thread = threading.Thread(
                target=self._input_loop, name=f'{node_name}_input', daemon=True)
            self._input_thread.start()
        self.get_logger().info(
            f'relaying {self._input_topic} (domain {in_domain}) -> {self._output_topic} '
            f'(domain {out_domain}): {config}'
        )

    # --- graph: type detection and QoS mirroring -------------------------------------------

    def _check_graph(self) -> None:
        infos = self._in_node.get_publishers_info_by_topic(self._input_topic)
        if self._msg_type is None:
            if not infos:
                return
            types = sorted({i.topic_type for i in infos})
            if len(types) > 1:
                self.get_logger().warning(
                    f'{self._input_topic} has publishers of several types {types}; '
                    f'relaying {types[0]}', throttle_duration_sec=5.0)
            self._type_name = types[0]
            try:
                self._msg_type = import_message_type(self._type_name)
            except ParameterError as exc:
                self.get_logger().error(str(exc), throttle_duration_sec=5.0)
                return
        if infos:
            wanted = _mirrored_qos(infos)
            other = {i.topic_type for i in infos} - {self._type_name}
            if other:
                self.get_logger().warning(
                    f'{self._input_topic} is published as {sorted(other)}, not '
                    f'{self._type_name}', throttle_duration_sec=5.0)
        else:
            wanted = self._qos or (True, False)  # unknown: reliable, volatile
        if wanted != self._qos:
            self._connect(wanted)
        if infos and self._graph_timer.timer_period_ns < 1_000_000_000:
            self._graph_timer.timer_period_ns = 1_000_000_000  # connected: look less often
            self._graph_timer.reset()

    def _connect(self, qos: tuple[bool, bool]) -> None:
        reliable, latched = qos
        reliability = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
        durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
        # Mirror the input's reliability and durability on both sides, so that the relay
        # neither refuses a publisher nor promises subscribers more than the source gives.
        sub_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=_IN_DEPTH,
                             reliability=reliability, durability=durability)
        pub_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                             depth=1 if latched else _OUT_DEPTH,
                             reliability=reliability, durability=durability)
        if self._sub is not None:
            self._in_node.destroy_subscription(self._sub)
        pub = self._out_node.create_publisher(self._msg_type, self._output_topic, pub_qos)
        with self._lock:  # the input thread publishes under the lock
            old_pub, self._pub = self._pub, pub
            if old_pub is not None:
                self._out_node.destroy_publisher(old_pub)
        self._sub = self._in_node.create_subscription(
            self._msg_type, self._input_topic, self._on_message, sub_qos, raw=True
        )
        self._qos = qos
        if self._input_wake is not None:
            self._input_wake.trigger()  # the input thread waits on the new subscription
        self.get_logger().info(
            f'{self._type_name}: {"reliable" if reliable else "best effort"}, '
            f'{"transient local" if latched else "volatile"}'
        )

    # --- relay ------------------------------------------------------------------------------

    def _on_message(self, raw: bytes) -> None:
        """The subscription callback (``input_thread`` false): this and what else waits."""
        batch = [raw]
        try:
            self._take(self._sub, batch)
        except InvalidHandle:  # the subscription is being replaced (QoS change)
            pass
        self._accept(batch)

    def _take(self, sub: Any, batch: list[bytes]) -> None:
        """Append what waits on ``sub`` to ``batch`` (up to _MAX_BATCH): one wake-up for a
        backlog, not one each.
        """
        with sub.handle:
            while len(batch) < _MAX_BATCH:
                taken = sub.handle.take_message(self._msg_type, True)
                if taken is None:
                    break
                batch.append(taken[0])

    def _input_loop(self) -> None:
        """The input thread: waits on the subscription and its own guard condition alone, so
        that a message costs one wait-set wake-up and no executor pass (3x less latency and
        CPU than the executor's path for camera images, measured in bench/bench_delay.py).
        Unless ROS time follows /clock, it also releases the queued copies itself: its wait
        ends at the earliest release, so no wake-up crosses to another thread.
        """
        context = self._in_node.context
        wait_set = _rclpy.WaitSet(1, 1, 0, 0, 0, 0, context.handle)
        while not self._input_stop.is_set() and context.ok():
            sub = self._sub
            batch: list[bytes] = []
            try:
                with self._input_wake.handle:
                    wait_set.clear_entities()
                    wait_set.add_guard_condition(self._input_wake.handle)
                    if sub is None:
                        wait_set.wait(_INPUT_WAIT_NS)
                        continue
                    with sub.handle:
                        wait_set.add_subscription(sub.handle)
                        wait_set.wait(self._input_wait_ns())
                        if sub.handle.pointer in wait_set.get_ready_entities('subscription'):
                            self._take(sub, batch)
            except InvalidHandle:  # replaced (QoS change) or shutting down: look again
                continue
            except Exception as exc:  # the context went away under the wait
                if self._input_stop.is_set() or not context.ok():
                    return
                raise exc
            if batch:
                self._accept(batch)
            elif self._queue and self._releases_here():
                now = self.get_clock().now().nanoseconds
                with self._lock:
                    self._release_due(now)

    def _releases_here(self) -> bool:
        """Whether the input thread releases the queue (it cannot wait for /clock ticks: in
        sim time the node's timer and jump callback do).
        """
        return self._input_thread is not None and not self.get_clock().ros_time_is_active

    def _input_wait_ns(self) -> int:
        """How long the input thread may wait: until the earliest release if it releases."""
        queue = self._queue
        if not queue or not self._releases_here():
            return _INPUT_WAIT_NS
        # an unlocked peek: a copy queued meanwhile was queued by this thread
        wait = queue[0][0] - self.get_clock().now().nanoseconds
        return max(0, min(_INPUT_WAIT_NS, wait))

    def _accept(self, batch: list[bytes]) -> None:
        """Ask the model about each message, queue its copies, publish what is due now."""
        now = self.get_clock().now().nanoseconds
        with self._lock:
            self._count_in += len(batch)
            if now < self._last_now_ns:  # ROS time went backwards (simulation restarted)
                self._dropped['clock_reset'] += len(self._queue)
                self._queue.clear()
                self._link.forget()
                self._epoch_ns = None
            self._last_now_ns = now
            if self._epoch_ns is None:
                self._epoch_ns = now
            t = (now - self._epoch_ns) * 1e-9
            for data in batch:
                verdict = self._link.send(t, len(data))
                for cause in verdict.causes:
                    self._dropped[cause] += 1
                for release in verdict.releases:
                    release_ns = self._epoch_ns + round(release * 1e9)
                    heapq.heappush(self._queue, (release_ns, self._sequence, data, now))
                    self._sequence += 1
            self._release_due(now)
            rearm = bool(self._queue) and (
                self._armed_ns is None or self._queue[0][0] < self._armed_ns
            )
        if rearm and not self._releases_here():
            if self._threaded_input:
                self._wake.trigger()  # the timer belongs to the node's own executor
            else:
                self._arm()

    def _release_due(self, now: int) -> None:
        """Publish every queued copy due at ``now`` [ns], in release order (lock held)."""
        queue = self._queue
        while queue and queue[0][0] <= now:
            release_ns, _, raw, received_ns = heapq.heappop(queue)
            self._pub.publish(raw)
            self._count_out += 1
            self._delays.append((now - received_ns) * 1e-9)
            late = (now - release_ns) * 1e-9
            if late > self._late_max:
                self._late_max = late

    def _arm(self) -> None:
        """Point the one-shot timer at the earliest queued release (executor thread)."""
        with self._lock:
            head = self._queue[0][0] if self._queue else None
            if head is None:
                # rclpy timers are periodic: an idle relay whose timer stayed armed would wake
                # every last period (every spin, after a 1 ns overdue re-arm) doing nothing
                self._timer.cancel()
                self._armed_ns = None
                return
            if head == self._armed_ns:
                return
            self._armed_ns = head
            wait = head - self.get_clock().now().nanoseconds
            self._timer.timer_period_ns = max(wait, 1)
            self._timer.reset()

    def _on_time_jump(self, jump: Any) -> None:
        if not self._queue:  # unlocked peek: the common case costs nothing
            return
        now = self.get_clock().now().nanoseconds
        with self._lock:
            if self._pub is None or not self._queue or self._queue[0][0] > now:
                return
            self._release_due(now)
        self._arm()

    def _on_timer(self) -> None:
        now = self.get_clock().now().nanoseconds
        with self._lock:
            self._armed_ns = None
            self._release_due(now)
        self._arm()

    def _on_wake(self) -> None:
        with self._lock:
            self._release_due(self.get_clock().now().nanoseconds)
        self._arm()

    # --- parameters and statistics ----------------------------------------------------------

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        names = {p.name for p in params}
        if not names & _RELOAD:
            return
        values = {s.name: self.get_parameter(s.name).value for s in PARAMS}
        try:
            config = link_config(values)
        except ParameterError as exc:  # the file changed since it was checked
            self.get_logger().error(f'{exc}; keeping the previous link settings')
            return
        with self._lock:
            self._link.reconfigure(config)
            if 'seed' in names:
                self._link.reseed(None if values['seed'] < 0 else values['seed'])
        self.get_logger().info(f'link settings now {config}')

    def stats(self) -> dict[str, Any]:
        """The counters the diagnostics report (also handy in tests)."""
        with self._lock:
            delays = np.array(self._delays)
            stats: dict[str, Any] = {
                'in': self._count_in,
                'out': self._count_out,
                'dropped': sum(self._dropped.values()),
                **{f'dropped_{c}': n for c, n in self._dropped.items()},
                'queued': len(self._queue),
                'release_late_max': self._late_max,
            }
            self._late_max = 0.0
        for q in (50, 90, 99):
            stats[f'delay_p{q}'] = float(np.percentile(delays, q)) if delays.size else None
        return stats

    def _publish_diagnostics(self) -> None:
        stats = self.stats()
        status = DiagnosticStatus(
            name=self.get_fully_qualified_name(),
            hardware_id=f'{self._input_topic} -> {self._output_topic}',
        )
        if self._sub is None:
            status.level = DiagnosticStatus.WARN
            status.message = f'waiting for a publisher on {self._input_topic}'
        else:
            status.level = DiagnosticStatus.OK
            status.message = f'{stats["in"]} in, {stats["out"]} out, {stats["dropped"]} dropped'
        status.values = [
            KeyValue(key=k, value='' if v is None else (f'{v:.6f}' if isinstance(v, float)
                                                          else str(v)))
            for k, v in stats.items()
        ]
        status.values.append(KeyValue(key='message_type', value=self._type_name))
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def destroy_node(self) -> None:
        self._jump.unregister()
        if self._input_thread is not None:
            self._input_stop.set()
            self._input_wake.trigger()
            self._input_thread.join(timeout=2.0)
            self._input_thread = None
        if self._in_node is not self and not any(self._in_node is s.node for s in self._sides):
            self._in_node.destroy_node()
        for side in self._sides:
            side.close()
        self._sides.clear()
        super().destroy_node()


def _frozen(node: DelayNode) -> DelayNode:
    """Move everything allocated so far out of the garbage collector's sight.

    The relay allocates no long-lived cycles afterwards, so this keeps the occasional full
    collection (which would otherwise walk all of rclpy's objects) off the release path.
    """
    gc.freeze()
    return node


def main(args: Sequence[str] | None = None) -> None:
    sys.exit(run_node(lambda: _frozen(DelayNode()), args))
