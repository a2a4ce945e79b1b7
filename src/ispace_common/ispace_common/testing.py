"""Helpers for in-process tests of rclpy nodes: a private Context, spin by a deadline, fuzz."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from ispace_common.fuzzing import FuzzStats, byte_cases


class RosHarness:
    """A Context, an executor on it, and the nodes made on it; torn down in order."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Node] = []

    def add(self, node: Node) -> Node:
        """Spin ``node`` with the harness executor and destroy it at teardown."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str, **kwargs: Any) -> Node:
        """A plain helper node on the harness context."""
        return self.add(Node(name, context=self.context, **kwargs))

    def close(self) -> None:
        """Shut the executor down, destroy the nodes newest first, then the Context."""
        self.executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()
        rclpy.shutdown(context=self.context)


def spin_until(
    executor: Executor, condition: Callable[[], bool], timeout: float, step: float = 0.01
) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` [s] of wall time passes.

    :returns: whether the condition held.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=step)
    return True


def publish_until(executor: Executor, publisher: Any, msg: Any,
                  condition: Callable[[], bool], *, tries: int = 20,
                  wait: float = 0.5) -> bool:
    """Publish ``msg`` and spin up to ``wait`` [s], again until ``condition()`` holds.

    For a first message that may race discovery (the reader not matched yet).

    :returns: whether the condition held within ``tries`` publications.
    """
    for _ in range(tries):
        publisher.publish(msg)
        if spin_until(executor, condition, wait):
            return True
    return False


def spin_for(executor: Executor, duration: float, step: float = 0.01) -> None:
    """Spin ``executor`` for ``duration`` [s] of wall time."""
    deadline = time.monotonic() + duration
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=step)


def fuzz_callback(
    callback: Callable[[Any], object], base: Any, *, n: int, seed: int,
    stats: FuzzStats | None = None,
) -> FuzzStats:
    """Hand ``n`` byte-level variants of message ``base`` to a subscription ``callback``.

    Each variant (``ispace_common.fuzzing.byte_cases``) is deserialised with rclpy's
    ``deserialize_message`` as the subscription would; one that does not deserialise is
    counted as ``undeserialisable`` (refused by the deserialiser), the others are passed to
    ``callback`` and timed. An exception of the callback propagates: the test fails.
    ``base`` itself goes first, untimed: one-time costs (lazy imports, first-use kernel
    compilation) are not per-message work.
    """
    callback(base)
    stats = stats if stats is not None else FuzzStats()
    msg_type = type(base)
    for i, (kind, raw) in enumerate(byte_cases(serialize_message(base), n, seed=seed)):
        stats.cases[kind] += 1
        try:
            msg = deserialize_message(raw, msg_type)
        except _rclpy.RMWError:
            stats.cases['undeserialisable'] += 1
            continue
        stats.cases['called'] += 1
        stats.timed(callback, msg)
        if i % 50 == 0:
            stats.sample_rss()
    stats.sample_rss()
    return stats


class DiagnosticsProbe:
    """Hears ``diagnostics`` on ``node``: the latest values of each status, by status name."""

    def __init__(self, node: Any, topic: str = '/diagnostics') -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.values: dict[str, dict[str, str]] = {}
        node.create_subscription(DiagnosticArray, topic, self._on_array, 10)

    def _on_array(self, msg: Any) -> None:
        for status in msg.status:
            self.values[status.name] = {kv.key: kv.value for kv in status.values}

    def rejected(self, name: str, key: str = 'rejected') -> int:
        """The count under ``key`` in the latest status ``name`` (0 before one came)."""
        return int(self.values.get(name, {}).get(key, 0))
