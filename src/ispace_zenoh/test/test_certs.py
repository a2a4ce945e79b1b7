"""``ispace certs``: a CA and the certificates of a deployment's ends, written safely.

Each role's certificate can do its part of a link only (a site connects, an NC listens and
connects, a router listens); every end gets a folder of its own (the CA's certificate, its
certificate and key, never the CA's key); folders are 0700, keys 0600, whatever the umask
or the modes of older files; nothing is overwritten without ``overwrite``, nor written
through a symbolic link.
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import os
import shutil
import stat
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from ispace_zenoh import certs, certs_cli

pytestmark = pytest.mark.host

NOW = dt.datetime(2026, 6, 1, tzinfo=dt.timezone.utc)
SKEW = dt.timedelta(hours=1)  # certificates start this much before now
HOSTS = ['nc.example.org', '10.0.0.2', '::1']
SERVER, CLIENT = ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH
# role -> the extended key usages of its certificates, and whether they name hosts
ROLES = {'site': ([CLIENT], False), 'nc': ([SERVER, CLIENT], True), 'router': ([SERVER], True)}


def _cn(cert: x509.Certificate) -> str:
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def _ext(cert: x509.Certificate, kind: type[Any]) -> x509.Extension[Any]:
    return cert.extensions.get_extension_for_class(kind)


def _sans(cert: x509.Certificate) -> tuple[list[str], list[str]] | None:
    """(DNS names, IP addresses) of the SANs; None: no SAN extension."""
    try:
        san = _ext(cert, x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return None
    return (san.get_values_for_type(x509.DNSName),
            [str(a) for a in san.get_values_for_type(x509.IPAddress)])


def _check_role(cert: x509.Certificate, role: str, hosts: list[str]) -> None:
    """``cert`` has exactly ``role``'s usages, and the hosts as SANs if the role listens."""
    usages, named = ROLES[role]
    assert list(_ext(cert, x509.ExtendedKeyUsage).value) == usages
    if named:
        dns = [h for h in hosts if not _is_ip(h)]
        ips = [str(ipaddress.ip_address(h)) for h in hosts if _is_ip(h)]
        assert _sans(cert) == (dns, ips)
    else:
        assert _sans(cert) is None  # no host at all: it cannot pass for a listener


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


