"""``ispace foxglove``: the loop (started here, or joined with ``--attach``) served to Foxglove.

Registered through the ``ispace.commands`` entry point group; the loop options are those of
``ispace run`` (:func:`ispace_bringup.live_cli.add_loop_arguments`). The command runs until
SIGINT or SIGTERM, then stops the server and closes the loop.
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from typing import Any

from ispace_bringup.config import RunError
from ispace_bringup.live_cli import add_loop_arguments, open_graph
from ispace_common.network import is_loopback
from ispace_common.signals import exit_status, received_signal, stop_on_signals
from rclpy.parameter import Parameter

from ispace_foxglove.bridge import BridgeError, FoxgloveBridge
from ispace_foxglove.origins import normalise_origin

DEFAULT_PORT = 8765  # Foxglove's default WebSocket port
# [s] between two looks at the stop flag and the loop's thread
_POLL = 0.2


def add_command(subparsers: Any) -> None:
    """Add ``foxglove`` to the ``ispace`` subcommands."""
    p = subparsers.add_parser(
        'foxglove', help='serve the loop to Foxglove (WebSocket, ws://127.0.0.1:8765)',
        description='A Foxglove WebSocket server on the loop: every topic with its ros2msg '
                    'schema, the guidance field as an image, goals published from Foxglove '
                    'on /<id>/goal_pose.')
    p.add_argument('--port', type=int, default=DEFAULT_PORT,
                   help=f'WebSocket port (default {DEFAULT_PORT}; 0: any free port)')
    p.add_argument('--host', default='127.0.0.1',
                   help='address to listen on (default 127.0.0.1; another one lets anyone '
                        'who reaches it watch and send goals: the protocol has no login)')
    p.add_argument('--allow-origin', action='append', default=[], metavar='ORIGIN',
                   help='let web pages of ORIGIN (scheme://host[:port], e.g. '
                        'https://app.foxglove.dev for the Foxglove web app) connect; '
                        'repeatable. Taken anyway: clients that send no Origin (Foxglove '
                        'desktop, scripts) and loopback pages (http://localhost:PORT ...)')
    add_loop_arguments(p, live=True)
    p.set_defaults(func=partial(run, parser=p))


def run(args: argparse.Namespace, parser: argparse.ArgumentParser | None = None) -> int:
    """Serve until a stop signal; the exit status (2: bad option, or nothing to serve)."""
    if not 0 <= args.port <= 65535:
        print(f'error: --port must be in [0, 65535], got {args.port}', file=sys.stderr)
        return 2
    try:
        origins = [normalise_origin(o) for o in args.allow_origin]
    except ValueError as exc:
        print(f'error: --allow-origin: {exc}', file=sys.stderr)
        return 2
    try:
        graph = open_graph(args, parser)
    except (RunError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    try:
        bridge = FoxgloveBridge(
            host=args.host, port=args.port, allowed_origins=origins, context=graph.context,
            name=f'ispace {graph.world_name or "(attached)"}',
            parameter_overrides=[Parameter('use_sim_time', value=True)]
            if graph.world_name is not None else [])
    except BridgeError as exc:
        graph.close()
        print(f'error: {exc}', file=sys.stderr)
        return 2
    if graph.world_name is None and bridge.count_publishers('/clock'):
        bridge.set_parameters([Parameter('use_sim_time', value=True)])  # a simulated graph
    if not is_loopback(args.host):
        print(f'warning: listening on {args.host}: anyone who reaches it can watch the loop '
              'and send goals', file=sys.stderr)
    graph.add(bridge)
    try:
        with stop_on_signals() as stopped:
            graph.start()
            print(f'Foxglove WebSocket server: ws://{args.host}:{bridge.port} '
                  f'(robots: {", ".join(graph.robots)}; goals on /<id>/goal_pose); '
                  'Ctrl-C stops', flush=True)
            while not stopped() and graph.running:
                time.sleep(_POLL)
            signum = received_signal()
    finally:
        bridge.stop_server()
        graph.close()
    error = getattr(graph, 'error', None)
    if error is not None:
        print(f'error: the loop stopped: {error}', file=sys.stderr)
        return 1
    return exit_status(signum) if signum is not None else 0
