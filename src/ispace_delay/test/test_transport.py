"""The relay's transport with real rclpy: another ROS domain on each side, the input thread."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading

import pytest
import rclpy
from geometry_msgs.msg import Twist, Vector3
from ispace_common.qos import COMMAND_QOS
from ispace_common.testing import spin_for, spin_until
from ispace_delay.delay_node import DelayNode
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

pytestmark = pytest.mark.host


def twist(i: int) -> Twist:
    return Twist(linear=Vector3(x=float(i), y=0.5), angular=Vector3(z=-0.25 * i))


BRIDGE = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import String
    from ispace_delay.delay_node import DelayNode

    a, b, c = (int(x) for x in sys.argv[1:4])
    ctx = {d: Context() for d in (a, c)}
    for d, context in ctx.items():
        rclpy.init(context=context, domain_id=d)
    def relay(context, name, **p):
        over = [Parameter(k, value=v) for k, v in p.items()]
        return DelayNode(name, context=context, parameter_overrides=over)
    # domain a -> (relay on a, output on b) -> b -> (relay on c, input on b) -> c
    r1 = relay(ctx[a], 'up', input_topic='x', output_topic='x', output_domain=b,
               message_type='std_msgs/msg/String', delay=0.1)
    r2 = relay(ctx[c], 'down', input_topic='x', output_topic='y', input_domain=b,
               message_type='std_msgs/msg/String', delay=0.1)
    src = Node('src', context=ctx[a])
    dst = Node('dst', context=ctx[c])
    pub = src.create_publisher(String, 'x', 10)
    got = []
    dst.create_subscription(String, 'y', lambda m: got.append((time.monotonic(), m.data)), 10)
    leak = []
    dst.create_subscription(String, 'x', leak.append, 10)  # domain c never sees 'x'
    exe = []
    for context, nodes in ((ctx[a], (r1, src)), (ctx[c], (r2, dst))):
        e = SingleThreadedExecutor(context=context)
        for n in nodes:
            e.add_node(n)
        exe.append(e)
    deadline = time.monotonic() + 20
    sent = {}
    i = 0
    while time.monotonic() < deadline and len(got) < 3:
        sent[str(i)] = time.monotonic()
        pub.publish(String(data=str(i)))
        i += 1
        end = time.monotonic() + 0.1
        while time.monotonic() < end:
            for e in exe:
                e.spin_once(timeout_sec=0.005)
    lags = [t - sent[d] for t, d in got]
    print('received', len(got), 'leaked', len(leak), 'min_lag', min(lags) if lags else None)
    for r in (r1, r2):
        r.destroy_node()
    for context in ctx.values():
        rclpy.try_shutdown(context=context)
""")


def test_bridges_two_domains() -> None:
    """Two relays chained across three domains (needs discovery, hence a subprocess)."""
    base = 150 + (os.getpid() % 25) * 3  # private ids, unlikely to meet another test run
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(base))
    out = subprocess.run(
        [sys.executable, '-c', BRIDGE, str(base), str(base + 1), str(base + 2)],
        env=env, capture_output=True, text=True, timeout=45,
    )
    line = [x for x in out.stdout.splitlines() if x.startswith('received')]
    assert line, out.stdout + out.stderr
    words = line[0].split()
    assert int(words[1]) >= 3 and words[3] == '0', line
    assert float(words[5]) >= 0.2  # both relays' delays


@pytest.mark.parametrize('threaded', [True, False])
def test_the_input_thread_relays_while_the_executor_is_idle_and_stops_with_the_node(
    threaded: bool,
) -> None:
    """``input_thread``: a zero-delay copy goes out while no executor spins the relay.

    destroy_node ends that thread. Without it, nothing moves.
    """
    context = Context()
    rclpy.init(context=context)
    relay = DelayNode('threaded_relay', context=context, parameter_overrides=[
        Parameter('input_topic', value='in'), Parameter('output_topic', value='out'),
        Parameter('message_type', value='geometry_msgs/msg/Twist'),
        Parameter('input_thread', value=threaded)])
    probe = Node('probe', context=context)
    pub = probe.create_publisher(Twist, 'in', COMMAND_QOS)
    got: list[bytes] = []
    probe.create_subscription(Twist, 'out', got.append, COMMAND_QOS, raw=True)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)  # the relay is in no executor
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0
                          and probe.count_publishers('out') > 0, timeout=5.0)
        sent = [serialize_message(twist(i)) for i in range(5)]
        for raw in sent:
            pub.publish(raw)
        if threaded:
            assert spin_until(executor, lambda: len(got) >= 5, timeout=5.0), got
            assert got == sent
        else:
            spin_for(executor, 0.3)
            assert got == []
    finally:
        executor.shutdown()
        probe.destroy_node()
        relay.destroy_node()
        rclpy.try_shutdown(context=context)
    alive = [t.name for t in threading.enumerate() if t.name == 'threaded_relay_input']
    assert alive == [], alive
