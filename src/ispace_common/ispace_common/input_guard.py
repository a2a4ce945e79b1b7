"""The accounting of refused input: counted per topic and reason, logged, on diagnostics.

A node owns one :class:`InputGuard`. Each refused message is counted under its topic and a
short reason (``ispace_common.validation``'s keys); one warning line per reason at most
every :data:`LOG_INTERVAL` seconds says what was wrong (and how many more were refused since
the last line), so a flood of garbage cannot flood the log. The counts go out in the node's
``diagnostics`` (a ``diagnostic_msgs/DiagnosticArray``; ``/diagnostics`` in the root
namespace, what ``rqt_robot_monitor`` reads) every :data:`DIAGNOSTICS_PERIOD` seconds on the
steady clock, so they flow under sim time too, as the delay relay publishes its statistics.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ispace_common.frames import robot_of
from ispace_common.validation import InvalidInputError

DIAGNOSTICS_PERIOD = 1.0  # [s] of steady time between diagnostics
LOG_INTERVAL = 1.0  # [s] between two log lines of one reason at least



# Every node's diagnostics go on the one absolute topic an aggregator (diagnostic_aggregator,
# rqt_robot_monitor, Foxglove) reads, whatever its namespace; the status names the node and
# its hardware_id the robot it serves.
DIAGNOSTICS_TOPIC = '/diagnostics'


def hardware_id(node: Node) -> str:
    """The robot a node serves: its namespace's last part (``ugv0``), or ``site``."""
    return robot_of(node.get_namespace()) or 'site'


class InputGuard:
    """Counts, logs and reports the messages ``node`` refuses.

    :param publish: publish the counts on ``diagnostics`` from a timer of ``node``; a node
        that publishes diagnostics of its own adds :meth:`key_values` to its status instead.
    :param extra: called at each report for more (key, value) pairs of the node's status.
    """

    def __init__(self, node: Node, *, publish: bool = True, period: float = DIAGNOSTICS_PERIOD,
                 extra: Callable[[], dict[str, object]] | None = None) -> None:
        self._node = node
        self._extra = extra
        self.counts: Counter[tuple[str, str]] = Counter()  # (topic, reason) -> refused
        self.log_lines = 0  # warning lines written
        self._last_log: dict[str, float] = {}  # reason -> time.monotonic() of its last line
        self._suppressed: Counter[str] = Counter()  # refusals since the reason's last line
        self._reported = 0  # total at the last report
        self._pub = None
        if publish:
            self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
            node.create_timer(period, self.publish_diagnostics,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def total(self) -> int:
        """Messages refused so far."""
        return sum(self.counts.values())

    def counts_of(self, topic: str) -> int:
        """Refusals on ``topic``, every reason."""
        return sum(n for (t, _), n in self.counts.items() if t == topic)

    def by_reason(self) -> Counter[str]:
        """Refusals per reason, over every topic."""
        out: Counter[str] = Counter()
        for (_, reason), n in self.counts.items():
            out[reason] += n
        return out

    def reject(self, topic: str, reason: str, text: str) -> None:
        """Count one refused message on ``topic`` for ``reason``; log it unless throttled."""
        key = (topic, reason)
        self.counts[key] += 1
        now = time.monotonic()
        last = self._last_log.get(reason)
        if last is not None and now - last < LOG_INTERVAL:
            self._suppressed[reason] += 1
            return
        self._last_log[reason] = now
        more = self._suppressed.pop(reason, 0)
        since = f', {more} more {reason} since the last line' if more else ''
        self._node.get_logger().warning(
            f'{topic} refused: {text} ({self.counts[key]} {reason} so far{since})')
        self.log_lines += 1

    def refuse(self, topic: str, exc: InvalidInputError) -> None:
        """:meth:`reject` with the reason and text of a validation error."""
        self.reject(topic, exc.reason, str(exc))

    def key_values(self) -> list[KeyValue]:
        """The counts as diagnostics values: ``rejected`` and ``rejected/<topic>/<reason>``."""
        values = [KeyValue(key='rejected', value=str(self.total))]
        values += [KeyValue(key=f'rejected/{topic}/{reason}', value=str(n))
                   for (topic, reason), n in sorted(self.counts.items())]
        if self._extra is not None:
            values += [KeyValue(key=k, value=str(v)) for k, v in self._extra().items()]
        return values

    def status(self) -> DiagnosticStatus:
        """The node's status: WARN when a message was refused since the last report."""
        total = self.total
        fresh = total - self._reported
        self._reported = total
        status = DiagnosticStatus(name=self._node.get_fully_qualified_name(),
                                  hardware_id=hardware_id(self._node), values=self.key_values())
        if fresh:
            status.level = DiagnosticStatus.WARN
            status.message = f'{fresh} input messages refused since the last report'
        else:
            status.level = DiagnosticStatus.OK
            status.message = f'{total} input messages refused in all'
        return status

    def publish_diagnostics(self) -> None:
        """Publish :meth:`status` on ``diagnostics`` (the timer's callback)."""
        if self._pub is None:
            return
        msg = DiagnosticArray(status=[self.status()])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)
