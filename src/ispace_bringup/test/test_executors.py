"""The in-process runner's executor: node order, and latched samples before the first drain."""

from __future__ import annotations

import rclpy
from ispace_bringup.executors import CallbackTimer, OrderedExecutor, deliver_latched
from ispace_common.qos import LATCHED_QOS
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


def test_latched_samples_reach_late_readers_before_the_first_drain() -> None:
    # A reader that joins after a latched sample was published gets it from a DDS thread:
    # without deliver_latched the first drain misses most of them (the lockstep run then
    # starts later on a busy machine); with it, every one is taken at once.
    context = Context()
    rclpy.init(args=[], context=context)
    executor = OrderedExecutor(context=context)
    writer = rclpy.create_node('writer', context=context)
    reader = rclpy.create_node('reader', context=context)
    try:
        pubs = [writer.create_publisher(UInt32, f'latched{k}', LATCHED_QOS) for k in range(20)]
        for k, pub in enumerate(pubs):
            pub.publish(UInt32(data=k))
        got: list[int] = []
        for k in range(20):
            reader.create_subscription(UInt32, f'latched{k}', lambda m: got.append(m.data),
                                       LATCHED_QOS)
        executor.add_node(reader)
        assert deliver_latched([writer, reader], 10.0) == []
        CallbackTimer(executor).drain()
        assert sorted(got) == list(range(20))
    finally:
        executor.shutdown()
        reader.destroy_node()
        writer.destroy_node()
        rclpy.shutdown(context=context)
