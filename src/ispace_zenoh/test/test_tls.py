"""TLS links between real Zenoh peers on loopback: who may connect, listen, put, and read.

Mutual TLS lets two ends with certificates of the deployment's CA exchange samples, and
nobody else connect, nor listen in an NC's place (another CA's certificate, or a site's,
which may only connect); access control on the NC lets the site's certificate exchange its
own keys only, in the directions granted, and another name of the same CA nothing at all;
an eavesdropping proxy on the path reads no frame (over plain TCP it does, so the test can
fail).
"""

from __future__ import annotations

import json
import re
import shutil
import stat
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zenoh
import zenoh.ext as ext
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID
from ispace_zenoh.tls import Grant, TlsFiles

from ispace_zenoh import certs, tls

pytestmark = pytest.mark.host

# The ends of the ``tls_certs`` deployments (conftest.py).
SITE, OTHER_SITE = 'site-alpha', 'site-beta'
NC, INTRUDER, ROUTER = 'nc-omega', 'intruder', 'router-x'
UPLINK = (f'ispace/{SITE}/*/pose', f'ispace/{SITE}/*/camera/image_raw')
DOWNLINK = (f'ispace/{SITE}/*/cmd_vel',)
GRANTS = [Grant(SITE, receive=UPLINK, send=DOWNLINK)]  # the NC's: what the site may exchange
CMD_VEL, POSE = f'ispace/{SITE}/ugv0/cmd_vel', f'ispace/{SITE}/ugv0/pose'
OTHER_POSE = f'ispace/{OTHER_SITE}/ugv0/pose'
INTRUDER_POSE = f'ispace/{INTRUDER}/ugv0/pose'
SECURITY_DOC = Path(__file__).resolve().parents[3] / 'docs' / 'security.md'


def _end(root: Path, name: str, *, of: str = 'main', grants: list[Grant] | None = None,
         verify_name: bool = True) -> dict[str, object]:
    """The settings of end ``name`` of deployment ``of`` (its own folder), with ``grants``."""
    files = TlsFiles.in_dir(root / of / name)
    assert files.name == name
    acl = tls.access_settings(grants) if grants else {}
    return {**tls.tls_settings(files, verify_name=verify_name), **acl}


def _url(scheme: str, port: int) -> list[str]:
    return [f'{scheme}/127.0.0.1:{port}']


def test_the_settings_make_a_tls_only_mutually_authenticated_end(tls_certs: Path) -> None:
    folder = tls_certs / 'main' / SITE
    files = TlsFiles.in_dir(folder)
    assert files == TlsFiles(ca=folder / 'ca.pem', cert=folder / f'{SITE}.pem',
                             key=folder / f'{SITE}.key', name=SITE)
    config = zenoh.Config()
    tls.apply(config, {**tls.tls_settings(files), **tls.access_settings(GRANTS)})
    # Zenoh took every key and value
    assert json.loads(config.get_json('transport/link/protocols')) == ['tls']
    link = json.loads(config.get_json('transport/link/tls'))
    assert link['enable_mtls'] is True and link['verify_name_on_connect'] is True
    assert link['close_link_on_expiration'] is True
    assert link['root_ca_certificate'] == str(folder / 'ca.pem')
    for side in ('listen', 'connect'):
        assert link[f'{side}_certificate'] == str(files.cert)
        assert link[f'{side}_private_key'] == str(files.key)
    acl = json.loads(config.get_json('access_control'))
    assert acl['enabled'] is True and acl['default_permission'] == 'deny'
    assert tls.tls_settings(files, verify_name=False)[
        'transport/link/tls/verify_name_on_connect'] is False


