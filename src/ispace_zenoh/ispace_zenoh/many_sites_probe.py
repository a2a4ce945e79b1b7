"""The measurement of :mod:`ispace_zenoh.many_sites`: a probe at every site, on its clock.

A probe joins its site's ROS domain (a Context of its own, spun in a thread): it sends the
UGV's goal every second (a volatile goal; the site bridge takes it up to the NC), counts the
camera's frames and takes every command arriving on the robot's ``cmd_vel``: its age is the
site's sim time at arrival less the command's stamp (its frame's capture time), so both
links, the router and the NC are in it. The sim time at arrival is the last ``/clock`` heard
plus the wall time since (the simulator paces to the wall clock), so the figure does not
depend on the clock's period.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from ispace_common.frames import MAP_FRAME
from ispace_common.qos import COMMAND_QOS, EVENT_QOS, SENSOR_QOS
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CompressedImage

from ispace_zenoh.many_sites import CpuWindow, Fleet, Site, by_kind, pids, quantiles_ms

GOAL_PERIOD = 1.0  # [s] of wall time between two sends of the goal


class SiteProbe:
    """The probe of one site: goal out, frames and commands in (see the module)."""

    def __init__(self, site: Site, goal: tuple[float, float]) -> None:
        self.site, self.goal = site, goal
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # as the fleet's processes
        self.context = Context()
        # SIGINT stays the caller's (a KeyboardInterrupt that stops the fleet)
        rclpy.init(args=[], context=self.context, domain_id=site.domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(f'probe_{site.name}', context=self.context)
        self._clock: tuple[int, float] | None = None  # last /clock [ns], wall [s] heard
        rid = site.robot
        self.frames: list[float] = []  # wall time [s] of each frame heard
        self.commands: list[tuple[float, int, float]] = []  # (wall [s], stamp [ns], age [s])
        self.node.create_subscription(TwistStamped, f'/{rid}/cmd_vel', self._on_command,
                                      COMMAND_QOS)
        self.node.create_subscription(Clock, '/clock', self._on_clock, 10)
        self.node.create_subscription(CompressedImage, '/camera/image_raw/compressed',
                                      self._on_frame, SENSOR_QOS, raw=True)
        self.goal_pub = self.node.create_publisher(PoseStamped, f'/{rid}/goal_pose', EVENT_QOS)
        self.node.create_timer(GOAL_PERIOD, self._send_goal,
                               clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.1)

    def _send_goal(self) -> None:
        msg = PoseStamped()
        msg.header.frame_id = MAP_FRAME
        if self._clock is not None:
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self._clock[0],
                                                                    1_000_000_000)
        msg.pose.position.x, msg.pose.position.y = self.goal
        msg.pose.orientation.w = 1.0
        self.goal_pub.publish(msg)

    def _on_frame(self, _: bytes) -> None:
        self.frames.append(time.monotonic())

    def _on_clock(self, msg: Clock) -> None:
        self._clock = (msg.clock.sec * 1_000_000_000 + msg.clock.nanosec, time.monotonic())

    def _on_command(self, msg: TwistStamped) -> None:
        wall = time.monotonic()
        if self._clock is None:  # no /clock heard yet
            return
        sim, heard = self._clock
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.commands.append((wall, stamp, (sim - stamp) * 1e-9 + wall - heard))

    def close(self) -> None:
        """Stop spinning and shut the Context down."""
        self._stop.set()
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def wait_for_commands(fleet: Fleet, probes: Sequence[SiteProbe], deadline: float) -> str | None:
    """Wait until every site has had a command; None then, else why not (by ``deadline``)."""
    while not all(p.commands for p in probes):
        exited = fleet.exited()
        if exited:
            return f'a process exited: {", ".join(exited)}'
        if time.monotonic() > deadline:
            waiting = [p.site.name for p in probes if not p.commands]
            return f'no command at {", ".join(waiting)} in time'
        time.sleep(0.1)
    return None


def measure(fleet: Fleet, goal: tuple[float, float], *, window: float, settle: float = 3.0,
            start_timeout: float = 120.0) -> dict[str, Any]:
    """The figures of one running fleet over ``window`` [s] of wall time.

    Once every site has its first command and ``settle`` [s] more have passed: the
    capture-to-command quantiles over every site's commands, frames sent (heard at the
    sites) and commanded (distinct command stamps), the cores each kind of process used
    (``nc/...``, ``site/...``, ``router``; ``probes`` is this process) and the machine's.
    ``ok`` is False with a ``reason`` when a site never got a command.
    """
    probes = [SiteProbe(site, goal) for site in fleet.sites]
    try:
        t0 = time.monotonic()
        reason = wait_for_commands(fleet, probes, t0 + start_timeout)
        started = round(time.monotonic() - t0, 1)
        if reason is not None:
            return {'n': fleet.n, 'ok': False, 'reason': reason, 'start_s': started}
        time.sleep(settle)
        me = os.getpid()
        cpu = CpuWindow.begin([*pids(fleet.procs), me])
        w0 = time.monotonic()
        time.sleep(window)
        w1 = time.monotonic()
        used, machine, wall = cpu.end()
        ages, sent, commanded, per_site = [], 0, 0, []
        for p in probes:
            site_ages = [age for t, _, age in list(p.commands) if w0 <= t <= w1]
            stamps = {s for t, s, _ in list(p.commands) if w0 <= t <= w1}
            frames = sum(1 for t in list(p.frames) if w0 <= t <= w1)
            ages += site_ages
            sent += frames
            commanded += len(stamps)
            per_site.append({'site': p.site.name, 'frames': frames, 'commanded': len(stamps),
                             **quantiles_ms(site_ages)})
        kinds = by_kind(fleet.procs, used)
        nc_host = sum(v for k, v in kinds.items() if not k.startswith('site/'))
        sites = sum(v for k, v in kinds.items() if k.startswith('site/'))
        return {'n': fleet.n, 'ok': True, 'start_s': started, 'window_s': round(wall, 1),
                **quantiles_ms(ages), 'commands': len(ages), 'frames_sent': sent,
                'frames_commanded': commanded, 'cores_nc_host': round(nc_host, 2),
                'cores_sites': round(sites, 2), 'cores_probes': round(used[me], 2),
                'cores_machine': round(machine, 2),
                'cores_others': round(max(machine - nc_host - sites - used[me], 0.0), 2),
                'cores_by_kind': kinds,
                'sites': per_site}
    finally:
        for p in probes:
            p.close()
