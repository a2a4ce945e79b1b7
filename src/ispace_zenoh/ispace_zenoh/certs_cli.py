"""``ispace certs OUT``: a CA and the certificates of a deployment's sites, NCs and router."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ispace_zenoh.certs import (
    CA_NAME,
    DEFAULT_DAYS,
    DEFAULT_HOSTS,
    make_deployment,
    read_ca,
    write_deployment,
)


def add_command(subparsers: Any) -> None:
    """Add ``ispace certs`` to the ``ispace`` parser (entry point ``ispace.commands``)."""
    p = subparsers.add_parser(
        'certs', help="make a CA and the sites', NCs' and router's certificates of TLS links")
    p.add_argument('dir', type=Path, metavar='OUT',
                   help='folder to write into (made if missing): OUT/ca/ and OUT/<name>/')
    p.add_argument('--site', nargs='+', metavar='NAME',
                   help="the sites' names: each certificate's common name and folder "
                        '(a new CA: default site; a site certificate can only connect)')
    p.add_argument('--nc', nargs='+', metavar='NAME',
                   help="the NCs' names (a new CA: default nc; an NC may listen or connect)")
    p.add_argument('--router', metavar='NAME',
                   help="a router's name (ispace-zenoh-router; default: none)")
    p.add_argument('--hosts', nargs='+', default=list(DEFAULT_HOSTS), metavar='H',
                   help='DNS names and IP addresses the NCs and the router are reached at '
                        f'(default {" ".join(DEFAULT_HOSTS)})')
    p.add_argument('--days', type=int, default=DEFAULT_DAYS, metavar='N',
                   help=f'days the certificates are valid (default {DEFAULT_DAYS})')
    p.add_argument('--overwrite', action='store_true',
                   help='replace files that exist, the CA too (default: refuse and write '
                        'nothing; an existing OUT/ca/ signs the new names)')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Make and write the certificates; 0, or 2 with the reason on stderr."""
    out: Path = args.dir
    try:
        ca = None
        if not args.overwrite and (out / CA_NAME).exists():
            ca = read_ca(out)  # more ends of the same deployment: the names given only
        sites, ncs = args.site or [], args.nc or []
        if ca is None:  # a new deployment has a site and an NC at least
            sites, ncs = sites or ['site'], ncs or ['nc']
        deployment = make_deployment(sites, ncs, router=args.router, hosts=args.hosts,
                                     days=args.days, ca=ca)
        paths = write_deployment(out, deployment, overwrite=args.overwrite)
    except (ValueError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    names = ', '.join(f'{out / n}/' for n in deployment.ends)
    print(f'give each host its own folder ({names}) as --certs; keep {out / CA_NAME}/ '
          '(its ca.key signs new certificates) off every host')
    return 0