def _granted(settings: dict[str, Any]) -> dict[str, dict[str, set[str]]]:
    """Name -> flow -> the keys its data rules allow, from access settings (checked)."""
    acl = settings['access_control']
    assert acl['enabled'] is True and acl['default_permission'] == 'deny'
    rules = {r['id']: r for r in acl['rules']}
    assert len(rules) == len(acl['rules'])
    assert all(r['permission'] == 'allow' for r in rules.values())
    names: dict[str, str] = {}
    for subject in acl['subjects']:
        assert len(subject['cert_common_names']) == 1 and set(subject) == {
            'id', 'cert_common_names'}
        names[subject['id']] = subject['cert_common_names'][0]
    out: dict[str, dict[str, set[str]]] = {}
    for policy in acl['policies']:
        (subject,) = policy['subjects']
        assert 'control' in policy['rules'], 'a granted name may subscribe and query'
        flows = out.setdefault(names[subject], {'ingress': set(), 'egress': set()})
        for rule_id in policy['rules']:
            if rule_id == 'control':
                continue
            rule = rules[rule_id]
            assert rule['messages'] == list(tls.DATA_MESSAGES)
            (flow,) = rule['flows']
            flows[flow] |= set(rule['key_exprs'])
    assert sorted(out) == sorted(names.values())  # one policy per subject
    return out


def test_access_settings_give_each_name_its_keys_and_anyone_else_nothing() -> None:
    extra = f'ispace/{SITE}/*/clock'
    settings = tls.access_settings(
        [*GRANTS, Grant(OTHER_SITE, receive=(OTHER_POSE,)), Grant(SITE, receive=(extra,))])
    assert _granted(settings) == {
        SITE: {'ingress': {*UPLINK, extra}, 'egress': set(DOWNLINK)},
        OTHER_SITE: {'ingress': {OTHER_POSE}, 'egress': set()}}
    acl: Any = settings['access_control']
    (control,) = [r for r in acl['rules'] if r['id'] == 'control']
    assert control == {'id': 'control', 'messages': list(tls.CONTROL_MESSAGES),
                       'flows': ['ingress', 'egress'], 'permission': 'allow',
                       'key_exprs': ['ispace/**', 'ispace/**/@adv/**']}
    assert not set(tls.CONTROL_MESSAGES) & set(tls.DATA_MESSAGES)
    assert len(acl['subjects']) == 2  # the two grants of SITE are one subject
    # no rule for any other name: default deny
    assert {n for s in acl['subjects'] for n in s['cert_common_names']} == {SITE, OTHER_SITE}


def test_tls_files_are_one_host_folder_of_a_deployment(tmp_path: Path) -> None:
    out = tmp_path / 'c'
    certs.write_deployment(out, certs.make_set('site', 'nc'))
    site = TlsFiles.in_dir(out / 'site')
    assert site.name == 'site' and site.cert == (out / 'site' / 'site.pem').absolute()
    assert TlsFiles.in_dir(out / 'site', 'site') == site
    with pytest.raises(ValueError, match=r'ca\.key'):  # the CA's folder is no host's
        TlsFiles.in_dir(out / 'ca')
    flat = tmp_path / 'flat'  # everything in one folder, the CA key too
    flat.mkdir()
    for p in [*(out / 'ca').iterdir(), *(out / 'nc').iterdir()]:
        shutil.copy(p, flat / p.name)
    with pytest.raises(ValueError, match=r'ca\.key'):
        TlsFiles.in_dir(flat, 'nc')
    (flat / 'ca.key').unlink()
    assert TlsFiles.in_dir(flat).name == 'nc'
    for p in (out / 'site').iterdir():  # two ends: name the one to use
        shutil.copy(p, flat / p.name)
    with pytest.raises(ValueError, match='several'):
        TlsFiles.in_dir(flat)
    assert TlsFiles.in_dir(flat, 'site').name == 'site'
    # a certificate under another end's file name: its common name gives it away
    shutil.copy(out / 'site' / 'site.pem', flat / 'nc.pem')
    with pytest.raises(ValueError, match="common name is 'site'"):
        TlsFiles.in_dir(flat, 'nc')
    (flat / 'site.pem').write_text('not a certificate')
    with pytest.raises(ValueError, match='not a PEM certificate'):
        TlsFiles.in_dir(flat, 'site')
    with pytest.raises(ValueError, match='bad name'):
        TlsFiles.in_dir(flat, '../c/site')


def test_missing_files_are_named(tmp_path: Path) -> None:
    certs.write_deployment(tmp_path, certs.make_set('site', 'nc'))
    (tmp_path / 'nc' / 'nc.key').unlink()
    with pytest.raises(FileNotFoundError, match=r'nc\.key'):
        TlsFiles.in_dir(tmp_path / 'nc')
    (tmp_path / 'site' / 'ca.pem').unlink()
    with pytest.raises(FileNotFoundError, match=r'site/ca\.pem'):
        TlsFiles.in_dir(tmp_path / 'site')
    with pytest.raises(FileNotFoundError, match='no certificates'):
        TlsFiles.in_dir(tmp_path / 'empty')


