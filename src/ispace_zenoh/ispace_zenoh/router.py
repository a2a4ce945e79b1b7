"""``ispace-zenoh-router``: one Zenoh router that many sites and one NC host meet through.

Every bridge (``mode: client``) connects out to the router, so neither a site nor the NC
host needs an open port but the router's; the key space (``ispace/<site>/<ugv>/...``) keeps
the sites apart. Like the bridges' sessions it uses only the endpoints given (no multicast
or gossip scouting). With a certificate folder (``--tls-dir``: its own folder of ``ispace
certs``, a router's certificate) it is TLS only with mutual authentication, and its access
control, default deny, forwards only what the routes (``--serve NC=SITE/UGV,...``) allow:
each site's uplink keys of its UGVs to the NC that serves them, and that NC's downlink keys
back to the site; any other certificate name gets nothing. Without certificates it listens
on loopback only. It runs until SIGINT or SIGTERM and exits 0 then, 2 on a bad option or a
session that cannot open.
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

from ispace_zenoh.session import SessionError, check_endpoint, open_session, secured_config
from ispace_zenoh.tls import Grant, TlsFiles

DEFAULT_LISTEN = 'tcp/127.0.0.1:7447'


def router_config(listen: Sequence[str], tls: TlsFiles | None = None,
                  grants: Sequence[Grant] = ()) -> zenoh.Config:
    """The Zenoh config of a router listening on ``listen`` (TLS only with ``tls``).

    :param grants: what each far end may send and get (:func:`ispace_zenoh.split.router_grants`);
        required with ``tls``.
    :raises ValueError: no endpoint, a malformed one, one whose protocol does not match
        ``tls``, a plaintext one off loopback, or TLS without grants.
    """
    if not listen:
        raise ValueError('a router needs at least one listen endpoint')
    for endpoint in listen:
        check_endpoint(endpoint)
    return secured_config({
        'mode': 'router',
        'listen/endpoints': list(listen),
        'connect/endpoints': [],
        'scouting/multicast/enabled': False,
        'scouting/gossip/enabled': False,
        'timestamping/enabled': True,
    }, list(listen), tls, grants, None)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='ispace-zenoh-router', description=__doc__.split('\n')[0])
    p.add_argument('--listen', action='append', metavar='PROTO/ADDR',
                   help=f'an endpoint to listen on (repeatable; default {DEFAULT_LISTEN})')
    p.add_argument('--tls-dir', type=Path, metavar='DIR',
                   help="the router's folder of `ispace certs` (OUT/<name>/): TLS only with "
                        'mutual authentication and access control by --serve')
    p.add_argument('--tls-name', metavar='NAME',
                   help="the router's certificate in --tls-dir (default: its one certificate)")
    p.add_argument('--serve', action='append', default=[], metavar='NC=SITE/UGV[,SITE/UGV]',
                   help='an NC certificate name and the UGVs it serves (repeatable; needed '
                        'with --tls-dir: nothing else is forwarded)')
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
        from ispace_zenoh.split import parse_routes, router_grants

        tls = TlsFiles.in_dir(args.tls_dir, args.tls_name) if args.tls_dir else None
        if args.serve and tls is None:
            raise ValueError('--serve needs --tls-dir: without certificates there are no '
                             'names to check')
        session = open_session(router_config(listen, tls,
                                             router_grants(parse_routes(args.serve))))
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
