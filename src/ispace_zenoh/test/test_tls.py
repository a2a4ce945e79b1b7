"""TLS links between real Zenoh peers on loopback: who may connect, put, and read.

Mutual TLS lets two ends with CA-signed certificates exchange samples, and nobody else
connect; access control keeps a site's certificate from commanding the robot; and an
eavesdropping proxy on the path reads no frame (over plain TCP it does, so the test can fail).
"""

from __future__ import annotations

import json
import queue
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zenoh
import zenoh.ext as ext
from ispace_zenoh.tls import TlsFiles

from ispace_zenoh import certs, tls

SITE, NC, OTHER_SITE = 'site-alpha', 'nc-omega', 'site-beta'
UPLINK, DOWNLINK = ['*/camera/image', '*/pose'], ['*/cmd_vel']
CMD_VEL, POSE = f'ispace/{SITE}/ugv0/cmd_vel', f'ispace/{SITE}/ugv0/pose'
README = Path(__file__).resolve().parents[3] / 'README.md'


def _end(root: Path, name: str, *, of: str = 'main', ca: str = 'main',
         acl: dict[str, object] | None = None) -> dict[str, object]:
    """The TLS settings of end ``name`` holding set ``of``'s certificate, trusting ``ca``'s."""
    own = TlsFiles.in_dir(root / of, name)
    files = TlsFiles(ca=root / ca / 'ca.pem', cert=own.cert, key=own.key)
    return {**tls.tls_settings(files), **(acl or {})}


def _acl(sites: str | list[str] = SITE) -> dict[str, object]:
    return tls.access_settings(sites, NC, uplink=UPLINK, downlink=DOWNLINK)


def test_the_settings_make_a_tls_only_mutually_authenticated_end(tls_certs: Path) -> None:
    files = TlsFiles.in_dir(tls_certs / 'main', SITE)
    settings = tls.tls_settings(files)
    config = zenoh.Config()
    tls.apply(config, {**settings, **_acl()})  # Zenoh accepts every key and value
    assert json.loads(config.get_json('transport/link/protocols')) == ['tls']
    link = json.loads(config.get_json('transport/link/tls'))
    assert link['enable_mtls'] is True and link['verify_name_on_connect'] is True
    assert link['root_ca_certificate'] == str(tls_certs / 'main' / 'ca.pem')
    for side in ('listen', 'connect'):
        assert link[f'{side}_certificate'] == str(files.cert)
        assert link[f'{side}_private_key'] == str(files.key)
    assert json.loads(config.get_json('access_control/default_permission')) == 'deny'


def test_missing_files_are_named(tmp_path: Path) -> None:
    certs.write_set(tmp_path, certs.make_set('site', 'nc'))
    (tmp_path / 'nc.key').unlink()
    assert TlsFiles.in_dir(tmp_path, 'site').cert == (tmp_path / 'site.pem').absolute()
    with pytest.raises(FileNotFoundError, match=r'nc\.key'):
        TlsFiles.in_dir(tmp_path, 'nc')


def test_endpoints_must_match_the_security(tls_certs: Path) -> None:
    files = TlsFiles.in_dir(tls_certs / 'main', SITE)
    tls.check_endpoints(['tls/127.0.0.1:7447'], files)
    tls.check_endpoints(['tcp/127.0.0.1:7447'], None)
    with pytest.raises(ValueError, match='not tls'):
        tls.check_endpoints(['tls/127.0.0.1:1', 'tcp/127.0.0.1:7447'], files)
    with pytest.raises(ValueError, match='no certificates'):
        tls.check_endpoints(['tls/127.0.0.1:7447'], None)


@pytest.mark.parametrize('kwargs', [
    {'sites': SITE, 'nc': SITE}, {'sites': [], 'nc': NC}, {'sites': ['a', 'a'], 'nc': NC},
    {'sites': 'a/b', 'nc': NC}, {'sites': SITE, 'nc': NC, 'uplink': []},
    {'sites': SITE, 'nc': NC, 'downlink': ['/cmd_vel']}])
def test_bad_access_settings_are_refused(kwargs: dict[str, Any]) -> None:
    kwargs = {'uplink': UPLINK, 'downlink': DOWNLINK, **kwargs}
    with pytest.raises(ValueError):
        tls.access_settings(kwargs.pop('sites'), kwargs.pop('nc'), **kwargs)