def test_endpoints_must_match_the_security(tls_certs: Path) -> None:
    files = TlsFiles.in_dir(tls_certs / 'main' / SITE)
    tls.check_endpoints(['tls/127.0.0.1:7447', 'tls/10.1.2.3:7447', 'tls/[::1]:1',
                         'tls/nc.example.org:7447'], files)
    tls.check_endpoints(['tcp/127.0.0.1:7447', 'tcp/127.0.0.1', 'tcp/[::1]:1',
                         'tcp/localhost:1', 'tcp/127.3.2.1:1', 'udp/127.0.0.1:9'], None)
    tls.check_endpoints([], None)
    with pytest.raises(ValueError, match='not tls'):
        tls.check_endpoints(['tls/127.0.0.1:1', 'tcp/127.0.0.1:7447'], files)
    with pytest.raises(ValueError, match='no certificates'):
        tls.check_endpoints(['tls/127.0.0.1:7447'], None)
    # plaintext leaves this machine only with no names to check: refused off loopback
    for endpoint in ('tcp/10.1.2.3:7447', 'tcp/0.0.0.0:7447', 'tcp/[::]:7447',
                     'tcp/nc.example.org:7447', 'udp/192.168.1.2:7447', 'tcp/localhost.evil:1'):
        with pytest.raises(ValueError, match='loopback'):
            tls.check_endpoints(['tcp/127.0.0.1:1', endpoint], None)
    with pytest.raises(ValueError, match='not proto/host:port'):
        tls.check_endpoints(['127.0.0.1:7447'], None)


@pytest.mark.parametrize('grants', [
    [], [Grant('a/b', receive=UPLINK)], [Grant('ca', receive=UPLINK)], [Grant('', send=DOWNLINK)],
    [Grant(SITE, receive=('/cmd_vel',))], [Grant(SITE, send=('cmd_vel',))],
    [Grant(SITE, receive=('other/x/pose',))], [Grant(SITE, receive=('ispace',))],
    [Grant(SITE, receive=('ispace/',))], [Grant(SITE, send=(f'ispace/{SITE}/',))],
    [Grant(SITE, receive=(f'ispace//{SITE}',))], [Grant(SITE, receive=('ispace/a/@adv/x',))],
    [*GRANTS, Grant('bad name', receive=UPLINK)]], ids=repr)
def test_bad_grants_are_refused(grants: list[Grant]) -> None:
    with pytest.raises(ValueError):
        tls.access_settings(grants)


# (listener, connecting end, whether the connecting end checks the listener's host names)
LINKS = [(NC, SITE, True), (NC, SITE, False), (ROUTER, SITE, True), (ROUTER, NC, True),
         (ROUTER, NC, False), (NC, INTRUDER, True)]


@pytest.mark.parametrize('listener, connector, verify_name', LINKS)
def test_peers_with_ca_signed_certificates_exchange_samples(
        listener: str, connector: str, verify_name: bool, peers: Any, tls_certs: Path) -> None:
    port = peers.free_port()
    server = peers.open(_end(tls_certs, listener), listen=_url('tls', port))
    client = peers.open(_end(tls_certs, connector, verify_name=verify_name),
                        connect=_url('tls', port))
    up, down = peers.subscribe(server, POSE), peers.subscribe(client, CMD_VEL)
    assert peers.put_until_received(lambda: client.put(POSE, b'up'), up,
                                    peers.DEADLINE) == b'up'
    assert peers.put_until_received(lambda: server.put(CMD_VEL, b'down'), down,
                                    peers.DEADLINE) == b'down'
    assert list(server.info.peers_zid()) == [client.info.zid()]
    assert list(client.info.peers_zid()) == [server.info.zid()]


