"""The loop's command-line options, shared by ``ispace run`` and the commands that attach.

``ispace run`` takes every option here; ``ispace console`` and ``ispace foxglove`` take the
same loop options (:func:`add_loop_arguments` with ``live=True``: the loop runs until
stopped, paced to the wall clock) or ``--attach`` to join a graph already running on the
ROS domain (:func:`open_graph`). Such commands come from the entry points of the group
``ispace.commands`` (:func:`add_plugin_commands`), so that this package does not depend on
theirs.
"""

from __future__ import annotations

import argparse
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from ispace_common.other_robots import TRAFFIC_SCHEMES

from ispace_bringup.config import SPLITS, RunConfig, RunError
from ispace_bringup.nc import NC_NAMES
from ispace_bringup.placement import GROUPINGS

# The entry-point group of the ``ispace`` subcommands other packages add.
COMMANDS_GROUP = 'ispace.commands'
# The loop options that mean nothing to a graph joined with --attach.
_LOOP_ONLY = ('goal', 'start', 'delay', 'uplink_delay', 'downlink_delay', 'jitter', 'loss',
              'nc', 'traffic', 'compensation', 'params', 'seed', 'camera_rate', 'goal_tolerance',
              'transport', 'record', 'command_latency', 'camera_noise', 'start_jitter',
              'sensing_radius', 'cameras', 'world_goals', 'visible', 'calibration')


def add_loop_arguments(p: argparse.ArgumentParser, *, live: bool = False) -> None:
    """The options that make a loop; ``live``: for a loop that runs until stopped."""
    world = p.add_mutually_exclusive_group() if live else p
    world.add_argument('--world', default=None if live else 'default',
                       help='world name or YAML path (default: default)')
    if live:
        world.add_argument('--attach', action='store_true',
                           help='join a graph already running on the ROS domain instead of '
                                'starting the loop')
        p.add_argument('--domain-id', type=int,
                       default=int(os.environ.get('ROS_DOMAIN_ID', 0)),
                       help='ROS domain id (0-232; default $ROS_DOMAIN_ID or 0): the loop '
                            'started with --visible, or the graph joined with --attach')
        p.add_argument('--visible', action='store_true',
                       help='let other processes on this machine see the loop started here')
        p.add_argument('--world-goals', action='store_true',
                       help="send every robot the world file's goal at start (default: "
                            "the robots wait for the operator's goal)")
    p.add_argument('--goal', nargs=2, type=float, metavar=('X', 'Y'),
                   help="goal [m] (default: the world file's)" if not live else
                   "the first robot's goal at start [m] (default: none)")
    p.add_argument('--start', nargs=3, type=float, metavar=('X', 'Y', 'THETA'),
                   help="start pose [m, m, rad] (default: the world file's)")
    add_link_options(p)
    if not live:
        p.add_argument('--realtime', action='store_true',
                       help='pace the sim to the wall clock (--processes always is)')
        p.add_argument('--processes', action='store_true',
                       help='every node in its own process, over DDS (paced to the wall '
                            'clock)')
        p.add_argument('--split', choices=SPLITS,
                       help='the site and the NC on two hosts joined only by Zenoh over TLS, '
                            'each on a ROS domain of its own (netns: two network namespaces '
                            'of this machine; needs root); a processes run')
        p.add_argument('--respawn', action='store_true',
                       help='with --processes: start a node that dies again (not the sim)')
        add_group_option(p)
        p.add_argument('--time-limit', type=float, default=60.0, help='[s] of sim time')
    if not live:
        p.add_argument('--out', default='results/run', help='results folder')
        p.add_argument('--overwrite', action='store_true',
                       help='write into a results folder that is not empty')
        p.add_argument('--json', action='store_true',
                       help='print the summary as one JSON object on the last line')
    add_model_options(p)
    p.add_argument('--goal-tolerance', type=float, default=0.10,
                   help='arrival radius of the evaluation [m]')
    p.add_argument('--record', help='also record every topic to this rosbag2 (MCAP)')
    p.add_argument('--camera-noise', type=float, metavar='STD',
                   help='camera sensor noise, Gaussian std [grey levels] (seeded by '
                        "--seed; the Case 5 noise: 4; default: the world's camera:, else 0)")
    p.add_argument('--start-jitter', type=float, default=0.0, metavar='M',
                   help='move the start by up to M [m], uniform in a disc drawn from '
                        '--seed (default 0); every robot by a stream of its own')
    p.add_argument('--sensing-radius', type=float, default=0.0, metavar='R',
                   help='each NC keeps only the other robots within R [m] of its own in '
                        'its edge map (nearest-neighbour awareness; default 0: all)')
    p.add_argument('--cameras', metavar='KxL',
                   help="an array of K x L overhead cameras whose edge maps are OR-ed "
                        "(default: the world's cameras, else one camera)")


