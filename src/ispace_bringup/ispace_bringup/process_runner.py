"""Running the graph with one process per node, over DDS on a private domain.

Every node runs its console script with a parameter file; this process watches every
robot with the shared monitors (:func:`~ispace_bringup.runners.watch_robots`), hears the
relays' diagnostics and, with ``respawn``, starts a dead node again (not the sim: it is the
robot) and sends a restarted planner or control the goals once more.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import rclpy
import yaml
from ispace_common.input_guard import DIAGNOSTICS_PERIOD as GUARD_PERIOD
from ispace_common.lifecycle import ACTIVE
from ispace_common.processes import stop_processes
from ispace_common.scripts import script_path
from ispace_common.signals import stop_requested
from ispace_sim.world import World
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from ispace_bringup.config import RunConfig
from ispace_bringup.entries import Placed, topic_name
from ispace_bringup.executors import CallbackTimer
from ispace_bringup.graph import DIAGNOSTICS_PERIOD, RUN_OUTPUTS, expand, place
from ispace_bringup.latency import (
    capture_to_command,
    frame_latency_figures,
    planner_figures,
    stamp_keep_up,
    stamp_latency,
)
from ispace_bringup.monitor import Monitor, monitor_node
from ispace_bringup.results import Log, conclude
from ispace_bringup.run_state import finished_all
from ispace_bringup.runners import Params, frame_times, make_recorder, watch_robots

# [s] of wall time for every robot's NC to be up (listening, its nodes active) before the
# goals go out anyway: a planner's start (its compiled kernels) takes ~20 s on a busy machine.
START_TIMEOUT = 60.0
# Times a node's process is started again at most in one run.
RESPAWN_LIMIT = 5
# [s] of wall time the goal is sent again (every GOAL_RESEND) after a goal listener restarted.
GOAL_RESEND = 0.5
GOAL_RESEND_FOR = 2.0

# How a node's process is started: (node, command, environment) -> the command and
# environment to run, e.g. inside a network namespace on a domain of its own (netns.Host.wrap).
Launcher = Callable[[Placed, list[str], dict[str, str]], tuple[list[str], dict[str, str]]]


def _ros_args(name: str, namespace: str, params_file: Path) -> list[str]:
    """The ROS arguments that start a node as ``/namespace/name`` with a parameter file."""
    args = ['--ros-args', '-r', f'__node:={name}', '--params-file', str(params_file)]
    if namespace:
        args += ['-r', f'__ns:=/{namespace}']
    return args


class ProcessFleet:
    """The node processes of a run: started, watched, and started again when one dies.

    :param respawn: start a dead node again (never the sim, which is the robot), at most
        ``RESPAWN_LIMIT`` times each.
    :param launcher: turns each node's command and environment into the ones started
        (default: as they are).
    """

    def __init__(self, placed: tuple[Placed, ...], params: Params, *, tmp: Path, logs: Path,
                 env: dict[str, str], respawn: bool, log: Log,
                 launcher: Launcher | None = None) -> None:
        self.placed = {p.fqn: p for p in placed}
        self.params, self.tmp, self.logs, self.env = params, tmp, logs, env
        self.respawn, self.log, self.launcher = respawn, log, launcher
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.respawns: Counter[str] = Counter()
        self.faults: list[dict[str, Any]] = []  # every exit seen while the run went on
        self.pids_file = logs / 'pids.json'  # node -> pid of its current process

    def start(self, fqn: str) -> None:
        """Start (or start again) the node ``fqn`` in a process of its own (its script)."""
        placed = self.placed[fqn]
        stem = fqn.strip('/').replace('/', '.')
        file = self.tmp / f'{stem}.yaml'
        file.write_text(yaml.safe_dump({fqn: {'ros__parameters': self.params[fqn]}}))
        exe = script_path(placed.entry.module.split('.')[0], placed.entry.script)
        cmd, env = [str(exe), *_ros_args(placed.entry.name, placed.namespace, file)], self.env
        if self.launcher is not None:
            cmd, env = self.launcher(placed, cmd, dict(env))
        # A node started again appends to its log: the life that ended stays readable.
        with open(self.logs / f'{stem}.log', 'a' if fqn in self.procs else 'w') as fh:
            self.procs[fqn] = subprocess.Popen(cmd, env=env, stdout=fh,
                                               stderr=subprocess.STDOUT)
        self.pids_file.write_text(json.dumps(self.pids()))

    def start_all(self) -> None:
        """Start every node, in table order."""
        for fqn in self.placed:
            self.start(fqn)

    def check(self, now: float) -> tuple[list[str], bool]:
        """Look for dead nodes at sim time ``now`` [s]; restart them if ``respawn``.

        :returns: the nodes started again, and whether the sim is alive.
        """
        restarted = []
        for fqn, proc in list(self.procs.items()):
            code = proc.poll()
            if code is None or any(f['pid'] == proc.pid for f in self.faults):
                continue
            again = (self.respawn and self.placed[fqn].entry.name != 'sim'
                     and self.respawns[fqn] < RESPAWN_LIMIT)
            self.faults.append({'node': fqn, 'pid': proc.pid, 'exit_code': code,
                                'sim_time_s': round(now, 3), 'respawned': again})
            self.log(f'{fqn} (pid {proc.pid}) exited with status {code} at {now:.2f} s sim'
                     + ('; starting it again' if again else ''))
            if again:
                self.respawns[fqn] += 1
                self.start(fqn)
                restarted.append(fqn)
        sim = next(f for f, p in self.placed.items() if p.entry.name == 'sim')
        return restarted, self.procs[sim].poll() is None

    def pids(self) -> dict[str, int]:
        """The pid of each node's current process."""
        return {fqn: proc.pid for fqn, proc in self.procs.items()}

    def stop(self) -> None:
        """SIGINT to every node, a bounded wait, SIGKILL for any that lingers."""
        stop_processes(list(self.procs.values()), sig=signal.SIGINT, timeout=10.0)


