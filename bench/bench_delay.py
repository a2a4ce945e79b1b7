"""Delay relay: throughput and added latency of a zero-delay relay, in one run.

Two relay processes (the real ``ispace-delay`` entry point, one per stream) on a private ROS
domain with localhost discovery; this process publishes 320x240 bgr8 images at 100 Hz and
Twists at 1 kHz from one Context, and a second Context (a separate DDS participant, so a real
transport hop like the one into the relay) subscribes to both the source and the relayed
topics. The added latency of a message is (DDS reception time of the relayed copy) - (DDS
reception time of the direct copy), both on the receiving Context: what putting the relay in
the path costs (one more hop, take, schedule, publish), independent of this script's own
Python overhead and of its publisher's timing.

Usage: ``.venv/bin/python bench/bench_delay.py [--seconds 10]``
"""

from __future__ import annotations

import argparse
import os
import shutil
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

DOMAIN = 200 + os.getpid() % 30  # private, so that nobody else's graph is in the way
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from ispace_common.qos import COMMAND_QOS, SENSOR_QOS  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

MEDIAN_TARGET = 1e-3  # [s]
P99_TARGET = 5e-3  # [s]
STALL = 5e-3  # [s] publisher lateness beyond which missed slots are skipped, not burst
STREAMS = (  # name, type, QoS, rate [Hz]
    ('image', Image, SENSOR_QOS, 100.0),
    ('twist', Twist, COMMAND_QOS, 1000.0),
)


def template(kind: str) -> bytearray:
    """CDR bytes of one message; its sequence number goes in bytes 4:8 (stamp.sec / x)."""
    if kind == 'image':
        msg = Image(height=240, width=320, encoding='bgr8', step=960)
        msg.header.frame_id = 'camera'
        msg.data = np.random.default_rng(0).integers(0, 256, 230_400, np.uint8).tobytes()
    else:
        msg = Twist()
    return bytearray(serialize_message(msg))


def sequence_of(raw: bytes, kind: str) -> int:
    if kind == 'image':
        return struct.unpack_from('<i', raw, 4)[0]
    return int(struct.unpack_from('<d', raw, 4)[0])


