"""The TLS and access-control part of a bridge's Zenoh configuration.

Secured, a link carries TLS only (``transport/link/protocols``), both ends authenticate
(mTLS: each presents a certificate the shared CA signed, see :mod:`ispace_zenoh.certs`),
and Zenoh's access control lets each end put samples only on the keys of its direction,
matched by the common name of the certificate the other end presented. The settings are
plain ``{'a/b/c': value}`` dicts; :func:`apply` puts them into a ``zenoh.Config``. This
module imports no Zenoh.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from ispace_zenoh.certs import CA_NAME, CERT_SUFFIX, KEY_SUFFIX, check_name

_TLS = 'transport/link/tls/'
# The messages that carry data (a reply: a latched sample from a publisher's cache), allowed
# in their direction only; and those that carry none (the declarations, queries and
# liveliness of Zenoh's advanced publishers and subscribers), allowed on every key.
DATA_MESSAGES = ('put', 'delete', 'reply')
CONTROL_MESSAGES = ('declare_subscriber', 'declare_queryable', 'query', 'liveliness_token',
                    'declare_liveliness_subscriber', 'liveliness_query')


class JsonConfig(Protocol):
    """What :func:`apply` needs of a ``zenoh.Config``."""

    def insert_json5(self, key: str, value: str) -> None:
        """Set ``key`` (``a/b/c``) to the JSON5 text ``value``."""


@dataclass(frozen=True)
class TlsFiles:
    """The files one end of a TLS link needs: the CA's certificate, its own and its key."""

    ca: Path
    cert: Path
    key: Path

    @classmethod
    def in_dir(cls, directory: str | Path, name: str) -> TlsFiles:
        """The files of end ``name`` in an ``ispace certs`` directory (absolute paths).

        FileNotFoundError names the files that are missing.
        """
        check_name(name)
        folder = Path(directory).absolute()
        files = cls(folder / f'{CA_NAME}{CERT_SUFFIX}', folder / f'{name}{CERT_SUFFIX}',
                    folder / f'{name}{KEY_SUFFIX}')
        missing = [str(p) for p in (files.ca, files.cert, files.key) if not p.is_file()]
        if missing:
            raise FileNotFoundError(f'TLS files missing: {", ".join(missing)}')
        return files


def tls_settings(files: TlsFiles, *, verify_name: bool = True) -> dict[str, object]:
    """The Zenoh settings of a TLS-only, mutually authenticated end presenting ``files``.

    The same certificate serves listening and connecting, so an end can do either.
    ``verify_name``: a connecting end checks the listener's certificate names the host it
    connected to (its subject alternative names, ``ispace certs --hosts``).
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


def check_endpoints(endpoints: Sequence[str], tls: TlsFiles | None) -> None:
    """ValueError unless every endpoint is ``tls/`` when ``tls`` is given, and none is if not."""
    for endpoint in endpoints:
        secured = endpoint.startswith('tls/')
        if tls is not None and not secured:
            raise ValueError(f'endpoint {endpoint!r} is not tls/HOST:PORT but TLS is on')
        if tls is None and secured:
            raise ValueError(f'endpoint {endpoint!r} is TLS but no certificates are given')


def _keys(prefix: str, site: str, suffixes: Sequence[str]) -> list[str]:
    if not suffixes:
        raise ValueError('each direction needs at least one key')
    for s in suffixes:
        if not s or s.startswith('/') or s.endswith('/'):
            raise ValueError(f'bad key suffix {s!r}: like "*/cmd_vel", no leading "/"')
    return [f'{prefix}/{site}/{s}' for s in suffixes]


def access_settings(sites: str | Sequence[str], nc: str, *, uplink: Sequence[str],
                    downlink: Sequence[str], prefix: str = 'ispace',
                    control: Sequence[str] = CONTROL_MESSAGES) -> dict[str, object]:
    """Zenoh access control of secured links: each end puts only its direction's keys.

    A peer whose certificate names a site may send data (put, delete, reply) only on
    ``<prefix>/<site>/<uplink suffix>`` and is sent only ``<prefix>/<site>/<downlink suffix>``;
    the NC's certificate the reverse, for every site. Anything else, and any other common
    name, is denied; the ``control`` messages (no data) are allowed on ``<prefix>/**`` and
    the advanced publishers' ``<prefix>/**/@adv/**``. The same settings serve both ends.
    ``uplink``/``downlink``: key expressions under the site, e.g. ``'*/camera/image_raw'``,
    ``'*/cmd_vel'``.
    """
    site_names = [sites] if isinstance(sites, str) else list(sites)
    if not site_names:
        raise ValueError('at least one site is needed')
    for name in (*site_names, nc):
        check_name(name)
    if nc in site_names or len(set(site_names)) != len(site_names):
        raise ValueError('the site and NC names must all differ')
    data = list(DATA_MESSAGES)
    rules: list[dict[str, object]] = [
        {'id': 'control', 'messages': list(control), 'flows': ['ingress', 'egress'],
         'permission': 'allow', 'key_exprs': [f'{prefix}/**', f'{prefix}/**/@adv/**']}]

    def rule(rule_id: str, flow: str, keys: list[str]) -> str:
        rules.append({'id': rule_id, 'messages': data, 'flows': [flow],
                      'permission': 'allow', 'key_exprs': keys})
        return rule_id

    subjects: list[dict[str, object]] = []
    policies: list[dict[str, object]] = []
    all_up: list[str] = []
    all_down: list[str] = []
    for i, site in enumerate(site_names):
        up, down = _keys(prefix, site, uplink), _keys(prefix, site, downlink)
        all_up += up
        all_down += down
        subjects.append({'id': f'site{i}', 'cert_common_names': [site]})
        policies.append({'rules': ['control', rule(f'site{i}_in', 'ingress', up),
                                   rule(f'site{i}_out', 'egress', down)],
                         'subjects': [f'site{i}']})
    subjects.append({'id': 'nc', 'cert_common_names': [nc]})
    policies.append({'rules': ['control', rule('nc_in', 'ingress', all_down),
                               rule('nc_out', 'egress', all_up)], 'subjects': ['nc']})
    return {'access_control': {'enabled': True, 'default_permission': 'deny', 'rules': rules,
                               'subjects': subjects, 'policies': policies}}
