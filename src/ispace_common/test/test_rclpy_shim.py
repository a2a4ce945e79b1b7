"""The private rclpy interfaces of rclpy_shim still exist and still do what we use them for.

Fails as soon as an rclpy release moves or changes one of them.
"""

from __future__ import annotations

import rclpy
from ispace_common.rclpy_shim import make_wait_set, share_time_source
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String


def test_the_wait_set_wakes_on_a_message_and_on_a_guard_condition(ros) -> None:
    node = ros.node('shim_wait')
    received = node.create_subscription(String, 'shim_topic', lambda _m: None, 10)
    pub = node.create_publisher(String, 'shim_topic', 10)
    guard = ros.context and node.create_guard_condition(lambda: None)
    wait_set = make_wait_set(ros.context, subscriptions=1, guard_conditions=1)

    def wait_once(timeout_ns: int) -> list[int]:
        wait_set.clear_entities()
        with received.handle, guard.handle:
            wait_set.add_subscription(received.handle)
            wait_set.add_guard_condition(guard.handle)
            wait_set.wait(timeout_ns)
            return list(wait_set.get_ready_entities('subscription'))

    assert wait_once(0) == []
    pub.publish(String(data='x'))
    ready: list[int] = []
    for _ in range(50):  # delivery inside one Context is quick; bounded all the same
        ready = wait_once(100_000_000)
        if ready:
            break
    assert ready == [received.handle.pointer]
    with received.handle:
        taken = received.handle.take_message(String, True)
    assert taken is not None
    guard.trigger()
    wait_set.clear_entities()
    with guard.handle:
        wait_set.add_guard_condition(guard.handle)
        wait_set.wait(1_000_000_000)
        assert wait_set.is_ready('guard_condition', 0)


def test_a_shared_time_source_drives_another_nodes_clock(ros) -> None:
    owner = ros.add(Node('shim_owner', context=ros.context,
                         parameter_overrides=[Parameter('use_sim_time', value=True)]))
    follower = ros.node('shim_follower')
    assert follower.get_clock().clock_type == ClockType.ROS_TIME
    share_time_source(owner, follower.get_clock())
    pub = follower.create_publisher(Clock, '/clock', 10)
    pub.publish(Clock(clock=Time(seconds=42).to_msg()))
    for _ in range(100):
        ros.executor.spin_once(timeout_sec=0.05)
        if follower.get_clock().now().nanoseconds == 42_000_000_000:
            break
    assert follower.get_clock().now().nanoseconds == 42_000_000_000
    assert rclpy.ok(context=ros.context)