def test_peers_with_ca_signed_certificates_exchange_a_sample(peers: Any,
                                                             tls_certs: Path) -> None:
    port = peers.free_port()
    site = peers.open(_end(tls_certs, SITE), listen=[f'tls/127.0.0.1:{port}'])
    nc = peers.open(_end(tls_certs, NC), connect=[f'tls/127.0.0.1:{port}'])
    got = peers.subscribe(site, CMD_VEL)
    assert peers.put_until_received(lambda: nc.put(CMD_VEL, b'go'), got, peers.DEADLINE) == b'go'
    assert list(site.info.peers_zid()) == [nc.info.zid()]
    assert list(nc.info.peers_zid()) == [site.info.zid()]


# What the connecting end (the NC) presents: the refused ways in.
REFUSED = {
    'no certificate': lambda root: {'transport/link/protocols': ['tls'],
                                    'transport/link/tls/root_ca_certificate':
                                        str(root / 'main' / 'ca.pem')},
    'signed by another CA': lambda root: _end(root, NC, of='other'),
    'listener signed by another CA': lambda root: _end(root, NC),
    'plaintext tcp': lambda root: {},
}


@pytest.mark.parametrize('case', sorted(REFUSED))
def test_an_end_without_a_ca_signed_certificate_cannot_connect(
        case: str, peers: Any, eavesdropper: Any, tls_certs: Path) -> None:
    port = peers.free_port()
    listener = _end(tls_certs, SITE, of='other' if case.startswith('listener') else 'main')
    site = peers.open(listener, listen=[f'tls/127.0.0.1:{port}'])
    middle = eavesdropper(port)  # to see the attempts reach the listener
    scheme = 'tcp' if case == 'plaintext tcp' else 'tls'
    nc = peers.open(REFUSED[case](tls_certs), connect=[f'{scheme}/127.0.0.1:{middle.port}'])
    got = peers.subscribe(site, CMD_VEL)
    assert peers.put_until_received(lambda: nc.put(CMD_VEL, b'go'), got,
                                    peers.REFUSED_WAIT) is None
    assert list(site.info.peers_zid()) == [] and list(nc.info.peers_zid()) == []
    assert middle.recorded()  # it was tried: refused, not unreachable


@pytest.mark.parametrize('holder', [SITE, NC])
def test_only_the_nc_certificate_gets_a_cmd_vel_to_the_robot(holder: str, peers: Any,
                                                             tls_certs: Path) -> None:
    port = peers.free_port()
    site = peers.open(_end(tls_certs, SITE, acl=_acl()), listen=[f'tls/127.0.0.1:{port}'])
    commands, poses = peers.subscribe(site, f'ispace/{SITE}/*/cmd_vel'), \
        peers.subscribe(site, f'ispace/{SITE}/*/pose')
    peer = peers.open(_end(tls_certs, holder), connect=[f'tls/127.0.0.1:{port}'])
    if holder == NC:
        assert peers.put_until_received(lambda: peer.put(CMD_VEL, b'go'), commands,
                                        peers.DEADLINE) == b'go'
        return

    def rogue() -> None:  # a command, then an uplink sample the site's certificate may put
        peer.put(CMD_VEL, b'go')
        peer.put(POSE, b'here')

    # one link, in order: once the pose is in, a command let through would be in too
    assert peers.put_until_received(rogue, poses, peers.DEADLINE) == b'here'
    assert commands.empty()


@pytest.mark.parametrize('holder', [SITE, NC])
def test_only_the_nc_certificate_gets_a_latched_cmd_vel_to_a_late_robot(
        holder: str, peers: Any, tls_certs: Path) -> None:
    # Latched topics cross as Zenoh's advanced publishers (a cache, a liveliness token) and
    # subscribers (a query on arrival): the cached sample comes back as a reply.
    port = peers.free_port()
    peer = peers.open(_end(tls_certs, holder), listen=[f'tls/127.0.0.1:{port}'])
    keep = [ext.declare_advanced_publisher(peer, key, cache=ext.CacheConfig(1),
                                           publisher_detection=True) for key in (CMD_VEL, POSE)]
    for pub, payload in zip(keep, (b'go', b'here'), strict=True):
        pub.put(payload)
    site = peers.open(_end(tls_certs, SITE, acl=_acl()), connect=[f'tls/127.0.0.1:{port}'])
    got: dict[str, queue.Queue[bytes]] = {CMD_VEL: queue.Queue(), POSE: queue.Queue()}
    history = ext.HistoryConfig(detect_late_publishers=True)
    keep += [ext.declare_advanced_subscriber(
        site, key, lambda s, q=got[key]: q.put(s.payload.to_bytes()), history=history)
        for key in got]
    if holder == NC:
        assert got[CMD_VEL].get(timeout=peers.DEADLINE) == b'go'
        return
    assert got[POSE].get(timeout=peers.DEADLINE) == b'here'  # replies do cross: uplink ones
    with pytest.raises(queue.Empty):
        got[CMD_VEL].get(timeout=peers.REFUSED_WAIT)