# The refused ways in: (listener, connecting end) of a case, by the certificates' folder.
REFUSED: dict[str, tuple[Callable[[Path], dict[str, object]],
                         Callable[[Path], dict[str, object]]]] = {
    'no certificate': (
        lambda root: _end(root, NC),
        lambda root: {'transport/link/protocols': ['tls'],
                      'transport/link/tls/root_ca_certificate': str(root / 'main' / SITE
                                                                    / 'ca.pem')}),
    'signed by another CA': (lambda root: _end(root, NC),
                             lambda root: _end(root, SITE, of='other')),
    'listener signed by another CA': (lambda root: _end(root, NC, of='other'),
                                      lambda root: _end(root, SITE)),
    # a copied site certificate cannot pose as the NC: it is for clients only (and names
    # no host); the connecting NC refuses it, even when it checks no host name
    'listener holding a site certificate': (lambda root: _end(root, SITE),
                                            lambda root: _end(root, NC)),
    'listener holding a site certificate, names unchecked': (
        lambda root: _end(root, SITE), lambda root: _end(root, NC, verify_name=False)),
    # a router's certificate is for listening only
    'client holding a router certificate': (lambda root: _end(root, NC),
                                            lambda root: _end(root, ROUTER)),
    'plaintext tcp': (lambda root: _end(root, NC), lambda root: {}),
}


@pytest.mark.parametrize('case', sorted(REFUSED))
def test_an_end_without_the_right_certificate_cannot_connect(
        case: str, peers: Any, eavesdropper: Any, tls_certs: Path) -> None:
    port = peers.free_port()
    listener, connector = (make(tls_certs) for make in REFUSED[case])
    server = peers.open(listener, listen=_url('tls', port))
    middle = eavesdropper(port)  # to see the attempts reach the listener
    scheme = 'tcp' if case == 'plaintext tcp' else 'tls'
    client = peers.open(connector, connect=_url(scheme, middle.port))
    to_server, to_client = peers.subscribe(server, POSE), peers.subscribe(client, CMD_VEL)

    def both() -> None:
        client.put(POSE, b'up')
        server.put(CMD_VEL, b'down')

    assert not peers.repeat(both, peers.REFUSED_WAIT,
                            until=lambda: not to_server.empty() or not to_client.empty())
    assert list(server.info.peers_zid()) == [] and list(client.info.peers_zid()) == []
    assert middle.recorded()  # it was tried: refused, not unreachable


def _open_nc_and(peers: Any, root: Path, *names: str,
                 grants: list[Grant] = GRANTS) -> tuple[Any, list[Any]]:
    """An NC listening with ``grants``, and an end per name connected to it (checked)."""
    port = peers.free_port()
    nc = peers.open(_end(root, NC, grants=grants), listen=_url('tls', port))
    ends = [peers.open(_end(root, n), connect=_url('tls', port)) for n in names]
    # every link is up: what follows is the access control's doing, not TLS's
    assert peers.connected(nc, peers.DEADLINE, count=len(names))
    assert all(peers.connected(e, peers.DEADLINE) for e in ends)
    return nc, ends


def test_another_name_of_the_ca_exchanges_nothing_while_the_site_exchanges_its_keys(
        peers: Any, tls_certs: Path) -> None:
    nc, (site, intruder) = _open_nc_and(peers, tls_certs, SITE, INTRUDER)
    at_nc = peers.collect(nc, 'ispace/**')
    at_site, at_intruder = peers.collect(site, CMD_VEL), peers.collect(intruder, CMD_VEL)

    def traffic() -> None:
        site.put(POSE, b'site-pose')
        intruder.put(POSE, b'intruder-pose')  # as the site
        intruder.put(INTRUDER_POSE, b'intruder-own')  # its own keys
        nc.put(CMD_VEL, b'nc-cmd')

    # the positive control, over the same NC at the same time: the site's pose gets in and
    # the NC's command gets out to it; then the intruder has had as long again, and more
    assert peers.repeat(traffic, peers.DEADLINE,
                        until=lambda: b'site-pose' in at_nc and b'nc-cmd' in at_site)
    peers.repeat(traffic, peers.REFUSED_WAIT)
    assert b'intruder-pose' not in at_nc and b'intruder-own' not in at_nc
    assert at_intruder == [] and set(at_site) == {b'nc-cmd'}


