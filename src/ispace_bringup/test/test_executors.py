"""The ordered executor keeps the order nodes were added in, whatever their addresses."""

from __future__ import annotations

import rclpy
from ispace_bringup.executors import CallbackTimer, OrderedExecutor
from rclpy.context import Context
from std_msgs.msg import UInt32


def test_nodes_are_visited_in_the_order_added_and_callbacks_are_timed_by_node() -> None:
    context = Context()
    rclpy.init(args=[], context=context)
    executor = OrderedExecutor(context=context)
    nodes = [rclpy.create_node(f'n{k}', context=context, namespace='ns') for k in range(6)]
    try:
        for node in reversed(nodes[:3]):
            executor.add_node(node)
        for node in nodes[3:]:
            executor.add_node(node)
        executor.add_node(nodes[0])  # a second add changes nothing
        order = [nodes[2], nodes[1], nodes[0], *nodes[3:]]
        assert executor.get_nodes() == order
        executor.remove_node(nodes[1])
        assert executor.get_nodes() == [n for n in order if n is not nodes[1]]
        got: list[str] = []
        for node in (nodes[4], nodes[3]):
            node.create_subscription(UInt32, 'count', lambda m, n=node: got.append(
                n.get_name()), 10)
        pub = nodes[5].create_publisher(UInt32, 'count', 10)
        pub.publish(UInt32(data=1))
        timer = CallbackTimer(executor)
        for _ in range(50):
            timer.run_one(0.1)
            if len(got) == 2:
                break
        assert got == ['n3', 'n4']  # nodes[3] was added first
        assert set(timer.times) == {('/ns/n3', 'count'), ('/ns/n4', 'count')}
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)
