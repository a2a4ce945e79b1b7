"""``ispace console``: the loop (or a graph joined with ``--attach``) and its web page.

The loop runs paced to the wall clock in the background threads of its
:class:`~ispace_bringup.live.LiveGraph`, the console's node in one of its own; the web
server's asyncio loop runs in the main thread until SIGINT or SIGTERM, then both close.
Bad values of the console's own options (an empty ``--token``, an ``--allowed-host`` that
is not a host name, a port out of range) end it with exit status 2 before the loop starts.
"""

from __future__ import annotations

import argparse
import asyncio
import secrets
import signal
import socket
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from ispace_common.network import is_loopback

from ispace_console.hosts import WILDCARDS, normal_name, parse_allowed
from ispace_console.hub import Hub, Requests
from ispace_console.server import ConsoleServer, page_url


def url_token(host: str, token: str | None) -> str | None:
    """The token the URL needs: ``token``; else a random one off loopback, else none."""
    if token is None and not is_loopback(host):
        return secrets.token_urlsafe(16)
    return token


def link_limits() -> dict[str, tuple[float, float]]:
    """The ranges of the link values a page may set: the relay's declared ones."""
    from ispace_delay.parameters import PARAMS

    return {p.name: (float(p.low), float(p.high)) for p in PARAMS
            if p.name in ('delay', 'jitter', 'loss') and p.low is not None
            and p.high is not None}


@dataclass
class Console:
    """A console attached to a graph: its node (on the graph) and its web application."""

    node: Any
    server: ConsoleServer


def shown_host(host: str) -> str:
    """The host of the printed URL: the machine's name for a server on every interface."""
    if (normal_name(host) if host.strip() else '') in WILDCARDS:
        return socket.gethostname()
    return host


def attach_console(graph: Any, *, token: str | None = None, host: str = '127.0.0.1',
                   allowed_hosts: Iterable[tuple[str, int | None]] = ()) -> Console:
    """Make the console's node on ``graph`` (before ``graph.start()``) and its server.

    :param host: the address it will be served on; :param allowed_hosts: more names it
        answers to (:class:`~ispace_console.server.ConsoleServer`).
    """
    from ispace_console.console_node import ConsoleNode

    hub, requests = Hub(), Requests()
    node = ConsoleNode(graph.robots, hub, requests, followups=graph.link_followups,
                       context=graph.context)
    graph.add(node)
    mode = 'world' if graph.world_name is not None else 'attach'
    server = ConsoleServer(hub, requests, robots=graph.robots, mode=mode,
                           world=graph.world_name, limits=link_limits(), token=token,
                           host=host, allowed_hosts=allowed_hosts)
    return Console(node, server)


def add_command(subparsers: Any) -> None:
    """Add ``ispace console`` to the ``ispace`` parser (entry point ``ispace.commands``)."""
    from ispace_bringup.live_cli import add_loop_arguments

    p = subparsers.add_parser(
        'console', help="the operator's console in the browser: view, goals, links, stop-all")
    p.add_argument('--port', type=int, default=8080, help='HTTP port of the page (default 8080)')
    p.add_argument('--host', default='127.0.0.1',
                   help='address to serve on (default 127.0.0.1: this machine only); any '
                        'other needs a token in the URL')
    p.add_argument('--token', help='the URL token, not empty (default: a random one when '
                                   '--host is not loopback, none otherwise)')
    p.add_argument('--allowed-host', action='append', default=[], metavar='NAME[:PORT]',
                   help='another name the page is reached by (a DNS alias, a tunnel or '
                        'port mapping with its port); repeatable. Requests naming any '
                        'other host are refused')
    add_loop_arguments(p, live=True)
    p.set_defaults(func=lambda args: run(args, p))


def run(args: argparse.Namespace, parser: argparse.ArgumentParser | None = None) -> int:
    """Start the graph and the console, serve until SIGINT/SIGTERM; the exit status."""
    from ispace_bringup.config import RunError
    from ispace_bringup.live_cli import open_graph
    from ispace_common.params import ParameterError
    from ispace_sim.world import WorldError

    if not 0 <= args.port <= 65535:
        print(f'error: --port must be in [0, 65535], got {args.port}', file=sys.stderr)
        return 2
    if args.token == '':
        print('error: --token must not be empty (an empty token would let anyone in); leave '
              'it out for none on loopback, a random one otherwise', file=sys.stderr)
        return 2
    try:
        allowed = [parse_allowed(value) for value in args.allowed_host]
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    token = url_token(args.host, args.token)
    try:
        graph = open_graph(args, parser)
    except (RunError, ParameterError, WorldError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    try:
        console = attach_console(graph, token=token, host=args.host, allowed_hosts=allowed)
        graph.start()
        return asyncio.run(_serve(console, graph, args.host, args.port, token))
    finally:
        graph.close()


async def _serve(console: Console, graph: Any, host: str, port: int, token: str | None) -> int:
    from ispace_console.server import serve

    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    got: list[int] = []

    def on_signal(signum: int) -> None:
        got.append(signum)
        stop.set()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, on_signal, sig)

    def started(bound: int) -> None:
        what = graph.world_name if graph.world_name is not None else 'the attached graph'
        print(f'console of {what} ({", ".join(graph.robots)}): '
              f'{page_url(shown_host(host), bound, token)}', flush=True)

    async def watch() -> None:  # the loop's thread died: nothing left to show
        while not stop.is_set():
            if not graph.running:
                print(f'error: the loop stopped: {graph.error!r}', file=sys.stderr)
                got.append(-1)
                stop.set()
            await asyncio.sleep(0.5)

    watcher = asyncio.create_task(watch())
    try:
        await serve(console.server.app(), host, port, stop, started)
    except OSError as exc:
        print(f'error: cannot serve on {host}:{port}: {exc}', file=sys.stderr)
        return 2
    finally:
        watcher.cancel()
    if got and got[0] == -1:
        return 1
    from ispace_common.signals import exit_status

    return exit_status(got[0]) if got else 0
