"""The delay relay node: one topic in, the same bytes out, impaired like a network link.

Glue: the :class:`~ispace_delay.transport.Transport` takes raw CDR bytes, the
:class:`~ispace_delay.link.Link` model says when (and whether) each copy is released, the
:class:`~ispace_delay.release_queue.ReleaseQueue` holds the copies, and each is published
untouched at its release's ROS time (sim time when ``use_sim_time`` is true).

Who releases: with ``input_thread`` and ROS time not following /clock, the input thread
itself (its wait ends at the earliest release, so no wake-up crosses threads). Otherwise a
one-shot timer of the node is re-armed for the earliest queued release, so each release is
one executor wake-up at the right time, and under sim time a callback on every forward step
of the clock releases at the due tick. A copy already due when its message is taken (zero
delay) is published by whoever took it.
"""

from __future__ import annotations

import gc
import sys
import threading
from collections import Counter, deque
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ispace_common.input_guard import DIAGNOSTICS_TOPIC, InputGuard, hardware_id
from ispace_common.lifecycle import ManagedNode
from ispace_common.msg_types import import_message_type
from ispace_common.node_main import run_node
from ispace_common.params import NodeParams, ParameterError, declare_params
from ispace_common.qos import mirrored_policies
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from ispace_delay.link import DROP_CAUSES, Link
from ispace_delay.parameters import PARAMS, RELOAD, check_combination, link_config
from ispace_delay.release_queue import ReleaseQueue
from ispace_delay.transport import INPUT_WAIT_NS, Batch, Transport

__all__ = ['PARAMS', 'DelayNode', 'main']

_DELAY_WINDOW = 1000  # released messages the delay percentiles are taken over
# [s of ROS time] the recent_* figures are taken over: a live change shows within it
RECENT_WINDOW = 5.0
_GRAPH_PERIOD = 0.2  # [s] between looks at the input's publishers until one is found
_CONNECTED_PERIOD_NS = 1_000_000_000  # and then

# a queued copy: (CDR bytes, ROS time it was taken [ns])
_Copy = tuple[bytes, int]


def _message_type(name: str) -> type:
    """The message class of ``name``; :raises ParameterError: naming ``message_type``."""
    try:
        return import_message_type(name)
    except LookupError as exc:
        raise ParameterError(f"parameter 'message_type': {exc}") from exc


