"""The certificates of a TLS link: a CA, and the site's and the NC's certificates it signs.

Both ends of a Zenoh TLS link (mutual authentication) trust one CA and each present a
certificate it signed: its common name names the end (Zenoh's access control matches on it),
its subject alternative names the hosts it may be reached at (the connecting side checks
them). Keys are ECDSA P-256 (what rustls, Zenoh's TLS, accepts everywhere). The functions
that make certificates are pure; :func:`write_set` is the one that touches files, private
keys written readable by the owner only.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

# The file names in a certificate directory: the CA's, then <name>.pem/<name>.key per end.
CA_NAME = 'ca'
CERT_SUFFIX = '.pem'
KEY_SUFFIX = '.key'
DEFAULT_HOSTS = ('localhost', '127.0.0.1')
DEFAULT_DAYS = 365
# Names go into file names and Zenoh keys (ispace/<site>/...): one plain chunk.
_NAME = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,62}')
_DNS = re.compile(r'(?=.{1,253}$)([A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)'
                  r'(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*')
# Certificates start an hour early: a host whose clock is a little behind still accepts them.
_SKEW = dt.timedelta(hours=1)


@dataclass(frozen=True)
class Issued:
    """A private key and its certificate, PEM-encoded."""

    key_pem: bytes
    cert_pem: bytes

    @property
    def cert(self) -> x509.Certificate:
        """The certificate, parsed."""
        return x509.load_pem_x509_certificate(self.cert_pem)

    @property
    def key(self) -> ec.EllipticCurvePrivateKey:
        """The private key, parsed."""
        key = serialization.load_pem_private_key(self.key_pem, password=None)
        assert isinstance(key, ec.EllipticCurvePrivateKey)
        return key


def check_name(name: str) -> str:
    """``name`` if it is a usable end name (letters, digits, ``_.-``), else ValueError."""
    if not _NAME.fullmatch(name) or name == CA_NAME:
        raise ValueError(f'bad name {name!r}: letters, digits and _.- only (not {CA_NAME!r})')
    return name


def san_entries(hosts: Sequence[str]) -> list[x509.GeneralName]:
    """Subject alternative names of ``hosts``: an IP address as such, else a DNS name."""
    if not hosts:
        raise ValueError('at least one host is needed')
    out: list[x509.GeneralName] = []
    for host in hosts:
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            if not _DNS.fullmatch(host):
                raise ValueError(
                    f'bad host {host!r}: neither an IP address nor a DNS name') from None
            out.append(x509.DNSName(host))
    return out


def _pem(key: ec.EllipticCurvePrivateKey, cert: x509.Certificate) -> Issued:
    key_pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                serialization.NoEncryption())
    return Issued(key_pem, cert.public_bytes(serialization.Encoding.PEM))


def _subject(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _key_usage(*, ca: bool) -> x509.KeyUsage:
    return x509.KeyUsage(digital_signature=True, content_commitment=False,
                         key_encipherment=False, data_encipherment=False, key_agreement=False,
                         key_cert_sign=ca, crl_sign=ca, encipher_only=False, decipher_only=False)


def make_ca(common_name: str = 'ispace-ca', *, days: int = DEFAULT_DAYS,
            now: dt.datetime | None = None) -> Issued:
    """A new CA: a key and its self-signed certificate (basicConstraints CA, no sub-CAs)."""
    if days < 1:
        raise ValueError('days must be at least 1')
    now = now or dt.datetime.now(dt.timezone.utc)
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder()
            .subject_name(_subject(common_name)).issuer_name(_subject(common_name))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - _SKEW).not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(_key_usage(ca=True), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    return _pem(key, cert)


def issue(ca: Issued, common_name: str, hosts: Sequence[str] = DEFAULT_HOSTS, *,
          days: int = DEFAULT_DAYS, now: dt.datetime | None = None) -> Issued:
    """A new key and its certificate signed by ``ca``, valid as TLS server and client.

    The common name is ``common_name`` (what access control matches), the subject alternative
    names are ``hosts`` (what a connecting peer checks the listener against).
    """
    if days < 1:
        raise ValueError('days must be at least 1')
    now = now or dt.datetime.now(dt.timezone.utc)
    ca_cert, ca_key = ca.cert, ca.key
    key = ec.generate_private_key(ec.SECP256R1())
    usages = [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
    cert = (x509.CertificateBuilder()
            .subject_name(_subject(common_name)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - _SKEW).not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(_key_usage(ca=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage(usages), critical=False)
            .add_extension(x509.SubjectAlternativeName(san_entries(hosts)), critical=False)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
    return _pem(key, cert)


def make_set(site: str, nc: str, hosts: Sequence[str] = DEFAULT_HOSTS, *,
             days: int = DEFAULT_DAYS, now: dt.datetime | None = None) -> dict[str, Issued]:
    """A CA and the certificates of ``site`` and ``nc`` it signs, by file stem."""
    check_name(site)
    check_name(nc)
    if site == nc:
        raise ValueError('the site and the NC need different names')
    ca = make_ca(days=days, now=now)
    return {CA_NAME: ca, site: issue(ca, site, hosts, days=days, now=now),
            nc: issue(ca, nc, hosts, days=days, now=now)}


def set_paths(directory: Path, names: Sequence[str]) -> list[Path]:
    """The files of the ends ``names`` in ``directory``: each one's certificate and key."""
    return [directory / f'{n}{suffix}' for n in names for suffix in (CERT_SUFFIX, KEY_SUFFIX)]


def write_set(directory: Path, issued: dict[str, Issued], *,
              overwrite: bool = False) -> list[Path]:
    """Write ``issued`` into ``directory`` (made if missing); the paths written.

    Keys are written mode 0600, certificates 0644. Without ``overwrite``, nothing is written
    when any of the files exists (FileExistsError names them).
    """
    paths = set_paths(directory, list(issued))
    if not overwrite:
        present = [str(p) for p in paths if p.exists()]
        if present:
            raise FileExistsError(f'exist already (use --overwrite): {", ".join(present)}')
    directory.mkdir(parents=True, exist_ok=True)
    for name, pair in issued.items():
        _write(directory / f'{name}{KEY_SUFFIX}', pair.key_pem, 0o600, overwrite)
        _write(directory / f'{name}{CERT_SUFFIX}', pair.cert_pem, 0o644, overwrite)
    return paths


def _write(path: Path, data: bytes, mode: int, overwrite: bool) -> None:
    """Write ``data`` to ``path`` with ``mode`` from the start (a key is never readable)."""
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    fd = os.open(path, flags, mode)
    try:
        os.fchmod(fd, mode)  # an overwritten file keeps its old mode otherwise
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
    finally:
        os.close(fd)
