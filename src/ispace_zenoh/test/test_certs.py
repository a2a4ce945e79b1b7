"""``ispace certs``: a CA and the site's and NC's certificates it signs, written safely."""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import shutil
import stat
import subprocess
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from ispace_zenoh import certs, certs_cli

NOW = dt.datetime(2026, 6, 1, tzinfo=dt.timezone.utc)


def _cn(cert: x509.Certificate) -> str:
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def _sans(cert: x509.Certificate) -> tuple[list[str], list[str]]:
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    return (san.get_values_for_type(x509.DNSName),
            [str(a) for a in san.get_values_for_type(x509.IPAddress)])


def _cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog='ispace')
    certs_cli.add_command(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


def test_the_ca_is_a_self_signed_ca_and_signs_the_site_and_nc_certificates() -> None:
    issued = certs.make_set('site-a', 'nc-b', days=30, now=NOW)
    assert set(issued) == {'ca', 'site-a', 'nc-b'}
    ca = issued['ca'].cert
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    ca.verify_directly_issued_by(ca)
    for name in ('site-a', 'nc-b'):
        cert = issued[name].cert
        cert.verify_directly_issued_by(ca)  # raises if the CA did not sign it
        assert _cn(cert) == name
        assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
        usage = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH} <= set(usage)
        assert _sans(cert) == (['localhost'], ['127.0.0.1'])
        assert cert.not_valid_before_utc <= NOW < cert.not_valid_after_utc
        assert cert.not_valid_after_utc == NOW + dt.timedelta(days=30)
        # the key is the certificate's
        assert issued[name].key.public_key().public_numbers() == \
            cert.public_key().public_numbers()


def test_hosts_become_dns_and_ip_subject_alternative_names() -> None:
    ca = certs.make_ca(now=NOW)
    cert = certs.issue(ca, 'nc', ['nc.example.org', '10.0.0.2', '::1'], now=NOW).cert
    dns, ips = _sans(cert)
    assert dns == ['nc.example.org']
    assert [ipaddress.ip_address(a) for a in ips] == [ipaddress.ip_address('10.0.0.2'),
                                                      ipaddress.ip_address('::1')]


def test_another_ca_does_not_verify_its_certificates() -> None:
    ours, theirs = certs.make_set('site', 'nc'), certs.make_set('site', 'nc')
    with pytest.raises(InvalidSignature):
        ours['site'].cert.verify_directly_issued_by(theirs['ca'].cert)


@pytest.mark.parametrize('site, nc, hosts, days', [
    ('site', 'site', ['localhost'], 1), ('ca', 'nc', ['localhost'], 1),
    ('a/b', 'nc', ['localhost'], 1), ('', 'nc', ['localhost'], 1),
    ('site', 'nc', [], 1), ('site', 'nc', ['bad host!'], 1), ('site', 'nc', ['localhost'], 0)])
def test_bad_names_hosts_or_days_are_refused(site: str, nc: str, hosts: list[str],
                                             days: int) -> None:
    with pytest.raises(ValueError):
        certs.make_set(site, nc, hosts, days=days)


def test_keys_are_private_and_existing_files_are_not_overwritten(tmp_path: Path) -> None:
    out = tmp_path / 'certs'
    paths = certs.write_set(out, certs.make_set('site', 'nc'))
    assert sorted(p.name for p in paths) == sorted(
        ['ca.pem', 'ca.key', 'site.pem', 'site.key', 'nc.pem', 'nc.key'])
    for p in paths:
        mode = stat.S_IMODE(p.stat().st_mode)
        assert mode == (0o600 if p.suffix == '.key' else 0o644), p
    before = {p: p.read_bytes() for p in paths}
    with pytest.raises(FileExistsError):
        certs.write_set(out, certs.make_set('site', 'nc'))
    assert {p: p.read_bytes() for p in paths} == before
    (out / 'nc.key').chmod(0o644)
    certs.write_set(out, certs.make_set('site', 'nc'), overwrite=True)
    assert all(p.read_bytes() != before[p] for p in paths)
    assert stat.S_IMODE((out / 'nc.key').stat().st_mode) == 0o600


def test_one_existing_file_stops_the_whole_set(tmp_path: Path) -> None:
    (tmp_path / 'nc.pem').write_text('mine')
    with pytest.raises(FileExistsError, match=r'nc\.pem'):
        certs.write_set(tmp_path, certs.make_set('site', 'nc'))
    assert sorted(p.name for p in tmp_path.iterdir()) == ['nc.pem']


def test_cli_writes_the_set_and_refuses_to_overwrite(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'c'
    argv = ['certs', str(out), '--site', 'lab', '--nc', 'server', '--hosts', 'nc.lan',
            '192.168.7.2', '--days', '10']
    assert _cli(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ['ca.pem', 'ca.key', 'lab.pem', 'lab.key', 'server.pem', 'server.key'])
    cert = x509.load_pem_x509_certificate((out / 'server.pem').read_bytes())
    assert _cn(cert) == 'server' and _sans(cert) == (['nc.lan'], ['192.168.7.2'])
    life = cert.not_valid_after_utc - cert.not_valid_before_utc
    assert dt.timedelta(days=10) <= life <= dt.timedelta(days=10, hours=1)
    capsys.readouterr()
    assert _cli(argv) == 2
    assert 'exist already' in capsys.readouterr().err
    assert _cli([*argv, '--overwrite']) == 0
    assert _cli(['certs', str(tmp_path / 'd'), '--site', 'x', '--nc', 'x']) == 2
    assert not (tmp_path / 'd').exists()


@pytest.mark.skipif(shutil.which('openssl') is None, reason='openssl is not installed')
def test_openssl_verifies_the_chain_and_the_names(tmp_path: Path) -> None:
    certs.write_set(tmp_path, certs.make_set('site', 'nc', ['localhost', '127.0.0.1']))
    ca = str(tmp_path / 'ca.pem')
    for name in ('site', 'nc'):
        for check in (['-purpose', 'sslserver', '-verify_ip', '127.0.0.1'],
                      ['-purpose', 'sslclient', '-verify_hostname', 'localhost']):
            done = subprocess.run(['openssl', 'verify', '-CAfile', ca, *check,
                                   str(tmp_path / f'{name}.pem')],
                                  capture_output=True, text=True, timeout=20)
            assert done.returncode == 0, done.stdout + done.stderr
        wrong = subprocess.run(['openssl', 'verify', '-CAfile', ca, '-verify_ip', '10.9.9.9',
                                str(tmp_path / f'{name}.pem')],
                               capture_output=True, text=True, timeout=20)
        assert wrong.returncode != 0
