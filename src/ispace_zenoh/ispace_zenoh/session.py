"""The Zenoh session of a bridge: its mode and endpoints, and TLS when certificates are given.

Only the endpoints given are used: no multicast or gossip scouting, and no listener unless
``listen`` names one (a peer would otherwise listen on every interface). A peer connects in
the background and retries every :data:`RETRY_MAX_MS` at most, so either side of a link may
start first; a client waits up to :data:`CLIENT_TIMEOUT_MS` for its router at open and
fails without one. Timestamping is on: the advanced publishers of latched topics need it.
With certificates the session is TLS only and applies access control (its grants, see
:mod:`ispace_zenoh.tls`); without, it reaches loopback addresses only. A message larger
than ``max_message_bytes`` is dropped by Zenoh as it arrives, before it is put together.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import zenoh

from ispace_zenoh.tls import Grant, TlsFiles, access_settings, apply, check_endpoints, tls_settings

MODES = ('peer', 'client')
RETRY_INIT_MS = 100  # first retry of a connect endpoint not answering
RETRY_MAX_MS = 1000  # retries at most this far apart
CLIENT_TIMEOUT_MS = 10_000  # a client's wait for its router at open
_ENDPOINT = re.compile(r'[a-z][a-z0-9-]*/\S+')


class SessionError(RuntimeError):
    """The session cannot open (no router for a client, an address in use, bad TLS files)."""


def check_endpoint(endpoint: str) -> str:
    """``endpoint`` if it has the form ``proto/address`` (``tcp/127.0.0.1:7447``)."""
    if not _ENDPOINT.fullmatch(endpoint):
        raise ValueError(f'endpoint {endpoint!r} is not proto/address, e.g. tcp/HOST:PORT')
    return endpoint


def robot_endpoint(endpoint: str, index: int) -> str:
    """The endpoint of the ``index``-th robot's link: the port of ``endpoint`` plus ``index``.

    Each UGV of a site has a pair of bridges of its own, so the k-th robot of the world
    (the same k at both ends) meets on port ``PORT + k``.

    :raises ValueError: not ``proto/HOST:PORT``, or a port out of 1..65535.
    """
    head, sep, port = check_endpoint(endpoint).rpartition(':')
    if not sep or not port.isdigit() or '/' not in head:
        raise ValueError(f'endpoint {endpoint!r} is not proto/HOST:PORT')
    value = int(port) + index
    if not (0 < int(port) and value <= 65535):
        raise ValueError(f'endpoint {endpoint!r}: port {port} + {index} is not in 1..65535')
    return f'{head}:{value}'


def session_settings(mode: str, listen: Sequence[str],
                     connect: Sequence[str]) -> dict[str, object]:
    """The plain settings (``{'a/b/c': value}``) of a session of ``mode`` at these endpoints.

    :raises ValueError: another mode, a malformed endpoint, or no endpoint at all.
    """
    if mode not in MODES:
        raise ValueError(f'mode {mode!r} is not one of {", ".join(MODES)}')
    for endpoint in (*listen, *connect):
        check_endpoint(endpoint)
    if not listen and not connect:
        raise ValueError('no endpoint: listen or connect somewhere')
    if mode == 'client' and not connect:
        raise ValueError('a client needs a connect endpoint (its router)')
    settings: dict[str, object] = {
        'mode': mode,
        'listen/endpoints': list(listen),
        'connect/endpoints': list(connect),
        'connect/exit_on_failure': mode == 'client',
        'connect/retry': {'period_init_ms': RETRY_INIT_MS, 'period_max_ms': RETRY_MAX_MS,
                          'period_increase_factor': 2},
        'scouting/multicast/enabled': False,
        'scouting/gossip/enabled': False,
        'scouting/delay': 0,
        'timestamping/enabled': True,
    }
    if mode == 'client':  # a peer's default: try at open, then keep trying in the background
        settings['connect/timeout_ms'] = CLIENT_TIMEOUT_MS
    return settings


def secured_config(settings: dict[str, object], endpoints: Sequence[str],
                   tls: TlsFiles | None, grants: Sequence[Grant],
                   max_message_bytes: int | None) -> zenoh.Config:
    """``settings`` with TLS and access control by ``grants`` (with ``tls``), as a config.

    :raises ValueError: the endpoints do not fit ``tls`` (:func:`check_endpoints`), or TLS
        without a grant (every secured session checks who the far end is).
    """
    check_endpoints(endpoints, tls)
    if tls is not None and not grants:
        raise ValueError('TLS without access control: name the far ends this end takes')
    if max_message_bytes is not None and max_message_bytes < 1024:
        raise ValueError(f'max_message_bytes {max_message_bytes} is under 1024')
    config: zenoh.Config = zenoh.Config()
    apply(config, settings)
    if max_message_bytes is not None:
        apply(config, {'transport/link/rx/max_message_size': int(max_message_bytes)})
    if tls is not None:
        apply(config, {**tls_settings(tls), **access_settings(grants)})
    return config


def session_config(mode: str, listen: Sequence[str], connect: Sequence[str],
                   tls: TlsFiles | None = None, grants: Sequence[Grant] = (), *,
                   max_message_bytes: int | None = None) -> zenoh.Config:
    """The Zenoh config of a bridge; with ``tls``, TLS only, mTLS and access control.

    :raises ValueError: see :func:`session_settings` and :func:`secured_config`.
    """
    return secured_config(session_settings(mode, listen, connect), [*listen, *connect], tls,
                          grants, max_message_bytes)


def open_session(config: zenoh.Config) -> zenoh.Session:
    """A session of ``config``.

    :raises SessionError: Zenoh's reason why it cannot open.
    """
    try:
        session: zenoh.Session = zenoh.open(config)
    except zenoh.ZError as exc:
        raise SessionError(f'cannot open a Zenoh session: {exc}') from exc
    return session