def managed_active(statuses: Mapping[str, Mapping[str, str]], managers: Iterable[str]) -> bool:
    """Whether every lifecycle manager's last diagnostics say all its nodes are active.

    :param statuses: the newest diagnostics values by node name (``Monitor.statuses``).
    :param managers: their full node names (each robot's ``lifecycle_manager``).
    """
    for name in managers:
        states = [v for k, v in statuses.get(name, {}).items() if k.endswith('.state')]
        if not states or any(state != ACTIVE for state in states):
            return False
    return True


def _watch_processes(config: RunConfig, monitors: dict[str, Monitor], timer: CallbackTimer,
                     fleet: ProcessFleet, *, listeners: int, takers: set[str],
                     managers: list[str], ready: Callable[[], None]) -> tuple[str, float]:
    """Publish the goals once every robot's NC is up, then watch until the run ends.

    :param listeners: the goal's takers of each robot (planner and control).
    :param takers: the nodes that take a goal: one started again is sent the goals again.
    :param managers: the lifecycle managers whose nodes are active before the goals go out,
        so that every robot starts at once however long its NC took to start.
    :param ready: called once every node listens, before the goals go out.
    :returns: why the run ended, and the wall time [s] from the goals to the end.
    """
    deadline = time.monotonic() + START_TIMEOUT
    mons = list(monitors.values())
    # The goal is volatile: publish it once planner and control listen.
    while ((any(m.goal_pub.get_subscription_count() < listeners for m in mons)
            or not managed_active(mons[0].statuses, managers))
           and time.monotonic() < deadline and not stop_requested()):
        timer.run_one(0.05)
    ready()
    for m in mons:
        m.publish_goal()
    wall0 = last_goal = time.monotonic()
    states = {rid: m.state for rid, m in monitors.items()}
    first, reason = mons[0].state, None
    wall_limit = config.time_limit * 3 + 30
    # A killed node's reader stays matched until its DDS lease ends: a restarted planner
    # or control is known by a reader that was not there when it was started again.
    readers: set[bytes] | None = None  # the goals' readers when a taker was restarted
    resend: float | None = None  # wall time its new reader was seen
    while reason is None:
        timer.run_one(0.05)
        now = time.monotonic()
        t = first.samples[-1].t if first.samples else 0.0
        restarted, sim_alive = fleet.check(t)
        if set(restarted) & takers:
            readers, resend = _goal_readers(mons), None
        if readers is not None:
            if resend is None and _goal_readers(mons) - readers:
                resend = now
            if resend is not None:
                if now - last_goal >= GOAL_RESEND:
                    for m in mons:
                        m.publish_goal()
                    last_goal = now
                if now - resend > GOAL_RESEND_FOR:
                    readers = None
        # Re-send a goal until its planner answers (a late subscriber misses it).
        elif now - last_goal >= GOAL_RESEND:
            unanswered = [m for m in mons
                          if m.state.first_field is None and m.state.reachable is None]
            for m in unanswered:
                m.publish_goal()
            if unanswered:
                last_goal = now
        reason = finished_all(states, config, now=t)
        if reason is None and not sim_alive:
            reason = 'sim_exited'
        if reason is None and now - wall0 > wall_limit:
            reason = 'time_limit'
    return reason, time.monotonic() - wall0