def _load(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _tree(root: Path) -> dict[str, tuple[str, int, bytes]]:
    """Relative path -> (kind, mode, content) of everything under ``root``, links unfollowed."""
    out: dict[str, tuple[str, int, bytes]] = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = Path(folder) / name
            st = path.lstat()
            kind = 'link' if stat.S_ISLNK(st.st_mode) else 'dir' if stat.S_ISDIR(
                st.st_mode) else 'file'
            data = path.read_bytes() if kind == 'file' else os.readlink(path).encode() \
                if kind == 'link' else b''
            out[str(path.relative_to(root))] = (kind, stat.S_IMODE(st.st_mode), data)
    return out


def _layout(names: list[str], *, ca: bool = True) -> dict[str, int]:
    """The paths and modes ``write_deployment`` makes for the ends ``names``."""
    out = {'ca': 0o700, 'ca/ca.pem': 0o644, 'ca/ca.key': 0o600} if ca else {}
    for n in names:
        out |= {n: 0o700, f'{n}/ca.pem': 0o644, f'{n}/{n}.pem': 0o644, f'{n}/{n}.key': 0o600}
    return out


def _modes(root: Path) -> dict[str, int]:
    return {p: mode for p, (_, mode, _) in _tree(root).items()}


@contextmanager
def _umask(mask: int) -> Iterator[None]:
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def _cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog='ispace')
    certs_cli.add_command(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


def _deployment(**kwargs: Any) -> certs.Deployment:
    """Sites ``site-a``, ``site-b``, the NC ``nc-a`` and the router ``router-a``."""
    return certs.make_deployment(['site-a', 'site-b'], ['nc-a'], router='router-a', **kwargs)


NAMES = ['site-a', 'site-b', 'nc-a', 'router-a']
ROLE_OF = {'site-a': 'site', 'site-b': 'site', 'nc-a': 'nc', 'router-a': 'router'}


def test_the_ca_is_a_self_signed_ca_and_signs_every_end() -> None:
    d = _deployment(hosts=HOSTS, days=30, now=NOW)
    assert d.new_ca and list(d.ends) == NAMES
    ca = d.ca.cert
    ca.verify_directly_issued_by(ca)  # self-signed
    assert _cn(ca) == 'ispace-ca' and ca.issuer == ca.subject
    bc = _ext(ca, x509.BasicConstraints)
    assert bc.critical and bc.value.ca and bc.value.path_length == 0  # no sub-CAs
    usage = _ext(ca, x509.KeyUsage)
    assert usage.critical and usage.value.key_cert_sign and usage.value.crl_sign
    assert ca.not_valid_before_utc == NOW - SKEW
    assert ca.not_valid_after_utc == NOW + dt.timedelta(days=30)
    ca_key_id = _ext(ca, x509.SubjectKeyIdentifier).value.digest
    for name, pair in d.ends.items():
        cert = pair.cert
        cert.verify_directly_issued_by(ca)  # raises if the CA did not sign it
        assert _cn(cert) == name and cert.issuer == ca.subject
        assert _ext(cert, x509.AuthorityKeyIdentifier).value.key_identifier == ca_key_id
        bc = _ext(cert, x509.BasicConstraints)
        assert bc.critical and not bc.value.ca
        usage = _ext(cert, x509.KeyUsage)
        assert usage.critical and usage.value.digital_signature
        assert not usage.value.key_cert_sign and not usage.value.crl_sign
        _check_role(cert, ROLE_OF[name], HOSTS)
        assert cert.not_valid_before_utc == NOW - SKEW  # a host a little behind accepts it
        assert cert.not_valid_after_utc == NOW + dt.timedelta(days=30)
        assert isinstance(cert.signature_hash_algorithm, hashes.SHA256)
        key = pair.key  # P-256, and the certificate's own
        assert isinstance(key.curve, ec.SECP256R1)
        assert key.public_key().public_numbers() == cert.public_key().public_numbers()
    keys = [p.key.private_numbers().private_value for p in (d.ca, *d.ends.values())]
    serials = [p.cert.serial_number for p in (d.ca, *d.ends.values())]
    assert len(set(keys)) == len(keys) and len(set(serials)) == len(serials)


@pytest.mark.parametrize('role', sorted(ROLES))
def test_a_certificate_can_do_its_roles_part_of_a_link_only(role: str) -> None:
    ca = certs.make_ca(now=NOW)
    cert = certs.issue(ca, 'end', HOSTS, role=role, now=NOW).cert
    _check_role(cert, role, HOSTS)
    # the default hosts
    _check_role(certs.issue(ca, 'end', role=role, now=NOW).cert, role,
                list(certs.DEFAULT_HOSTS))


def test_hosts_become_dns_and_ip_subject_alternative_names() -> None:
    cert = certs.issue(certs.make_ca(), 'nc', HOSTS).cert  # role nc by default
    assert _sans(cert) == (['nc.example.org'], ['10.0.0.2', '::1'])
    assert list(_ext(cert, x509.ExtendedKeyUsage).value) == [SERVER, CLIENT]
    assert _sans(certs.issue(certs.make_ca(), 'nc').cert) == (['localhost'], ['127.0.0.1'])


def test_another_ca_does_not_verify_its_certificates() -> None:
    ours, theirs = _deployment(), _deployment()
    for name in NAMES:
        with pytest.raises(InvalidSignature):
            ours.ends[name].cert.verify_directly_issued_by(theirs.ca.cert)
        ours.ends[name].cert.verify_directly_issued_by(ours.ca.cert)


def test_an_existing_ca_signs_new_ends(tmp_path: Path) -> None:
    first = certs.make_set('site', 'nc')
    more = certs.make_deployment(['site-2'], [], ca=first.ca)
    assert not more.new_ca and more.ca == first.ca and list(more.ends) == ['site-2']
    more.ends['site-2'].cert.verify_directly_issued_by(first.ca.cert)
    assert certs.deployment_paths(tmp_path, more) == [
        tmp_path / 'site-2' / n for n in ('ca.pem', 'site-2.pem', 'site-2.key')]


@pytest.mark.parametrize('kwargs', [
    # repeated names, in a role or across roles
    {'sites': ['s', 's'], 'ncs': ['n']}, {'sites': ['x'], 'ncs': ['x']},
    {'sites': ['x'], 'ncs': ['n'], 'router': 'x'}, {'sites': ['s'], 'ncs': ['r'], 'router': 'r'},
    # bad names
    *({'sites': [bad], 'ncs': ['n']} for bad in (
        'ca', 'a/b', '', '-a', '.a', '_a', 'a b', 'x' * 64, 'é', '../x', 'a\n', 'a*', 'a@b')),
    {'sites': ['s'], 'ncs': ['n'], 'router': 'ca'},
    # bad hosts (an NC's or a router's)
    *({'sites': ['s'], 'ncs': ['n'], 'hosts': hosts} for hosts in (
        [], ['bad host!'], ['-bad.example'], ['a..b'], ['a.' * 127 + 'b'], ['nc.example.org', ''],
        ['x' * 64 + '.org'], ['10.0.0.1/24'])),
    {'sites': [], 'ncs': [], 'router': 'r', 'hosts': []},
    # bad days
    {'sites': ['s'], 'ncs': ['n'], 'days': 0}, {'sites': ['s'], 'ncs': ['n'], 'days': -1},
    # no end at all
    {'sites': [], 'ncs': []}], ids=repr)
def test_bad_names_hosts_or_days_are_refused(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        certs.make_deployment(kwargs.pop('sites'), kwargs.pop('ncs'), **kwargs)


def test_the_limits_of_names_and_the_other_makers_refuse_too() -> None:
    longest = 'a' + 'b-._' * 15 + 'cd'  # 63 characters
    assert certs.check_name(longest) == longest
    ca = certs.make_ca()
    with pytest.raises(ValueError, match='role'):
        certs.issue(ca, 'x', role='admin')
    with pytest.raises(ValueError, match='days'):
        certs.issue(ca, 'x', days=0)
    with pytest.raises(ValueError, match='days'):
        certs.make_ca(days=0)
    with pytest.raises(ValueError, match='bad name'):
        certs.issue(ca, 'ca')


def test_write_deployment_gives_each_end_a_folder_of_its_own(tmp_path: Path) -> None:
    out = tmp_path / 'deploy'
    d = _deployment()
    paths = certs.write_deployment(out, d)
    assert paths == certs.deployment_paths(out, d)
    tree = _tree(out)
    # exactly these, nothing else (no temporary file left either)
    assert {p: mode for p, (_, mode, _) in tree.items()} == _layout(NAMES)
    assert sorted(str(p.relative_to(out)) for p in paths) == sorted(
        p for p, (kind, _, _) in tree.items() if kind == 'file')
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    assert (out / 'ca' / 'ca.pem').read_bytes() == d.ca.cert_pem
    assert (out / 'ca' / 'ca.key').read_bytes() == d.ca.key_pem
    for name in NAMES:
        folder = out / name
        assert not (folder / 'ca.key').exists()  # a host never gets the CA's key
        assert (folder / 'ca.pem').read_bytes() == d.ca.cert_pem
        assert (folder / f'{name}.pem').read_bytes() == d.ends[name].cert_pem
        assert (folder / f'{name}.key').read_bytes() == d.ends[name].key_pem
        assert certs.end_files(folder) == (folder / 'ca.pem', folder / f'{name}.pem',
                                           folder / f'{name}.key', name)
    assert certs.read_ca(out) == d.ca


@pytest.mark.parametrize('mask', [0o000, 0o022, 0o777])
def test_folders_are_0700_and_keys_0600_whatever_the_umask(mask: int, tmp_path: Path) -> None:
    out = tmp_path / 'deploy'
    with _umask(mask):
        certs.write_deployment(out, _deployment())
    assert _modes(out) == _layout(NAMES)
    assert stat.S_IMODE(out.stat().st_mode) == 0o700


def test_modes_are_set_over_older_files_and_folders(tmp_path: Path) -> None:
    out = tmp_path / 'deploy'
    certs.write_deployment(out, certs.make_set('site', 'nc'))
    older = {out: 0o777, out / 'ca': 0o777, out / 'nc': 0o755, out / 'site': 0o777,
             out / 'ca' / 'ca.key': 0o644, out / 'nc' / 'nc.key': 0o777,
             out / 'site' / 'site.key': 0o644, out / 'nc' / 'nc.pem': 0o777,
             out / 'site' / 'ca.pem': 0o600}
    with _umask(0):
        for path, mode in older.items():
            path.chmod(mode)
        new = certs.make_set('site', 'nc')
        certs.write_deployment(out, new, overwrite=True)
    assert _modes(out) == _layout(['site', 'nc'])
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    assert (out / 'nc' / 'nc.key').read_bytes() == new.ends['nc'].key_pem


def test_nothing_is_overwritten_or_half_written_without_overwrite(tmp_path: Path) -> None:
    out = tmp_path / 'deploy'
    first = certs.make_set('site', 'nc')
    certs.write_deployment(out, first)
    before = _tree(out)
    with pytest.raises(FileExistsError, match=r'nc/nc\.key') as refused:
        certs.write_deployment(out, certs.make_set('site', 'nc'))
    assert 'ca/ca.key' in str(refused.value) and 'site/site.pem' in str(refused.value)
    assert _tree(out) == before
    # one file of the set is enough to stop all of it: not even a folder is made
    lone = tmp_path / 'lone'
    (lone / 'nc').mkdir(parents=True)
    (lone / 'nc' / 'nc.pem').write_bytes(b'mine')
    lone_before = _tree(lone)
    with pytest.raises(FileExistsError, match=r'nc\.pem') as refused:
        certs.write_deployment(lone, certs.make_set('site', 'nc'))
    assert str(lone / 'site') not in str(refused.value)  # only what exists is named
    assert _tree(lone) == lone_before
    # a link counts, even one to nothing
    dangling = tmp_path / 'dangling'
    (dangling / 'site').mkdir(parents=True)
    (dangling / 'site' / 'site.key').symlink_to(tmp_path / 'nowhere')
    with pytest.raises(FileExistsError, match=r'site\.key'):
        certs.write_deployment(dangling, certs.make_set('site', 'nc'))
    assert not (tmp_path / 'nowhere').exists() and not (dangling / 'ca').exists()
    # ends added by the same CA: only their folders are written, the others untouched
    more = certs.make_deployment(['site-2'], [], ca=certs.read_ca(out))
    assert certs.write_deployment(out, more) == certs.deployment_paths(out, more)
    after = _tree(out)
    assert {p: v for p, v in after.items() if not p.startswith('site-2')} == before
    assert set(after) - set(before) == set(_layout(['site-2'], ca=False))
    with pytest.raises(FileExistsError, match=r'site-2\.pem'):
        certs.write_deployment(out, more)
    # with overwrite, every file is new
    again = certs.make_set('site', 'nc')
    certs.write_deployment(out, again, overwrite=True)
    replaced = _tree(out)
    assert all(replaced[p][2] != before[p][2] for p, (kind, _, _) in before.items()
               if kind == 'file')
    assert replaced['nc/nc.key'][2] == again.ends['nc'].key_pem


def test_a_planted_link_is_replaced_not_followed(tmp_path: Path) -> None:
    out = tmp_path / 'deploy'
    certs.write_deployment(out, certs.make_set('site', 'nc'))
    outside = {tmp_path / 'precious.key': out / 'nc' / 'nc.key',
               tmp_path / 'precious.pem': out / 'site' / 'ca.pem'}
    for target, link in outside.items():
        target.write_bytes(b'precious ' + target.name.encode())
        target.chmod(0o640)
        link.unlink()
        link.symlink_to(target)
    new = certs.make_set('site', 'nc')
    certs.write_deployment(out, new, overwrite=True)
    for target, link in outside.items():
        assert not link.is_symlink() and link.is_file()
        assert target.read_bytes() == b'precious ' + target.name.encode()
        assert stat.S_IMODE(target.stat().st_mode) == 0o640
    assert (out / 'nc' / 'nc.key').read_bytes() == new.ends['nc'].key_pem
    assert (out / 'site' / 'ca.pem').read_bytes() == new.ca.cert_pem
    assert _modes(out) == _layout(['site', 'nc'])


def test_a_linked_end_folder_is_not_written_through(tmp_path: Path) -> None:
    out, elsewhere = tmp_path / 'deploy', tmp_path / 'elsewhere'
    certs.write_deployment(out, certs.make_set('site', 'nc'))
    elsewhere.mkdir()
    shutil.rmtree(out / 'nc')
    (out / 'nc').symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(OSError):
        certs.write_deployment(out, certs.make_set('site', 'nc'), overwrite=True)
    assert list(elsewhere.iterdir()) == [] and (out / 'nc').is_symlink()


@pytest.mark.parametrize('overwrite', [False, True])
def test_out_itself_a_link_is_refused(overwrite: bool, tmp_path: Path) -> None:
    target, out = tmp_path / 'target', tmp_path / 'out'
    target.mkdir()
    out.symlink_to(target, target_is_directory=True)
    with pytest.raises(OSError):
        certs.write_deployment(out, certs.make_set('site', 'nc'), overwrite=overwrite)
    assert list(target.iterdir()) == [] and out.is_symlink()


def test_read_ca_takes_the_ca_folder_and_checks_the_pair(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        certs.read_ca(tmp_path)
    d = certs.make_set('site', 'nc')
    certs.write_deployment(tmp_path, d)
    assert certs.read_ca(tmp_path) == d.ca
    (tmp_path / 'ca' / 'ca.key').write_bytes(certs.make_ca().key_pem)
    with pytest.raises(ValueError, match='not the key'):
        certs.read_ca(tmp_path)


def test_cli_makes_a_site_and_an_nc_by_default(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'c'
    assert _cli(['certs', str(out)]) == 0
    assert _modes(out) == _layout(['site', 'nc'])
    printed = capsys.readouterr().out
    for path in _layout(['site', 'nc']):
        if '/' in path:
            assert str(out / path) in printed.splitlines()
    assert f'keep {out / "ca"}/' in printed and f'{out / "site"}/' in printed
    ca = _load(out / 'ca' / 'ca.pem')
    for name, role in (('site', 'site'), ('nc', 'nc')):
        cert = _load(out / name / f'{name}.pem')
        cert.verify_directly_issued_by(ca)
        assert _cn(cert) == name
        _check_role(cert, role, list(certs.DEFAULT_HOSTS))
        assert cert.not_valid_after_utc - cert.not_valid_before_utc == \
            dt.timedelta(days=certs.DEFAULT_DAYS) + SKEW


def test_cli_makes_several_sites_ncs_and_a_router(tmp_path: Path) -> None:
    out = tmp_path / 'c'
    names = {'lab-1': 'site', 'lab-2': 'site', 'nc-1': 'nc', 'nc-2': 'nc', 'hub': 'router'}
    assert _cli(['certs', str(out), '--site', 'lab-1', 'lab-2', '--nc', 'nc-1', 'nc-2',
                 '--router', 'hub', '--hosts', 'nc.lan', '192.168.7.2', '--days', '10']) == 0
    assert _modes(out) == _layout(list(names))
    ca_pem = (out / 'ca' / 'ca.pem').read_bytes()
    for name, role in names.items():
        assert (out / name / 'ca.pem').read_bytes() == ca_pem
        cert = _load(out / name / f'{name}.pem')
        cert.verify_directly_issued_by(x509.load_pem_x509_certificate(ca_pem))
        assert _cn(cert) == name
        _check_role(cert, role, ['nc.lan', '192.168.7.2'])
        assert cert.not_valid_after_utc - cert.not_valid_before_utc == \
            dt.timedelta(days=10) + SKEW


def test_cli_refuses_existing_files_and_overwrites_when_told(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'c'
    argv = ['certs', str(out), '--site', 'lab', '--nc', 'server']
    assert _cli(argv) == 0
    before = _tree(out)
    capsys.readouterr()
    assert _cli(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: exist already') and str(out / 'lab' / 'lab.key') in err
    assert _tree(out) == before
    assert _cli([*argv, '--overwrite']) == 0  # a new CA and new certificates
    after = _tree(out)
    assert set(after) == set(before)
    assert all(after[p][2] != before[p][2] for p, (kind, _, _) in before.items()
               if kind == 'file')
    with pytest.raises(InvalidSignature):  # the old certificates are of the old CA
        x509.load_pem_x509_certificate(before['lab/lab.pem'][2]).verify_directly_issued_by(
            _load(out / 'ca' / 'ca.pem'))


def test_cli_adds_ends_signed_by_the_existing_ca(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'c'
    assert _cli(['certs', str(out)]) == 0
    before = _tree(out)
    assert _cli(['certs', str(out), '--site', 'gamma', '--nc', 'nc-2']) == 0
    after = _tree(out)
    assert {p: v for p, v in after.items() if p in before} == before  # the CA is kept
    assert _modes(out) == _layout(['site', 'nc', 'gamma', 'nc-2'])
    old_ca = x509.load_pem_x509_certificate(before['ca/ca.pem'][2])
    for name, role in (('gamma', 'site'), ('nc-2', 'nc')):
        assert (out / name / 'ca.pem').read_bytes() == before['ca/ca.pem'][2]
        cert = _load(out / name / f'{name}.pem')
        cert.verify_directly_issued_by(old_ca)
        _check_role(cert, role, list(certs.DEFAULT_HOSTS))
    capsys.readouterr()
    assert _cli(['certs', str(out), '--site', 'site']) == 2  # a name of the deployment
    assert 'exist already' in capsys.readouterr().err
    assert _cli(['certs', str(out)]) == 2  # with a CA, only the names given are made
    assert 'no end' in capsys.readouterr().err
    assert _tree(out) == after


@pytest.mark.parametrize('argv', [
    ['--site', 'x', '--nc', 'x'], ['--site', 'ca'], ['--days', '0'],
    ['--hosts', 'bad host!'], ['--router', 'a/b']], ids=' '.join)
def test_cli_refuses_bad_names_hosts_and_days(argv: list[str], tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert _cli(['certs', str(tmp_path / 'd'), *argv]) == 2
    assert capsys.readouterr().err.startswith('error: ')
    assert not (tmp_path / 'd').exists()


def test_cli_refuses_a_broken_ca_folder(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'c'
    assert _cli(['certs', str(out)]) == 0
    (out / 'ca' / 'ca.key').write_bytes(certs.make_ca().key_pem)
    before = _tree(out)
    assert _cli(['certs', str(out), '--site', 'more']) == 2
    assert 'not the key' in capsys.readouterr().err
    (out / 'ca' / 'ca.key').unlink()
    assert _cli(['certs', str(out), '--site', 'more']) == 2
    assert 'ca.key' in capsys.readouterr().err
    assert set(_tree(out)) == set(before) - {'ca/ca.key'}


def _openssl_verify(ca: Path, cert: Path, *check: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(['openssl', 'verify', '-CAfile', str(ca), *check, str(cert)],
                          capture_output=True, text=True, timeout=30)


@pytest.mark.skipif(shutil.which('openssl') is None, reason='openssl is not installed')
def test_openssl_verifies_the_chain_for_each_roles_use(tmp_path: Path) -> None:
    out = tmp_path / 'c'
    assert _cli(['certs', str(out), '--router', 'hub']) == 0
    server, client = ['-purpose', 'sslserver'], ['-purpose', 'sslclient']
    accepted = [('nc', [*server, '-verify_ip', '127.0.0.1']),
                ('nc', [*server, '-verify_hostname', 'localhost']), ('nc', client),
                ('site', client), ('hub', [*server, '-verify_ip', '127.0.0.1'])]
    refused = [('site', server),  # a site certificate cannot serve
               ('site', [*server, '-verify_hostname', 'localhost']),
               ('hub', client),  # a router's cannot connect
               ('nc', ['-verify_ip', '10.9.9.9']),  # not one of its hosts
               ('nc', ['-verify_hostname', 'nc.example.org'])]
    for name, check in accepted + refused:
        # each with the CA certificate of its own folder, what its host is given
        done = _openssl_verify(out / name / 'ca.pem', out / name / f'{name}.pem', *check)
        assert (done.returncode == 0) == ((name, check) in accepted), \
            (name, check, done.stdout + done.stderr)
    # another deployment's CA does not verify ours
    assert _cli(['certs', str(tmp_path / 'd')]) == 0
    for name in ('site', 'nc'):
        done = _openssl_verify(tmp_path / 'd' / name / 'ca.pem', out / name / f'{name}.pem')
        assert done.returncode != 0, done.stdout
