"""Delay relay: throughput and added latency of a zero-delay relay, in one run.

Three kinds of process on a private ROS domain with localhost discovery: two relays (the
real ``ispace-delay`` entry point, one per stream), a source process (this script with
``--source``) that publishes 320x240 bgr8 images at 100 Hz and Twists at 1 kHz, and this
process, which subscribes to both the source's and the relayed topics. The added latency of a
message is (DDS reception time of the relayed copy) - (DDS reception time of the direct copy),
both here: what putting the relay between two processes costs (one more inter-process hop,
take, schedule, publish), independent of the source's timing. The direct copy crosses a
process boundary too, as it would to any consumer of a camera or a controller.

Usage: ``.venv/bin/python bench/bench_delay.py [--seconds 10]``
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

# private, so that nobody else's graph is in the way; the source process inherits it
DOMAIN = int(os.environ.setdefault('ISPACE_BENCH_DOMAIN', str(200 + os.getpid() % 30)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from ispace_common.processes import stop_processes  # noqa: E402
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
    """The sequence number in bytes 4:8 of a message made from :func:`template`."""
    if kind == 'image':
        return struct.unpack_from('<i', raw, 4)[0]
    return int(struct.unpack_from('<d', raw, 4)[0])


def relay_cpu(pid: int) -> float:
    """CPU time [s] (user + system) the process has used."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def start_relay(kind: str) -> subprocess.Popen:
    """A zero-delay ``ispace-delay`` process relaying ``/bench/<kind>``."""
    exe = shutil.which('ispace-delay') or str(Path(sys.executable).parent / 'ispace-delay')
    args = [exe, '--ros-args', '-r', f'__node:=relay_{kind}',
            '-p', f'input_topic:=/bench/{kind}', '-p', f'output_topic:=/bench/{kind}_out',
            '-p', 'delay:=0.0', '-p', 'diagnostics_period:=0.2', '--log-level', 'warn']
    return subprocess.Popen(args, env=dict(os.environ), stdout=subprocess.DEVNULL)


def run_source(seconds: float) -> int:
    """The publishing process: wait for the relay and the sink, publish for ``seconds`` [s].

    Prints one JSON line: messages sent by stream, and its own lateness [s] percentiles.
    """
    ctx = Context()
    rclpy.init(context=ctx)
    source = Node('bench_delay_source', context=ctx)
    pubs = {kind: source.create_publisher(msg_type, f'/bench/{kind}', qos)
            for kind, msg_type, qos, _ in STREAMS}
    try:
        deadline = time.monotonic() + 30.0
        while not all(p.get_subscription_count() >= 2 for p in pubs.values()):
            if time.monotonic() > deadline:
                print('error: the relay or the sink did not connect within 30 s',
                      file=sys.stderr)
                return 1
            time.sleep(0.05)
        time.sleep(0.5)  # both ends matched both ways before the first message
        templates = {kind: template(kind) for kind, *_ in STREAMS}
        sent = {kind: 0 for kind, *_ in STREAMS}
        late: list[float] = []  # [s] publish time - schedule
        start = time.monotonic()
        next_at = {kind: start for kind, *_ in STREAMS}
        period = {kind: 1.0 / rate for kind, _, _, rate in STREAMS}
        while time.monotonic() - start < seconds:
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
        elapsed = time.monotonic() - start
        time.sleep(0.5)  # let the last copies leave before the participant goes
        p50, p99, pmax = np.percentile(late, [50, 99, 100])
        print(json.dumps({'sent': sent, 'seconds': elapsed, 'late': [p50, p99, pmax]}),
              flush=True)
        return 0
    finally:
        source.destroy_node()
        rclpy.try_shutdown(context=ctx)


Received = dict[tuple[str, str], dict[int, tuple[int, int]]]


