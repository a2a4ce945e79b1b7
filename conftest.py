"""Shared pytest fixtures: an isolated rclpy Context per test (see README, Testing)."""

from __future__ import annotations

import os
from collections.abc import Iterator

# A test's Context hears only itself: no discovery beyond its own DDS participant.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '1')

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


class RosHarness:
    """A Context, an executor on it, and the nodes a test made; torn down in order."""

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

    def node(self, name: str, **kwargs) -> Node:
        """A plain helper node on the harness context."""
        return self.add(Node(name, context=self.context, **kwargs))

    def close(self) -> None:
        """Shut the executor down, destroy the nodes newest first, then the Context."""
        self.executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def ros() -> Iterator[RosHarness]:
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
