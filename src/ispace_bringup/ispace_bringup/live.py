"""A loop that runs until it is closed, for an operator's console or a bridge to attach to.

:func:`live_loop` builds the whole loop of :mod:`ispace_bringup.graph` in this process, paced
to the wall clock as ``ispace run --realtime`` is, but it never ends on its own: no goal is
sent unless asked (the operator sets them), and arrival ends nothing. Every node keeps its
parameter services, so a console sets a relay's delay the way it would on a deployed graph.
:func:`attached` joins a graph that runs elsewhere on a ROS domain instead. Both give a
:class:`LiveGraph`: the Context to make a node on, ``add`` to spin it, ``start`` and
``close``.
"""

from __future__ import annotations

import dataclasses
import os
import re
import tempfile
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped
from ispace_common.executors import CallbackTimer, OrderedExecutor
from ispace_common.frames import MAP_FRAME
from ispace_common.params import ParameterError
from ispace_common.qos import EVENT_QOS
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from ispace_bringup.config import RunConfig, RunError, prepare_world, with_world_camera
from ispace_bringup.core import QUIET, RunCore, bring_up
from ispace_bringup.entries import Placed
from ispace_bringup.graph import expand, place
from ispace_bringup.placement import placement
from ispace_bringup.run_parameters import node_parameters
from ispace_bringup.runners import make_recorder
from ispace_bringup.timing import Link, Links, derived_parameters

# [s] the loop's thread waits for a ready callback before it looks at its stop flag again
_WAIT = 0.05
# A robot of an attached graph is a namespace with the NC's pose topic.
_POSE_TOPIC = re.compile(r'^/([A-Za-z][A-Za-z0-9_]*)/ugv_pose$')
LINKS = ('uplink', 'downlink')
# The highest ROS domain id (REP 2005's range for Fast DDS's ports).
MAX_DOMAIN_ID = 232
LINK_VALUES = ('delay', 'jitter', 'loss')