def _goal_readers(monitors: list[Monitor]) -> set[bytes]:
    """The endpoint ids of the goals' subscriptions in the graph."""
    return {bytes(i.endpoint_gid) for m in monitors
            for i in m.node.get_subscriptions_info_by_topic(m.goal_pub.topic_name)}


def _last_diagnostics(mon: Monitor, timer: CallbackTimer, relays: list[str],
                      nodes: list[str]) -> None:
    """Wait (a bounded time) for a status of every relay and node sent after the run's end.

    :param nodes: the other nodes whose figures the summary takes (perception, planner),
        reporting every ``input_guard.DIAGNOSTICS_PERIOD``.
    """
    end = time.monotonic()
    deadline = end + 3 * max(DIAGNOSTICS_PERIOD, GUARD_PERIOD)
    while time.monotonic() < deadline and not (
            all(mon.relay_heard.get(name, 0.0) > end for name in relays)
            and all(mon.status_heard.get(name, 0.0) > end for name in nodes)):
        timer.run_one(0.05)


def robot_figures(heard: Monitor, *, robot: str, frames: list[float]) -> dict[str, Any]:
    """One robot's own figures of a processes run (its summary entry).

    :param heard: the monitor whose diagnostics are read (every monitor hears them all).
    :param frames: the robot's frame times (``runners.frame_times`` of its monitor).
    """
    seen = heard.statuses.get(place('perception', robot=robot).fqn, {}).get('frames_processed')
    return {
        'dropped_uplink': heard.dropped(place('uplink', robot=robot).fqn),
        'dropped_downlink': heard.dropped(place('downlink', robot=robot).fqn),
        'frame_latency_ms': frame_latency_figures(frames),
        'frames_processed': int(seen) if seen is not None else None,
        **planner_figures(heard.statuses.get(place('planner', robot=robot).fqn)),
    }


def _total(counts: Iterable[int | None]) -> int | None:
    """The sum of the robots' counts; None when a robot's was not heard."""
    total = 0
    for count in counts:
        if count is None:
            return None
        total += count
    return total


def run_domain(config: RunConfig) -> int:
    """The DDS domain of a processes run: the option, $ROS_DOMAIN_ID or one per process."""
    if config.domain_id is not None:
        return config.domain_id
    env_domain = os.environ.get('ROS_DOMAIN_ID', '')
    return int(env_domain) if env_domain.isdigit() else 100 + os.getpid() % 100


