"""Garbage bytes through the relay: passed on untouched, and the relay keeps relaying."""

from __future__ import annotations

from geometry_msgs.msg import Twist
from ispace_common.fuzzing import FuzzStats, byte_cases
from ispace_common.testing import spin_until
from ispace_delay.delay_node import DelayNode
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

N_BYTES = 2000
BATCH = 8  # within the output's history depth


def test_byte_level_cases_pass_through_untouched(ros) -> None:
    relay = ros.add(DelayNode(context=ros.context, parameter_overrides=[
        Parameter('message_type', value='geometry_msgs/msg/Twist'),
        Parameter('input_thread', value=False)]))
    got: list[bytes] = []
    ros.node('listener').create_subscription(Twist, 'output', got.append, 10, raw=True)
    assert spin_until(ros.executor, lambda: relay._transport.pub is not None
                      and relay._transport.pub.get_subscription_count() > 0, 5.0)
    base = Twist()
    base.linear.x = 0.2
    cases = [raw for _, raw in byte_cases(serialize_message(base), N_BYTES, seed=50)]
    sent = [raw for raw in cases if raw]  # DDS carries no empty sample
    stats = FuzzStats()
    refused = relay.guard.counts
    key = ('/output', 'unpublishable')  # bytes beyond a bounded type's size: DDS refuses them
    for i in range(0, len(sent), BATCH):
        batch = sent[i:i + BATCH]
        stats.timed(relay._accept, batch)
        done = i + len(batch)
        assert spin_until(ros.executor, lambda n=done: len(got) + refused[key] >= n, 5.0), i
    stats.sample_rss()
    assert not stats.problems(), stats.problems()
    assert 0 < refused[key] < len(sent) // 4 and len(got) + refused[key] == len(sent)
    rest = iter(sent)
    assert all(any(raw == s for s in rest) for raw in got)  # the very bytes, in order
    assert relay.stats()['in'] == len(sent) and relay.stats()['out'] == len(got)
    good = serialize_message(base)
    relay._accept([good])
    assert spin_until(ros.executor, lambda: got[-1] == good, 3.0)
