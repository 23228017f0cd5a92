"""The bench's certificate authority and one certificate per process kind, for secure mode.

``make_certs(directory, hosts)`` writes the files protocol.security reads: ``ca.pem`` and
``ca.key`` (the CA), and ``<name>.pem`` / ``<name>.key`` for each name of
``protocol.security.CERT_NAMES`` with CN = the name, or ``<name>@<bench>`` for a bench other
than the default (``protocol.security.common_name``: one CA may serve several benches, each
certificate's rights are its own bench's). Keys are ECDSA P-256 (what rustls,
under zenoh's TLS, accepts and what is quick to make); each certificate is valid for both
TLS server and client authentication, because every bench process both listens and dials,
and names the hosts it may be reached at (``hosts``: IP addresses or DNS names) in its
subject alternative names, which the dialling side checks. Private keys are written
readable by their owner only.

The ``opcua`` kind (``hil-bench opcua-server --secure``): OPC UA's policies Basic256Sha256 and
the Aes ones are RSA, so these keys are RSA 2048, signed by the same CA. ``opcua-server.pem``
/ ``.key`` is the gateway's application-instance certificate and ``opcua-client.pem`` /
``.key`` one for a client application (asyncua's client and tools announce the application
URI it names); both carry their application URI in subjectAltName (OPC UA Part 6, 6.2.2) and
the key usages OPC UA asks of one. ``opcua_user_certificate`` issues a user's X.509 identity:
CN = the user's name, OU = the bench role (``operator`` or ``observer``), under
``opcua-users/``. Issuing with the CA's key is what grants the role, so it needs ``ca.key``.
OPC UA keys end in ``-key.pem``: asyncua reads a key file as DER unless its name ends in ``.pem``.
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
from cryptography.hazmat.primitives.asymmetric import ec, rsa
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from protocol.errors import ZenohConfigError
from protocol.keys import DEFAULT_BENCH, validate_bench_id
from protocol.security import CA_CERTIFICATE, CA_KEY, CERT_NAMES, common_name

__all__ = [
    "CA_NAME",
    "DEFAULT_HOSTS",
    "DEFAULT_VALID_DAYS",
    "OPCUA_CLIENT",
    "OPCUA_CLIENT_URI",
    "OPCUA_ROLES",
    "OPCUA_SERVER",
    "OPCUA_SERVER_URI",
    "OPCUA_USERS_DIR",
    "IssuedFiles",
    "make_certs",
    "make_opcua_certs",
    "opcua_user_certificate",
    "valid_user_name",
]

CA_NAME: Final = "hil-bench CA"
OPCUA_SERVER: Final = "opcua-server"  # file stem of the gateway's application-instance certificate
OPCUA_CLIENT: Final = "opcua-client"  # file stem of a client application's certificate
OPCUA_SERVER_URI: Final = "urn:ship-propulsion-hil-bench:opcua-server"
# the application URI asyncua's Client (and so uaread, uawrite, uals, uasubscribe) announces
OPCUA_CLIENT_URI: Final = "urn:example.org:FreeOpcUa:opcua-asyncio"
OPCUA_USERS_DIR: Final = "opcua-users"  # user certificates and the password file
OPCUA_ROLES: Final = ("operator", "observer")  # an operator writes op/*, an observer only reads
_RSA_BITS: Final = 2048  # the size Basic256Sha256 and Aes128Sha256RsaOaep require at least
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
    bench: str = DEFAULT_BENCH,
) -> IssuedFiles:
    """Create a CA and a certificate per process kind of ``bench`` in ``directory``.

    Raises:
        ZenohConfigError: no hosts or a malformed one, a validity out of range, or a
            directory that already holds a CA (unless ``force``); nothing is written then.
    """
    names = _subject_names(hosts)
    validate_bench_id(bench)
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
        cert = _leaf_certificate(common_name(name, bench), key, ca_key, names, start, end)
        written += [_write_cert(folder / f"{name}.pem", cert), _write_key(folder / f"{name}.key", key)]
    written += _opcua_files(folder, ca_key, names, start, end)
    return IssuedFiles(folder, tuple(written), tuple(hosts), end)


def make_opcua_certs(
    directory: str | Path,
    hosts: Sequence[str] = DEFAULT_HOSTS,
    *,
    valid_days: int = DEFAULT_VALID_DAYS,
    now: datetime.datetime | None = None,
) -> IssuedFiles:
    """Issue (again) the OPC UA server and client certificates from the CA already in ``directory``.

    Raises:
        ZenohConfigError: no CA and CA key there, bad hosts, or a validity out of range.
    """
    names = _subject_names(hosts)
    if not 1 <= valid_days <= 3650:
        raise ZenohConfigError(f"validity must be 1 to 3650 days, got {valid_days}")
    folder = Path(directory)
    ca_key = _ca_key(folder)
    start = (now or datetime.datetime.now(datetime.timezone.utc)) - _BACKDATE
    end = start + _BACKDATE + datetime.timedelta(days=valid_days)
    return IssuedFiles(folder, tuple(_opcua_files(folder, ca_key, names, start, end)), tuple(hosts), end)


def opcua_user_certificate(
    directory: str | Path,
    name: str,
    role: str,
    *,
    valid_days: int = DEFAULT_VALID_DAYS,
    now: datetime.datetime | None = None,
) -> tuple[Path, Path]:
    """Issue user ``name``'s X.509 identity with bench role ``role``: ``opcua-users/<name>.pem`` and ``<name>-key.pem``.

    Raises:
        ZenohConfigError: a name that is not a plain word, an unknown role, no CA key in ``directory``.
    """
    if not valid_user_name(name):
        raise ZenohConfigError(f"user name {name!r}: use 1 to 64 letters, digits, '-', '_' or '.'")
    if role not in OPCUA_ROLES:
        raise ZenohConfigError(f"role {role!r}: expected one of {', '.join(OPCUA_ROLES)}")
    if not 1 <= valid_days <= 3650:
        raise ZenohConfigError(f"validity must be 1 to 3650 days, got {valid_days}")
    folder = Path(directory)
    ca_key = _ca_key(folder)
    start = (now or datetime.datetime.now(datetime.timezone.utc)) - _BACKDATE
    end = start + _BACKDATE + datetime.timedelta(days=valid_days)
    key = rsa.generate_private_key(public_exponent=65537, key_size=_RSA_BITS)
    subject = x509.Name(
        [x509.NameAttribute(NameOID.COMMON_NAME, name), x509.NameAttribute(NameOID.ORGANIZATIONAL_UNIT_NAME, role)]
    )
    usage = _key_usage(digital_signature=True, content_commitment=True)
    cert = (
        _builder(subject, _issuer(), key.public_key(), start, end)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(usage, critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    users = folder / OPCUA_USERS_DIR
    users.mkdir(exist_ok=True)
    return _write_cert(users / f"{name}.pem", cert), _write_key(users / f"{name}-key.pem", key)


def valid_user_name(name: str) -> bool:
    """True for an OPC UA user name of the bench: 1 to 64 ASCII letters, digits, '-', '_' or '.'."""
    return 0 < len(name) <= 64 and name.isascii() and name.replace("-", "").replace("_", "").replace(".", "").isalnum()


def _ca_key(folder: Path) -> ec.EllipticCurvePrivateKey:
    """The CA's private key in ``folder``; a missing or foreign one is a ZenohConfigError."""
    path = folder / CA_KEY
    if not path.is_file():
        raise ZenohConfigError(
            f"{folder} has no {CA_KEY}: issue OPC UA certificates where `hil-bench make-certs {folder}` made the CA"
        )
    key = serialization.load_pem_private_key(path.read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise ZenohConfigError(f"{path} is not the key make-certs writes (ECDSA P-256)")
    return key


def _opcua_files(
    folder: Path,
    ca_key: ec.EllipticCurvePrivateKey,
    hosts: list[x509.GeneralName],
    start: datetime.datetime,
    end: datetime.datetime,
) -> list[Path]:
    """Write the OPC UA server's and a client's application-instance certificates and keys."""
    written: list[Path] = []
    for stem, uri in ((OPCUA_SERVER, OPCUA_SERVER_URI), (OPCUA_CLIENT, OPCUA_CLIENT_URI)):
        key = rsa.generate_private_key(public_exponent=65537, key_size=_RSA_BITS)
        cert = _application_certificate(f"hil-bench {stem}", uri, key, ca_key, hosts, start, end)
        written += [_write_cert(folder / f"{stem}.pem", cert), _write_key(folder / f"{stem}-key.pem", key)]
    return written


def _application_certificate(
    name: str,
    uri: str,
    key: rsa.RSAPrivateKey,
    ca_key: ec.EllipticCurvePrivateKey,
    hosts: list[x509.GeneralName],
    start: datetime.datetime,
    end: datetime.datetime,
) -> x509.Certificate:
    """An OPC UA application-instance certificate: the application URI and the hosts in subjectAltName."""
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    usage = _key_usage(digital_signature=True, content_commitment=True, key_encipherment=True, data_encipherment=True)
    purposes = x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH])
    return (
        _builder(subject, _issuer(), key.public_key(), start, end)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.SubjectAlternativeName([x509.UniformResourceIdentifier(uri), *hosts]), critical=False)
        .add_extension(usage, critical=True)
        .add_extension(purposes, critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )


def _key_usage(**granted: bool) -> x509.KeyUsage:
    """A KeyUsage with the named usages granted and every other one not."""
    fields = ("digital_signature", "content_commitment", "key_encipherment", "data_encipherment", "key_agreement",
              "key_cert_sign", "crl_sign", "encipher_only", "decipher_only")
    return x509.KeyUsage(**{field: granted.get(field, False) for field in fields})


def _issuer() -> x509.Name:
    """The CA's name, the issuer of every certificate here."""
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, CA_NAME)])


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
    purposes = x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH])
    return (
        _builder(subject, _issuer(), key.public_key(), start, end)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.SubjectAlternativeName(hosts), critical=False)
        .add_extension(purposes, critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )


def _builder(
    subject: x509.Name,
    issuer: x509.Name,
    public_key: ec.EllipticCurvePublicKey | rsa.RSAPublicKey,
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


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey | rsa.RSAPrivateKey) -> Path:
    """Write a private key as unencrypted PKCS#8 PEM, readable by its owner only."""
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as out:
        out.write(data)
    os.chmod(path, 0o600)  # O_CREAT's mode does not apply to a file that already existed
    return path
