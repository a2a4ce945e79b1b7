"""Who may use the console: a request's ``Host``, a WebSocket's ``Origin``, the token (no ROS).

- **Host**, on every request (the page, its assets, ``/ws``): one of the names of the bound
  address (:func:`~ispace_console.hosts.bound_names`) with the port the request came in at
  (no port: 80), or an ``--allowed-host`` (``NAME`` with that port, ``NAME:PORT`` as
  given). Bound to every interface, the address a connection came in at is taken too (a
  literal address cannot be rebound). This is what defeats DNS rebinding.
- **Origin**, on ``/ws``: a browser always sends it, so any page may otherwise open the
  console's WebSocket (cross-site WebSocket hijacking); only ``http://`` and an accepted
  Host (as above) is taken: the console's own page, at any of its names. A WebSocket without
  ``Origin`` (a native client: no browser omits it) is taken only when the console has a
  token, which the request then carried, or is bound to loopback.
- **Token**: compared in constant time as UTF-8 bytes, so that any text is just wrong.
"""

from __future__ import annotations

import hmac
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ispace_common.network import is_loopback

from ispace_console.hosts import LOOKUP_TIMEOUT, WILDCARDS, bound_names, normal_name, split_host

HTTP_PORT = 80  # of a Host or Origin without one
# (address, port) of the socket a request came in at
Local = tuple[str, int]


def _utf8(text: str) -> bytes:
    return text.encode('utf-8', 'surrogatepass')


def _shown(text: str) -> str:
    """``text`` quoted and cut short, for a refusal's body."""
    return repr(text[:80] + ('…' if len(text) > 80 else ''))


@dataclass(frozen=True)
class Access:
    """The checks of one console server.

    :param names: the names and addresses it answers to, with the port it listens on.
    :param pinned: (name, port) pairs it answers to as they are.
    :param token: the URL's ``?token=``, or None.
    :param loopback: bound to a loopback address (a WebSocket may omit ``Origin``).
    :param wildcard: bound to every interface (the address a request came in at is a name).
    """

    names: frozenset[str]
    pinned: frozenset[tuple[str, int]] = frozenset()
    token: str | None = None
    loopback: bool = True
    wildcard: bool = False

    @classmethod
    def bound_to(cls, host: str, *, allowed: Iterable[tuple[str, int | None]] = (),
                 token: str | None = None, timeout: float = LOOKUP_TIMEOUT) -> Access:
        """The checks of a server bound to ``host``, with ``--allowed-host`` values.

        :raises ValueError: an empty token (it would match a missing one).
        """
        if token == '':
            raise ValueError('an empty token is no token: give one or None')
        extra = list(allowed)
        names = bound_names(host, timeout) | {n for n, port in extra if port is None}
        pinned = frozenset((n, port) for n, port in extra if port is not None)
        wildcard = (normal_name(host) if host.strip() else '') in WILDCARDS
        return cls(names, pinned, token, is_loopback(host), wildcard)

    def _accepts(self, value: str, local: Local) -> bool:
        """Whether ``value`` (a Host, or an origin's host and port) names this console."""
        parsed = split_host(value)
        if parsed is None:
            return False
        name, port = parsed[0], HTTP_PORT if parsed[1] is None else parsed[1]
        if (name, port) in self.pinned:
            return True
        address, local_port = local
        return port == local_port and (
            name in self.names or (self.wildcard and name == normal_name(address)))

    def host_refusal(self, hosts: Sequence[str], local: Local | None) -> str | None:
        """Why a request with these ``Host`` headers is refused; None: it is not.

        :param local: where it came in, None when the connection is gone.
        """
        if local is None:
            return 'the connection is gone'
        if len(hosts) != 1:
            return 'a request needs one Host header'
        if not self._accepts(hosts[0], local):
            return (f'this console does not answer to the name {_shown(hosts[0])}: open the '
                    'URL it printed (or start it with --allowed-host NAME)')
        return None

    def origin_refusal(self, origins: Sequence[str], local: Local | None) -> str | None:
        """Why a WebSocket with these ``Origin`` headers is refused; None: it is not.

        Call it after the token's check: a missing ``Origin`` is taken with a token.
        """
        if local is None:
            return 'the connection is gone'
        if not origins:
            if self.token is not None or self.loopback:
                return None
            return 'a WebSocket without an Origin needs the token'
        refused = (f'a WebSocket from the page at {_shown(origins[0])} is refused: only the '
                   "console's own page may connect")
        if len(origins) != 1:
            return refused
        scheme, sep, rest = origins[0].partition('://')
        if not sep or scheme.lower() != 'http':
            return refused
        if not self._accepts(rest, local):
            return refused
        return None

    def token_ok(self, given: str | None) -> bool:
        """Whether ``given`` (the URL's ``?token=``) opens the console."""
        if self.token is None:
            return True
        return given is not None and hmac.compare_digest(_utf8(given), _utf8(self.token))
