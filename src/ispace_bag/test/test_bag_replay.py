"""Player: bytes and counts, rate, loop, filters, remaps, start offset, /clock, latched QoS."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from geometry_msgs.msg import Twist
from ispace_bag.bag import BagError
from ispace_bag.qos import qos_to_bag
from ispace_bag.replay import Player, parse_remaps
from ispace_bag.writer import BagWriter
from ispace_common.qos import COMMAND_QOS, LATCHED_QOS
from ispace_common.testing import spin_for, spin_until
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_msgs.msg import String

T0 = 1_000_000_000_000  # [ns] bag start: 1000 s
NS = 1_000_000_000


def _twist(x: float) -> bytes:
    msg = Twist()
    msg.linear.x = x
    return serialize_message(msg)


def make_bag(path: Path, span: float = 1.0, n: int = 21, storage: str = 'mcap') -> Path:
    """``n`` Twists on /a and /b evenly over ``span`` [s] from 1000 s, a latched grid first.

    Strings of growing length go on /text, so byte counts differ per message.
    """
    bag = BagWriter(path, storage)
    bag.add_topic('/a', 'geometry_msgs/msg/Twist', offered=[COMMAND_QOS])
    bag.add_topic('/b', 'geometry_msgs/msg/Twist', offered=[COMMAND_QOS])
    bag.add_topic('/text', 'std_msgs/msg/String', offered=[COMMAND_QOS])
    bag.add_topic('/grid', 'nav_msgs/msg/OccupancyGrid', offered=[qos_to_bag(LATCHED_QOS)])
    grid = OccupancyGrid()
    grid.info.width, grid.info.height = 2, 2
    grid.data = [0, 100, 100, 0]
    bag.write('/grid', T0, serialize_message(grid))
    for i in range(n):
        t = T0 + round(i * span / (n - 1) * NS)
        bag.write('/a', t, _twist(float(i)))
        bag.write('/b', t, _twist(-float(i)))
        bag.write('/text', t, serialize_message(String(data='x' * (i + 1))))
    return bag.close()


class Sink:
    """Raw subscriptions on some topics of a helper node, arrival times kept."""

    def __init__(self, ros, topics: dict[str, type], qos=COMMAND_QOS) -> None:
        self.node = ros.node('sink')
        self.raw: dict[str, list[bytes]] = {t: [] for t in topics}
        self.times: dict[str, list[float]] = {t: [] for t in topics}
        for topic, cls in topics.items():
            self.node.create_subscription(cls, topic, self._cb(topic), qos, raw=True)

    def _cb(self, topic: str):
        def cb(data: bytes) -> None:
            self.raw[topic].append(data)
            self.times[topic].append(time.monotonic())
        return cb

    def count(self, topic: str) -> int:
        return len(self.raw[topic])


def _play(ros, player: Player, sink: Sink, timeout: float = 10.0) -> float:
    """Start ``player`` once ``sink`` is matched; :returns: wall time of the playback [s]."""
    ros.add(player)
    assert spin_until(ros.executor, lambda: all(
        player.count_subscribers(player.output_topic(t)) > 0 for t in player.topics
        if player.output_topic(t) in sink.raw), 5.0)
    spin_for(ros.executor, 0.2)  # the subscriptions' side of the match, too
    t = time.monotonic()
    player.start()
    assert spin_until(ros.executor, player.finished.is_set, timeout)
    wall = time.monotonic() - t
    spin_for(ros.executor, 0.1)  # the last deliveries
    return wall


def test_replay_publishes_the_recorded_bytes(ros, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / 'bag', span=0.3, n=11)
    sink = Sink(ros, {'/a': Twist, '/text': String})
    player = Player(bag, context=ros.context)
    _play(ros, player, sink)
    assert player.error is None
    assert player.published == {'/a': 11, '/b': 11, '/text': 11, '/grid': 1}
    assert sink.raw['/a'] == [_twist(float(i)) for i in range(11)]
    assert sink.raw['/text'] == [serialize_message(String(data='x' * (i + 1)))
                                 for i in range(11)]
    assert sum(map(len, sink.raw['/text'])) == sum(
        len(serialize_message(String(data='x' * (i + 1)))) for i in range(11))
    # the latched grid stays latched: a late subscriber still gets it
    late: list[OccupancyGrid] = []
    sink.node.create_subscription(OccupancyGrid, '/grid', late.append, LATCHED_QOS)
    assert spin_until(ros.executor, lambda: len(late) == 1, 5.0)
    assert list(late[0].data) == [0, 100, 100, 0]


@pytest.mark.host
def test_rate_two_halves_the_wall_time(ros, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / 'bag', span=1.0, n=21)
    sink = Sink(ros, {'/a': Twist})
    walls = {}
    for rate in (1.0, 2.0):
        player = Player(bag, rate=rate, topics=['/a'], context=ros.context,
                        node_name=f'player_{int(rate)}')
        sink.raw['/a'].clear()
        walls[rate] = _play(ros, player, sink)  # first to last message on the player's side
        assert sink.raw['/a'] == [_twist(float(i)) for i in range(21)]
    # Paced from the first message: never early (less a clock tick), late only as much as a
    # loaded machine makes it; rate 2 takes clearly less time than rate 1.
    assert 0.99 <= walls[1.0] < 1.5, walls
    assert 0.49 <= walls[2.0] < 1.0, walls
    assert walls[2.0] < 0.8 * walls[1.0], walls


def test_loop_restarts_until_stopped(ros, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / 'bag', span=0.2, n=5)
    sink = Sink(ros, {'/a': Twist})
    player = ros.add(Player(bag, loop=True, topics=['/a'], context=ros.context))
    assert spin_until(ros.executor, lambda: player.count_subscribers('/a') > 0, 5.0)
    player.start()
    assert spin_until(ros.executor, lambda: sink.count('/a') >= 13, 5.0)
    assert not player.finished.is_set() and player.loops_done >= 2
    player.stop()
    assert player.finished.is_set()
    assert sink.raw['/a'][:10] == [_twist(float(i)) for i in range(5)] * 2


def test_topic_filters_remaps_and_offset(ros, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / 'bag', span=0.4, n=9)
    sink = Sink(ros, {'/a': Twist, '/b': Twist, '/text': String, '/renamed': Twist})
    player = Player(bag, topics=['a', '/b'], exclude=['^/a$'],
                    remap=parse_remaps(['b:=/renamed']), start_offset=0.2,
                    context=ros.context)
    assert player.topics == ['/b']
    _play(ros, player, sink)
    assert sink.count('/a') == 0 and sink.count('/b') == 0 and sink.count('/text') == 0
    # offset 0.2 s of 0.4 s: messages 4..8
    assert sink.raw['/renamed'] == [_twist(-float(i)) for i in range(4, 9)]
    exclude_only = Player(bag, exclude=['text', 'grid'], context=ros.context,
                          node_name='player2')
    assert exclude_only.topics == ['/a', '/b']
    exclude_only.destroy_node()


def test_clock_drives_a_sim_time_node(ros, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / 'bag', span=0.5, n=11)
    sim_node = ros.node('sim_time_node', parameter_overrides=[
        Parameter('use_sim_time', value=True)])
    seen: list[int] = []
    sim_node.create_subscription(
        Twist, '/a', lambda _: seen.append(sim_node.get_clock().now().nanoseconds),
        COMMAND_QOS)
    # A quarter of the recorded pace: the player's thread publishes by the wall clock, and the
    # executor that takes the messages may be starved for a while on a busy machine.
    player = ros.add(Player(bag, topics=['/a'], clock_hz=100.0, rate=0.25,
                            context=ros.context))
    assert spin_until(ros.executor, lambda: player.count_subscribers('/clock') > 0
                      and player.count_subscribers('/a') > 0, 5.0)
    spin_for(ros.executor, 0.2)
    assert sim_node.get_clock().now().nanoseconds == 0
    player.start()
    assert spin_until(ros.executor, player.finished.is_set, 10.0)
    spin_for(ros.executor, 0.1)
    assert player.clock_ticks >= 10  # 100 Hz over 2 s; late ticks are skipped under load
    now = sim_node.get_clock().now().nanoseconds
    assert T0 + 0.4 * NS <= now <= T0 + 0.6 * NS
    assert len(seen) == 11 and seen == sorted(seen)
    # The messages arrive when the sim clock is near their bag times: the clock never runs
    # past the bag's end, and it moved between the first message and the last. /clock and
    # /a are two topics, so a loaded machine may deliver either first: a message can see
    # the clock a few ticks behind or ahead of its own time, no more.
    assert T0 - 0.02 * NS <= seen[0] and seen[-1] <= T0 + 0.6 * NS, seen
    assert seen[-1] - seen[0] >= 0.25 * NS, seen
    lags = sorted(t - (T0 + round(i * 0.05 * NS)) for i, t in enumerate(seen))
    assert abs(lags[5]) < 0.1 * NS, lags


def test_bad_arguments_are_refused(ros, tmp_path: Path) -> None:
    bag = make_bag(tmp_path / 'bag', span=0.1, n=2)
    for kwargs, text in (({'rate': 0.0}, 'rate'), ({'start_offset': -1.0}, 'offset'),
                         ({'clock_hz': 0.0}, 'clock'), ({'exclude': ['(']}, 'regular')):
        with pytest.raises(BagError, match=text):
            Player(bag, context=ros.context, **kwargs)
    with pytest.raises(BagError, match='old:=new'):
        parse_remaps(['a=b'])
    with pytest.raises(BagError, match='does not exist'):
        Player(tmp_path / 'missing', context=ros.context)
