"""The certificates of a deployment's TLS links: a CA, and the certificates it signs.

Every end of a Zenoh TLS link (mutual authentication) trusts one CA and presents a
certificate it signed; its common name names the end (Zenoh's access control matches on
it). An end has a role, and its certificate can do that role's part of a link only:

- a **site** connects out (to its NC or a router): clientAuth only, no host names, so a
  copied site certificate cannot pose as a listener;
- an **NC** listens for its sites or connects to a router: serverAuth and clientAuth, the
  hosts it is reached at as subject alternative names (what a connecting end checks);
- a **router** listens and forwards: serverAuth, with the hosts.

Keys are ECDSA P-256 (what rustls, Zenoh's TLS, accepts everywhere). The functions that
make certificates are pure; :func:`write_deployment` is the one that touches files: folders
0700, keys 0600, each file written to a temporary name and renamed, never through a
symbolic link. The layout: ``OUT/ca/`` (``ca.pem``, ``ca.key``) and one folder per end,
``OUT/<name>/`` (``ca.pem``, ``<name>.pem``, ``<name>.key``), the folder a host is given;
it never holds ``ca.key``.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import re
import secrets
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

CA_NAME = 'ca'  # the CA's file stem and folder
CERT_SUFFIX = '.pem'
KEY_SUFFIX = '.key'
DEFAULT_HOSTS = ('localhost', '127.0.0.1')
DEFAULT_DAYS = 365
ROLES = ('site', 'nc', 'router')
_USAGES = {'site': (ExtendedKeyUsageOID.CLIENT_AUTH,),
           'nc': (ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH),
           'router': (ExtendedKeyUsageOID.SERVER_AUTH,)}
# Names go into file names and Zenoh keys (ispace/<site>/...): one plain chunk.
_NAME = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,62}')
_DNS = re.compile(r'(?=.{1,253}$)([A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)'
                  r'(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*')
# Certificates start an hour early: a host whose clock is a little behind still accepts them.
_SKEW = dt.timedelta(hours=1)
_DIR_MODE = 0o700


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
        if not isinstance(key, ec.EllipticCurvePrivateKey):
            raise ValueError('the key is not an elliptic-curve key')
        return key


@dataclass(frozen=True)
class Deployment:
    """A CA and the ends it signed, by name (:param new_ca: the CA was made now)."""

    ca: Issued
    ends: Mapping[str, Issued]
    new_ca: bool = True


def check_name(name: str) -> str:
    """``name`` if it is a usable end name (letters, digits, ``_.-``), else ValueError."""
    if not _NAME.fullmatch(name) or name == CA_NAME:
        raise ValueError(f'bad name {name!r}: letters, digits and _.- only (not {CA_NAME!r})')
    return name


def common_name(cert: x509.Certificate) -> str:
    """The common name of ``cert`` (ValueError if it has none)."""
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    if not names:
        raise ValueError('the certificate has no common name')
    return str(names[0].value)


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


def _subject(name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])


def _key_usage(*, ca: bool) -> x509.KeyUsage:
    return x509.KeyUsage(digital_signature=True, content_commitment=False,
                         key_encipherment=False, data_encipherment=False, key_agreement=False,
                         key_cert_sign=ca, crl_sign=ca, encipher_only=False, decipher_only=False)


def make_ca(name: str = 'ispace-ca', *, days: int = DEFAULT_DAYS,
            now: dt.datetime | None = None) -> Issued:
    """A new CA: a key and its self-signed certificate (basicConstraints CA, no sub-CAs)."""
    if days < 1:
        raise ValueError('days must be at least 1')
    now = now or dt.datetime.now(dt.timezone.utc)
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder()
            .subject_name(_subject(name)).issuer_name(_subject(name))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - _SKEW).not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(_key_usage(ca=True), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    return _pem(key, cert)


def issue(ca: Issued, name: str, hosts: Sequence[str] = DEFAULT_HOSTS, *, role: str = 'nc',
          days: int = DEFAULT_DAYS, now: dt.datetime | None = None) -> Issued:
    """A new key and its certificate for end ``name`` of ``role``, signed by ``ca``.

    The common name is ``name`` (what access control matches); a listening role (``nc``,
    ``router``) has ``hosts`` as subject alternative names (what a connecting end checks
    the listener against); a ``site`` has none and may only connect.
    """
    check_name(name)
    if role not in ROLES:
        raise ValueError(f'role {role!r} is not one of {", ".join(ROLES)}')
    if days < 1:
        raise ValueError('days must be at least 1')
    now = now or dt.datetime.now(dt.timezone.utc)
    ca_cert, ca_key = ca.cert, ca.key
    key = ec.generate_private_key(ec.SECP256R1())
    builder = (x509.CertificateBuilder()
               .subject_name(_subject(name)).issuer_name(ca_cert.subject)
               .public_key(key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(now - _SKEW).not_valid_after(now + dt.timedelta(days=days))
               .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
               .add_extension(_key_usage(ca=False), critical=True)
               .add_extension(x509.ExtendedKeyUsage(list(_USAGES[role])), critical=False)
               .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                              critical=False)
               .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                   ca_key.public_key()), critical=False))
    if role != 'site':
        builder = builder.add_extension(x509.SubjectAlternativeName(san_entries(hosts)),
                                        critical=False)
    return _pem(key, builder.sign(ca_key, hashes.SHA256()))


def make_deployment(sites: Sequence[str], ncs: Sequence[str], *, router: str | None = None,
                    hosts: Sequence[str] = DEFAULT_HOSTS, days: int = DEFAULT_DAYS,
                    now: dt.datetime | None = None, ca: Issued | None = None) -> Deployment:
    """The certificates of ``sites``, ``ncs`` and ``router``, signed by ``ca`` (new if None).

    :raises ValueError: a bad or repeated name, bad hosts or days, or no end at all.
    """
    roles = [*((n, 'site') for n in sites), *((n, 'nc') for n in ncs),
             *(((router, 'router'),) if router else ())]
    names = [check_name(n) for n, _ in roles]
    if not names:
        raise ValueError('no end to make a certificate for')
    if len(set(names)) != len(names):
        raise ValueError(f'names must differ: {", ".join(names)}')
    if any(r != 'site' for _, r in roles):
        san_entries(hosts)
    new_ca = ca is None
    if ca is None:
        ca = make_ca(days=days, now=now)
    return Deployment(ca, {n: issue(ca, n, hosts, role=r, days=days, now=now)
                           for n, r in roles}, new_ca)


def make_set(site: str, nc: str, hosts: Sequence[str] = DEFAULT_HOSTS, *,
             days: int = DEFAULT_DAYS, now: dt.datetime | None = None) -> Deployment:
    """A new CA with one site's and one NC's certificates (:func:`make_deployment`)."""
    return make_deployment([site], [nc], hosts=hosts, days=days, now=now)


def deployment_paths(out: Path, deployment: Deployment) -> list[Path]:
    """The files :func:`write_deployment` writes for ``deployment`` under ``out``."""
    paths = ([out / CA_NAME / f'{CA_NAME}{CERT_SUFFIX}', out / CA_NAME / f'{CA_NAME}{KEY_SUFFIX}']
             if deployment.new_ca else [])
    for name in deployment.ends:
        folder = out / name
        paths += [folder / f'{CA_NAME}{CERT_SUFFIX}', folder / f'{name}{CERT_SUFFIX}',
                  folder / f'{name}{KEY_SUFFIX}']
    return paths


def read_ca(out: Path) -> Issued:
    """The CA of an ``ispace certs`` folder (``OUT/ca/``).

    :raises FileNotFoundError: it has none; ValueError: the files are not a CA's.
    """
    folder = out / CA_NAME
    issued = Issued((folder / f'{CA_NAME}{KEY_SUFFIX}').read_bytes(),
                    (folder / f'{CA_NAME}{CERT_SUFFIX}').read_bytes())
    if issued.key.public_key() != issued.cert.public_key():
        raise ValueError(f'{folder}: ca.key is not the key of ca.pem')
    return issued


def write_deployment(out: Path, deployment: Deployment, *,
                     overwrite: bool = False) -> list[Path]:
    """Write ``deployment`` into ``out`` (made if missing); the paths written.

    Without ``overwrite`` nothing is written when any of the files exists (FileExistsError
    names them). No path is followed through a symbolic link (OSError).
    """
    paths = deployment_paths(out, deployment)
    if not overwrite:
        present = [str(p) for p in paths if os.path.lexists(p)]
        if present:
            raise FileExistsError(f'exist already (use --overwrite): {", ".join(present)}')
    ca_pem = deployment.ca.cert_pem
    Path(out).absolute().parent.mkdir(parents=True, exist_ok=True)
    with _folder(out) as root:
        if deployment.new_ca:
            with _folder(CA_NAME, parent=root) as fd:
                _write(fd, f'{CA_NAME}{KEY_SUFFIX}', deployment.ca.key_pem, 0o600)
                _write(fd, f'{CA_NAME}{CERT_SUFFIX}', ca_pem, 0o644)
        for name, pair in deployment.ends.items():
            with _folder(name, parent=root) as fd:
                _write(fd, f'{name}{KEY_SUFFIX}', pair.key_pem, 0o600)
                _write(fd, f'{name}{CERT_SUFFIX}', pair.cert_pem, 0o644)
                _write(fd, f'{CA_NAME}{CERT_SUFFIX}', ca_pem, 0o644)
    return paths


@contextmanager
def _folder(path: str | Path, *, parent: int | None = None) -> Iterator[int]:
    """A descriptor of folder ``path`` (made 0700 if missing, set 0700), never a link."""
    try:
        os.mkdir(path, _DIR_MODE, dir_fd=parent)
    except FileExistsError:
        pass
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=parent)
    try:
        os.fchmod(fd, _DIR_MODE)
        yield fd
    finally:
        os.close(fd)


def _write(folder: int, name: str, data: bytes, mode: int) -> None:
    """Write ``data`` as ``name`` in ``folder``: a new file of ``mode``, then a rename."""
    tmp = f'.{name}.{secrets.token_hex(6)}.tmp'
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, mode,
                 dir_fd=folder)
    try:
        try:
            os.fchmod(fd, mode)  # the umask may have taken bits away; never adds any
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, name, src_dir_fd=folder, dst_dir_fd=folder)  # a link is replaced
    except BaseException:
        os.unlink(tmp, dir_fd=folder)
        raise


def end_files(folder: Path, name: str | None = None) -> tuple[Path, Path, Path, str]:
    """(ca.pem, certificate, key, name) of the end in a host folder (``OUT/<name>/``).

    ``name`` None: the folder's one certificate besides ``ca.pem``.

    :raises FileNotFoundError: a file is missing; ValueError: the folder holds ``ca.key``
        (it is the CA's folder or a flat one: a host gets only its own folder), or several
        certificates and no ``name``.
    """
    folder = Path(folder).absolute()
    if (folder / f'{CA_NAME}{KEY_SUFFIX}').exists():
        raise ValueError(f'{folder} holds the CA key {CA_NAME}{KEY_SUFFIX}: give a host only '
                         'its own folder of `ispace certs` (OUT/<name>/)')
    if name is None:
        stems = sorted(p.stem for p in folder.glob(f'*{CERT_SUFFIX}') if p.stem != CA_NAME)
        if len(stems) != 1:
            raise (FileNotFoundError if not stems else ValueError)(
                f'{folder}: {"no" if not stems else "several"} certificates besides '
                f'{CA_NAME}{CERT_SUFFIX} ({", ".join(stems)}); name the one to use')
        name = stems[0]
    check_name(name)
    files = (folder / f'{CA_NAME}{CERT_SUFFIX}', folder / f'{name}{CERT_SUFFIX}',
             folder / f'{name}{KEY_SUFFIX}')
    missing = [str(p) for p in files if not p.is_file()]
    if missing:
        raise FileNotFoundError(f'TLS files missing: {", ".join(missing)}')
    return (*files, name)
