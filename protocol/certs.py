"""The bench's certificate authority and one certificate per process kind, for secure mode.

``make_certs(directory, hosts)`` writes the files protocol.security reads: ``ca.pem`` and
``ca.key`` (the CA), and ``<name>.pem`` / ``<name>.key`` for each name of
``protocol.security.CERT_NAMES`` with CN = the name. Keys are ECDSA P-256 (what rustls,
under zenoh's TLS, accepts and what is quick to make); each certificate is valid for both
TLS server and client authentication, because every bench process both listens and dials,
and names the hosts it may be reached at (``hosts``: IP addresses or DNS names) in its
subject alternative names, which the dialling side checks. Private keys are written
readable by their owner only.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from protocol.errors import ZenohConfigError
from protocol.security import CA_CERTIFICATE, CA_KEY, CERT_NAMES

__all__ = ["CA_NAME", "DEFAULT_HOSTS", "DEFAULT_VALID_DAYS", "IssuedFiles", "make_certs"]

CA_NAME: Final = "hil-bench CA"
DEFAULT_HOSTS: Final = ("127.0.0.1", "::1", "localhost")  # loopback: the default bench
DEFAULT_VALID_DAYS: Final = 825  # the longest validity common TLS stacks accept for a leaf certificate
_BACKDATE: Final = datetime.timedelta(minutes=5)  # tolerate clocks a little behind the issuer's


@dataclass(frozen=True)
class IssuedFiles:
    """What make_certs wrote."""

    directory: Path
    files: tuple[Path, ...]
    hosts: tuple[str, ...]
    not_after: datetime.datetime


def make_certs(
    directory: str | Path,
    hosts: Sequence[str] = DEFAULT_HOSTS,
    *,
    valid_days: int = DEFAULT_VALID_DAYS,
    force: bool = False,
    now: datetime.datetime | None = None,
) -> IssuedFiles:
    """Create a CA and a certificate per process kind in ``directory``.

    Raises:
        ZenohConfigError: no hosts or a malformed one, a validity out of range, or a
            directory that already holds a CA (unless ``force``); nothing is written then.
    """
    names = _subject_names(hosts)
    if not 1 <= valid_days <= 3650:
        raise ZenohConfigError(f"validity must be 1 to 3650 days, got {valid_days}")
    folder = Path(directory)
    if (folder / CA_CERTIFICATE).exists() and not force:
        raise ZenohConfigError(
            f"{folder} already holds a CA ({CA_CERTIFICATE}); certificates made again would not match the ones "
            "already copied to other hosts. Use another directory, or --force to replace them all"
        )
    start = (now or datetime.datetime.now(datetime.timezone.utc)) - _BACKDATE
    end = start + _BACKDATE + datetime.timedelta(days=valid_days)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_cert = _ca_certificate(ca_key, start, end)
    folder.mkdir(parents=True, exist_ok=True)
    written = [_write_cert(folder / CA_CERTIFICATE, ca_cert), _write_key(folder / CA_KEY, ca_key)]
    for name in CERT_NAMES.values():
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _leaf_certificate(name, key, ca_key, names, start, end)
        written += [_write_cert(folder / f"{name}.pem", cert), _write_key(folder / f"{name}.key", key)]
    return IssuedFiles(folder, tuple(written), tuple(hosts), end)


def _subject_names(hosts: Sequence[str]) -> list[x509.GeneralName]:
    """The subject alternative names for ``hosts``: IP addresses as such, the rest as DNS names."""
    if isinstance(hosts, str) or not hosts:
        raise ZenohConfigError("give at least one host (an IP address or a DNS name) the certificates serve")
    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
            continue
        except ValueError:
            pass
        labels = host.split(".")
        if not host or len(host) > 253 or not all(_is_label(label) for label in labels):
            raise ZenohConfigError(f"host {host!r} is neither an IP address nor a DNS name")
        names.append(x509.DNSName(host))
    return names


def _is_label(label: str) -> bool:
    """A DNS label: 1 to 63 letters, digits and inner hyphens."""
    return 0 < len(label) <= 63 and label.replace("-", "").isalnum() and label.isascii() and label[0] != "-" != label[-1]


def _ca_certificate(key: ec.EllipticCurvePrivateKey, start: datetime.datetime, end: datetime.datetime) -> x509.Certificate:
    """The self-signed CA certificate, allowed to sign leaf certificates only (path length 0)."""
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, CA_NAME)])
    usage = x509.KeyUsage(
        digital_signature=True,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=True,
        crl_sign=True,
        encipher_only=False,
        decipher_only=False,
    )
    return (
        _builder(subject, subject, key.public_key(), start, end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(usage, critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )


def _leaf_certificate(
    name: str,
    key: ec.EllipticCurvePrivateKey,
    ca_key: ec.EllipticCurvePrivateKey,
    hosts: list[x509.GeneralName],
    start: datetime.datetime,
    end: datetime.datetime,
) -> x509.Certificate:
    """A certificate with CN ``name`` for TLS server and client use on ``hosts``."""
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    issuer = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, CA_NAME)])
    purposes = x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH])
    return (
        _builder(subject, issuer, key.public_key(), start, end)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.SubjectAlternativeName(hosts), critical=False)
        .add_extension(purposes, critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )


def _builder(
    subject: x509.Name,
    issuer: x509.Name,
    public_key: ec.EllipticCurvePublicKey,
    start: datetime.datetime,
    end: datetime.datetime,
) -> x509.CertificateBuilder:
    """A certificate builder with the fields every certificate here shares."""
    return (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(issuer)
        .public_key(public_key)
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
    )


def _write_cert(path: Path, cert: x509.Certificate) -> Path:
    """Write a certificate as PEM."""
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return path


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> Path:
    """Write a private key as unencrypted PKCS#8 PEM, readable by its owner only."""
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as out:
        out.write(data)
    os.chmod(path, 0o600)  # O_CREAT's mode does not apply to a file that already existed
    return path
