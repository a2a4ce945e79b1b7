"""Punctuality: how close to the wall clock the timed parts of the system keep.

The tests assert only what a loaded machine keeps (never early, not grossly late); these
are the figures: the relay's release lateness at a set delay, the player's wall time at
rate 1 and 2, the paced simulator's sim time against the wall clock, and a paced run of the
whole loop against the same run in lockstep.

    python bench/bench_punctuality.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'

import numpy as np
from geometry_msgs.msg import Twist
from ispace_bag.replay import Player
from ispace_bag.writer import BagWriter
from ispace_common.qos import COMMAND_QOS, SENSOR_QOS
from ispace_common.testing import RosHarness, spin_for, spin_until
from ispace_delay.delay_node import DelayNode
from ispace_sim.sim_node import SimNode
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

NS = 1_000_000_000


def _image_bytes(i: int) -> bytes:
    msg = Image(height=240, width=320, encoding='bgr8', step=960)
    msg.data = np.random.default_rng(i).integers(0, 256, 240 * 320 * 3, np.uint8).tobytes()
    return serialize_message(msg)


def relay_lateness(kind: str, threaded: bool, *, delay: float = 0.1, count: int = 60,
                   period: float = 0.02) -> list[float]:
    """Release lateness [s] beyond ``delay`` of ``count`` messages through one relay."""
    h = RosHarness()
    try:
        msg_type, qos = (Twist, COMMAND_QOS) if kind == 'twist' else (Image, SENSOR_QOS)
        h.add(DelayNode(context=h.context, parameter_overrides=[
            Parameter('input_topic', value='in'), Parameter('output_topic', value='out'),
            Parameter('delay', value=delay), Parameter('input_thread', value=threaded)]))
        probe = h.add(Node('probe', context=h.context))
        pub = probe.create_publisher(msg_type, 'in', qos)
        arrived: list[int] = []
        sub = probe.create_subscription(
            msg_type, 'out', lambda _m, info: arrived.append(info['received_timestamp']), qos,
            raw=True)
        assert spin_until(h.executor, lambda: pub.get_subscription_count() > 0
                          and sub.get_publisher_count() > 0, 5.0)
        msgs = [serialize_message(Twist()) if kind == 'twist' else _image_bytes(i)
                for i in range(count)]
        sent = []
        for m in msgs:
            sent.append(time.time_ns())
            pub.publish(m)
            spin_for(h.executor, period, step=0.002)
        spin_until(h.executor, lambda: len(arrived) >= count, 10.0)
        return [(a - s) / NS - delay for s, a in zip(sent, arrived, strict=False)]
    finally:
        h.close()


def player_walls(tmp: Path) -> dict[float, float]:
    """Wall time [s] of playing a 1 s bag of 21 Twists at rate 1 and at rate 2."""
    bag = BagWriter(tmp / 'bag', 'mcap')
    bag.add_topic('/a', 'geometry_msgs/msg/Twist', offered=[COMMAND_QOS])
    for i in range(21):
        bag.write('/a', 1000 * NS + round(i * 0.05 * NS), serialize_message(Twist()))
    path = bag.close()
    walls = {}
    for rate in (1.0, 2.0):
        h = RosHarness()
        try:
            player = h.add(Player(path, rate=rate, context=h.context))
            t = time.monotonic()
            player.start()
            assert spin_until(h.executor, player.finished.is_set, 10.0)
            walls[rate] = time.monotonic() - t
        finally:
            h.close()
    return walls


def sim_pacing(seconds: float = 3.0) -> float:
    """Sim time over wall time of a real_time_factor 1 simulator over ``seconds``."""
    h = RosHarness()
    try:
        sim = h.add(SimNode(context=h.context, parameter_overrides=[
            Parameter('world', value='default'), Parameter('real_time_factor', value=1.0)]))
        wall0, sim0 = time.monotonic(), sim.sim.time
        spin_until(h.executor, lambda: time.monotonic() - wall0 >= seconds, seconds + 1)
        return (sim.sim.time - sim0) / (time.monotonic() - wall0)
    finally:
        h.close()


def paced_against_lockstep(tmp: Path) -> tuple[float, float]:
    """Max error [cm] of a short paced run and of the same run in lockstep."""
    from ispace_bringup.system import RunConfig, run

    kw = dict(world='default', uplink_delay=0.15, downlink_delay=0.15, jitter=0.05, seed=7,
              time_limit=30.0, goal=(2.0, 0.3), start=(0.45, 0.45, 0.0))
    lock = run(RunConfig(out=tmp / 'lock', **kw), log=lambda _: None)  # type: ignore[arg-type]
    paced = run(RunConfig(out=tmp / 'paced', realtime=True, **kw),  # type: ignore[arg-type]
                log=lambda _: None)
    return float(paced['max_error_cm']), float(lock['max_error_cm'])


def _ms(values: list[float], q: float) -> str:
    return f'{np.quantile(values, q) * 1e3:.2f}'


def main() -> None:
    """Measure each figure ``--repeats`` times and print Markdown tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeats', type=int, default=3)
    args = ap.parse_args()
    print('| relay, delay 0.1 s | input | lateness median [ms] | p90 [ms] | max [ms] |')
    print('|---|---|---|---|---|')
    for kind in ('twist', 'image'):
        for threaded in (True, False):
            late: list[float] = []
            for _ in range(args.repeats):
                late += relay_lateness(kind, threaded)
            print(f'| {kind} | {"thread" if threaded else "executor"} | {_ms(late, 0.5)} | '
                  f'{_ms(late, 0.9)} | {_ms(late, 1.0)} |')
    with tempfile.TemporaryDirectory() as tmp:
        walls = [player_walls(Path(tmp) / f'p{k}') for k in range(args.repeats)]
        ratios = [sim_pacing() for _ in range(args.repeats)]
        errors = [paced_against_lockstep(Path(tmp) / f'r{k}') for k in range(args.repeats)]
    print('\n| figure | median | worst |\n|---|---|---|')
    for rate in (1.0, 2.0):
        w = [x[rate] for x in walls]
        print(f'| player wall time of a 1 s bag at rate {rate:g} [s] | '
              f'{statistics.median(w):.3f} | {max(w):.3f} |')
    print(f'| simulator at real_time_factor 1: sim / wall | {statistics.median(ratios):.4f} '
          f'| {min(ratios):.4f} |')
    diffs = [abs(p - lk) for p, lk in errors]
    print(f'| paced run max error minus lockstep [cm] ({errors[0][1]:.2f} cm lockstep) | '
          f'{statistics.median(diffs):.2f} | {max(diffs):.2f} |')


if __name__ == '__main__':
    main()