def add_link_options(p: argparse.ArgumentParser) -> None:
    """The links' options: delays, jitter, loss, the NC, --params, what the uplink carries.

    Shared by every way of starting the loop (``ispace run``, the live loops, ``ispace site``
    and ``ispace nc``), so each takes the same link settings.
    """
    p.add_argument('--delay', type=float, default=0.0,
                   help='total loop delay [s], split evenly between uplink and downlink')
    p.add_argument('--uplink-delay', type=float, help='camera -> NC delay [s]')
    p.add_argument('--downlink-delay', type=float, help='NC -> robot delay [s]')
    p.add_argument('--jitter', type=float, default=0.0, help='delay jitter on each link [s]')
    p.add_argument('--loss', type=float, default=0.0, help='loss probability on each link')
    p.add_argument('--nc', choices=NC_NAMES, default='ispace',
                   help="the network controller: this project's (ispace), the paper's "
                        '(paper) or its Sec. V baseline (baseline); a preset of node '
                        'parameters that --params may change')
    p.add_argument('--traffic', choices=TRAFFIC_SCHEMES, default='rules',
                   help='how each NC keeps clear of the other robots: rules (swept discs in '
                        'its field, keep right, yield: the default), filter (the field on the '
                        'static workspace, a safety filter on the command) or none (only '
                        "through the edge map's edges, the paper's)")
    p.add_argument('--compensation', choices=('none', 'gsm', 'predictor'),
                   help="delay compensation (default: the controller's)")
    p.add_argument('--params', help='ROS 2 parameter YAML for any node')
    p.add_argument('--edge-at-site', action='store_true',
                   help='perception at the site: the uplink carries the edge map (1-bit '
                        'PNG) and the pose instead of frames (Sec. VII)')


def add_group_option(p: argparse.ArgumentParser) -> None:
    """``--groups``: how the nodes of a run with processes share them."""
    p.add_argument('--groups', choices=GROUPINGS, default='node', dest='grouping',
                   help='with processes: node, a process per node (default); robot, each '
                        "robot's NC nodes in one process and the site's in another; host, "
                        "one process per host")


def add_model_options(p: argparse.ArgumentParser) -> None:
    """The options of the models' seed, the camera stream and the robot's playout."""
    p.add_argument('--seed', type=int, default=0, help='seed of noise and link models')
    p.add_argument('--camera-rate', type=float, metavar='HZ',
                   help="camera frames per s (default: the world's camera:, else 5)")
    p.add_argument('--calibration', metavar='FILE',
                   help="the camera's calibration (ispace calibrate): perception maps its "
                        'frames onto the floor through it; needed by a world with camera:')
    p.add_argument('--transport', choices=('compressed', 'raw'), default='compressed',
                   help="what the uplink carries: JPEG (the paper's ~6 KB) or raw bgr8")
    p.add_argument('--command-latency', type=float,
                   help='the robot acts on each command at its frame capture time + S '
                        "(playout buffer; default: the links' worst delay + 0.05 s)")