def test_the_site_certificate_cannot_put_a_cmd_vel(peers: Any, tls_certs: Path) -> None:
    nc, (site,) = _open_nc_and(peers, tls_certs, SITE)
    # commands first: once the site knows of the pose subscriber, it knows of this one
    commands, poses = peers.subscribe(nc, CMD_VEL), peers.subscribe(nc, POSE)

    def rogue() -> None:  # a command, then an uplink sample the site's certificate may put
        site.put(CMD_VEL, b'go')
        site.put(POSE, b'here')

    # one link, in order: once the pose is in, a command let through would be in too
    assert peers.put_until_received(rogue, poses, peers.DEADLINE) == b'here'
    assert commands.empty()


def test_a_site_cannot_put_on_another_sites_keys(peers: Any, tls_certs: Path) -> None:
    grants = [*GRANTS, Grant(OTHER_SITE, receive=(f'ispace/{OTHER_SITE}/*/pose',),
                             send=(f'ispace/{OTHER_SITE}/*/cmd_vel',))]
    nc, (other,) = _open_nc_and(peers, tls_certs, OTHER_SITE, grants=grants)
    theirs, own = peers.subscribe(nc, POSE), peers.subscribe(nc, OTHER_POSE)

    def put() -> None:
        other.put(POSE, b'fake')
        other.put(OTHER_POSE, b'mine')

    assert peers.put_until_received(put, own, peers.DEADLINE) == b'mine'
    assert theirs.empty()


def _latched(session: Any, key: str, payload: bytes) -> Any:
    """An advanced publisher of ``key`` with a cache of one sample, ``payload`` put."""
    pub = ext.declare_advanced_publisher(session, key, cache=ext.CacheConfig(1),
                                         publisher_detection=True)
    pub.put(payload)
    return pub


def _late_subscriber(session: Any, key: str) -> tuple[Any, list[bytes]]:
    """An advanced subscriber of ``key`` asking the publishers' caches; what it gets."""
    got: list[bytes] = []
    sub = ext.declare_advanced_subscriber(
        session, key, lambda s: got.append(s.payload.to_bytes()),
        history=ext.HistoryConfig(detect_late_publishers=True))
    return sub, got


def test_latched_samples_reach_a_late_nc_only_on_the_sites_uplink_keys(
        peers: Any, tls_certs: Path) -> None:
    # Latched topics cross as Zenoh's advanced publishers (a cache, a liveliness token) and
    # subscribers (a query on arrival): a cached sample comes back as a reply.
    nc, (site, intruder) = _open_nc_and(peers, tls_certs, SITE, INTRUDER)
    keep = [_latched(site, CMD_VEL, b'go'), _latched(site, POSE, b'here'),
            _latched(intruder, POSE, b'intruder-pose'),
            _latched(intruder, INTRUDER_POSE, b'intruder-own')]
    subs = [_late_subscriber(nc, key) for key in (CMD_VEL, POSE, INTRUDER_POSE)]
    keep += [sub for sub, _ in subs]
    commands, poses, intruders = (got for _, got in subs)
    assert peers.repeat(lambda: None, peers.DEADLINE, until=lambda: b'here' in poses)
    peers.repeat(lambda: None, peers.REFUSED_WAIT)
    assert set(poses) == {b'here'} and commands == [] and intruders == []


def test_a_latched_cmd_vel_reaches_a_late_site_and_not_another_name(
        peers: Any, tls_certs: Path) -> None:
    port = peers.free_port()
    nc = peers.open(_end(tls_certs, NC, grants=GRANTS), listen=_url('tls', port))
    keep = [_latched(nc, CMD_VEL, b'go')]
    site = peers.open(_end(tls_certs, SITE), connect=_url('tls', port))
    intruder = peers.open(_end(tls_certs, INTRUDER), connect=_url('tls', port))
    assert peers.connected(nc, peers.DEADLINE, count=2)
    (at_site_sub, at_site), (at_intruder_sub, at_intruder) = (
        _late_subscriber(s, CMD_VEL) for s in (site, intruder))
    keep += [at_site_sub, at_intruder_sub]
    assert peers.repeat(lambda: None, peers.DEADLINE, until=lambda: b'go' in at_site)
    peers.repeat(lambda: None, peers.REFUSED_WAIT)
    assert set(at_site) == {b'go'} and at_intruder == []


MARKER = b'ISPACE-EAVESDROP-MARKER-'
FRAME_KEY = f'ispace/{SITE}/ugv0/camera/image_raw_secret'