def relay_cpu(pid: int) -> float:
    """CPU time [s] (user + system) the process has used."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def start_relay(kind: str) -> subprocess.Popen:
    exe = shutil.which('ispace-delay') or str(Path(sys.executable).parent / 'ispace-delay')
    args = [exe, '--ros-args', '-r', f'__node:=relay_{kind}',
            '-p', f'input_topic:=/bench/{kind}', '-p', f'output_topic:=/bench/{kind}_out',
            '-p', 'delay:=0.0', '-p', 'diagnostics_period:=0.2', '--log-level', 'warn']
    return subprocess.Popen(args, env=dict(os.environ), stdout=subprocess.DEVNULL)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='measured duration [s]')
    parser.add_argument('--streams', default='image,twist', help='comma-separated subset')
    opts = parser.parse_args()
    global STREAMS
    STREAMS = tuple(s for s in STREAMS if s[0] in opts.streams.split(','))

    relays = [start_relay(kind) for kind, *_ in STREAMS]
    ctx_pub, ctx = Context(), Context()
    rclpy.init(context=ctx_pub)
    rclpy.init(context=ctx)
    source = Node('bench_delay_source', context=ctx_pub)
    node = Node('bench_delay_sink', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    # by stream, path ('direct' / 'relayed') and sequence number: DDS reception time [ns]
    received = {(kind, path): {} for kind, *_ in STREAMS for path in ('direct', 'relayed')}
    pubs = {}
    outs = {}
    relay_stats: dict[str, dict[str, str]] = {}  # the relays' own counters, by node name

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            relay_stats[status.name] = {kv.key: kv.value for kv in status.values}

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    for kind, msg_type, qos, _ in STREAMS:
        pubs[kind] = source.create_publisher(msg_type, f'/bench/{kind}', qos)
        # deep history: a busy moment of this script must not cost samples
        deep = QoSProfile(depth=1000 if kind == 'twist' else 200,
                          reliability=qos.reliability, durability=qos.durability)
        for path, topic in (('direct', f'/bench/{kind}'), ('relayed', f'/bench/{kind}_out')):
            store = received[(kind, path)]

            def on_msg(raw, info, store=store, kind=kind) -> None:
                store[sequence_of(raw, kind)] = (
                    info['received_timestamp'], info['source_timestamp'])

            outs[(kind, path)] = node.create_subscription(msg_type, topic, on_msg, deep, raw=True)
    try:
        deadline = time.monotonic() + 30.0
        while not all(p.get_subscription_count() >= 2 for p in pubs.values()) or not all(
            s.get_publisher_count() >= 1 for s in outs.values()
        ):
            if time.monotonic() > deadline:
                print('error: the relays did not connect within 30 s', file=sys.stderr)
                return 1
            executor.spin_once(timeout_sec=0.05)

        templates = {kind: template(kind) for kind, *_ in STREAMS}
        sent = {kind: 0 for kind, *_ in STREAMS}
        stop = threading.Event()
        late: list[float] = []  # [s] publish time - schedule, of this script's publisher

        def publish_loop() -> None:
            start = time.monotonic()
            next_at = {kind: start for kind, *_ in STREAMS}
            period = {kind: 1.0 / rate for kind, _, _, rate in STREAMS}
            while not stop.is_set():
                now = time.monotonic()
                for kind in next_at:
                    if next_at[kind] <= now:
                        buf = templates[kind]
                        n = sent[kind]
                        if kind == 'image':
                            struct.pack_into('<i', buf, 4, n)
                        else:
                            struct.pack_into('<d', buf, 4, float(n))
                        raw = bytes(buf)
                        late.append(time.monotonic() - next_at[kind])
                        pubs[kind].publish(raw)
                        sent[kind] += 1
                        next_at[kind] += period[kind]
                        if now - next_at[kind] > STALL:
                            # after a stall of this VM, skip the missed slots instead of
                            # bursting them (a burst would measure this script, not the relay)
                            next_at[kind] = now + period[kind]
                time.sleep(max(0.0, min(next_at.values()) - time.monotonic()))

        cpu0 = [relay_cpu(r.pid) for r in relays]
        thread = threading.Thread(target=publish_loop, daemon=True)
        t0 = time.monotonic()
        thread.start()
        while time.monotonic() - t0 < opts.seconds:
            executor.spin_once(timeout_sec=0.01)
        stop.set()
        thread.join()
        drain = time.monotonic() + 1.0
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.01)
        elapsed = time.monotonic() - t0 - 1.0
        cpu = [(relay_cpu(r.pid) - c) / elapsed for r, c in zip(relays, cpu0, strict=True)]
    finally:
        for relay in relays:
            relay.terminate()
        for relay in relays:
            try:
                relay.wait(timeout=5)
            except subprocess.TimeoutExpired:
                relay.kill()
        executor.shutdown()
        node.destroy_node()
        source.destroy_node()
        rclpy.try_shutdown(context=ctx)
        rclpy.try_shutdown(context=ctx_pub)

    print(f'## Delay relay: zero-delay throughput and added latency ({opts.seconds:.0f} s, '
          f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs)')
    print()
    print('| stream | sent | rate [Hz] | received direct | relay in / out | received relayed | '
          'relayed [MB/s] | relay CPU | one hop median [ms] | added median [ms] | p90 [ms] | '
          'p99 [ms] | '
          'target (median <= 1 ms, p99 <= 5 ms) |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|---|')
    all_met = True
    for (kind, _, _, _), load in zip(STREAMS, cpu, strict=True):
        direct, got = received[(kind, 'direct')], received[(kind, 'relayed')]
        added = np.array([got[i][0] - direct[i][0] for i in got if i in direct]) * 1e-9
        hop = np.array([r - s for r, s in direct.values()]) * 1e-9  # publish -> reception
        size = len(templates[kind])
        median = float(np.median(added)) if added.size else float('nan')
        p90, p99 = np.percentile(added, [90, 99]) if added.size else (np.nan, np.nan)
        own = relay_stats.get(f'/relay_{kind}', {})
        # throughput: the relay passes on all it takes (best-effort transport losses before
        # or after it are DDS's, shown in the 'relay in' and 'received' columns)
        kept_up = own.get('in') == own.get('out') and int(own.get('in', 0)) >= 0.95 * sent[kind]
        met = median <= MEDIAN_TARGET and p99 <= P99_TARGET and kept_up
        all_met &= met
        print(f'| {kind} ({size} B) | {sent[kind]} | {sent[kind] / elapsed:.0f} | '
              f'{len(direct)} | {own.get("in", "?")} / {own.get("out", "?")} | {len(got)} | '
              f'{len(got) * size / elapsed / 1e6:.2f} | {load:.0%} | '
              f'{np.median(hop) * 1e3:.3f} | '
              f'{median * 1e3:.3f} | {p90 * 1e3:.3f} | {p99 * 1e3:.3f} | '
              f'{"met" if met else "NOT met"} |')
    lp50, lp99, lmax = np.percentile(late, [50, 99, 100]) * 1e3
    print()
    print('added = relayed - direct DDS reception time, on a second participant of this '
          'script; one hop = direct publish -> reception inside this process (no '
          'inter-process transport: the relay\'s two inter-process hops are all in "added", '
          'an over-estimate of what it costs a consumer in another process).')
    print(f'(this script published late by median {lp50:.3f} ms, p99 {lp99:.3f} ms, '
          f'max {lmax:.1f} ms of its schedule)')
    print()
    print(f'Targets {"met" if all_met else "NOT met"}.')
    return 0  # ran; the table says whether the targets were met


if __name__ == '__main__':
    sys.exit(main())
