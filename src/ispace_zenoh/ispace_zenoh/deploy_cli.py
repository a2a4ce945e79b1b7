"""``ispace site`` and ``ispace nc``: one side of a deployment each, on two real hosts.

Each starts its side's nodes of the graph table as processes on this host's ROS domain
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: DDS stays on the host) and its
``zenoh_bridge`` (:func:`ispace_zenoh.split_runner.split_bridges`, without the evaluation
traffic): the site (simulator, camera) connects out to the NC (``--connect tls/HOST:PORT``),
the NC (relays, perception, planner, control of each UGV) listens (``--listen
tls/0.0.0.0:PORT``), both with the certificates of ``ispace certs`` (``--certs DIR``: this
host's own folder of it). Each side's bridges take only the far end's certificate name:
the site's only its NC's (``--nc-name``), the NC's only its site's (``--site``); any other
certificate of the same CA may connect but exchanges no sample. The site sends the first
robot's goal (the world's, or ``--goal``) every second until the robot has moved, so either
side may start first. Both run until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

SIDES = ('site', 'nc')
GOAL_EVERY = 1.0  # [s] between the site's goals until the robot moves
MOVED = 0.05  # [m] from its start: the NC has the goal


def add_site_command(subparsers: Any) -> None:
    """``ispace site``."""
    _add(subparsers, 'site')


def add_nc_command(subparsers: Any) -> None:
    """``ispace nc``."""
    _add(subparsers, 'nc')


def _add(subparsers: Any, side: str) -> None:
    """The parser of one side's command."""
    p = subparsers.add_parser(side, help=(
        "run the site's nodes (sim, camera) and its bridge, connecting to the NC"
        if side == 'site' else
        "run the NC's nodes (relays, perception, planner, control) and its bridge, "
        'listening for the site'))
    if side == 'site':
        p.add_argument('--connect', required=True, metavar='tls/HOST:PORT',
                       help="the NC's Zenoh endpoint (its certificate names HOST)")
        p.add_argument('--goal', nargs=2, type=float, metavar=('X', 'Y'),
                       help="the first robot's goal [m] (default: the world file's)")
        p.add_argument('--nc-name', action='append', metavar='NAME[=UGV,...]',
                       help="the NC's certificate name, the one whose commands the robots "
                            'take (default nc); NAME=ugv0,ugv1 for the UGVs one of several '
                            'NCs serves (repeatable; a plain NAME serves the others)')
    else:
        p.add_argument('--listen', required=True, metavar='tls/ADDRESS:PORT',
                       help='where to listen for the site, e.g. tls/0.0.0.0:7447')
        p.add_argument('--robots', metavar='UGV[,UGV]',
                       help='the UGVs this NC serves (default: every robot of the world)')
    p.add_argument('--certs', required=True, metavar='DIR',
                   help="this host's folder of `ispace certs` (OUT/<name>/: ca.pem, its "
                        'certificate and key; never the CA key)')
    p.add_argument('--site', default='site', metavar='NAME',
                   help="the site's name: its keys' second part and its certificate's name "
                        '(default site)')
    p.add_argument('--world', default='default', help='world name or YAML path (the same '
                   'on both hosts)')
    p.add_argument('--delay', type=float, default=0.0,
                   help='emulated loop delay on top of the real link [s] (both hosts '
                        'the same: the NC delays, the site plays the commands out)')
    p.add_argument('--domain-id', type=int,
                   default=int(os.environ.get('ROS_DOMAIN_ID', 0) or 0),
                   help="this host's ROS domain (default $ROS_DOMAIN_ID or 0)")
    p.add_argument('--logs', default=f'results/{side}', help="the nodes' log folder")
    p.set_defaults(func=lambda args, side=side: run(args, side))


def _parameters(args: argparse.Namespace, tmp: Path) -> tuple[Any, Any, dict[str, Any]]:
    """The run's config, world and every node's parameters (as ``ispace run --processes``)."""
    from ispace_bringup.config import RunConfig, node_parameters, prepare_world

    config = RunConfig(world=args.world, processes=True, out=tmp,
                       goal=tuple(getattr(args, 'goal', None) or ()) or None,
                       uplink_delay=args.delay / 2, downlink_delay=args.delay / 2)
    world, world_file = prepare_world(config, tmp)
    return config, world, node_parameters(config, world_file)


def serving_ncs(items: list[str] | None, robots: list[str]) -> dict[str, str]:
    """Each robot's NC certificate name from ``--nc-name`` items (``NAME`` or ``NAME=UGV,...``).

    :raises ValueError: a bad name, a UGV of no robot or named twice, or several plain names.
    """
    from ispace_zenoh.certs import check_name

    plain: list[str] = []
    named: dict[str, str] = {}
    for item in items or ['nc']:
        name, sep, ugvs = item.partition('=')
        check_name(name)
        if not sep:
            plain.append(name)
            continue
        for ugv in (u.strip() for u in ugvs.split(',')):
            if ugv not in robots:
                raise ValueError(f'--nc-name {item}: {ugv!r} is not a robot of the world '
                                 f'({", ".join(robots)})')
            if ugv in named:
                raise ValueError(f'--nc-name: {ugv} is named for {named[ugv]} and {name}')
            named[ugv] = name
    if len(plain) > 1:
        raise ValueError(f'--nc-name: several plain names ({", ".join(plain)}): give each its '
                         'UGVs, NAME=ugv0,ugv1')
    rest = [r for r in robots if r not in named]
    if rest and not plain:
        raise ValueError(f'--nc-name: no NC serves {", ".join(rest)}')
    return {r: named.get(r, plain[0] if plain else '') for r in robots}


