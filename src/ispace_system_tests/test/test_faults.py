"""Faults the loop survives: cut links, stale commands, killed processes (README, Faults).

The link faults run in lockstep (sim-time figures, the same on any machine), set live on
the relays' parameters by a fault schedule that the run calls after every step. The
process faults are one ``ispace run --processes --respawn`` that this test drives: it kills
each NC process in turn (SIGKILL), watches the robot stop on ground truth and waits for the
run to start the process again; that run also records a bag and is paced (``--realtime``).
Each test prints its table of times to a safe stop (``pytest test/test_faults.py -s``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import rclpy
from ispace_bringup.config import RunConfig
from ispace_bringup.runners import Live
from ispace_bringup.system import run
from ispace_control.control_node import WATCHDOG_PERIOD
from rclpy.parameter import Parameter

pytestmark = pytest.mark.host

CMD_TIMEOUT = 0.5  # [s] the sim's default watchdog
# [s] wheels at their 15 rad/s limit braked at 40 rad/s^2 (the default robot), plus a step
BRAKING = 15.0 / 40.0 + 0.01
ROBOT = 'ugv0'


@dataclass
class Fault:
    """One fault of a schedule: set at ``start``, undone ``duration`` [s] later."""

    name: str
    start: Any
    undo: Any
    duration: float = 3.0
    figures: dict[str, float] = field(default_factory=dict)


class Schedule:
    """Injects each fault once the robot drives, and times the stop and the recovery."""

    def __init__(self, faults: list[Fault]) -> None:
        self.faults = faults
        self.k = 0
        self.phase = 'wait'
        self.moving_since: float | None = None
        self.t_fault = 0.0
        self.ready_at = 2.0  # [s] of sim time: let the run settle first

    def __call__(self, live: Live) -> None:
        if self.k >= len(self.faults):
            return
        sim, control = live.nodes['sim'], live.nodes['control']
        t = live.sim_time
        wheels = sim.sim.wheel_speeds_of(ROBOT)
        moving = max(abs(w) for w in wheels) > 1.0  # [rad/s]: 3 cm/s at the rim
        fault = self.faults[self.k]
        f = fault.figures
        if self.phase == 'wait':
            self.moving_since = (self.moving_since or t) if moving else None
            if t >= self.ready_at and self.moving_since is not None and \
                    t - self.moving_since >= 0.5:
                fault.start(live)
                self.phase, self.t_fault = 'fault', t
                f.update(expired=sim.expired_commands, zeros=control.watchdog_stops)
        elif self.phase == 'fault':
            if 'zero_s' not in f and control.watchdog_stops > f['zeros']:
                f['zero_s'] = t - self.t_fault
            if 'rest_s' not in f and not any(wheels):
                f['rest_s'] = t - self.t_fault
                f['rest_after_last_command_s'] = t - sim.sim.robots[ROBOT].command_time
            if t - self.t_fault >= fault.duration:
                fault.undo(live)
                f['expired'] = sim.expired_commands - f['expired']
                f['zeros'] = control.watchdog_stops - f['zeros']
                self.phase = 'recover'
        elif moving:
            f['moving_again_s'] = t - self.t_fault - fault.duration
            self.phase, self.k, self.ready_at = 'wait', self.k + 1, t + 1.0


def _set(node: str, **values: float) -> Any:
    def apply(live: Live) -> None:
        result = live.nodes[node].set_parameters([Parameter(k, value=v)
                                                  for k, v in values.items()])
        assert all(r.successful for r in result), result
    return apply


def _table(title: str, faults: list[Fault]) -> None:
    print(f'\n{title}')
    for fault in faults:
        print(f'  {fault.name:28s} ' + ', '.join(f'{k} {v:.3f}' if isinstance(v, float)
                                                 else f'{k} {v}'
                                                 for k, v in fault.figures.items()))


def test_link_cuts_and_stale_commands_stop_the_robot_and_the_run_arrives(
        tmp_path: Path) -> None:
    config = RunConfig(world='default', uplink_delay=0.15, downlink_delay=0.15,
                       time_limit=120.0, out=tmp_path / 'links')
    faults = [
        Fault('downlink cut (loss 1, 3 s)', _set('downlink', loss=1.0),
              _set('downlink', loss=0.0)),
        Fault('uplink cut (loss 1, 3 s)', _set('uplink', loss=1.0), _set('uplink', loss=0.0)),
        # 0.85 s later than the playout buffer allows: every command is past its due time
        Fault('stale commands (downlink 1 s)', _set('downlink', delay=1.0),
              _set('downlink', delay=0.15)),
    ]
    schedule = Schedule(faults)
    summary = run(config, log=lambda s: None, on_step=schedule)
    _table('link faults (lockstep, 0.3 s loop delay; s of sim time after the fault)', faults)
    assert schedule.k == len(faults), [f.figures for f in faults]
    assert summary['reached'] and summary['collisions'] == 0, summary
    down, up, stale = (f.figures for f in faults)
    # The sim's watchdog: the wheels brake cmd_timeout after the last command applied.
    for f in (down, up, stale):
        assert f['rest_after_last_command_s'] <= CMD_TIMEOUT + BRAKING, f
    # With the playout buffer the last commands sent before the cut still act.
    assert down['rest_s'] <= config.downlink_delay + config.playout() + CMD_TIMEOUT + BRAKING
    # Uplink: control's watchdog sends zero within pose_timeout of the last pose.
    assert up['zeros'] > 0 and up['zero_s'] <= config.pose_timeout() + WATCHDOG_PERIOD + 0.02
    # Stale: the robot drops what comes past max_command_age and stops.
    assert stale['expired'] > 0 and stale['rest_s'] <= 0.5 + config.playout() + 1.0
    # (and those still in flight when the delay was set back)
    assert summary['expired_commands'] >= stale['expired']
    for f in (down, up, stale):
        assert f['moving_again_s'] <= 2.0, f


def test_respawn_needs_processes(tmp_path: Path) -> None:
    ispace = str(Path(sys.executable).parent / 'ispace')
    result = subprocess.run([ispace, 'run', '--respawn', '--out', str(tmp_path / 'r')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and '--respawn needs --processes' in result.stderr


class Watch:
    """The robot's ground truth over DDS on the run's domain (sim time, speed)."""

    def __init__(self, domain: int) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        # The run's processes are other processes: this Context must hear the machine.
        before = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        try:
            self.context = Context()
            rclpy.init(args=[], context=self.context, domain_id=domain)
            self.node = rclpy.create_node('fault_watch', context=self.context)
        finally:
            if before is None:
                del os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
            else:
                os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = before
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.t, self.v, self.omega = 0.0, 0.0, 0.0
        self.node.create_subscription(Odometry, f'/{ROBOT}/ground_truth', self._on, 10)

    def _on(self, msg: Any) -> None:
        self.t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.v, self.omega = msg.twist.twist.linear.x, msg.twist.twist.angular.z

    @property
    def moving(self) -> bool:
        return abs(self.v) > 0.03 or abs(self.omega) > 0.3

    @property
    def resting(self) -> bool:
        return abs(self.v) < 0.005 and abs(self.omega) < 0.05

    def until(self, condition: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


# [s] of sim time from the kill to the robot at rest: the stop's cause, the playout buffer
# (0.25 s here), braking, and 1 s of slack for a loaded machine (the processes pace to the
# wall clock, so their lags are sim time too).
_STOP_BOUND = {'perception': CMD_TIMEOUT, 'uplink': CMD_TIMEOUT, 'control': CMD_TIMEOUT,
               'downlink': CMD_TIMEOUT, 'planner': None}


def test_killed_processes_stop_the_robot_and_respawn_arrives(tmp_path: Path) -> None:
    domain = 72
    out, bag = tmp_path / 'procs', tmp_path / 'bag'
    config = RunConfig(uplink_delay=0.1, downlink_delay=0.1, loss=0.1)
    cmd = [str(Path(sys.executable).parent / 'ispace'), 'run', '--processes', '--respawn',
           '--realtime', '--record', str(bag), '--json', '--delay', '0.2', '--loss', '0.1',
           '--goal', '2.0', '0.3', '--start', '0.45', '0.45', '0', '--time-limit', '90',
           '--out', str(out)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    stdout_file, stderr_file = tmp_path / 'stdout', tmp_path / 'stderr'
    with open(stdout_file, 'w') as so, open(stderr_file, 'w') as se:  # files: never full
        proc = subprocess.Popen(cmd, stdout=so, stderr=se, text=True, env=env)
    watch = Watch(domain)
    rows: dict[str, dict[str, float]] = {}
    try:
        pids_file = out / 'logs' / 'pids.json'
        for name in ('perception', 'planner', 'control', 'uplink', 'downlink'):
            fqn = f'/{ROBOT}/{name}'
            assert watch.until(lambda: watch.moving, 60.0), f'not driving before {name}'
            t_moving = watch.t
            assert watch.until(lambda t0=t_moving: watch.t - t0 >= 0.5 and watch.moving, 20.0)
            pid = json.loads(pids_file.read_text())[fqn]
            os.kill(pid, signal.SIGKILL)
            t_kill = watch.t
            assert watch.until(lambda: watch.resting, 20.0), f'no stop after killing {name}'
            row = {'rest_s': watch.t - t_kill}
            assert watch.until(lambda f=fqn, p=pid: json.loads(pids_file.read_text())[f] != p,
                               20.0), f'{name} not started again'
            assert watch.until(lambda: watch.moving, 60.0), f'no recovery after {name}'
            row['moving_again_s'] = watch.t - t_kill
            rows[name] = row
        proc.wait(timeout=180)
    finally:
        watch.close()
        if proc.poll() is None:  # a failed test: SIGINT, so that the run stops its nodes
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        stdout, stderr = stdout_file.read_text(), stderr_file.read_text()
        print(stderr[-3000:] if proc.returncode else '')
    print('\nkilled processes (--processes --respawn, 0.2 s loop delay, 10 % loss; '
          's of sim time after the SIGKILL)')
    for name, row in rows.items():
        print(f'  {name:12s} ' + ', '.join(f'{k} {v:.3f}' for k, v in row.items()))
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert proc.returncode == 0, (summary, stderr[-3000:])
    assert summary['reached'] and summary['mode'] == 'processes'
    assert summary['respawns'] == {f'/{ROBOT}/{n}': 1 for n in rows}, summary['faults']
    assert all(f['exit_code'] == -signal.SIGKILL and f['respawned'] for f in summary['faults'])
    playout = config.playout()
    for name, row in rows.items():
        cause = _STOP_BOUND[name] or config.field_timeout()
        assert row['rest_s'] <= cause + playout + BRAKING + 1.0, (name, row)
    # The relays' counters (over both lives of each) and the stamps' figures.
    assert summary['dropped_uplink'] > 0 and summary['dropped_downlink'] > 0, summary
    # The loop delay is in every command's age; the rest of its p50 is the processes' own
    # lag, sim time of a run paced to the wall: it grows with the machine's load (610 ms was
    # seen beside a busy machine), so the bound above only catches stamps gone wrong.
    c2c = summary['capture_to_command_ms']
    assert c2c['n'] > 0 and 200.0 <= c2c['p50'] <= 200.0 + 1000.0, c2c
    for key in ('uplink', 'perception', 'planner', 'control', 'downlink', 'total'):
        assert summary['latency_ms'][key] is not None, summary['latency_ms']
    # --record: the bag is complete and readable (rosbags), with the whole run in it.
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        n = sum(1 for _ in reader.messages())
    assert n == sum(counts.values())
    assert counts[f'/{ROBOT}/ground_truth'] >= 40 * summary['sim_time_s'] * 0.5, counts
    assert counts[f'/{ROBOT}/cmd_vel'] > 0 and counts['/camera/image_raw/compressed'] > 0


def _stop(proc: subprocess.Popen[str]) -> None:
    """SIGINT to a run still going (a failed test), so that it stops its nodes."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_a_killed_process_group_stops_the_robot_and_comes_back_whole(tmp_path: Path) -> None:
    # Each robot's NC nodes in one process (--groups robot): killing it stops the robot; the
    # core starts the group again, its lifecycle manager brings its nodes up, and it arrives.
    domain = 73
    out = tmp_path / 'procs'
    cmd = [str(Path(sys.executable).parent / 'ispace'), 'run', '--processes', '--groups',
           'robot', '--respawn', '--json', '--delay', '0.2', '--goal', '2.0', '0.3',
           '--start', '0.45', '0.45', '0', '--time-limit', '90', '--out', str(out)]
    stdout_file, stderr_file = tmp_path / 'stdout', tmp_path / 'stderr'
    with open(stdout_file, 'w') as so, open(stderr_file, 'w') as se:
        proc = subprocess.Popen(cmd, stdout=so, stderr=se, text=True,
                                env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
    watch = Watch(domain)
    try:
        pids_file = out / 'logs' / 'pids.json'
        assert watch.until(lambda: watch.moving, 90.0), 'not driving'
        pids = json.loads(pids_file.read_text())
        group = {fqn: pid for fqn, pid in pids.items() if fqn.startswith(f'/{ROBOT}/')}
        assert len(set(group.values())) == 1 and f'/{ROBOT}/planner' in group, pids
        assert pids['/sim'] == pids['/camera'] != pids[f'/{ROBOT}/planner']
        pid = pids[f'/{ROBOT}/planner']
        os.kill(pid, signal.SIGKILL)
        t_kill = watch.t
        assert watch.until(lambda: watch.resting, 20.0), 'no stop after killing the group'
        rest = watch.t - t_kill
        assert watch.until(lambda: json.loads(pids_file.read_text())[f'/{ROBOT}/control'] != pid,
                           20.0), 'the group was not started again'
        assert watch.until(lambda: watch.moving, 60.0), 'no recovery after the group'
        proc.wait(timeout=180)
    finally:
        watch.close()
        _stop(proc)
    stdout, stderr = stdout_file.read_text(), stderr_file.read_text()
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert proc.returncode == 0 and summary['reached'], (summary, stderr[-3000:])
    assert summary['respawns'] == dict.fromkeys(group, 1), summary['faults']
    (fault,) = summary['faults']
    assert fault['node'] == f'{ROBOT}.nc' and set(fault['nodes']) == set(group)
    assert ['/sim', 'site', 'site'] in summary['placement']
    config = RunConfig(uplink_delay=0.1, downlink_delay=0.1)
    assert rest <= CMD_TIMEOUT + config.playout() + BRAKING + 1.0, rest
