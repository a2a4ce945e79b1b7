"""The Zenoh session of a bridge: its mode and endpoints, and TLS when certificates are given.

Only the endpoints given are used: no multicast or gossip scouting, and no listener unless
``listen`` names one (a peer would otherwise listen on every interface). A peer connects in
the background and retries every :data:`RETRY_MAX_MS` at most, so either side of a link may
start first; a client waits up to :data:`CLIENT_TIMEOUT_MS` for its router at open and
fails without one. Timestamping is on: the advanced publishers of latched topics need it.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import zenoh

from ispace_zenoh.tls import TlsFiles, apply, check_endpoints, tls_settings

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


def session_config(mode: str, listen: Sequence[str], connect: Sequence[str],
                   tls: TlsFiles | None = None) -> zenoh.Config:
    """The Zenoh config of a bridge; with ``tls``, TLS only and mutual authentication.

    :raises ValueError: see :func:`session_settings`; with ``tls`` every endpoint must be
        ``tls/...``, without it none may be.
    """
    settings = session_settings(mode, listen, connect)
    check_endpoints([*listen, *connect], tls)
    config: zenoh.Config = zenoh.Config()
    apply(config, settings)
    if tls is not None:
        apply(config, tls_settings(tls))
    return config


def open_session(config: zenoh.Config) -> zenoh.Session:
    """A session of ``config``.

    :raises SessionError: Zenoh's reason why it cannot open.
    """
    try:
        session: zenoh.Session = zenoh.open(config)
    except zenoh.ZError as exc:
        raise SessionError(f'cannot open a Zenoh session: {exc}') from exc
    return session
