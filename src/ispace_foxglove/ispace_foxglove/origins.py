"""Which WebSocket handshakes the server takes: an Origin allow list and a Host check.

A web page the operator opens can open a WebSocket to any address, the server's included,
and the browser sends the page's origin (``Origin: https://evil.example``) with it: taking
it would let any site watch the loop and send goals (cross-site WebSocket hijacking). So a
handshake is taken only without an ``Origin`` header (native clients: Foxglove desktop,
Python), from a loopback origin (``http(s)://localhost``, ``127.0.0.1`` or ``[::1]``, any
port) or from an origin the operator allowed (``--allow-origin``). A page can also make its
own name resolve to 127.0.0.1 (DNS rebinding): then its origin is its own name, and the
``Host`` header names it too; so a server bound to an address takes only a ``Host`` that is
one of that address's names with the server's port (any ``Host`` on a wildcard bind such as
0.0.0.0, where the Origin check still holds).
"""

from __future__ import annotations

import ipaddress
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ispace_common.network import is_loopback

LOOPBACK_NAMES = ('localhost', '127.0.0.1', '[::1]')
_DEFAULT_PORTS = {'http': 80, 'https': 443, 'ws': 80, 'wss': 443}
_SCHEME_CHARS = frozenset('abcdefghijklmnopqrstuvwxyz0123456789+-.')
_HOST_CHARS = frozenset("abcdefghijklmnopqrstuvwxyz0123456789-._~%!$&'()*+,;=")

# Refusal reasons (counted on diagnostics).
BAD_ORIGIN = 'origin'
BAD_HOST = 'host'


def _split_host_port(text: str) -> tuple[str, int | None]:
    """``host`` (lowercase, IPv6 bracketed) and the port of ``host[:port]``.

    :raises ValueError: an empty or malformed host, or a port outside [0, 65535].
    """
    text = text.lower()
    if text.startswith('['):
        end = text.find(']')
        if end < 0:
            raise ValueError('an unclosed [')
        host, rest = text[:end + 1], text[end + 1:]
        ipaddress.IPv6Address(host[1:-1])  # raises ValueError
    else:
        host, sep, port_text = text.partition(':')
        rest = sep + port_text
        if not host or not set(host) <= _HOST_CHARS:
            raise ValueError(f'a bad host {host!r}')
    if not rest:
        return host, None
    if not rest.startswith(':') or not rest[1:].isascii() or not rest[1:].isdigit():
        raise ValueError(f'a bad port {rest!r}')
    port = int(rest[1:])
    if not 0 <= port <= 65535:
        raise ValueError(f'port {port} is out of range')
    return host, port


def normalise_origin(origin: str) -> str:
    """``origin`` as ``scheme://host[:port]``: lowercase, default port and a final ``/`` dropped.

    :raises ValueError: not an origin of that form (a path, user info, ``null``, no host).
    """
    text = origin.strip()
    if text.endswith('/'):
        text = text[:-1]
    scheme, sep, rest = text.partition('://')
    scheme = scheme.lower()
    if not sep or not scheme or not set(scheme) <= _SCHEME_CHARS or not scheme[0].isalpha():
        raise ValueError(f'{origin!r} is not an origin (scheme://host[:port])')
    if not rest or any(c in rest for c in '/?#@'):
        raise ValueError(f'{origin!r} is not an origin (scheme://host[:port], no path)')
    try:
        host, port = _split_host_port(rest)
    except ValueError as exc:
        raise ValueError(f'{origin!r} is not an origin: {exc}') from None
    if port is None or port == _DEFAULT_PORTS.get(scheme):
        return f'{scheme}://{host}'
    return f'{scheme}://{host}:{port}'


def _loopback_origin(origin: str) -> bool:
    scheme, _, rest = origin.partition('://')
    host, _ = _split_host_port(rest)
    return scheme in ('http', 'https') and host in LOOPBACK_NAMES


def host_names(bind_host: str, port: int) -> frozenset[str] | None:
    """The ``Host`` values a server bound to ``bind_host``:``port`` takes; ``None``: any.

    A loopback bind takes ``localhost``, ``127.0.0.1`` and ``[::1]``; a wildcard bind
    (``0.0.0.0``, ``::``, empty) any name; another address or name only itself. Each with
    ``:port``, or bare when the port is 80 (where clients leave it out).
    """
    host = bind_host.strip().lower()
    bare = host[1:-1] if host.startswith('[') and host.endswith(']') else host
    if bare in ('', '0.0.0.0', '::'):
        return None
    if is_loopback(bare):
        names: Iterable[str] = LOOPBACK_NAMES
    else:
        try:
            names = [f'[{ipaddress.IPv6Address(bare)}]']
        except ValueError:
            names = [bare]
    out = {f'{name}:{port}' for name in names}
    if port == 80:
        out.update(names)
    return frozenset(out)


@dataclass(frozen=True)
class HandshakePolicy:
    """The Origin allow list and the ``Host`` names of one server.

    :param allowed_origins: normalised origins taken beside none and loopback ones.
    :param hosts: the ``Host`` values taken (:func:`host_names`); ``None``: any.
    """

    allowed_origins: frozenset[str]
    hosts: frozenset[str] | None

    @classmethod
    def of(cls, bind_host: str, port: int, allowed_origins: Iterable[str] = ()
           ) -> HandshakePolicy:
        """The policy of a server bound to ``bind_host``:``port``.

        :raises ValueError: an allowed origin that is not ``scheme://host[:port]``.
        """
        return cls(frozenset(normalise_origin(o) for o in allowed_origins),
                   host_names(bind_host, port))

    def refusal(self, origins: Sequence[str], hosts: Sequence[str]) -> tuple[str, str] | None:
        """Why a handshake with these ``Origin`` and ``Host`` headers is refused.

        :returns: (reason, sentence), or ``None`` when the handshake is taken.
        """
        if len(hosts) != 1:
            return BAD_HOST, f'{len(hosts)} Host headers (one is needed)'
        if self.hosts is not None and hosts[0].strip().lower() not in self.hosts:
            return BAD_HOST, (f'Host {_shown(hosts[0])} is not this server '
                              f'({", ".join(sorted(self.hosts))})')
        if not origins:
            return None
        if len(origins) > 1:
            return BAD_ORIGIN, f'{len(origins)} Origin headers'
        try:
            origin = normalise_origin(origins[0])
        except ValueError:
            return BAD_ORIGIN, f'Origin {_shown(origins[0])} is not allowed (not an origin)'
        if _loopback_origin(origin) or origin in self.allowed_origins:
            return None
        return BAD_ORIGIN, (f'Origin {_shown(origins[0])} is not allowed (allow it with '
                            '--allow-origin)')


def _shown(text: str, limit: int = 80) -> str:
    return repr(text if len(text) <= limit else text[:limit] + '...')