class DelayNode(ManagedNode):
    """Relays ``input_topic`` to ``output_topic`` through the impairment model.

    Managed: inactive, it forwards nothing; what it takes then, and what it held as it
    stopped, is discarded (counted as ``inactive_discarded``, not as a link drop).
    """

    def __init__(self, node_name: str = 'delay', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        values = declare_params(self, PARAMS, on_change=self._on_params,
                                extra_check=check_combination)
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
        self._msg_type = _message_type(self._type_name) if self._type_name else None

        self._lock = threading.Lock()
        seed = values['seed']
        self._link = Link(config, None if seed < 0 else seed)
        self._queue: ReleaseQueue[_Copy] = ReleaseQueue()
        self._armed_ns: int | None = None  # the release the timer is armed for
        self._count_in = 0
        self._count_out = 0
        self.bytes_out = 0  # serialised bytes released (what the link carried)
        self._dropped: Counter[str] = Counter({c: 0 for c in (*DROP_CAUSES, 'clock_reset')})
        self._inactive_discarded = 0  # taken while inactive, or held as it stopped
        self._delays: deque[float] = deque(maxlen=_DELAY_WINDOW)  # [s] measured
        # the last RECENT_WINDOW: (taken in [ns], lost) and (released [ns], delay [s])
        self._recent_in: deque[tuple[int, bool]] = deque()
        self._recent_out: deque[tuple[int, float]] = deque()
        self._late_max = 0.0  # [s] worst release after the scheduled time, this period
        # bytes the output refuses (larger than a bounded type's most), on the diagnostics
        self.guard = InputGuard(self, publish=False)
        self._transport = Transport(
            self, name=node_name, in_domain=in_domain, out_domain=out_domain,
            threaded=values['input_thread'], lock=self._lock, on_batch=self._accept,
            on_idle=self._on_input_idle, wait_ns=self._input_wait_ns)
        self._make_callbacks(values['diagnostics_period'])
        self._check_graph()
        self._transport.start()
        self.start_lifecycle(values['autostart'])
        self.get_logger().info(
            f'relaying {self._input_topic} (domain {in_domain}) -> {self._output_topic} '
            f'(domain {out_domain}): {config}'
        )

    def _make_callbacks(self, diagnostics_period: float) -> None:
        """The node's own guard condition, timers and clock-jump callback."""
        # wakes the node's executor when another thread queued an earlier release
        self._wake = (self.create_guard_condition(self._on_wake)
                      if self._transport.threaded_input else None)
        # One-shot release timer on the ROS clock, re-armed for the earliest release.
        self._timer = self.create_timer(1.0, self._on_timer, autostart=False)
        # Under sim time a timer becomes ready one /clock message after its due time; a
        # callback on every forward step of ROS time releases exactly at the due tick.
        self._jump = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None,
                          on_clock_change=False),
            post_callback=self._on_time_jump)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Diagnostics go on /diagnostics, what an aggregator reads: the status name is this
        # node's full name, its hardware_id the robot whose link it is.
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._diag_timer = self.create_timer(
            diagnostics_period, self._publish_diagnostics, clock=steady)
        self._graph_timer = self.create_timer(_GRAPH_PERIOD, self._check_graph, clock=steady)

    @property
    def qos(self) -> tuple[bool, bool] | None:
        """(reliable, transient_local) of both ends; ``None`` before they exist."""
        return self._transport.qos

    # --- graph: type detection and QoS mirroring -------------------------------------------

    def _check_graph(self) -> None:
        infos = self._transport.publishers_info(self._input_topic)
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
                self._msg_type = _message_type(self._type_name)
            except ParameterError as exc:
                self.get_logger().error(str(exc), throttle_duration_sec=5.0)
                return
        if infos:
            wanted = mirrored_policies([i.qos_profile for i in infos])
            other = {i.topic_type for i in infos} - {self._type_name}
            if other:
                self.get_logger().warning(
                    f'{self._input_topic} is published as {sorted(other)}, not '
                    f'{self._type_name}', throttle_duration_sec=5.0)
        else:
            wanted = self._transport.qos or (True, False)  # unknown: reliable, volatile
        if wanted != self._transport.qos:
            self._transport.connect(self._msg_type, input_topic=self._input_topic,
                                    output_topic=self._output_topic, qos=wanted)
            reliable, latched = wanted
            self.get_logger().info(
                f'{self._type_name}: {"reliable" if reliable else "best effort"}, '
                f'{"transient local" if latched else "volatile"}'
            )
        if infos and self._graph_timer.timer_period_ns < _CONNECTED_PERIOD_NS:
            self._graph_timer.timer_period_ns = _CONNECTED_PERIOD_NS  # look less often
            self._graph_timer.reset()

    # --- relay ------------------------------------------------------------------------------

    def _releases_here(self) -> bool:
        """Whether the input thread releases the queue.

        It cannot wait for /clock ticks: in sim time the node's timer and jump callback do.
        """
        return (self._transport.input_thread is not None
                and not self.get_clock().ros_time_is_active)

    def _input_wait_ns(self) -> int:
        """How long the input thread may wait: until the earliest release if it releases."""
        # an unlocked peek: a copy queued meanwhile was queued by this thread
        head = self._queue.next_release()
        if head is None or not self._releases_here():
            return INPUT_WAIT_NS
        wait = head - self.get_clock().now().nanoseconds
        return max(0, min(INPUT_WAIT_NS, wait))

    def _on_input_idle(self) -> None:
        """The input thread woke without a message: release what is due if it releases."""
        if len(self._queue) and self._releases_here():
            now = self.get_clock().now().nanoseconds
            with self._lock:
                self._release_due(now)

    def _accept(self, batch: Batch) -> None:
        """Ask the model about each message, queue its copies, publish what is due now."""
        if not self.active:
            with self._lock:
                self._inactive_discarded += len(batch)
            return
        now = self.get_clock().now().nanoseconds
        queue = self._queue
        with self._lock:
            self._count_in += len(batch)
            discarded = queue.observe(now)
            if discarded is not None:  # ROS time went backwards (simulation restarted)
                self._dropped['clock_reset'] += discarded
                self._link.forget()
            t = queue.model_time(now)
            for data in batch:
                verdict = self._link.send(t, len(data))
                for cause in verdict.causes:
                    self._dropped[cause] += 1
                self._recent_in.append((now, not verdict.releases))
                for release in verdict.releases:
                    queue.push(queue.release_ns(release), (data, now))
            self._release_due(now)
            head = queue.next_release()
            rearm = head is not None and (self._armed_ns is None or head < self._armed_ns)
        if rearm and not self._releases_here():
            if self._wake is not None:
                self._wake.trigger()  # the timer belongs to the node's own executor
            else:
                self._arm()

    def _release_due(self, now: int) -> None:
        """Publish every queued copy due at ``now`` [ns], in release order (lock held)."""
        pub = self._transport.pub
        assert pub is not None  # copies are queued only once both ends exist
        for release_ns, (raw, received_ns) in self._queue.due(now):
            try:
                pub.publish(raw)
            except _rclpy.RCLError as exc:
                self.guard.reject(self._output_topic, 'unpublishable', f'{len(raw)} bytes: {exc}')
                continue
            self._count_out += 1
            self.bytes_out += len(raw)
            self._delays.append((now - received_ns) * 1e-9)
            self._recent_out.append((now, self._delays[-1]))
            late = (now - release_ns) * 1e-9
            if late > self._late_max:
                self._late_max = late

    def _arm(self) -> None:
        """Point the one-shot timer at the earliest queued release (executor thread)."""
        with self._lock:
            head = self._queue.next_release()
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
        if not len(self._queue):  # unlocked peek: the common case costs nothing
            return
        now = self.get_clock().now().nanoseconds
        with self._lock:
            head = self._queue.next_release()
            if self._transport.pub is None or head is None or head > now:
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

    def deactivated(self) -> None:
        """Stop forwarding: the copies held are discarded, the link model starts afresh."""
        with self._lock:
            self._inactive_discarded += self._queue.reset()
            self._link.forget()
        self._arm()  # an empty queue: the release timer is cancelled

    # --- parameters and statistics ----------------------------------------------------------

    def _on_params(self, values: NodeParams, changed: frozenset[str]) -> None:
        """Rebuild the link's settings after a change; the queued copies keep their times."""
        if not changed & RELOAD:
            return
        try:
            config = link_config(values)
        except ParameterError as exc:  # the file changed since it was checked
            self.get_logger().error(f'{exc}; keeping the previous link settings')
            return
        with self._lock:
            self._link.reconfigure(config)
            if 'seed' in changed:
                self._link.reseed(None if values['seed'] < 0 else values['seed'])
        self.get_logger().info(f'link settings now {config}')

    def stats(self) -> dict[str, Any]:
        """The counters the diagnostics report (also handy in tests)."""
        now = self.get_clock().now().nanoseconds
        with self._lock:
            delays = np.array(self._delays)
            since = now - round(RECENT_WINDOW * 1e9)
            for recent in (self._recent_in, self._recent_out):
                while recent and (recent[0][0] < since or recent[0][0] > now):
                    recent.popleft()  # old, or from before a clock reset
            recent_delays = np.array([d for _, d in self._recent_out])
            recent_in = len(self._recent_in)
            recent_lost = sum(lost for _, lost in self._recent_in)
            stats: dict[str, Any] = {
                'in': self._count_in,
                'out': self._count_out,
                'bytes_out': self.bytes_out,
                'dropped': sum(self._dropped.values()),
                **{f'dropped_{c}': n for c, n in self._dropped.items()},
                'queued': len(self._queue),
                'inactive_discarded': self._inactive_discarded,
                'release_late_max': self._late_max,
            }
            self._late_max = 0.0
        for q in (50, 90, 99):
            stats[f'delay_p{q}'] = float(np.percentile(delays, q)) if delays.size else None
        # the last RECENT_WINDOW of ROS time only: what a live change of the link does
        stats['recent_in'] = recent_in
        stats['recent_loss'] = recent_lost / recent_in if recent_in else None
        stats['recent_delay_p50'] = (float(np.median(recent_delays)) if recent_delays.size
                                     else None)
        return stats

    def _publish_diagnostics(self) -> None:
        stats = self.stats()
        status = DiagnosticStatus(
            name=self.get_fully_qualified_name(), hardware_id=hardware_id(self),
        )
        if self._transport.sub is None:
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
        status.values.append(KeyValue(key='link', value=f'{self._input_topic} -> '
                                                        f'{self._output_topic}'))
        status.values += self.guard.key_values()
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def destroy_node(self) -> None:
        """Stop the input thread and the other domains' helpers, then destroy the node."""
        self._jump.unregister()
        self._transport.close()
        super().destroy_node()


def _frozen(node: DelayNode) -> DelayNode:
    """Move everything allocated so far out of the garbage collector's sight.

    The relay allocates no long-lived cycles afterwards, so this keeps the occasional full
    collection (which would otherwise walk all of rclpy's objects) off the release path.
    """
    gc.freeze()
    return node


def main(args: Sequence[str] | None = None) -> None:
    """The ``ispace-delay`` entry point."""
    sys.exit(run_node(lambda: _frozen(DelayNode()), args))