def _eavesdrop(scheme: str, peers: Any, proxy: Callable[[int], Any], root: Path) -> bytes:
    """Every byte a proxy between the site and the NC forwards while one frame crosses."""
    port = peers.free_port()
    settings: Callable[[str], dict[str, object]] = \
        (lambda name: _end(root, name)) if scheme == 'tls' else (lambda name: {})
    nc = peers.open(settings(NC), listen=_url(scheme, port))
    middle = proxy(port)
    site = peers.open(settings(SITE), connect=_url(scheme, middle.port))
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
    """The sh block of docs/security.md's `ispace certs` section that makes them with openssl."""
    text = SECURITY_DOC.read_text()
    start = text.index('\n## `ispace certs`')
    section = text[start:text.find('\n## ', start + 1)]
    blocks = re.findall(r'```sh\n(.*?)```', section, re.DOTALL)
    found = [b for b in blocks if 'openssl req' in b]
    assert found, 'docs/security.md, `ispace certs`, lacks the openssl block'
    return found[0]


def _usages(pem: Path) -> tuple[set[x509.ObjectIdentifier], list[str] | None]:
    """The extended key usages of a certificate, and its SANs (None: no SAN extension)."""
    cert = x509.load_pem_x509_certificate(pem.read_bytes())
    eku = set(cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value)
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return eku, None
    return eku, [*san.get_values_for_type(x509.DNSName),
                 *(str(a) for a in san.get_values_for_type(x509.IPAddress))]


@pytest.mark.skipif(shutil.which('openssl') is None, reason='openssl is not installed')
def test_readme_openssl_certificates_make_a_working_mtls_link(peers: Any,
                                                              tmp_path: Path) -> None:
    done = subprocess.run(['sh', '-e', '-c', _readme_openssl_block()], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    # the layout of `ispace certs`: OUT/ca/ and a folder per end, without the CA's key
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob('*')) == [
        'ca', 'ca/ca.key', 'ca/ca.pem', 'nc', 'nc/ca.pem', 'nc/nc.key', 'nc/nc.pem',
        'site', 'site/ca.pem', 'site/site.key', 'site/site.pem']
    for key in tmp_path.rglob('*.key'):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600, key
    for folder in ('ca', 'site', 'nc'):
        assert stat.S_IMODE((tmp_path / folder).stat().st_mode) == 0o700, folder
    ca = (tmp_path / 'ca' / 'ca.pem').read_bytes()
    assert (tmp_path / 'site' / 'ca.pem').read_bytes() == ca == \
        (tmp_path / 'nc' / 'ca.pem').read_bytes()
    server, client = ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH
    assert _usages(tmp_path / 'site' / 'site.pem') == ({client}, None)
    assert _usages(tmp_path / 'nc' / 'nc.pem') == ({server, client}, ['localhost', '127.0.0.1'])
    site_files, nc_files = TlsFiles.in_dir(tmp_path / 'site'), TlsFiles.in_dir(tmp_path / 'nc')
    assert (site_files.name, nc_files.name) == ('site', 'nc')
    port = peers.free_port()
    grants = [Grant('site', receive=('ispace/site/*/pose',), send=('ispace/site/*/cmd_vel',))]
    nc = peers.open({**tls.tls_settings(nc_files), **tls.access_settings(grants)},
                    listen=_url('tls', port))
    site = peers.open(tls.tls_settings(site_files), connect=_url('tls', port))
    # the NC's command subscriber first: once the site knows of the pose one, it knows of it
    at_nc_commands = peers.collect(nc, 'ispace/site/*/cmd_vel')
    poses, commands = peers.collect(nc, 'ispace/site/*/pose'), \
        peers.collect(site, 'ispace/site/*/cmd_vel')

    def up() -> None:  # a command the site's certificate may not put, then a pose it may
        site.put('ispace/site/ugv0/cmd_vel', b'rogue')
        site.put('ispace/site/ugv0/pose', b'p')

    assert peers.repeat(up, peers.DEADLINE, until=lambda: b'p' in poses)
    assert at_nc_commands == []  # one link, in order: the command was dropped
    assert peers.repeat(lambda: nc.put('ispace/site/ugv0/cmd_vel', b'c'), peers.DEADLINE,
                        until=lambda: b'c' in commands)