def subscribe_sink(node: Node) -> tuple[Received, dict, dict[str, dict[str, str]]]:
    """The sink's subscriptions to the direct and relayed streams and to the diagnostics.

    :returns: the reception times [ns] (DDS reception, source stamp) by (stream, path
        'direct' / 'relayed') and sequence number, the subscriptions by (stream, path), and
        the relays' own counters by node name (filled as diagnostics arrive).
    """
    received: Received = {(kind, path): {} for kind, *_ in STREAMS
                          for path in ('direct', 'relayed')}
    outs = {}
    relay_stats: dict[str, dict[str, str]] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            relay_stats[status.name] = {kv.key: kv.value for kv in status.values}

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    for kind, msg_type, qos, _ in STREAMS:
        # deep history: a busy moment of this script must not cost samples
        deep = QoSProfile(depth=1000 if kind == 'twist' else 200,
                          reliability=qos.reliability, durability=qos.durability)
        for path, topic in (('direct', f'/bench/{kind}'), ('relayed', f'/bench/{kind}_out')):
            store = received[(kind, path)]

            def on_msg(raw, info, store=store, kind=kind) -> None:
                store[sequence_of(raw, kind)] = (
                    info['received_timestamp'], info['source_timestamp'])

            outs[(kind, path)] = node.create_subscription(msg_type, topic, on_msg, deep, raw=True)
    return received, outs, relay_stats


def measure(seconds: float, *, relays: list[subprocess.Popen],
            executor: SingleThreadedExecutor, outs: dict) -> tuple[list[float], dict] | None:
    """Run the source process for ``seconds`` while the sink spins.

    :returns: each relay's CPU share and the source's report, or ``None`` (with a message)
        when the source or the relays failed.
    """
    source = None
    try:
        cmd = [sys.executable, __file__, '--source', '--seconds', str(seconds),
               '--streams', ','.join(kind for kind, *_ in STREAMS)]
        source = subprocess.Popen(cmd, env=dict(os.environ), stdout=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30.0
        while not all(s.get_publisher_count() >= 1 for s in outs.values()):
            if time.monotonic() > deadline or source.poll() is not None:
                print('error: the source or the relays did not connect', file=sys.stderr)
                return None
            executor.spin_once(timeout_sec=0.05)
        cpu0 = [relay_cpu(r.pid) for r in relays]
        t0 = time.monotonic()
        while source.poll() is None:
            executor.spin_once(timeout_sec=0.01)
        drain = time.monotonic() + 1.0
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.01)
        wall = time.monotonic() - t0 - 1.0
        cpu = [(relay_cpu(r.pid) - c) / wall for r, c in zip(relays, cpu0, strict=True)]
        lines = source.stdout.read().splitlines() if source.stdout else []
        if source.returncode != 0 or not lines:
            print(f'error: the source process failed (exit {source.returncode})',
                  file=sys.stderr)
            return None
        return cpu, json.loads(lines[-1])
    finally:
        if source is not None and source.poll() is None:
            source.kill()


def print_table(seconds: float, *, cpu: list[float], report: dict, received: Received,
                relay_stats: dict[str, dict[str, str]]) -> None:
    """The Markdown table of the run and whether the targets were met."""
    sent, elapsed, late = report['sent'], report['seconds'], report['late']
    print(f'## Delay relay: zero-delay throughput and added latency ({seconds:.0f} s, '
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
        size = len(template(kind))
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
    lp50, lp99, lmax = np.array(late) * 1e3
    print()
    print('added = relayed - direct DDS reception time in this process; one hop = the direct '
          'copy from publish in the source process to reception here (source timestamp; the '
          'same clock). The relayed copy makes two such hops, the direct one one.')
    print(f'(the source published late by median {lp50:.3f} ms, p99 {lp99:.3f} ms, '
          f'max {lmax:.1f} ms of its schedule)')
    print()
    print(f'Targets {"met" if all_met else "NOT met"}.')


def main() -> int:
    """Run the relays, the source and the sink; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='measured duration [s]')
    parser.add_argument('--streams', default='image,twist', help='comma-separated subset')
    parser.add_argument('--source', action='store_true',
                        help='(internal) be the publishing process')
    opts = parser.parse_args()
    global STREAMS
    STREAMS = tuple(s for s in STREAMS if s[0] in opts.streams.split(','))
    if opts.source:
        return run_source(opts.seconds)

    relays = [start_relay(kind) for kind, *_ in STREAMS]
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node('bench_delay_sink', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    received, outs, relay_stats = subscribe_sink(node)
    try:
        run = measure(opts.seconds, relays=relays, executor=executor, outs=outs)
    finally:
        stop_processes(relays, sig=signal.SIGTERM, timeout=5.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if run is None:
        return 1
    cpu, report = run
    print_table(opts.seconds, cpu=cpu, report=report, received=received,
                relay_stats=relay_stats)
    return 0  # ran; the table says whether the targets were met


if __name__ == '__main__':
    sys.exit(main())
