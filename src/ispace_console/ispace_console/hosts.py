"""The names the console answers to: the Host names of the address it is bound to (no ROS).

A browser names the server it talks to in each request's ``Host`` header, and a page's
scripts carry their page's origin in ``Origin``. A site that points its own DNS name at
this machine (DNS rebinding) gets requests here with its name in ``Host``; the console
serves only the names its bound address is reached by:

- a loopback address: ``localhost``, ``127.0.0.1`` and ``::1`` (and the address itself);
- a specific address: that address, and the machine's name (``gethostname``, ``getfqdn``)
  when it resolves to it;
- ``0.0.0.0``, ``::`` or empty (every interface): that literal, loopback's names, the
  machine's names and every address they resolve to (the address a connection came in at
  is taken too, see :mod:`ispace_console.access`);
- a name: the name, its addresses, and the machine's names when they resolve to one of them.

Names are compared lowercase without a trailing dot, addresses in their compressed form.
Lookups run in a thread of their own with a deadline, so a resolver that hangs delays the
start by that much at most (the names found by then are kept).
"""

from __future__ import annotations

import ipaddress
import re
import socket
import threading
from collections.abc import Callable

from ispace_common.network import is_loopback

LOOPBACK_NAMES = frozenset({'localhost', '127.0.0.1', '::1'})
WILDCARDS = ('', '0.0.0.0', '::')
LOOKUP_TIMEOUT = 2.0  # [s] for all the name lookups of one start
_LABELS = re.compile(r'[a-z0-9_]([a-z0-9_-]*[a-z0-9_])?(\.[a-z0-9_]([a-z0-9_-]*[a-z0-9_])?)*')


def normal_name(name: str) -> str | None:
    """``name`` as names are compared (an address compressed, IPv4-mapped ones as IPv4).

    :returns: None when it is neither an IP address nor a DNS name (``[::1]`` is taken).
    """
    if name.startswith('[') and name.endswith(']'):
        name = name[1:-1]
    name = name.lower().removesuffix('.')
    try:
        address = ipaddress.ip_address(name)
    except ValueError:
        return name if len(name) <= 253 and _LABELS.fullmatch(name) else None
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        address = address.ipv4_mapped
    return address.compressed


def split_host(value: str) -> tuple[str, int | None] | None:
    """(name, port or None) of a ``Host`` value: ``name``, ``name:port``, ``[v6]:port``.

    :returns: None when malformed (an IPv6 address must be bracketed, as in a URL).
    """
    value = value.strip()
    port: int | None = None
    if value.startswith('['):
        end = value.find(']')
        if end < 0:
            return None
        name, rest = value[:end + 1], value[end + 1:]
        if rest:
            if not rest.startswith(':'):
                return None
            port = _port(rest[1:])
            if port is None:
                return None
        try:
            ipaddress.IPv6Address(name[1:-1])
        except ValueError:
            return None
        normal = normal_name(name)
        return (normal, port) if normal is not None else None
    name, colon, rest = value.partition(':')
    if colon:
        port = _port(rest)
        if port is None:
            return None
    normal = normal_name(name)
    return (normal, port) if normal is not None and ':' not in normal else None


def _port(text: str) -> int | None:
    if not (text.isascii() and text.isdigit()) or len(text) > 5 or int(text) > 65535:
        return None
    return int(text)


def _addresses(name: str) -> list[str]:
    """The addresses ``name`` resolves to (none when it does not)."""
    try:
        infos = socket.getaddrinfo(name, None, proto=socket.IPPROTO_TCP)
    except (OSError, UnicodeError):
        return []
    found = (normal_name(str(info[4][0]).split('%')[0]) for info in infos)
    return [a for a in found if a is not None]


# (name, one of its addresses, or None just to say that the name exists)
Found = list[tuple[str, str | None]]


def _resolve(name: str, out: Found) -> None:
    out.append((name, None))
    out.extend((name, address) for address in _addresses(name))


def _machine(out: Found) -> None:
    """This machine's names (``gethostname``, ``getfqdn``) and their addresses."""
    _resolve(socket.gethostname(), out)
    _resolve(socket.getfqdn(), out)


def _bounded(work: Callable[[Found], None], timeout: float) -> Found:
    """What ``work`` found before it ended or ``timeout`` [s] passed (it may go on, unheard)."""
    out: Found = []
    thread = threading.Thread(target=work, args=(out,), name='ispace-console-names',
                              daemon=True)
    thread.start()
    thread.join(timeout)
    return list(out)


def _names(found: Found) -> set[str]:
    normal = (normal_name(name) for name, _ in found)
    return {n for n in normal if n is not None} | {a for _, a in found if a is not None}


def bound_names(host: str, timeout: float = LOOKUP_TIMEOUT) -> frozenset[str]:
    """The names (and addresses) a server bound to ``host`` is reached by; see the module.

    :param timeout: [s] for all the lookups together.
    """
    own = normal_name(host) if host.strip() else ''
    if own is None:
        return frozenset()
    if own in WILDCARDS:
        literal = {own} if own else {'0.0.0.0', '::'}
        return frozenset({*literal, *LOOPBACK_NAMES, *_names(_bounded(_machine, timeout))})
    if is_loopback(own):
        return frozenset({own, *LOOPBACK_NAMES})
    try:
        ipaddress.ip_address(own)
    except ValueError:  # a name: its addresses, and the machine's names that share one
        def work(out: Found) -> None:
            _resolve(own, out)
            _machine(out)
        found = _bounded(work, timeout)
        addresses = {a for n, a in found if n == own and a is not None}
    else:
        found = _bounded(_machine, timeout)
        addresses = {own}
    sharing: Found = [(n, a) for n, a in found if a in addresses]
    return frozenset({own, *addresses, *_names(sharing)})


def parse_allowed(value: str) -> tuple[str, int | None]:
    """An ``--allowed-host`` value: ``NAME`` (with the console's port) or ``NAME:PORT``.

    :raises ValueError: neither a DNS name nor an address, or a bad port.
    """
    parsed = split_host(value)
    if parsed is None or not parsed[0]:
        raise ValueError(f'--allowed-host {value!r} is not a host name or address (NAME or '
                         'NAME:PORT; an IPv6 address in brackets)')
    return parsed