def loop_config(args: argparse.Namespace) -> RunConfig:
    """The :class:`RunConfig` of parsed loop options.

    :raises RunError: a value out of its range, named by its option.
    """
    up = args.uplink_delay if args.uplink_delay is not None else args.delay / 2
    down = args.downlink_delay if args.downlink_delay is not None else args.delay / 2
    checks = [('--delay', args.delay), ('--uplink-delay', up), ('--downlink-delay', down),
              ('--jitter', args.jitter), ('--command-latency', args.command_latency or 0.0),
              ('--camera-noise', args.camera_noise or 0.0),
              ('--start-jitter', args.start_jitter)]
    if hasattr(args, 'time_limit'):
        checks.append(('--time-limit', args.time_limit))
    for name, value in checks:
        if not (value >= 0.0):
            raise RunError(f'{name} must be at least 0, got {value}')
    if not 0.0 <= args.loss <= 1.0:
        raise RunError(f'--loss must be in [0, 1], got {args.loss}')
    extra: dict[str, Any] = {}
    if hasattr(args, 'out'):  # ispace run's own
        extra = dict(realtime=args.realtime, processes=args.processes,
                     time_limit=args.time_limit, out=Path(args.out),
                     overwrite=args.overwrite, respawn=args.respawn, split=args.split,
                     grouping=args.grouping)
    return RunConfig(
        world=args.world or 'default', goal=tuple(args.goal) if args.goal else None,
        start=tuple(args.start) if args.start else None, uplink_delay=up, downlink_delay=down,
        jitter=args.jitter, loss=args.loss, compensation=args.compensation,
        params_file=Path(args.params) if args.params else None, seed=args.seed,
        camera_rate=args.camera_rate, goal_tolerance=args.goal_tolerance,
        transport=args.transport, record=Path(args.record) if args.record else None,
        command_latency=args.command_latency, camera_noise=args.camera_noise,
        start_jitter=args.start_jitter, nc=args.nc, sensing_radius=args.sensing_radius,
        traffic=args.traffic,
        calibration=Path(args.calibration) if args.calibration else None,
        cameras=args.cameras, edge_at_site=getattr(args, 'edge_at_site', False), **extra)


def open_graph(args: argparse.Namespace, parser: argparse.ArgumentParser | None = None) -> Any:
    """The graph of a live command's options: a loop started here, or one joined.

    :param parser: the command's parser, whose defaults tell which loop options were given
        (refused with ``--attach``: they would not reach a graph running elsewhere).
    :raises RunError: a bad option, world or parameter; or nothing to attach to.
    """
    from ispace_bringup.live import attached, live_loop

    if args.attach:
        if parser is not None:
            given = [name for name in _LOOP_ONLY
                     if getattr(args, name, None) != parser.get_default(name)]
            if given:
                flags = ', '.join('--' + n.replace('_', '-') for n in given)
                raise RunError(f'--attach joins a graph running elsewhere: {flags} cannot '
                               'apply to it')
        return attached(args.domain_id)
    return live_loop(loop_config(args), visible=args.visible,
                     domain_id=args.domain_id if args.visible else None,
                     world_goals=args.world_goals)


def add_plugin_commands(sub: Any) -> None:
    """Add the subcommands other installed packages register (``ispace.commands``).

    One that cannot be loaded (a dependency missing) still appears, and says why when it is
    called: the other commands keep working.
    """
    for ep in sorted(entry_points(group=COMMANDS_GROUP), key=lambda e: e.name):
        try:
            ep.load()(sub)
        except Exception as exc:  # an ImportError, or a bug of that package
            # every argument is taken as it comes (none is an option): it only says why
            broken = sub.add_parser(ep.name, help=f'(cannot load: {exc})', add_help=False,
                                    prefix_chars='\x00')
            broken.add_argument('rest', nargs='*')
            broken.set_defaults(func=_cannot_load(ep.name, ep.value, exc))


def _cannot_load(name: str, where: str, exc: Exception) -> Any:
    """The function of a subcommand whose package failed to load: exit status 2."""

    def report(args: argparse.Namespace) -> int:
        print(f'error: ispace {name} is installed ({where}) but cannot load: {exc!r}',
              file=sys.stderr)
        return 2

    return report