def run(args: argparse.Namespace, side: str) -> int:
    """Start one side's nodes and bridge; watch them until a stop signal; exit status."""
    from ispace_bringup.config import RunError
    from ispace_bringup.graph import expand
    from ispace_bringup.process_runner import ProcessFleet
    from ispace_common.processes import stop_processes
    from ispace_common.signals import stop_on_signals, stop_requested
    from ispace_netns.hosts import ros_env

    from ispace_zenoh.split_runner import bridge_command, split_bridges
    from ispace_zenoh.tls import TlsFiles

    try:
        own = TlsFiles.in_dir(args.certs)
    except (OSError, ValueError) as exc:
        print(f'error: --certs: {exc}', file=sys.stderr)
        return 2
    if side == 'site' and own.name != args.site:  # the NC's access control decides
        print(f'warning: {own.cert} is the certificate of {own.name!r}, not of the site '
              f'{args.site!r} (--site): an NC serving {args.site!r} takes nothing from it',
              file=sys.stderr, flush=True)
    logs = Path(args.logs)
    logs.mkdir(parents=True, exist_ok=True)
    env = ros_env(args.domain_id)
    with tempfile.TemporaryDirectory(prefix=f'ispace-{side}-') as tmp:
        try:
            config, world, params = _parameters(args, Path(tmp))
        except (RunError, OSError, ValueError) as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        robots = [r.id for r in world.robots]
        try:
            if side == 'site':
                ncs = serving_ncs(args.nc_name, robots)
            else:
                served = [r.strip() for r in (args.robots or ','.join(robots)).split(',')]
                unknown = [r for r in served if r not in robots]
                if unknown or not served:
                    raise ValueError(f'--robots: {", ".join(unknown) or "none"} of the world\'s '
                                     f'{", ".join(robots)}')
                robots = served
                ncs = dict.fromkeys(robots, own.name)
        except ValueError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        placed = tuple(p for p in expand(robots) if (p.robot is None) == (side == 'site'))
        bridges = []
        folder = str(Path(args.certs).resolve())
        try:
            for robot in robots:
                sides = split_bridges(robot, site=args.site, nc_name=ncs[robot],
                                      endpoint=getattr(args, 'connect', None) or args.listen,
                                      site_tls=folder if side == 'site' else '',
                                      nc_tls=folder if side == 'nc' else '',
                                      transport=config.transport,
                                      stamped=config.commands_stamped, evaluation=False)
                cmd = bridge_command(robot, sides[side], Path(tmp) / f'bridge_{robot}.yaml')
                with open(logs / f'{robot}.zenoh_bridge.log', 'w') as fh:
                    bridges.append(subprocess.Popen(cmd, env=env, stdout=fh,
                                                    stderr=subprocess.STDOUT))
        except ValueError as exc:  # a bad endpoint or site name
            stop_processes(bridges)
            print(f'error: {exc}', file=sys.stderr)
            return 2
        fleet = ProcessFleet(placed, params, tmp=Path(tmp), logs=logs, env=env,
                             respawn=False, log=print)
        print(f'ispace {side}: {len(placed)} nodes and {len(bridges)} bridge(s) on ROS domain '
              f'{args.domain_id}; logs in {logs}', flush=True)
        dead: dict[str, int | None] = {}
        stopped = False
        with stop_on_signals():
            try:
                fleet.start_all()
                procs = [*bridges, *fleet.procs.values()]
                if side == 'site':
                    _send_goal(world, args.domain_id, lambda: stop_requested() or any(
                        p.poll() is not None for p in procs))
                while not stop_requested() and all(p.poll() is None for p in procs):
                    time.sleep(0.2)
                stopped = stop_requested()
                dead = {fqn: p.returncode for fqn, p in fleet.procs.items()
                        if p.poll() is not None}
                dead.update({f'bridge {i}': p.returncode for i, p in enumerate(bridges)
                             if p.poll() is not None})
            finally:
                fleet.stop()
                stop_processes(bridges)
    if dead and not stopped:
        print(f'error: exited: {dead}; see the logs in {logs}', file=sys.stderr)
        return 1
    return 0


def _send_goal(world: Any, domain: int, stop: Any) -> None:
    """Publish the first robot's goal every :data:`GOAL_EVERY` until it has moved."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from ispace_bringup.graph import RUN_OUTPUTS, topic, topic_name
    from ispace_common.qos import EVENT_QOS
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    robot = world.robots[0]
    context = Context()
    rclpy.init(args=[], context=context, domain_id=domain)
    try:
        node = rclpy.create_node('site_goal', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        moved = [False]

        def on_truth(msg: Odometry) -> None:
            p = msg.pose.pose.position
            moved[0] = moved[0] or math.dist((p.x, p.y), robot.start[:2]) > MOVED

        node.create_subscription(Odometry, topic('sim', 'ground_truth', robot=robot.id),
                                 on_truth, 10)
        pub = node.create_publisher(
            PoseStamped, topic_name(RUN_OUTPUTS['goal_pose'], robot=robot.id), EVENT_QOS)
        goal = PoseStamped()
        goal.header.frame_id = 'map'
        goal.pose.position.x, goal.pose.position.y = robot.goal
        goal.pose.orientation.w = 1.0
        last = 0.0
        while not moved[0] and not stop():
            if time.monotonic() - last >= GOAL_EVERY:
                pub.publish(goal)
                last = time.monotonic()
            executor.spin_once(timeout_sec=0.1)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