class LiveGraph:
    """A ROS graph a console or bridge attaches its nodes to.

    :ivar context: the Context every node added must be made on.
    :ivar robots: the robot ids (namespaces) of the graph.
    :ivar world_name: the world of a loop run here; None when attached.
    """

    def __init__(self, context: Context, robots: list[str], world_name: str | None) -> None:
        self.context = context
        self.robots = robots
        self.world_name = world_name
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._nodes: list[Node] = []
        self.error: BaseException | None = None  # what ended the loop's thread, if anything

    def add(self, node: Node) -> None:
        """Spin ``node`` with the graph (before :meth:`start`); it is destroyed at close."""
        if self._threads:
            raise RuntimeError('add nodes before start()')
        self._nodes.append(node)
        self._add(node)

    def _add(self, node: Node) -> None:
        raise NotImplementedError

    def _spinners(self) -> list[Callable[[], None]]:
        """One step of each background thread's spin (a thread each)."""
        raise NotImplementedError

    def _shutdown_executors(self) -> None:
        raise NotImplementedError

    def start(self) -> None:
        """Spin every node in background threads until :meth:`close`."""
        if self._threads:
            return

        def spin(step: Callable[[], None]) -> None:
            try:
                while not self._stop.is_set() and self.context.ok():
                    step()
            except ExternalShutdownException:
                pass
            except BaseException as exc:  # seen by close() and the console's status
                self.error = exc
                self._stop.set()  # the others stop too: the graph is broken
                raise

        for k, step in enumerate(self._spinners()):
            thread = threading.Thread(target=spin, args=(step,), name=f'ispace-live-{k}',
                                      daemon=True)
            self._threads.append(thread)
            thread.start()

    @property
    def running(self) -> bool:
        """Whether every background thread spins."""
        return bool(self._threads) and all(t.is_alive() for t in self._threads)

    def _join(self) -> None:
        """Stop the background threads and wait for them."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=10.0)

    def close(self) -> None:
        """Stop the threads, destroy every node newest first, shut the Context down."""
        self._join()
        self._shutdown_executors()
        for node in reversed(self._nodes):
            node.destroy_node()
        self._nodes.clear()
        if self.context.ok():
            rclpy.shutdown(context=self.context)

    def link_followups(self, robot: str, link: str,
                       values: dict[str, float]) -> dict[str, dict[str, Any]]:
        """The other nodes' parameters that follow from a relay's new settings (none here).

        :param robot: whose link changed; :param link: ``uplink`` or ``downlink``;
            :param values: its new ``delay``, ``jitter`` and/or ``loss``.
        :returns: {fully qualified node name: {parameter: value}} to set beside it.
        """
        return {}


class LiveLoop(LiveGraph):
    """The whole loop in this process, paced to the wall clock (see :func:`live_loop`)."""

    def __init__(self, config: RunConfig, *, visible: bool, domain_id: int | None,
                 world_goals: bool) -> None:
        self.config = config
        check_domain(domain_id)
        if config.record is not None and Path(config.record).exists():
            raise RunError(f'--record {config.record}: exists already: not overwriting it')
        self._tmp = tempfile.TemporaryDirectory(prefix='ispace-live-')
        try:
            world, world_file = prepare_world(config, Path(self._tmp.name))
            config = self.config = with_world_camera(config, world)
            params = node_parameters(config, world_file)
        except BaseException:
            self._tmp.cleanup()
            raise
        self.world = world
        self.params = params
        # One process: deaf to the network unless others on this machine should see it.
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST' if visible else 'OFF'
        context = Context()
        rclpy.init(args=[], context=context, domain_id=domain_id)
        super().__init__(context, [r.id for r in world.robots], world.name)
        self.executor = OrderedExecutor(context=context, quiet_events=True)
        # the planner when nothing on the command's path is ready: as in `ispace run`
        self.background = OrderedExecutor(context=context, quiet_events=True)
        # the nodes added (a console, a bridge): a thread of their own, so that a loop
        # whose command path is always busy (five UGVs) does not starve them, nor they it
        self.attached = SingleThreadedExecutor(context=context)
        self.timer = CallbackTimer(self.executor, background=self.background)
        self.nodes: dict[str, Node] = {}  # by fully qualified name
        self.recorder: Any = None
        try:
            where = placement(expand(self.robots, edge_at_site=config.edge_at_site),
                              mode='live')

            def built(p: Placed, node: Node) -> None:
                self.nodes[p.fqn] = node
                self._nodes.append(node)
                (self.executor if p.entry.command_path else self.background).add_node(node)

            core = RunCore(where, params, tmp=Path(self._tmp.name), logs=Path(self._tmp.name),
                           env=os.environ)
            core.build_here(context, services=True, built=built)
            bring_up(self._nodes)
            # --record: every topic of the loop to a bag, on sim time, closed at close(); in
            # the added nodes' thread, so that a busy loop does not make it miss messages
            self.recorder = make_recorder(config, context, sim_time=True)
            if self.recorder is not None:
                self._nodes.append(self.recorder)
                self.attached.add_node(self.recorder)
        except (ParameterError, RunError) as exc:
            self.close()
            raise RunError(str(exc)) from exc
        # what the operator set on each link, for the parameters that follow from it
        self.links = {rid: {'uplink': self._link_values(rid, 'uplink'),
                            'downlink': self._link_values(rid, 'downlink')}
                      for rid in self.robots}
        self._goals: list[tuple[str, tuple[float, float]]] = []
        if world_goals or config.goal is not None:
            self._goals = [(r.id, r.goal) for r in world.robots if r.goal is not None]
            if not world_goals:  # --goal alone: the first robot's
                self._goals = self._goals[:1]

    def _link_values(self, robot: str, link: str) -> dict[str, float]:
        node = place(link, robot=robot)
        return {k: float(node.value(self.params, k)) for k in LINK_VALUES}

    def node(self, name: str, robot: str | None = None) -> Node:
        """A node of the loop by its graph name (``sim``, ``uplink``, ...) and robot."""
        return self.nodes[place(name, robot=robot or self.robots[0]).fqn]

    def _add(self, node: Node) -> None:
        self.attached.add_node(node)

    def _spinners(self) -> list[Callable[[], None]]:
        return [partial(self.timer.run_one, _WAIT),
                partial(self.attached.spin_once, timeout_sec=_WAIT)]

    def _shutdown_executors(self) -> None:
        self.executor.shutdown()
        self.background.shutdown()
        self.attached.shutdown()

    def start(self) -> None:
        """Send the goals asked for, then spin in the background until :meth:`close`."""
        if self._goals and not self._threads:
            sender = Node('live_goals', context=self.context,
                          parameter_overrides=[Parameter(k, value=v)
                                               for k, v in QUIET.items()])
            self.add(sender)
            for rid, (x, y) in self._goals:
                pub = sender.create_publisher(PoseStamped, f'/{rid}/goal_pose', EVENT_QOS)
                msg = PoseStamped()
                msg.header.frame_id = MAP_FRAME
                msg.pose.position.x, msg.pose.position.y = float(x), float(y)
                msg.pose.orientation.w = 1.0
                pub.publish(msg)
        super().start()

    def close(self) -> None:
        """Stop and tear the loop down (the bag is closed); its temporary world file goes."""
        try:
            if self.recorder is not None:
                self._join()
                self.recorder.close()
        finally:
            super().close()
            self._tmp.cleanup()

    def link_followups(self, robot: str, link: str,
                       values: dict[str, float]) -> dict[str, dict[str, Any]]:
        """Control's delays and timeouts and the robot's playout buffer for a link's change.

        They follow from the links by the run's one rule
        (:func:`ispace_bringup.timing.derived_parameters`): the playout is the worst loop
        over every robot (one simulator applies all commands), each control is told its
        own downlink delay and timeouts from its own uplink.
        """
        if robot not in self.links or link not in LINKS:
            return {}
        self.links[robot][link].update({k: float(v) for k, v in values.items()
                                        if k in LINK_VALUES})
        links = {rid: Links(*(Link(**ls[k]) for k in LINKS)) for rid, ls in self.links.items()}
        out = derived_parameters(links, self.config.commanding(),
                                 sim=place('sim', robot=robot).fqn)
        if not self.config.commands_stamped:  # no playout buffer on the robot to follow
            out.pop(place('sim', robot=robot).fqn)
        return out


class Attached(LiveGraph):
    """A graph that runs elsewhere on a ROS domain, joined by a Context of this process."""

    def __init__(self, domain_id: int | None, *, wait: float) -> None:
        check_domain(domain_id)
        # another process's graph: this machine's unless the environment says otherwise
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        context = Context()
        rclpy.init(args=[], context=context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=context)
        probe = Node('ispace_graph_probe', context=context)
        super().__init__(context, [], None)
        self._nodes.append(probe)
        deadline = time.monotonic() + wait
        while True:
            names = [n for n, _ in probe.get_topic_names_and_types()]
            robots = sorted({m.group(1) for n in names if (m := _POSE_TOPIC.match(n))})
            if robots or time.monotonic() > deadline:
                break
            time.sleep(0.1)  # discovery runs in DDS threads: nothing to spin meanwhile
        if not robots:
            self.close()
            domain = domain_id if domain_id is not None else os.environ.get('ROS_DOMAIN_ID', 0)
            raise RunError(f'no robot found on ROS domain {domain} within {wait:g} s (looked '
                           'for /<id>/ugv_pose topics; is the loop running, on this domain?)')
        self.robots = robots

    def _add(self, node: Node) -> None:
        self.executor.add_node(node)

    def _spinners(self) -> list[Callable[[], None]]:
        return [partial(self.executor.spin_once, timeout_sec=_WAIT)]

    def _shutdown_executors(self) -> None:
        self.executor.shutdown()


def check_domain(domain_id: int | None) -> None:
    """Refuse a ROS domain id DDS cannot take (it would abort the process)."""
    if domain_id is not None and not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise RunError(f'the ROS domain id must be in 0-{MAX_DOMAIN_ID}, got {domain_id}')


def live_loop(config: RunConfig, *, visible: bool = False, domain_id: int | None = None,
              world_goals: bool = False) -> LiveLoop:
    """The whole loop of ``config``'s world in this process, paced to the wall clock.

    Nothing spins until :meth:`LiveGraph.start`. ``config.realtime`` and
    ``config.processes`` are ignored (always paced, always one process); a results folder
    is not written (``config.record`` records nothing here).

    :param visible: let other processes of this machine see the topics (discovery
        LOCALHOST) on ``domain_id``; else the loop is deaf and mute to the network.
    :param world_goals: send each robot the goal of the world file at start; else only
        ``config.goal`` (the first robot's), if given.
    :raises RunError: a bad world or parameter (nothing has started).
    """
    return LiveLoop(dataclasses.replace(config, realtime=True, processes=False),
                    visible=visible, domain_id=domain_id, world_goals=world_goals)


def attached(domain_id: int | None = None, *, wait: float = 5.0) -> Attached:
    """A Context on ``domain_id`` (None: ``$ROS_DOMAIN_ID``) that joins a running graph.

    :param wait: [s] to wait for a robot's ``/<id>/ugv_pose`` topic to be discovered.
    :raises RunError: no robot is found within ``wait``.
    """
    return Attached(domain_id, wait=wait)
