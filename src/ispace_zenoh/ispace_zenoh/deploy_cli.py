"""``ispace site`` and ``ispace nc``: one side of a deployment each, on two real hosts.

Each starts its side's nodes of the graph table as processes on this host's ROS domain
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: DDS stays on the host) and its
``zenoh_bridge`` (:func:`ispace_zenoh.split_runner.split_bridges`, without the evaluation
traffic): the site (simulator, camera) connects out to the NC (``--connect tls/HOST:PORT``),
the NC (relays, perception, planner, control of each UGV) listens (``--listen
tls/0.0.0.0:PORT``), both with the certificates of ``ispace certs`` (``--certs DIR``: this
host's own folder of it). Each side's bridges take only the far end's certificate name:
the site's only its NC's (``--nc-name``), the NC's only its site's (``--site``); any other
certificate of the same CA may connect but exchanges no sample. Both take the link options
of ``ispace run`` (delays, jitter, loss, ``--nc``, ``--params``, ...) and send each other
their resulting settings: an end whose far end runs with other settings stops with the
differences (exit status 2). The site sends each robot its goal (the world's; ``--goal`` sets
the first robot's) every second until that robot has moved, so either side may start first;
``--groups`` puts each side's nodes in fewer processes as in ``ispace run``. With ``--out``
the site writes each robot's figures from its ground truth when it stops. The nodes are the
``site`` or ``nc`` placement of the run core (:mod:`ispace_bringup.core`). Both run until
SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from ispace_bringup.live_cli import add_group_option, add_link_options, add_model_options

from ispace_zenoh.agreement import SETTINGS_TOPICS, SETTINGS_TYPE, link_settings

SIDES = ('site', 'nc')
# the loop options ispace site and ispace nc do not take, at ispace run's defaults
_RUN_DEFAULTS = dict(start=None, camera_noise=None, start_jitter=0.0, sensing_radius=0.0,
                     cameras=None, record=None, goal_tolerance=0.10)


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
                       help="the NC's Zenoh endpoint (its certificate names HOST); the k-th "
                            'robot of the world (from 0) meets its NC on PORT + k')
        p.add_argument('--goal', nargs=2, type=float, metavar=('X', 'Y'),
                       help="the first robot's goal [m] (default: the world file's)")
        p.add_argument('--nc-name', action='append', metavar='NAME[=UGV,...]',
                       help="the NC's certificate name, the one whose commands the robots "
                            'take (default nc); NAME=ugv0,ugv1 for the UGVs one of several '
                            'NCs serves (repeatable; a plain NAME serves the others)')
    else:
        p.add_argument('--listen', required=True, metavar='tls/ADDRESS:PORT',
                       help='where to listen for the site, e.g. tls/0.0.0.0:7447; the k-th '
                            'robot of the world (from 0) on PORT + k')
        p.add_argument('--robots', metavar='UGV[,UGV]',
                       help='the UGVs this NC serves (default: every robot of the world)')
        p.set_defaults(goal=None)
    p.add_argument('--certs', required=True, metavar='DIR',
                   help="this host's folder of `ispace certs` (OUT/<name>/: ca.pem, its "
                        'certificate and key; never the CA key)')
    p.add_argument('--site', default='site', metavar='NAME',
                   help="the site's name: its keys' second part and its certificate's name "
                        '(default site)')
    p.add_argument('--world', default='default', help='world name or YAML path (the same '
                   'on both hosts)')
    # emulated on top of the real link, the same on both hosts (checked): the NC's relays
    # delay, the site's robot plays the commands out
    add_link_options(p)
    add_model_options(p)
    add_group_option(p)
    if side == 'site':
        p.add_argument('--out', metavar='DIR', dest='figures',
                       help="write each robot's figures (trajectory.csv, summary.json), "
                            'measured from its ground truth, here when the site stops')
        p.add_argument('--goal-tolerance', type=float, default=0.10,
                       help='arrival radius of the figures [m]')
    p.set_defaults(**{k: v for k, v in _RUN_DEFAULTS.items()
                      if side == 'nc' or k != 'goal_tolerance'})
    p.add_argument('--domain-id', type=int,
                   default=int(os.environ.get('ROS_DOMAIN_ID', 0) or 0),
                   help="this host's ROS domain (default $ROS_DOMAIN_ID or 0)")
    p.add_argument('--logs', default=f'results/{side}', help="the nodes' log folder")
    p.set_defaults(func=lambda args, side=side: run(args, side))


def _parameters(args: argparse.Namespace, tmp: Path) -> tuple[Any, Any, dict[str, Any]]:
    """The run's config, world and every node's parameters (as ``ispace run --processes``)."""
    from ispace_bringup.config import prepare_world, with_world_camera
    from ispace_bringup.live_cli import loop_config
    from ispace_bringup.run_parameters import node_parameters

    config = dataclasses.replace(loop_config(args), processes=True, out=tmp,
                                 grouping=args.grouping)
    world, world_file = prepare_world(config, tmp)
    config = with_world_camera(config, world)
    return config, world, node_parameters(config, world_file)


def settings(config: Any, params: dict[str, Any], robots: list[str]) -> dict[str, Any]:
    """Each UGV's settings both ends must share (:func:`ispace_zenoh.agreement.link_settings`)."""
    from ispace_bringup.run_parameters import run_links

    links = run_links(params, robots)
    return {rid: link_settings(
        rid, links=[links[rid].uplink.delay, links[rid].uplink.jitter, links[rid].uplink.loss,
                    links[rid].downlink.delay, links[rid].downlink.jitter,
                    links[rid].downlink.loss],
        playout=params['/sim'].get('command_latency', 0.0), nc=config.nc,
        stamped=config.commands_stamped, transport=config.transport,
        camera_rate=config.camera_hz, compensation=config.compensation,
        edge_at_site=config.edge_at_site) for rid in robots}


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
    from ispace_bringup.core import RunCore
    from ispace_bringup.graph import expand
    from ispace_bringup.placement import Host, Where, placement
    from ispace_common.signals import stop_on_signals, stop_requested
    from ispace_netns.hosts import ros_env

    from ispace_zenoh.session import robot_endpoint
    from ispace_zenoh.split_runner import (
        bridge_command,
        nc_remaps,
        split_bridges,
        take_in_namespace,
    )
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
        host: Host = 'site' if side == 'site' else 'nc'
        where = placement(expand(robots, edge_at_site=config.edge_at_site), mode=side,
                          grouping=args.grouping, hosts=[host])
        clocks: dict[str, str] = {}  # each robot's bridged /clock at the NC
        core = RunCore(where, params, tmp=Path(tmp), logs=logs, env=env, log=print,
                       remaps=nc_remaps(clocks), edge_at_site=config.edge_at_site)
        folder = str(Path(args.certs).resolve())
        try:
            index = {r.id: k for k, r in enumerate(world.robots)}  # the world's, both ends
            for robot in robots:
                endpoint = robot_endpoint(getattr(args, 'connect', None) or args.listen,
                                          index[robot])
                sides = split_bridges(robot, site=args.site, nc_name=ncs[robot],
                                      endpoint=endpoint,
                                      site_tls=folder if side == 'site' else '',
                                      nc_tls=folder if side == 'nc' else '',
                                      transport=config.transport,
                                      stamped=config.commands_stamped, evaluation=False,
                                      edge_at_site=config.edge_at_site)
                clocks[robot] = take_in_namespace(robot, sides, params)
                for end, values in sides.items():  # each end's settings to the other
                    other = 'nc' if end == 'site' else 'site'
                    values['outgoing'] += \
                        f',{SETTINGS_TOPICS[end].format(robot=robot)}={SETTINGS_TYPE}'
                    values['incoming'] += \
                        f',{SETTINGS_TOPICS[other].format(robot=robot)}={SETTINGS_TYPE}'
                name = f'{robot}.zenoh_bridge'
                core.add_link(name, Where(host, name), bridge_command(
                    robot, sides[side], Path(tmp) / f'bridge_{robot}.yaml'))
        except ValueError as exc:  # a bad endpoint or site name
            print(f'error: {exc}', file=sys.stderr)
            return 2
        print(f'ispace {side}: {len(where.placed)} nodes in {len(core.groups)} process(es) and '
              f'{len(core.links)} bridge(s) on ROS domain {args.domain_id}; logs in {logs}',
              flush=True)
        dead: dict[str, int] = {}
        stopped = False
        refused: dict[str, list[str]] = {}
        from ispace_zenoh.deploy_watch import DeployWatch

        starts = {r.id: (r.start, r.goal) for r in world.robots if r.id in robots}
        watch = DeployWatch(side, args.domain_id, settings(config, params, robots),
                            starts if side == 'site' else None)
        with stop_on_signals():
            try:
                core.start_all()
                while not stop_requested() and not core.exited():
                    watch.spin(0.2)
                    if watch.mismatch:
                        refused = watch.mismatch
                        break
                stopped = stop_requested()
                dead = core.exited()
            finally:
                core.stop()
                if side == 'site' and args.figures:  # --out (not ispace run's own --out)
                    summary = watch.write_figures(Path(args.figures), args.goal_tolerance)
                    print(f'figures in {args.figures}: reached {summary["reached"]}',
                          flush=True)
                watch.close()
    if refused:
        far = 'NC' if side == 'site' else 'site'
        for rid, found in refused.items():
            print(f'error: {rid}: the {far} runs with other link settings than this {side} '
                  f'(give both ends the same options): {"; ".join(found)}', file=sys.stderr)
        return 2
    if dead and not stopped:
        print(f'error: exited: {dead}; see the logs in {logs}', file=sys.stderr)
        return 1
    return 0
