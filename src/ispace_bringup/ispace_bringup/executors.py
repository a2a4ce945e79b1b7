"""Deterministic callback order and per-callback timing for the in-process runner."""

from __future__ import annotations

import time
from array import array
from collections import defaultdict
from typing import Any

from rclpy.duration import Duration
from rclpy.event_handler import EventHandler
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy


class OrderedExecutor(SingleThreadedExecutor):
    """A single-threaded executor that visits its nodes in the order they were added.

    rclpy keeps an executor's nodes in a set, whose order follows the nodes' addresses and
    so changes from process to process: which of two ready callbacks runs first (the
    planner's or the controller's, say) would then differ between two runs of one seed.

    :param quiet_events: do not wait on the QoS event handlers of publishers and
        subscriptions (they only log an incompatible QoS or type): every wait visits each
        such waitable in Python, and a run's 30 of them took half of each wait. For one
        process whose QoS are all its own.
    """

    def __init__(self, *, quiet_events: bool = False, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._ordered: list[Node] = []
        self._quiet_events = quiet_events

    def can_execute(self, entity: Any) -> bool:
        """Whether ``entity`` is waited on and run now (never a QoS event when quiet)."""
        if self._quiet_events and isinstance(entity, EventHandler):
            return False
        return bool(super().can_execute(entity))

    def add_node(self, node: Node) -> bool:
        """Add ``node`` after the nodes added before it."""
        added = super().add_node(node)
        if node not in self._ordered:
            self._ordered.append(node)
        return added

    def remove_node(self, node: Node) -> None:
        """Remove ``node``; the others keep their order."""
        super().remove_node(node)
        if node in self._ordered:
            self._ordered.remove(node)

    def get_nodes(self) -> list[Node]:
        """The executor's nodes in the order they were added."""
        present = set(super().get_nodes())
        return [n for n in self._ordered if n in present]


def deliver_latched(nodes: list[Node], timeout: float) -> list[str]:
    """Wait until every reliable publisher of ``nodes`` is acknowledged by all its readers.

    A reader that joins after a latched (transient local) sample was published gets it from
    a DDS thread, not inside ``publish``: a wait right after may or may not see it (the
    camera's world, the first collision count), so on a busy machine a lockstep run would
    start a few steps later than on an idle one. Called once every node exists, before the
    first step; what is published from then on reaches readers already matched, at once.

    :param timeout: [s] for each publisher.
    :returns: the topics still unacknowledged after ``timeout`` (empty: all delivered).
    """
    late = []
    for node in nodes:
        for pub in node.publishers:
            if (pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                    and not pub.wait_for_all_acked(Duration(seconds=timeout))):
                late.append(pub.topic_name)
    return late


class CallbackTimer:
    """Runs ready callbacks of an executor one at a time, timing each by its node.

    :param background: an executor whose callbacks run only when ``executor`` has none
        ready (the planner's solve, off the command's path: a frame's command is not held
        up by it in one process either); None: ``executor`` alone.
    """

    def __init__(self, executor: SingleThreadedExecutor, *,
                 background: SingleThreadedExecutor | None = None) -> None:
        self.executor = executor
        self.background = background
        self.background_seconds = 0.0  # wall time in background callbacks (reset by its user)
        # (fully qualified node name, last part of the topic name or 'timer') -> durations [s],
        # flat arrays of doubles: a long run calls hundreds of callbacks a second
        self.times: dict[tuple[str, str], array[float]] = defaultdict(lambda: array('d'))
        self.last_end = time.monotonic()  # when the newest callback returned

    def run_one(self, timeout: float) -> bool:
        """Run one ready callback (waiting up to ``timeout`` [s]); whether one ran.

        The foreground executor's first; the background's when it has none ready.
        """
        if self.background is None:
            return self._run(self.executor, timeout)
        # a look for ready callbacks ends when its batch is run: the second one is fresh, so
        # a message the batch published is taken before the background's turn
        return (self._run(self.executor, 0.0) or self._run(self.executor, 0.0)
                or self._run(self.background, 0.0) or self._run(self.executor, timeout))

    def _run(self, executor: SingleThreadedExecutor, timeout: float) -> bool:
        """Run one ready callback of ``executor``; whether one ran."""
        try:
            handler, entity, node = executor.wait_for_ready_callbacks(timeout_sec=timeout)
        except TimeoutException:
            return False
        t0 = time.perf_counter()
        handler()
        topic = getattr(entity, 'topic_name', None) or 'timer'
        # a task (a coroutine or a future's done callback) belongs to no node
        owner = node.get_fully_qualified_name() if node is not None else '(task)'
        key = (owner, topic.rsplit('/', 1)[-1])
        took = time.perf_counter() - t0
        self.times[key].append(took)
        if executor is self.background:
            self.background_seconds += took
        self.last_end = time.monotonic()
        if handler.exception() is not None:
            raise handler.exception()
        return True

    def drain(self) -> None:
        """Run the callbacks ready now: the foreground's, then the background's.

        One look for ready callbacks each, so a message published by one of them is taken
        at the next drain (lockstep: one hop per tick).
        """
        while self._run(self.executor, 0.0):
            pass
        while self.background is not None and self._run(self.background, 0.0):
            pass
