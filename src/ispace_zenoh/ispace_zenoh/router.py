"""``ispace-zenoh-router``: one Zenoh router that many sites and one NC host meet through.

Every bridge (``mode: client``) connects out to the router, so neither a site nor the NC
host needs an open port but the router's; the key space (``ispace/<site>/<ugv>/...``) keeps
the sites apart. Like the bridges' sessions it uses only the endpoints given (no multicast
or gossip scouting), with TLS and mutual authentication when a certificate directory is
given. It runs until SIGINT or SIGTERM and exits 0 then, 2 on a bad option or a session
that cannot open.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from types import FrameType

import zenoh

from ispace_zenoh.session import SessionError, check_endpoint, open_session
from ispace_zenoh.tls import TlsFiles, apply, check_endpoints, tls_settings

DEFAULT_LISTEN = 'tcp/127.0.0.1:7447'


def router_config(listen: Sequence[str], tls: TlsFiles | None = None) -> zenoh.Config:
    """The Zenoh config of a router listening on ``listen`` (TLS only with ``tls``).

    :raises ValueError: no endpoint, a malformed one, or one whose protocol does not match
        ``tls`` (see :func:`ispace_zenoh.tls.check_endpoints`).
    """
    if not listen:
        raise ValueError('a router needs at least one listen endpoint')
    for endpoint in listen:
        check_endpoint(endpoint)
    check_endpoints(list(listen), tls)
    config: zenoh.Config = zenoh.Config()
    apply(config, {
        'mode': 'router',
        'listen/endpoints': list(listen),
        'connect/endpoints': [],
        'scouting/multicast/enabled': False,
        'scouting/gossip/enabled': False,
        'timestamping/enabled': True,
    })
    if tls is not None:
        apply(config, tls_settings(tls))
    return config


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='ispace-zenoh-router', description=__doc__.split('\n')[0])
    p.add_argument('--listen', action='append', metavar='PROTO/ADDR',
                   help=f'an endpoint to listen on (repeatable; default {DEFAULT_LISTEN})')
    p.add_argument('--tls-dir', type=Path, metavar='DIR',
                   help='`ispace certs` directory: TLS only with mutual authentication')
    p.add_argument('--tls-name', default='nc', metavar='NAME',
                   help="the router's certificate in --tls-dir (NAME.pem, NAME.key; default nc)")
    return p


def main(argv: Sequence[str] | None = None) -> None:
    """Open the router, print ``ready`` with its endpoints, wait for SIGINT or SIGTERM."""
    args = _parser().parse_args(argv)
    listen = args.listen or [DEFAULT_LISTEN]
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        tls = TlsFiles.in_dir(args.tls_dir, args.tls_name) if args.tls_dir else None
        session = open_session(router_config(listen, tls))
    except (ValueError, FileNotFoundError, SessionError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        sys.exit(2)
    print(f'ready: router {session.info.zid()} on {", ".join(listen)}', flush=True)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        session.close()  # type: ignore[no-untyped-call]
    sys.exit(0)
