"""``ispace certs DIR``: a CA and the site's and the NC's certificates for a TLS link."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ispace_zenoh.certs import DEFAULT_DAYS, DEFAULT_HOSTS, make_set, write_set


def add_command(subparsers: Any) -> None:
    """Add ``ispace certs`` to the ``ispace`` parser (entry point ``ispace.commands``)."""
    p = subparsers.add_parser(
        'certs', help='make a CA and the site and NC certificates of a TLS Zenoh link')
    p.add_argument('dir', type=Path, metavar='DIR',
                   help='directory to write into (made if missing)')
    p.add_argument('--site', default='site', metavar='NAME',
                   help="the site's name: its certificate's common name and file stem "
                        '(default site)')
    p.add_argument('--nc', default='nc', metavar='NAME',
                   help="the NC's name: its certificate's common name and file stem "
                        '(default nc)')
    p.add_argument('--hosts', nargs='+', default=list(DEFAULT_HOSTS), metavar='H',
                   help='DNS names and IP addresses the certificates are valid for '
                        f'(default {" ".join(DEFAULT_HOSTS)})')
    p.add_argument('--days', type=int, default=DEFAULT_DAYS, metavar='N',
                   help=f'days the certificates are valid (default {DEFAULT_DAYS})')
    p.add_argument('--overwrite', action='store_true',
                   help='replace files that exist (default: refuse and write nothing)')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Make and write the set; 0, or 2 with the reason on stderr."""
    try:
        issued = make_set(args.site, args.nc, args.hosts, days=args.days)
        paths = write_set(args.dir, issued, overwrite=args.overwrite)
    except (ValueError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    print(f'copy {args.dir / "ca.pem"} and {args.site}.pem/.key to the site, '
          f'ca.pem and {args.nc}.pem/.key to the NC; keep ca.key off both')
    return 0