def test_a_site_cannot_put_on_another_sites_keys(peers: Any, tls_certs: Path) -> None:
    port = peers.free_port()
    nc = peers.open(_end(tls_certs, NC, acl=_acl([SITE, OTHER_SITE])),
                    listen=[f'tls/127.0.0.1:{port}'])
    theirs, own = peers.subscribe(nc, POSE), peers.subscribe(nc, f'ispace/{OTHER_SITE}/*/pose')
    other = peers.open(_end(tls_certs, OTHER_SITE), connect=[f'tls/127.0.0.1:{port}'])

    def put() -> None:
        other.put(POSE, b'fake')
        other.put(f'ispace/{OTHER_SITE}/ugv0/pose', b'mine')

    assert peers.put_until_received(put, own, peers.DEADLINE) == b'mine'
    assert theirs.empty()


MARKER = b'ISPACE-EAVESDROP-MARKER-'
FRAME_KEY = f'ispace/{SITE}/ugv0/camera/image_raw_secret'


def _eavesdrop(scheme: str, peers: Any, proxy: Callable[[int], Any], root: Path) -> bytes:
    """Every byte a proxy between the site and the NC forwards while one frame crosses."""
    port = peers.free_port()
    settings: Callable[[str], dict[str, object]] = \
        (lambda name: _end(root, name)) if scheme == 'tls' else (lambda name: {})
    nc = peers.open(settings(NC), listen=[f'{scheme}/127.0.0.1:{port}'])
    middle = proxy(port)
    site = peers.open(settings(SITE), connect=[f'{scheme}/127.0.0.1:{middle.port}'])
    got = peers.subscribe(nc, FRAME_KEY)
    frame = MARKER * 5000  # ~120 KB: far more than the handshake
    assert peers.put_until_received(lambda: site.put(FRAME_KEY, frame), got,
                                    peers.DEADLINE) == frame
    recorded: bytes = middle.recorded()
    assert len(recorded) > len(frame)  # the frame did cross the proxy
    return recorded


def test_an_eavesdropper_on_a_tls_link_reads_no_frame(peers: Any, eavesdropper: Any,
                                                      tls_certs: Path) -> None:
    recorded = _eavesdrop('tls', peers, eavesdropper, tls_certs)
    assert MARKER not in recorded
    assert b'image_raw_secret' not in recorded and SITE.encode() not in recorded
    assert NC.encode() not in recorded  # TLS 1.3: even the certificates are encrypted


def test_an_eavesdropper_on_plain_tcp_reads_the_frame(peers: Any, eavesdropper: Any,
                                                      tls_certs: Path) -> None:
    recorded = _eavesdrop('tcp', peers, eavesdropper, tls_certs)
    assert MARKER in recorded and b'image_raw_secret' in recorded


def _readme_openssl_block() -> str:
    """The sh block of README's Security section that makes the certificates with openssl."""
    text = README.read_text()
    start = text.index('\n## Security')
    section = text[start:text.find('\n## ', start + 1)]
    blocks = re.findall(r'```sh\n(.*?)```', section, re.DOTALL)
    found = [b for b in blocks if 'openssl req' in b]
    assert found, 'README Security section lacks the openssl block'
    return found[0]


@pytest.mark.skipif(shutil.which('openssl') is None, reason='openssl is not installed')
def test_readme_openssl_certificates_make_a_working_mtls_link(peers: Any,
                                                              tmp_path: Path) -> None:
    done = subprocess.run(['sh', '-e', '-c', _readme_openssl_block()], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ['ca.pem', 'ca.key', 'site.pem', 'site.key', 'nc.pem', 'nc.key'])
    assert all((p.stat().st_mode & 0o077) == 0 for p in tmp_path.glob('*.key'))
    port = peers.free_port()
    site = peers.open(tls.tls_settings(TlsFiles.in_dir(tmp_path, 'site')),
                      listen=[f'tls/127.0.0.1:{port}'])
    acl = tls.access_settings('site', 'nc', uplink=UPLINK, downlink=DOWNLINK)
    nc = peers.open({**tls.tls_settings(TlsFiles.in_dir(tmp_path, 'nc')), **acl},
                    connect=[f'tls/127.0.0.1:{port}'])
    got = peers.subscribe(nc, 'ispace/site/*/pose')
    assert peers.put_until_received(lambda: site.put('ispace/site/ugv0/pose', b'p'), got,
                                    peers.DEADLINE) == b'p'
