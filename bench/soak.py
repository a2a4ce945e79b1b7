"""Soak: the whole loop, one process per node, 640 x 480 at 30 Hz, for 10 minutes.

``ispace run --processes`` drives the UGV on the default world with the camera at 640 x 480
and 30 frames per second (width and height from a ``--params`` file). A run ends when its
UGV arrives, so this script keeps it driving: the run's own goal is a corner the route never
passes (``RUN_GOAL``), and the soak sends the UGV back and forth between two far goals
(``LEGS``) on the run's goal topic, switching when it is within ``REACHED`` of one (or after
``--leg-timeout``). At the end the run is stopped with SIGINT (it writes its results:
reason ``interrupted``).

Every ``--period`` seconds it samples each process's resident memory (VmRSS of
``/proc/<pid>/status``; the node processes are the children of ``ispace run``) and CPU
time. It listens to the relays' ``diagnostics`` (their ``queued`` copies) and to the
controller's TwistStamped commands: the capture-to-command latency of a command is the sim
time it is heard minus its stamp (the capture time of the frame it answers).

Figures, after ``--warmup`` seconds: each process's RSS slope (least squares) [MB/min], the
relays' queue lengths in the first and the last third, the latency's p50 / p99 / max and
p99 per minute. Checks: slope < ``--max-slope`` for every node process, no queue growth,
p99 < ``--max-p99``. Writes ``soak.json`` and ``soak.md`` under ``--out``.

Run: ``make soak`` or ``.venv/bin/python bench/soak.py [--minutes 10]`` (it loads both
cores; ``python bench/run.py soak`` runs it too, ``make bench`` does not).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ISPACE = Path(sys.executable).parent / 'ispace'
ROBOT = 'ugv0'
# The run's goal: the free bottom-right corner of the default world, off the legs' route.
RUN_GOAL = (3.75, 0.25)
# The soak's goals [m]: the default world's start and goal corners, obstacles between.
LEGS = ((3.5, 2.55), (0.45, 0.45))
REACHED = 0.15  # [m]: a leg ends this close to its goal


def children(pid: int) -> list[int]:
    """Every descendant process of ``pid`` (from /proc/<pid>/task/*/children)."""
    out: list[int] = []
    try:
        tasks = list(Path(f'/proc/{pid}/task').iterdir())
    except OSError:
        return out
    for task in tasks:
        try:
            kids = [int(k) for k in (task / 'children').read_text().split()]
        except OSError:
            continue
        for k in kids:
            out += [k, *children(k)]
    return out


def node_name(pid: int) -> str | None:
    """``/ns/name`` of a node process from its ``--ros-args`` remaps, or None."""
    try:
        args = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
    except OSError:
        return None
    name = ns = None
    for a in (x.decode(errors='replace') for x in args):
        if a.startswith('__node:='):
            name = a.split(':=', 1)[1]
        elif a.startswith('__ns:='):
            ns = a.split(':=', 1)[1]
    if name is None:
        return None
    return f'{ns.rstrip("/")}/{name}' if ns else f'/{name}'


def rss_mb(pid: int) -> float | None:
    """Resident memory [MB] of ``pid`` (VmRSS), or None once it has gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def cpu_s(pid: int) -> float | None:
    """User + system CPU time [s] of ``pid`` so far, or None."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def slope_mb_per_min(t: list[float], mb: list[float]) -> float | None:
    """The least-squares slope of RSS over wall time [MB/min]."""
    if len(t) < 3:
        return None
    return float(np.polyfit(np.asarray(t), np.asarray(mb), 1)[0] * 60.0)


class Listener:
    """The soak's node: sends the legs' goals, hears commands, poses and relay queues."""

    def __init__(self, domain: int) -> None:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from ispace_common.qos import COMMAND_QOS, EVENT_QOS
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain)
        self.node = rclpy.create_node('soak', context=self.context, parameter_overrides=[
            Parameter('use_sim_time', value=True)])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._PoseStamped = PoseStamped
        self.goal_pub = self.node.create_publisher(PoseStamped, f'/{ROBOT}/goal_pose',
                                                   EVENT_QOS)
        self.latencies: list[tuple[float, float]] = []  # (wall [s], latency [s])
        self.queues: list[tuple[float, str, int]] = []  # (wall, relay, queued)
        self.pose: tuple[float, float] | None = None
        self.commands = 0
        self.lock = threading.Lock()
        self.node.create_subscription(TwistStamped, f'/{ROBOT}/cmd_vel', self._on_cmd,
                                      COMMAND_QOS)
        self.node.create_subscription(Odometry, f'/{ROBOT}/ground_truth', self._on_truth, 10)
        self.node.create_subscription(DiagnosticArray, f'/{ROBOT}/diagnostics', self._on_diag,
                                      10)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.1)

    def _on_cmd(self, msg: Any) -> None:
        now = self.node.get_clock().now().nanoseconds
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            self.commands += 1
            if now > 0 and stamp > 0:
                self.latencies.append((time.monotonic(), (now - stamp) * 1e-9))

    def _on_truth(self, msg: Any) -> None:
        p = msg.pose.pose.position
        self.pose = (p.x, p.y)

    def _on_diag(self, msg: Any) -> None:
        t = time.monotonic()
        with self.lock:
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if 'queued' in values:
                    self.queues.append((t, status.name, int(values['queued'])))

    def send_goal(self, x: float, y: float) -> None:
        """Publish a goal on the run's goal topic."""
        from ispace_common.conversions import make_pose_stamped
        from std_msgs.msg import Header

        self.goal_pub.publish(make_pose_stamped(x, y, 0.0, Header(frame_id='map')))

    def close(self) -> None:
        """Stop spinning and shut the Context down."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _params_file(folder: Path, width: int, height: int, rate: float) -> Path:
    path = folder / 'soak_params.yaml'
    path.write_text(f'/camera:\n  ros__parameters:\n    width_px: {width}\n'
                    f'    height_px: {height}\n    rate: {rate}\n')
    return path


def _quantiles(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {'n': 0, 'p50_ms': None, 'p99_ms': None, 'max_ms': None}
    a = np.asarray(values) * 1e3
    return {'n': int(a.size), 'p50_ms': round(float(np.percentile(a, 50)), 1),
            'p99_ms': round(float(np.percentile(a, 99)), 1),
            'max_ms': round(float(a.max()), 1)}


def soak(args: argparse.Namespace) -> dict[str, Any]:
    """Run the soak; the report (also written to ``args.out``)."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    domain = args.domain_id
    tmp = Path(tempfile.mkdtemp(prefix='ispace_soak_'))
    params = _params_file(tmp, args.width, args.height, args.rate)
    cmd = [str(ISPACE), 'run', '--processes', '--json', '--overwrite', '--params', str(params),
           '--camera-rate', str(args.rate), '--delay', str(args.delay),
           '--goal', *map(str, RUN_GOAL), '--time-limit', str(args.minutes * 60 * 10 + 600),
           '--out', str(out / 'soak_run')]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    listener = Listener(domain)
    run_log = open(out / 'soak_run.log', 'w')
    run = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=run_log, text=True,
                           cwd=ROOT)
    samples: dict[str, list[tuple[float, float, float]]] = {}  # name -> (t, rss, cpu)
    legs = {'done': 0, 'timed_out': 0}
    t_start = time.monotonic()
    try:
        # the loop runs once the controller commands; then the legs begin
        deadline = time.monotonic() + 120.0
        while listener.commands == 0 and time.monotonic() < deadline:
            if run.poll() is not None:
                raise RuntimeError(f'ispace run ended early ({run.returncode}): see '
                                   f'{out / "soak_run.log"}')
            time.sleep(0.2)
        if listener.commands == 0:
            raise RuntimeError('no command within 120 s')
        # planner and control take the goal: send it once both listen
        while listener.goal_pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        t0 = time.monotonic()
        end = t0 + args.minutes * 60.0
        leg, leg_t0 = 0, t0
        listener.send_goal(*LEGS[leg])
        _say(f'loop running; goal {LEGS[leg]} to '
             f'{listener.goal_pub.get_subscription_count()} subscribers')
        next_sample = t0
        while time.monotonic() < end:
            if run.poll() is not None:
                raise RuntimeError(f'ispace run ended during the soak ({run.returncode})')
            now = time.monotonic()
            pose = listener.pose
            gx, gy = LEGS[leg]
            reached = pose is not None and math.hypot(pose[0] - gx, pose[1] - gy) < REACHED
            if reached or now - leg_t0 > args.leg_timeout:
                legs['done' if reached else 'timed_out'] += 1
                leg, leg_t0 = 1 - leg, now
                listener.send_goal(*LEGS[leg])
                _say(f'{now - t0:6.0f} s: leg {"done" if reached else "timed out"} at {pose}; '
                     f'goal {LEGS[leg]}')
            elif now - leg_t0 > 2.0 and now - leg_t0 < 2.3:
                listener.send_goal(*LEGS[leg])  # once more, in case the first was missed
            if now >= next_sample:
                next_sample += args.period
                for pid in [run.pid, *children(run.pid)]:
                    name = 'ispace run (monitor)' if pid == run.pid else node_name(pid)
                    rss, cpu = rss_mb(pid), cpu_s(pid)
                    if name is None or rss is None or cpu is None:
                        continue
                    samples.setdefault(name, []).append((now - t0, rss, cpu))
            time.sleep(0.1)
    finally:
        if run.poll() is None:
            run.send_signal(signal.SIGINT)
        try:
            stdout, _ = run.communicate(timeout=90)
        except subprocess.TimeoutExpired:
            run.kill()
            stdout, _ = run.communicate()
        run_log.close()
        listener.close()
    lines = [x for x in (stdout or '').strip().splitlines() if x.startswith('{')]
    summary = json.loads(lines[-1]) if lines else {}
    return _report(args, samples, listener, legs, summary, wall=time.monotonic() - t_start,
                   t0=t0, exit_status=run.returncode)


def _report(args: argparse.Namespace, samples: dict[str, list[tuple[float, float, float]]],
            listener: Listener, legs: dict[str, int], summary: dict[str, Any], *,
            wall: float, t0: float, exit_status: int | None) -> dict[str, Any]:
    span = args.minutes * 60.0
    procs = {}
    for name, rows in sorted(samples.items()):
        kept = [r for r in rows if r[0] >= args.warmup]
        t, mb = [r[0] for r in kept], [r[1] for r in kept]
        cpu = (rows[-1][2] - rows[0][2]) / max(rows[-1][0] - rows[0][0], 1e-9) * 100
        slope = slope_mb_per_min(t, mb)
        procs[name] = {
            'rss_start_mb': round(rows[0][1], 1), 'rss_end_mb': round(rows[-1][1], 1),
            'rss_max_mb': round(max(r[1] for r in rows), 1),
            'slope_mb_per_min': None if slope is None else round(slope, 3),
            'cpu_percent': round(cpu, 1), 'samples': len(rows),
            'node': name != 'ispace run (monitor)',
        }
    lat = [(t - t0, v) for t, v in listener.latencies]
    after = [v for t, v in lat if t >= args.warmup]
    per_minute = []
    for m in range(math.ceil(span / 60.0)):
        vals = [v for t, v in lat if m * 60 <= t < (m + 1) * 60]
        per_minute.append(_quantiles(vals)['p99_ms'])
    queues: dict[str, dict[str, Any]] = {}
    for t, relay, q in listener.queues:
        queues.setdefault(relay, {'rows': []})['rows'].append((t - t0, q))
    for d in queues.values():
        rows = [r for r in d.pop('rows') if r[0] >= args.warmup]
        third = (span - args.warmup) / 3.0
        first = [q for t, q in rows if t < args.warmup + third]
        last = [q for t, q in rows if t >= span - third]
        d.update(first_third_max=max(first, default=None), last_third_max=max(last, default=None),
                 max=max((q for _, q in rows), default=None), reports=len(rows))
    lat_q = _quantiles(after)
    checks = {
        'rss_slope_below_max': all(p['slope_mb_per_min'] is not None
                                   and p['slope_mb_per_min'] < args.max_slope
                                   for p in procs.values()),
        'no_queue_growth': all(d['last_third_max'] is not None and d['first_third_max'] is not None
                               and d['last_third_max'] <= max(2, 2 * d['first_third_max'])
                               for d in queues.values()) and bool(queues),
        'p99_below_max': lat_q['p99_ms'] is not None and lat_q['p99_ms'] < args.max_p99 * 1e3,
    }
    return {
        'config': {'minutes': args.minutes, 'width_px': args.width, 'height_px': args.height,
                   'rate_hz': args.rate, 'delay_s': args.delay, 'warmup_s': args.warmup,
                   'period_s': args.period, 'max_slope_mb_per_min': args.max_slope,
                   'max_p99_s': args.max_p99, 'legs': LEGS, 'run_goal': RUN_GOAL},
        'wall_s': round(wall, 1), 'legs': legs, 'commands_heard': listener.commands,
        'processes': procs, 'capture_to_command': {**lat_q, 'p99_ms_per_minute': per_minute},
        'relay_queues': queues, 'checks': checks, 'passed': all(checks.values()),
        'run_exit_status': exit_status,
        'run_summary': {k: summary.get(k) for k in (
            'reason', 'sim_time_s', 'frames', 'frames_processed', 'commands', 'collisions',
            'dropped_uplink', 'dropped_downlink', 'latency_ms', 'capture_to_command_ms')},
    }


def markdown(r: dict[str, Any]) -> str:
    """The report as Markdown tables."""
    c = r['config']
    lines = [f"Soak: {c['minutes']} min, {c['width_px']} x {c['height_px']} at {c['rate_hz']} Hz,"
             f" delay {c['delay_s']} s, one process per node; {r['legs']['done']} legs driven"
             f" ({r['legs']['timed_out']} timed out); passed: {r['passed']}", '',
             '| process | RSS start / end / max [MB] | slope after warm-up [MB/min] | CPU [%] |',
             '|---|---|---|---|']
    for name, p in r['processes'].items():
        lines.append(f"| {name} | {p['rss_start_mb']} / {p['rss_end_mb']} / {p['rss_max_mb']} "
                     f"| {p['slope_mb_per_min']} | {p['cpu_percent']} |")
    q = r['capture_to_command']
    lines += ['', '| capture-to-command | n | p50 [ms] | p99 [ms] | max [ms] |',
              '|---|---|---|---|---|',
              f"| after warm-up | {q['n']} | {q['p50_ms']} | {q['p99_ms']} | {q['max_ms']} |",
              '', f"p99 per minute [ms]: {q['p99_ms_per_minute']}", '',
              '| relay | queued max, first third | last third | max | reports |',
              '|---|---|---|---|---|']
    for relay, d in r['relay_queues'].items():
        lines.append(f"| {relay} | {d['first_third_max']} | {d['last_third_max']} | {d['max']} "
                     f"| {d['reports']} |")
    lines += ['', f"checks: {r['checks']}", '', f"run summary: {r['run_summary']}"]
    return '\n'.join(lines) + '\n'


def main() -> int:
    """Run the soak, write soak.json and soak.md, print the tables; 1 if a check failed."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=10.0)
    ap.add_argument('--width', type=int, default=640)
    ap.add_argument('--height', type=int, default=480)
    ap.add_argument('--rate', type=float, default=30.0, help='camera frames per s')
    ap.add_argument('--delay', type=float, default=0.0, help='total loop delay [s]')
    ap.add_argument('--period', type=float, default=5.0, help='[s] between RSS samples')
    ap.add_argument('--warmup', type=float, default=60.0, help='[s] left out of the fits')
    ap.add_argument('--leg-timeout', type=float, default=120.0,
                    help='[s] after which a leg that did not arrive turns back')
    ap.add_argument('--max-slope', type=float, default=1.0, help='[MB/min] per process')
    ap.add_argument('--max-p99', type=float, default=0.5,
                    help='[s] bound of the p99 capture-to-command latency (plus --delay)')
    ap.add_argument('--domain-id', type=int, default=150 + os.getpid() % 50)
    ap.add_argument('--out', default=str(ROOT / 'results' / 'bench'))
    args = ap.parse_args()
    args.max_p99 += args.delay
    args.warmup = min(args.warmup, args.minutes * 60.0 / 3.0)
    report = soak(args)
    out = Path(args.out)
    (out / 'soak.json').write_text(json.dumps(report, indent=2) + '\n')
    text = markdown(report)
    (out / 'soak.md').write_text(text)
    print(text)
    return 0 if report['passed'] else 1


if __name__ == '__main__':
    sys.exit(main())