def run_processes(config: RunConfig, world: World, *, params: Params, out: Path,
                  log: Log, launcher: Launcher | None = None, goal_listeners: int | None = None,
                  summary: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every node in its own process, over DDS on a private domain; this one watches.

    :param launcher: how each node is started (default: on this domain, as it is).
    :param goal_listeners: the goal's subscribers awaited before it goes out (default: each
        robot's planner and control; a split run's: the site bridge).
    :param summary: entries added to the summary (they win over the runner's own).
    """
    robot = world.robots[0].id
    domain = run_domain(config)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    placed = expand([r.id for r in world.robots], edge_at_site=config.edge_at_site)
    # each robot's goal takers (its planner and control)
    takers = {p.fqn for r in world.robots for p in placed
              if topic_name(RUN_OUTPUTS['goal_pose'], robot=r.id)
              in p.topics('inputs', robots=[r.id], transport=config.transport)}
    relays = [place(name, robot=robot).fqn for name in ('uplink', 'downlink')]
    perception, planner = (place(name, robot=robot).fqn for name in ('perception', 'planner'))
    logs = out / 'logs'
    logs.mkdir(exist_ok=True)
    context = Context()
    rclpy.init(args=[], context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    watcher = monitor_node(robot, context=context)
    executor.add_node(watcher)
    recorders: list[Any] = []
    fleet: ProcessFleet | None = None

    def record() -> None:
        # Once every node is up: a relay's output QoS follows its input's publisher, so a
        # topic is subscribed by its final QoS (latched topics are in the bag all the same).
        recorder = make_recorder(config, context, sim_time=True)
        if recorder is not None:
            recorders.append(recorder)
            executor.add_node(recorder)

    try:
        monitors = watch_robots(config, world, params, watcher, out=out, processes=True)
        mon = monitors[robot]
        timer = CallbackTimer(executor)
        with tempfile.TemporaryDirectory() as tmp:
            fleet = ProcessFleet(placed, params, tmp=Path(tmp), logs=logs, env=env,
                                 respawn=config.respawn, log=log, launcher=launcher)
            fleet.start_all()
            reason, wall = _watch_processes(config, monitors, timer, fleet,
                                            listeners=goal_listeners or (
                                                len(takers) // len(world.robots)),
                                            takers=takers, ready=record,
                                            managers=[p.fqn for p in placed
                                                      if p.entry.manager])
            _last_diagnostics(mon, timer, relays, [perception, planner])
        for recorder in recorders:
            recorder.drain(executor)
            recorder.close()
    finally:
        if fleet is not None:
            fleet.stop()
        executor.shutdown()
        for recorder in recorders:
            recorder.destroy_node()
    try:
        frames = {rid: frame_times(config, m) for rid, m in monitors.items()}
        for rid, m in monitors.items():
            m.settle()
            m.state.figures['capture_to_command_ms'] = capture_to_command(m.arrivals)
            m.state.figures.update(robot_figures(mon, robot=rid, frames=frames[rid]))
        own = mon.state.figures
        robots = [m.state.figures for m in monitors.values()]
        extra = {'dropped_uplink': _total(f['dropped_uplink'] for f in robots),
                 'dropped_downlink': _total(f['dropped_downlink'] for f in robots),
                 **stamp_latency(mon.arrivals, uplink_delay=config.uplink_delay,
                                 downlink_delay=config.downlink_delay, frames=frames[robot]),
                 'frame_latency_ms': own['frame_latency_ms'],
                 'capture_to_command_ms': own['capture_to_command_ms'],
                 # of the perception and planner processes' last lives (a respawned one
                 # counts from its restart)
                 'frames_processed': own['frames_processed'],
                 'frames_keep_up': stamp_keep_up(mon.arrivals['edges'], config.camera_rate),
                 **{k: v for k, v in own.items() if k.startswith('planner_')},
                 'wall_time_s': round(wall, 3), 'mode': 'processes', 'domain_id': domain,
                 'respawns': dict(fleet.respawns),
                 'faults': [{k: v for k, v in f.items() if k != 'pid'} for f in fleet.faults],
                 **(summary or {})}
        states = {rid: m.state for rid, m in monitors.items()}
        return conclude(config, states, out=out, reason=reason, world=world.name,
                        extra=extra, log=log, how=', one process per node', geometry=world)
    finally:
        watcher.destroy_node()
        rclpy.shutdown(context=context)
