"""The recorder node: every chosen topic of the graph into a rosbag2, as raw CDR bytes.

Glue around :class:`ispace_bag.writer.BagWriter`. The graph is scanned at once and then
every ``scan_period`` seconds (wall time) for new topics; a topic is subscribed once it has a
publisher, with ``raw=True`` (nothing is decoded) and a profile compatible with every
offered one (transient local when all publishers latch, so grids and fields arrive at once);
when a publisher comes whose profile that subscription cannot match (a relay that starts
reliable and turns best effort once it sees its source), the topic is subscribed again with
the weaker profile.
Each message is written with its receive time on the node's ROS clock (sim time when
``use_sim_time`` is true), and the bag records every publisher's offered QoS.

In-process use (as ``ispace run --record`` does)::

    recorder = Recorder(Path('runs/a'), topics=None, exclude=[], context=context)
    executor.add_node(recorder)
    ...                                  # spin
    recorder.close()                     # finalise: the bag appears at runs/a
    recorder.destroy_node()
"""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.subscription import Subscription

from ispace_bag.bag import BagError, compile_patterns, import_message_class, known_type
from ispace_bag.qos import subscription_qos
from ispace_bag.writer import BagWriter


def _hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


class Recorder(Node):
    """Records topics of the graph into the bag folder ``output`` (created on :meth:`close`).

    :param output: bag folder; it must not exist (:class:`BagError` otherwise).
    :param topics: topic names to record (relative names are resolved in the node's
        namespace); ``None`` records every topic seen (hidden ``_`` topics excepted).
    :param exclude: regular expressions; a topic any of them matches (re.search) is skipped.
    :param storage: ``'mcap'`` or ``'sqlite3'``.
    :param scan_period: seconds of wall time between graph scans for new topics.
    :param node_kwargs: for ``Node`` (``context=``, ``namespace=``, ``parameter_overrides=``).
    """

    def __init__(self, output: Path | str, *, topics: Sequence[str] | None = None,
                 exclude: Sequence[str] = (), storage: str = 'mcap', scan_period: float = 0.5,
                 node_name: str = 'ispace_recorder', **node_kwargs: Any) -> None:
        patterns = compile_patterns(exclude)
        if scan_period <= 0.0:
            raise BagError(f'scan_period must be > 0, got {scan_period}')
        self.bag = BagWriter(output, storage)
        try:
            super().__init__(node_name, **node_kwargs)
        except BaseException:
            self.bag.abort()
            raise
        self._wanted = (None if topics is None else
                        {self.resolve_topic_name(t) for t in topics})
        self._patterns: list[re.Pattern[str]] = patterns
        self._subs: dict[str, Subscription] = {}
        self._classes: dict[str, type] = {}
        self._skipped: set[str] = set()
        # The first write error (a full disk): recording stops, close() reports it.
        self.failure: BagError | None = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Wall-time scans: with use_sim_time there may be no /clock yet.
        self._scan_timer = self.create_timer(scan_period, self.scan, clock=steady)
        self.scan()

    @property
    def output(self) -> Path:
        """The bag folder (it exists once :meth:`close` returned)."""
        return self.bag.output

    @property
    def counts(self) -> dict[str, int]:
        """Topic -> messages written so far."""
        return dict(self.bag.counts)

    @property
    def recording(self) -> list[str]:
        """The topics subscribed so far."""
        return sorted(self._subs)

    def _chosen(self, topic: str) -> bool:
        if self._wanted is not None:
            if topic not in self._wanted:
                return False
        elif _hidden(topic):
            return False
        return not any(p.search(topic) for p in self._patterns)

    def scan(self) -> None:
        """Subscribe the chosen topics that have appeared since the last scan."""
        if not self.bag.is_open:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs:
                self._follow_qos(topic)
                continue
            if topic in self._skipped or not self._chosen(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far: no offered QoS to record yet
            msgtype = infos[0].topic_type
            if len(set(types)) > 1:
                self.get_logger().warning(
                    f'{topic} has several types {sorted(set(types))}: recording {msgtype}')
            offered = [i.qos_profile for i in infos if i.topic_type == msgtype]
            try:
                if not known_type(msgtype):
                    raise BagError(f'{msgtype} is not in the Jazzy type store')
                cls = import_message_class(msgtype)
                self.bag.add_topic(topic, msgtype, offered=offered)
            except BagError as exc:
                self._skipped.add(topic)
                self.get_logger().warning(f'not recording {topic}: {exc}')
                continue
            self._classes[topic] = cls
            self._subs[topic] = self.create_subscription(
                cls, topic, partial(self._on_message, topic), subscription_qos(offered),
                raw=True)
            self.get_logger().info(f'recording {topic} ({msgtype})')

    def _follow_qos(self, topic: str) -> None:
        """Subscribe ``topic`` again if a publisher offers less than its subscription asks.

        Only ever weaker (reliable to best effort, transient local to volatile): a stricter
        publisher still matches the weaker subscription, so the profile cannot flap.
        """
        offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
        if not offered:
            return
        have = self._subs[topic].qos_profile
        want = subscription_qos(offered)
        best_effort = ReliabilityPolicy.BEST_EFFORT in (have.reliability, want.reliability)
        volatile = DurabilityPolicy.VOLATILE in (have.durability, want.durability)
        if ((best_effort, volatile) == (have.reliability == ReliabilityPolicy.BEST_EFFORT,
                                        have.durability == DurabilityPolicy.VOLATILE)):
            return
        if best_effort:
            want.reliability = ReliabilityPolicy.BEST_EFFORT
        if volatile:
            want.durability = DurabilityPolicy.VOLATILE
        self.destroy_subscription(self._subs[topic])
        self._subs[topic] = self.create_subscription(
            self._classes[topic], topic, partial(self._on_message, topic), want, raw=True)
        self.get_logger().info(f'{topic}: a publisher offers less; subscribed again '
                               f'({want.reliability.name.lower()}, '
                               f'{want.durability.name.lower()})')

    def _on_message(self, topic: str, data: bytes) -> None:
        if not self.bag.is_open or self.failure is not None:
            return
        try:
            self.bag.write(topic, self.get_clock().now().nanoseconds, data)
        except Exception as exc:
            # A storage whose last record is half written cannot be finalised: stop here.
            n = sum(self.bag.counts.values())
            self.failure = BagError(f'cannot write bag {self.output} (after {n} messages): '
                                    f'{type(exc).__name__}: {exc}')
            self.get_logger().error(str(self.failure))

    def drain(self, executor: Executor, *, quiet: float = 0.05, timeout: float = 1.0) -> None:
        """Take the messages already received or in flight, so that :meth:`close` loses none.

        Spins ``executor`` until nothing is written for ``quiet`` [s] (a message published
        just before may still be on its way, even within one process), for at most
        ``timeout`` [s] of wall time (a publisher that never pauses).
        """
        deadline = time.monotonic() + timeout
        last = time.monotonic()
        while time.monotonic() < deadline and self.failure is None:
            before = sum(self.bag.counts.values())
            executor.spin_once(timeout_sec=quiet / 4)
            now = time.monotonic()
            if sum(self.bag.counts.values()) != before:
                last = now
            elif now - last >= quiet:
                break

    def close(self) -> Path | None:
        """Stop recording and finalise the bag at ``output``.

        Idempotent; :returns: the bag path (``None`` when it was closed before).
        :raises BagError: when a write failed or finalising fails (the partial bag is
            deleted: its storage cannot be read back).
        """
        if not self.bag.is_open:
            return None
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._scan_timer.cancel()
        if self.failure is not None:
            self.bag.abort()
            raise BagError(f'{self.failure}; the partial bag is deleted')
        return self.bag.close()

    def abort(self) -> None:
        """Stop recording and delete the partial bag."""
        self._scan_timer.cancel()
        self.bag.abort()

    def destroy_node(self) -> None:
        """Finalise the bag if :meth:`close` was not called, then destroy the node."""
        try:
            if self.bag.is_open:
                self.close()
        finally:
            super().destroy_node()

