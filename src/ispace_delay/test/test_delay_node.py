"""The relay in-process with real rclpy: timing in ROS time, bytes untouched, drops, params."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, Vector3
from ispace_common.params import ParameterError
from ispace_common.qos import COMMAND_QOS, SENSOR_QOS
from ispace_common.testing import spin_until
from ispace_delay.delay_node import DelayNode
from ispace_delay.link import Link, LinkConfig
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image


def make_relay(ros, **params) -> DelayNode:
    params.setdefault('input_topic', 'in')
    params.setdefault('output_topic', 'out')
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(DelayNode(context=ros.context, parameter_overrides=overrides))


class Probe:
    """A test node that publishes on ``in`` and records raw bytes and ROS times from ``out``."""

    def __init__(self, ros, msg_type: type, qos=COMMAND_QOS) -> None:
        self.ros = ros
        self.node = ros.node('probe')
        self.pub = self.node.create_publisher(msg_type, 'in', qos)
        self.received: list[tuple[int, bytes]] = []  # (ROS time [ns], CDR bytes)
        # DDS reception times [ns of system time]: when the relay's copy arrived, before this
        # probe's executor got round to it
        self.arrived: list[int] = []
        self.sub = self.node.create_subscription(msg_type, 'out', self._on_out, qos, raw=True)

    def _on_out(self, raw: bytes, info: dict) -> None:
        self.received.append((self.now(), raw))
        self.arrived.append(info['received_timestamp'])

    def now(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def connect(self, relay: DelayNode) -> None:
        ok = spin_until(
            self.ros.executor,
            lambda: self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0,
            timeout=5.0,
        )
        assert ok, 'relay did not connect'

    def send(self, msgs: list, period: float) -> list[int]:
        """Publish ``msgs`` every ``period`` [s] of wall time; return the send ROS times."""
        sent = []
        for m in msgs:
            sent.append(self.now())
            self.pub.publish(m)
            spin_until(self.ros.executor, lambda: False, timeout=period, step=0.002)
        return sent


def twist(i: int) -> Twist:
    return Twist(linear=Vector3(x=float(i), y=0.5), angular=Vector3(z=-0.25 * i))


def image(i: int) -> Image:
    rng = np.random.default_rng(i)
    msg = Image(height=240, width=320, encoding='bgr8', step=960, is_bigendian=0)
    msg.header.frame_id = 'camera'
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1000 + i, 123_456_789
    msg.data = rng.integers(0, 256, 240 * 320 * 3, dtype=np.uint8).tobytes()
    return msg


@pytest.mark.parametrize(
    'kind, make, qos, count, period, delay, threaded',
    [
        ('twist', twist, COMMAND_QOS, 30, 0.01, 0.1, True),
        ('image', image, SENSOR_QOS, 12, 0.03, 0.05, True),
        ('twist', twist, COMMAND_QOS, 30, 0.01, 0.1, False),  # the path lockstep runs use
    ],
)
def test_relayed_with_the_set_delay_and_bytes_untouched(
    ros, kind, make, qos, count, period, delay, threaded
) -> None:
    msg_type = Twist if kind == 'twist' else Image
    # message_type detected from the graph; input on its own thread or in the executor
    relay = make_relay(ros, delay=delay, input_thread=threaded)
    probe = Probe(ros, msg_type, qos)
    probe.connect(relay)
    # published as CDR bytes, so the exact bytes (CDR padding too) are known
    msgs = [serialize_message(make(i)) for i in range(count)]
    sent = probe.send(msgs, period)
    assert spin_until(ros.executor, lambda: len(probe.received) >= count, timeout=10.0)
    assert [raw for _, raw in probe.received] == msgs  # the very bytes, padding included
    # Held for the delay and never released early (arrival = DDS reception at the probe),
    # whatever the machine does. How close to the delay it is released is a speed figure
    # (bench/bench_delay.py); here only a bound that a loaded machine keeps: a relay that
    # waited a second delay, or polled coarsely, would still fail it.
    lags = np.array([(t - s) * 1e-9 for s, t in zip(sent, probe.arrived, strict=True)])
    assert lags.min() >= delay, lags
    assert np.median(lags - delay) < min(delay / 2, 0.04), lags
    if kind == 'image':
        stamps = [deserialize_message(raw, Image).header.stamp for _, raw in probe.received]
        expected = [(1000 + i, 123_456_789) for i in range(count)]
        assert [(s.sec, s.nanosec) for s in stamps] == expected
        # a best-effort source is mirrored, not upgraded
        info = probe.node.get_publishers_info_by_topic('out')
        assert [i.qos_profile.reliability for i in info] == [ReliabilityPolicy.BEST_EFFORT]


def test_drops_counted_in_diagnostics(ros) -> None:
    relay = make_relay(ros, loss=0.3, seed=5, message_type='geometry_msgs/msg/Twist',
                       diagnostics_period=0.1)
    probe = Probe(ros, Twist)
    reports: list[DiagnosticArray] = []
    probe.node.create_subscription(DiagnosticArray, 'diagnostics', reports.append, 10)
    probe.connect(relay)
    n = 60
    link = Link(LinkConfig(loss=0.3), seed=5)
    expected_lost = sum(1 for i in range(n) if not link.send(i * 0.001, 1).releases)
    assert 5 < expected_lost < 35

    def values() -> dict[str, str]:
        return {kv.key: kv.value for kv in reports[-1].status[0].values} if reports else {}

    probe.send([twist(i) for i in range(n)], 0.001)
    assert spin_until(ros.executor, lambda: values().get('in') == str(n), timeout=5.0)
    v = values()
    assert v['dropped_loss'] == str(expected_lost) and v['dropped'] == str(expected_lost)
    assert v['out'] == str(n - expected_lost) == str(len(probe.received))
    assert float(v['delay_p99']) < 0.1 and v['message_type'] == 'geometry_msgs/msg/Twist'
    assert reports[-1].status[0].name == relay.get_fully_qualified_name()


def test_parameter_change_applies_without_restart_and_keeps_the_queue(ros) -> None:
    relay = make_relay(ros, delay=0.4)
    probe = Probe(ros, Twist)
    probe.connect(relay)
    t_first = probe.send([twist(1)], 0.0)[0]
    assert spin_until(ros.executor, lambda: relay.stats()['in'] == 1, timeout=2.0)
    result = relay.set_parameters([Parameter('delay', value=0.05)])[0]
    assert result.successful
    t_second = probe.send([twist(2)], 0.0)[0]
    assert spin_until(ros.executor, lambda: relay.stats()['in'] == 2, timeout=2.0)
    assert spin_until(ros.executor, lambda: len(probe.received) >= 2, timeout=3.0)
    (t2, raw2), (t1, raw1) = probe.received  # the second overtakes the queued first
    assert deserialize_message(raw2, Twist) == twist(2)
    assert deserialize_message(raw1, Twist) == twist(1)
    # Lower bounds exact (never early); upper bounds those a loaded machine keeps.
    assert 0.05 <= (t2 - t_second) * 1e-9 < 0.35
    assert 0.4 <= (t1 - t_first) * 1e-9 < 0.75


def test_bad_parameters_refused_at_start_and_on_change(ros, tmp_path: Path) -> None:
    for name, value in [('jitter', -1.0), ('distribution', 'gauss'), ('loss_model', 'bursty'),
                        ('trace_file', str(tmp_path / 'none.txt')), ('message_type', 'no/Such'),
                        ('output_topic', 'in')]:
        with pytest.raises(ParameterError, match=name):
            make_relay(ros, **{name: value})
    relay = make_relay(ros, delay=0.1)
    for name, value in [('loss', 1.5), ('distribution', 'gauss'), ('delay', float('nan')),
                        ('trace_file', str(tmp_path / 'none.txt'))]:
        result = relay.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and name in result.reason, (name, result.reason)
    result = relay.set_parameters_atomically(
        [Parameter('preserve_order', value=True), Parameter('reorder', value=0.5)])
    assert not result.successful and 'reorder' in result.reason
    assert relay.get_parameter('delay').value == 0.1
    assert relay.get_parameter('reorder').value == 0.0


def test_releases_follow_sim_time(ros) -> None:
    relay = make_relay(ros, delay=0.5, use_sim_time=True, message_type='geometry_msgs/msg/Twist')
    probe = Probe(ros, Twist)
    clock_pub = probe.node.create_publisher(Clock, '/clock', 10)

    def set_clock(t: float) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = int(t), round((t % 1) * 1e9)
        clock_pub.publish(msg)

    def relay_time() -> float:
        return relay.get_clock().now().nanoseconds * 1e-9

    probe.connect(relay)
    set_clock(100.0)
    assert spin_until(ros.executor, lambda: abs(relay_time() - 100.0) < 1e-9, timeout=3.0)
    probe.pub.publish(twist(7))
    assert spin_until(ros.executor, lambda: relay.stats()['in'] == 1, timeout=3.0)
    for t in (100.1, 100.2, 100.3, 100.499):  # wall time passes, sim time not enough
        set_clock(t)
        spin_until(ros.executor, lambda: False, timeout=0.05)
        assert not probe.received, t
    set_clock(100.5)
    assert spin_until(ros.executor, lambda: bool(probe.received), timeout=2.0)
    assert deserialize_message(probe.received[0][1], Twist) == twist(7)


def test_known_type_reconnects_to_a_later_best_effort_publisher(ros) -> None:
    """With message_type given the relay starts reliable; a best-effort source appears later."""
    relay = make_relay(ros, message_type='sensor_msgs/msg/Image')
    assert relay.qos == (True, False)  # unknown publishers: reliable, volatile
    probe = Probe(ros, Image, SENSOR_QOS)
    probe.connect(relay)
    assert relay.qos == (False, False)
    raw = serialize_message(image(3))
    probe.pub.publish(raw)
    assert spin_until(ros.executor, lambda: bool(probe.received), timeout=3.0)
    assert probe.received[0][1] == raw


def test_sim_time_release_is_on_the_due_tick_not_the_next(ros) -> None:
    """With /clock every 10 ms a copy due at a tick goes out at that tick (no tick late)."""
    from ispace_common.conversions import sec_to_stamp, stamp_to_sec
    from rosgraph_msgs.msg import Clock as ClockMsg
    from std_msgs.msg import Header

    sim_time = [Parameter('use_sim_time', value=True)]
    clock_pub = ros.node('clock').create_publisher(ClockMsg, '/clock', 10)
    src = ros.node('src', parameter_overrides=sim_time)
    pub = src.create_publisher(Header, 'tick_in', 10)
    relay = ros.add(DelayNode(context=ros.context, parameter_overrides=[
        *sim_time, Parameter('input_topic', value='tick_in'),
        Parameter('output_topic', value='tick_out'),
        Parameter('message_type', value='std_msgs/msg/Header'), Parameter('delay', value=0.3)]))
    sink = ros.node('sink', parameter_overrides=sim_time)
    got: list[float] = []
    sink.create_subscription(
        Header, 'tick_out',
        lambda m: got.append(sink.get_clock().now().nanoseconds * 1e-9 - stamp_to_sec(m.stamp)),
        10)
    sent: list[int] = []  # the ticks a copy went in at
    for k in range(100):
        stamp = sec_to_stamp(k * 0.01)
        tick = stamp.sec * 10**9 + stamp.nanosec  # [ns]
        clock_pub.publish(ClockMsg(clock=stamp))
        due = sum(1 for j in sent if j + 30 <= k)
        # every node on this tick, and every copy due by it out, before the next tick (not
        # a wall-clock spin: a loaded machine only takes longer)
        assert spin_until(ros.executor, lambda due=due, tick=tick: len(got) >= due and all(
            n.get_clock().now().nanoseconds == tick for n in (src, relay, sink)), 10.0), (
            k, due, len(got))
        if k % 10 == 3:
            pub.publish(Header(stamp=src.get_clock().now().to_msg()))
            sent.append(k)
            assert spin_until(ros.executor, lambda: relay.stats()['in'] >= len(sent), 10.0)
    assert len(got) == 7  # the copies of ticks 3 to 63, due at 33 to 93
    assert got == pytest.approx([0.3] * len(got), abs=1e-6)


def test_an_idle_relay_has_no_timer_armed(ros) -> None:
    """Rclpy timers are periodic: once the queue is empty the release timer must be off."""
    relay = make_relay(ros, delay=0.05, message_type='geometry_msgs/msg/Twist')
    probe = Probe(ros, Twist)
    probe.connect(relay)
    probe.send([twist(i) for i in range(5)], 0.003)
    assert spin_until(ros.executor, lambda: len(probe.received) == 5, timeout=3.0)
    assert relay.stats()['queued'] == 0 and relay._timer.is_canceled()


def test_recent_figures_follow_a_live_change_of_the_link(ros) -> None:
    relay = make_relay(ros, delay=0.0, message_type='geometry_msgs/msg/Twist')
    probe = Probe(ros, Twist)
    probe.connect(relay)
    assert relay.stats()['recent_delay_p50'] is None and relay.stats()['recent_loss'] is None
    probe.send([twist(i) for i in range(20)], 0.002)
    assert spin_until(ros.executor, lambda: len(probe.received) == 20, timeout=5.0)
    assert relay.stats()['recent_loss'] == 0.0 and relay.stats()['recent_in'] == 20
    assert relay.set_parameters([Parameter('delay', value=0.2),
                                 Parameter('loss', value=1.0)])[0].successful
    probe.send([twist(i) for i in range(20)], 0.002)
    stats = relay.stats()
    # the 40 of the window: the first 20 all through, the last 20 all lost
    assert stats['recent_in'] == 40 and stats['recent_loss'] == pytest.approx(0.5)
    assert relay.set_parameters([Parameter('loss', value=0.0)])[0].successful
    probe.send([twist(i) for i in range(40)], 0.002)
    assert spin_until(ros.executor, lambda: len(probe.received) == 60, timeout=5.0)
    # the median of the window is now a delayed copy's: at least the new delay, at once
    assert relay.stats()['recent_delay_p50'] >= 0.2


@pytest.mark.parametrize('threaded', [True, False])
def test_deactivated_it_forwards_nothing_and_discards_what_it_held(ros, threaded) -> None:
    relay = make_relay(ros, delay=0.5, input_thread=threaded, autostart=False)
    probe = Probe(ros, Twist)
    probe.connect(relay)
    probe.send([twist(i) for i in range(5)], 0.01)  # before activation: discarded
    assert spin_until(ros.executor, lambda: relay.stats()['inactive_discarded'] == 5, 5.0)
    relay.bring_up()
    probe.send([twist(i) for i in range(3)], 0.01)  # held for 0.5 s
    assert spin_until(ros.executor, lambda: relay.stats()['queued'] == 3, 5.0)
    relay.trigger_deactivate()
    stats = relay.stats()
    assert (stats['queued'], stats['inactive_discarded'], stats['dropped']) == (0, 8, 0)
    spin_until(ros.executor, lambda: bool(probe.received), timeout=1.0)
    assert probe.received == []  # never released, though their delay passed
    relay.trigger_activate()
    probe.send([twist(9)], 0.0)
    assert spin_until(ros.executor, lambda: len(probe.received) == 1, 5.0)
    assert deserialize_message(probe.received[0][1], Twist) == twist(9)
