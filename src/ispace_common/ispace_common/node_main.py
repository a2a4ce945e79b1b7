"""The ``main()`` shared by every node's console entry point."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ispace_common.executors import OrderedExecutor
from ispace_common.params import ParameterError


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Init rclpy with ``args`` (ROS arguments such as ``--ros-args -p x:=1``), spin one node.

    :returns: the process exit status: 0 after a clean shutdown, 2 on a bad parameter.
    """
    rclpy.init(args=list(args) if args is not None else sys.argv)
    try:
        node = factory()
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = OrderedExecutor()  # the kept wait set: each /clock tick wakes a wait
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
