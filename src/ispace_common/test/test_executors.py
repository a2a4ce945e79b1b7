"""The in-process runner's executor: node order, its kept wait, latched samples in time."""

from __future__ import annotations

import time
from typing import Any

import pytest
import rclpy
from ispace_common.executors import CallbackTimer, OrderedExecutor, deliver_latched
from ispace_common.qos import LATCHED_QOS
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from std_msgs.msg import UInt32
from std_srvs.srv import Empty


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


class _RclpyWait(OrderedExecutor):
    """The ordered executor with rclpy's own wait: the reference for the kept wait."""

    _wait_for_ready_callbacks = SingleThreadedExecutor._wait_for_ready_callbacks


def _one_wait(executor: OrderedExecutor, nodes: list[Node]) -> list[Any]:
    """The entities one wait (timeout 0) of ``executor`` yields, left as they were."""
    for node in nodes:
        executor.add_node(node)
    got = []
    try:
        for _handler, entity, _node in executor._wait_for_ready_callbacks(timeout_sec=0.0):
            got.append(entity)
    except TimeoutException:
        pass
    for entity in got:  # not run: ready again for the next wait
        entity._executor_event = False
    executor._tasks.clear()
    for node in nodes:
        executor.remove_node(node)
    return got


# the handlers of the waits compared are never run (their coroutines are dropped unawaited)
@pytest.mark.filterwarnings('ignore:coroutine .* was never awaited:RuntimeWarning')
def test_the_kept_wait_yields_the_work_of_rclpy_s_wait_in_its_order() -> None:
    context = Context()
    rclpy.init(args=[], context=context)
    nodes = [rclpy.create_node(f'w{k}', context=context) for k in range(3)]
    ours, reference = OrderedExecutor(context=context), _RclpyWait(context=context)
    try:
        expected = []
        for k, node in enumerate(nodes):
            for j in range(2):
                expected.append(node.create_subscription(UInt32, f'w{k}_{j}', lambda m: None,
                                                         10))
                node.create_publisher(UInt32, f'w{k}_{j}', 10).publish(UInt32(data=j))
            expected.append(node.create_timer(1e-6, lambda: None))
            guard = node.create_guard_condition(lambda: None)
            guard.trigger()
            expected.append(guard)
        expected.append(nodes[1].create_service(Empty, 'reset', lambda q, r: r))
        client = nodes[2].create_client(Empty, 'reset')
        deadline = time.monotonic() + 10.0
        while not client.service_is_ready() and time.monotonic() < deadline:
            time.sleep(0.01)
        client.call_async(Empty.Request())
        want = {id(e) for e in expected}
        seen: list[Any] = []
        while time.monotonic() < deadline:  # until every message has arrived
            seen = _one_wait(reference, nodes)
            if want <= set(map(id, seen)):
                break
        assert want <= set(map(id, seen)), 'the reference never saw all the work'
        assert [id(e) for e in _one_wait(ours, nodes)] == [id(e) for e in seen]
    finally:
        ours.shutdown()
        reference.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


def test_an_entity_made_or_destroyed_between_waits_is_waited_on_or_forgotten() -> None:
    context = Context()
    rclpy.init(args=[], context=context)
    executor = OrderedExecutor(context=context, quiet_events=True)
    node = rclpy.create_node('changing', context=context)
    try:
        executor.add_node(node)
        timer = CallbackTimer(executor)
        t0 = time.monotonic()
        assert not timer.run_one(0.05)  # nothing ready: the wait times out
        assert time.monotonic() - t0 >= 0.04
        got: list[int] = []
        sub = node.create_subscription(UInt32, 'late', lambda m: got.append(m.data), 10)
        pub = node.create_publisher(UInt32, 'late', 10)
        pub.publish(UInt32(data=7))
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            timer.run_one(0.1)
        assert got == [7]
        node.destroy_subscription(sub)
        pub.publish(UInt32(data=8))
        for _ in range(5):
            timer.run_one(0.01)
        assert got == [7]
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
