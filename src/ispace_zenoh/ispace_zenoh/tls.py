"""The TLS and access-control part of a Zenoh configuration, and the endpoint policy.

Secured, a link carries TLS only (``transport/link/protocols``), both ends authenticate
(mTLS: each presents a certificate the shared CA signed, see :mod:`ispace_zenoh.certs`),
and Zenoh's access control, default deny, lets each far end (matched by the common name of
the certificate it presented) send data only on the keys granted to it and be sent data
only on the keys granted to it (:class:`Grant`). A name without a grant may connect, but
no sample of its gets in and none reaches it. Without TLS there are no names to check: a
plaintext end may only listen on and dial loopback addresses (:func:`check_endpoints`).
The settings are plain ``{'a/b/c': value}`` dicts; :func:`apply` puts them into a
``zenoh.Config``. This module imports no Zenoh.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from cryptography import x509
from ispace_common.network import is_loopback

from ispace_zenoh.certs import check_name, common_name, end_files

_TLS = 'transport/link/tls/'
# The messages that carry data (a reply: a latched sample from a publisher's cache), allowed
# per granted key and direction; and those that carry none (the declarations, queries and
# liveliness of Zenoh's advanced publishers and subscribers), allowed to every granted name.
DATA_MESSAGES = ('put', 'delete', 'reply')
CONTROL_MESSAGES = ('declare_subscriber', 'declare_queryable', 'query', 'liveliness_token',
                    'declare_liveliness_subscriber', 'liveliness_query')
PREFIX = 'ispace'
_ENDPOINT_HOST = re.compile(r'[a-z][a-z0-9-]*/(\[[^\]]*\]|[^:/]*)(:.*)?')


class JsonConfig(Protocol):
    """What :func:`apply` needs of a ``zenoh.Config``."""

    def insert_json5(self, key: str, value: str) -> None:
        """Set ``key`` (``a/b/c``) to the JSON5 text ``value``."""


@dataclass(frozen=True)
class TlsFiles:
    """The files one end of a TLS link needs, and its name (its certificate's common name)."""

    ca: Path
    cert: Path
    key: Path
    name: str

    @classmethod
    def in_dir(cls, directory: str | Path, name: str | None = None) -> TlsFiles:
        """The files of the end in a host folder of ``ispace certs`` (``OUT/<name>/``).

        ``name`` None: the folder's one certificate besides ``ca.pem``.

        :raises FileNotFoundError: naming the files that are missing; ValueError: the folder
            holds ``ca.key``, several certificates, or one whose common name is not its
            file's name.
        """
        ca, cert, key, stem = end_files(Path(directory), name)
        try:
            cn = common_name(x509.load_pem_x509_certificate(cert.read_bytes()))
        except ValueError as exc:
            raise ValueError(f'{cert}: not a PEM certificate with a common name: {exc}') \
                from None
        if cn != stem:
            raise ValueError(f'{cert}: its common name is {cn!r}, not {stem!r}')
        return cls(ca, cert, key, cn)


def tls_settings(files: TlsFiles, *, verify_name: bool = True) -> dict[str, object]:
    """The Zenoh settings of a TLS-only, mutually authenticated end presenting ``files``.

    The same certificate serves listening and connecting (what its role allows:
    :mod:`ispace_zenoh.certs`). ``verify_name``: a connecting end checks the listener's
    certificate names the host it connected to (its subject alternative names).
    """
    cert, key = str(files.cert), str(files.key)
    return {
        'transport/link/protocols': ['tls'],
        f'{_TLS}root_ca_certificate': str(files.ca),
        f'{_TLS}listen_certificate': cert,
        f'{_TLS}listen_private_key': key,
        f'{_TLS}connect_certificate': cert,
        f'{_TLS}connect_private_key': key,
        f'{_TLS}enable_mtls': True,
        f'{_TLS}verify_name_on_connect': verify_name,
        f'{_TLS}close_link_on_expiration': True,
    }


def apply(config: JsonConfig, settings: Mapping[str, object]) -> None:
    """Put ``settings`` (``{'a/b/c': value}``) into a ``zenoh.Config``."""
    for key, value in settings.items():
        config.insert_json5(key, json.dumps(value))


def endpoint_host(endpoint: str) -> str:
    """The host of ``proto/host:port`` (brackets of an IPv6 address dropped)."""
    match = _ENDPOINT_HOST.fullmatch(endpoint)
    if match is None:
        raise ValueError(f'endpoint {endpoint!r} is not proto/host:port')
    return match.group(1).strip('[]')


def check_endpoints(endpoints: Sequence[str], tls: TlsFiles | None) -> None:
    """ValueError unless the endpoints fit the security.

    With ``tls`` every one is ``tls/``; without it none is, and every one is a loopback
    address: a plaintext link never leaves this machine (it has no names to check).
    """
    for endpoint in endpoints:
        secured = endpoint.startswith('tls/')
        if tls is not None and not secured:
            raise ValueError(f'endpoint {endpoint!r} is not tls/HOST:PORT but TLS is on')
        if tls is None and secured:
            raise ValueError(f'endpoint {endpoint!r} is TLS but no certificates are given')
        if tls is None and not is_loopback(endpoint_host(endpoint)):
            raise ValueError(f'endpoint {endpoint!r}: without TLS only loopback addresses '
                             '(127.0.0.1, ::1, localhost); give certificates (ispace certs) '
                             'for any other')


@dataclass(frozen=True)
class Grant:
    """What one far end (by its certificate's common name) may exchange with this end.

    :param name: the far end's common name.
    :param receive: keys whose data this end takes from it (ingress).
    :param send: keys whose data this end gives it (egress).
    """

    name: str
    receive: tuple[str, ...] = ()
    send: tuple[str, ...] = ()


def _check_key(key: str, prefix: str) -> str:
    if not key.startswith(f'{prefix}/') or key.endswith('/') or '//' in key or '@' in key:
        raise ValueError(f'bad key {key!r}: not under {prefix}/')
    return key


def merge(grants: Iterable[Grant]) -> list[Grant]:
    """One grant per name, the keys of all of that name's grants (sorted, once each)."""
    by_name: dict[str, tuple[set[str], set[str]]] = {}
    for g in grants:
        receive, send = by_name.setdefault(g.name, (set(), set()))
        receive.update(g.receive)
        send.update(g.send)
    return [Grant(n, tuple(sorted(r)), tuple(sorted(s))) for n, (r, s) in by_name.items()]


def access_settings(grants: Sequence[Grant], *, prefix: str = PREFIX,
                    control: Sequence[str] = CONTROL_MESSAGES) -> dict[str, object]:
    """Zenoh access control, default deny: each granted name sends and gets its keys only.

    The ``control`` messages (no data) are allowed to every granted name on ``<prefix>/**``
    and the advanced publishers' ``<prefix>/**/@adv/**``; any name not granted gets
    nothing at all.

    :raises ValueError: no grant, a bad name, or a key not under ``prefix``.
    """
    merged = merge(grants)
    if not merged:
        raise ValueError('access control needs at least one granted name')
    rules: list[dict[str, object]] = [
        {'id': 'control', 'messages': list(control), 'flows': ['ingress', 'egress'],
         'permission': 'allow', 'key_exprs': [f'{prefix}/**', f'{prefix}/**/@adv/**']}]
    subjects: list[dict[str, object]] = []
    policies: list[dict[str, object]] = []
    for i, grant in enumerate(merged):
        check_name(grant.name)
        own = ['control']
        for flow, keys in (('ingress', grant.receive), ('egress', grant.send)):
            if keys:
                rules.append({'id': f'g{i}_{flow}', 'messages': list(DATA_MESSAGES),
                              'flows': [flow], 'permission': 'allow',
                              'key_exprs': [_check_key(k, prefix) for k in keys]})
                own.append(f'g{i}_{flow}')
        subjects.append({'id': f'g{i}', 'cert_common_names': [grant.name]})
        policies.append({'rules': own, 'subjects': [f'g{i}']})
    return {'access_control': {'enabled': True, 'default_permission': 'deny', 'rules': rules,
                               'subjects': subjects, 'policies': policies}}
