"""Running the graph in processes, over DDS on a private domain.

The run core (:class:`~ispace_bringup.core.RunCore`) starts the placement's processes (a
process per node, or groups: ``--groups``); this process watches every robot with the shared
monitors (:func:`~ispace_bringup.runners.watch_robots`), hears the relays' diagnostics and,
with ``respawn``, has the core start a dead process again (not the sim's: it is the robot)
and sends a restarted planner or control the goals once more. A split run is this run with
the NC host's processes started in a network namespace of their own
(:mod:`ispace_zenoh.split_runner`).
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import rclpy
from ispace_common.executors import CallbackTimer
from ispace_common.input_guard import DIAGNOSTICS_PERIOD as GUARD_PERIOD
from ispace_common.lifecycle import ACTIVE
from ispace_common.signals import stop_requested
from ispace_evaluation.latency import (
    capture_to_command,
    frame_latency_figures,
    planner_figures,
    stamp_keep_up,
    stamp_latency,
)
from ispace_sim.world import World
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from ispace_bringup.config import RunConfig
from ispace_bringup.core import Launcher, Params, Remaps, RunCore
from ispace_bringup.entries import topic_name
from ispace_bringup.graph import DIAGNOSTICS_PERIOD, RUN_OUTPUTS, expand, place
from ispace_bringup.monitor import Monitor, monitor_node
from ispace_bringup.placement import Grouping, Where, placement
from ispace_bringup.results import Log, conclude
from ispace_bringup.run_state import finished_all
from ispace_bringup.runners import frame_times, make_recorder, watch_robots

# [s] of wall time for every robot's NC to be up (listening, its nodes active) before the
# goals go out anyway: a planner's start (its compiled kernels) takes ~20 s on a busy machine.
START_TIMEOUT = 60.0
# [s] of wall time the goal is sent again (every GOAL_RESEND) after a goal listener restarted.
GOAL_RESEND = 0.5
GOAL_RESEND_FOR = 2.0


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
                     fleet: RunCore, *, listeners: int, takers: set[str],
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
    goals_at = first.samples[-1].t if first.samples else 0.0  # [s] of sim time
    wall_limit = config.time_limit * 3 + 30
    after: RestartResend | None = None  # the goals' resends after a taker was restarted
    while reason is None:
        timer.run_one(0.05)
        now = time.monotonic()
        t = first.samples[-1].t if first.samples else 0.0
        restarted, sim_alive = fleet.check(t)
        if set(restarted) & takers:
            after = RestartResend(now, _goal_readers(mons))
        if after is not None:
            due = after.due(now, last_goal, _goal_readers(mons),
                            lambda since: _active_since(mons[0], managers, since))
            if due:
                for m in mons:
                    m.publish_goal()
                last_goal = now
            if after.over(now):
                after = None
        # Re-send a goal until its planner answers (a late subscriber misses it).
        elif now - last_goal >= GOAL_RESEND:
            unanswered = [m for m in mons
                          if m.state.first_field is None and m.state.reachable is None]
            for m in unanswered:
                m.publish_goal()
            if unanswered:
                last_goal = now
        reason = finished_all(states, config, now=t, goals_at=goals_at)
        if reason is None and not sim_alive:
            reason = 'sim_exited'
        if reason is None and now - wall0 > wall_limit:
            reason = 'time_limit'
    return reason, time.monotonic() - wall0


@dataclass
class RestartResend:
    """When to send the goals again after a planner or control was started again.

    A killed node's reader stays matched until its DDS lease ends, so a restarted taker is
    known by a reader that was not there at its restart; it takes a goal only once its
    lifecycle manager reports it active again. From then the goals go out every
    ``GOAL_RESEND`` for ``GOAL_RESEND_FOR`` [s]; after ``START_TIMEOUT`` they go out anyway.

    :param at: wall time [s] of the restart.
    :param readers: the goals' readers at the restart.
    """

    at: float
    readers: set[bytes]
    up: float | None = None  # wall time [s] the restarted takers were seen up

    def due(self, now: float, last_goal: float, readers: set[bytes],
            active_since: Callable[[float], bool]) -> bool:
        """Whether to send the goals at wall time ``now`` [s].

        :param last_goal: wall time [s] the goals were last sent.
        :param readers: the goals' readers now.
        :param active_since: whether every lifecycle manager reported all its nodes active
            after the given wall time.
        """
        if self.up is None and (now - self.at > START_TIMEOUT or (
                readers - self.readers and active_since(self.at))):
            self.up = now
        return self.up is not None and now - last_goal >= GOAL_RESEND

    def over(self, now: float) -> bool:
        """Whether the resends after this restart are done."""
        return self.up is not None and now - self.up > GOAL_RESEND_FOR


def _active_since(monitor: Monitor, managers: list[str], since: float) -> bool:
    """Whether every lifecycle manager reported all its nodes active after wall time ``since``."""
    return (managed_active(monitor.statuses, managers)
            and all(monitor.status_heard.get(name, 0.0) > since for name in managers))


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
                  log: Log, launcher: Launcher | None = None, remaps: Remaps | None = None,
                  links: Mapping[str, tuple[Where, list[str]]] | None = None,
                  goal_listeners: int | None = None, mode: str = 'processes',
                  summary: dict[str, Any] | None = None) -> dict[str, Any]:
    """The nodes in processes (``config.grouping``), over DDS on a private domain; this watches.

    :param launcher: how each process is started on its host (default: on this domain).
    :param remaps: each node's own remappings (default: none).
    :param links: the processes that join the hosts (a split run's bridges), by name: where
        each runs and its command; started first, watched and stopped with the nodes.
    :param goal_listeners: the goal's subscribers awaited before it goes out (default: each
        robot's planner and control; a split run's: the site bridge).
    :param mode: the placement's mode (:data:`ispace_bringup.placement.MODES`).
    :param summary: entries added to the summary (they win over the runner's own).
    """
    robot = world.robots[0].id
    domain = run_domain(config)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    placed = expand([r.id for r in world.robots], edge_at_site=config.edge_at_site)
    where = placement(placed, mode=mode, grouping=cast(Grouping, config.grouping))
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
    fleet: RunCore | None = None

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
            fleet = RunCore(where, params, tmp=Path(tmp), logs=logs, env=env,
                            respawn=config.respawn, log=log, launcher=launcher, remaps=remaps,
                            edge_at_site=config.edge_at_site)
            for name, (host, cmd) in (links or {}).items():
                fleet.add_link(name, host, cmd)
            fleet.start_all()
            reason, wall = _watch_processes(config, monitors, timer, fleet,
                                            listeners=goal_listeners or (
                                                len(takers) // len(world.robots)),
                                            takers=takers, ready=record,
                                            managers=[p.fqn for p in where.placed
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
                 'frames_keep_up': stamp_keep_up(mon.arrivals['edges'], config.camera_hz),
                 **{k: v for k, v in own.items() if k.startswith('planner_')},
                 'wall_time_s': round(wall, 3), 'mode': 'processes', 'domain_id': domain,
                 'placement': where.rows(),
                 'respawns': dict(fleet.respawns),
                 'faults': [{k: v for k, v in f.items() if k != 'pid'} for f in fleet.faults],
                 **(summary or {})}
        states = {rid: m.state for rid, m in monitors.items()}
        return conclude(config, states, out=out, reason=reason, world=world.name,
                        extra=extra, log=log, how=', one process per node', geometry=world)
    finally:
        watcher.destroy_node()
        rclpy.shutdown(context=context)
