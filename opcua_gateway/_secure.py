"""The gateway's secure mode (``--secure DIR``): encrypted endpoints only, and every client known by name and role.

What the directory holds (``hil-bench make-certs DIR``, ``hil-bench opcua-user``):

======================================  =====================================================
``ca.pem``                              the bench's CA: it signs the certificates trusted here
``opcua-server.pem``, ``-key.pem``      the gateway's application-instance certificate (RSA)
``opcua-users/passwords``               user names, roles and scrypt hashes (``_identity``)
``opcua-users/<name>.pem``              X.509 user identities (CN the user, OU the role)
``opcua-trusted/*.pem|der`` (optional)  client application certificates trusted as they are
``panel.pem`` / ``.key``                the gateway's zenoh certificate (an operator's)
======================================  =====================================================

The endpoints are Basic256Sha256, Aes128Sha256RsaOaep and Aes256Sha256RsaPss, each
SignAndEncrypt only; the identity tokens are a user name with a password, or an X.509 user
certificate, never anonymous. asyncua still opens a channel with policy None for discovery
(GetEndpoints), and would let a session be created and activated over it: a session is
activated here only over a channel whose client certificate the bench trusts
(:class:`_SecureSession`), which a None channel has not.

UserAccessLevel is each session's own (:func:`user_access_level`, asyncua's PostRead hook):
an operator reads the Variables' (op/* writable), an observer the same without any write
bit, so a generic client shows op/* read-only to an observer before it tries a write.
"""

from __future__ import annotations

import dataclasses
import datetime
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from asyncua import ua
from asyncua.common.callback import ServerItemCallback
from asyncua.common.utils import ServiceError
from asyncua.crypto.permission_rules import User, UserRole
from asyncua.server.internal_server import InternalServer
from asyncua.server.internal_session import InternalSession
from cryptography import x509

from opcua_gateway._identity import PasswordUser, certificate_user, check_password, hash_password, is_trusted, parse_passwords
from protocol.certs import CA_NAME, OPCUA_SERVER, OPCUA_USERS_DIR
from protocol.security import CA_CERTIFICATE
from runtime.errors import UserError

__all__ = [
    "PASSWORDS",
    "SECURE_POLICIES",
    "TRUSTED_DIR",
    "BenchUser",
    "SecureSetup",
    "load_secure",
    "may_write",
    "secure_internal_server",
    "user_access_level",
    "validate_client_certificate",
]

PASSWORDS: Final = f"{OPCUA_USERS_DIR}/passwords"
TRUSTED_DIR: Final = "opcua-trusted"
# Every SignAndEncrypt policy asyncua has beside the deprecated ones (Basic128Rsa15, Basic256), newest first
SECURE_POLICIES: Final = tuple(
    getattr(ua.SecurityPolicyType, name)
    for name in (
        "Aes256Sha256RsaPss_SignAndEncrypt",
        "Aes128Sha256RsaOaep_SignAndEncrypt",
        "Basic256Sha256_SignAndEncrypt",
    )
    if hasattr(ua.SecurityPolicyType, name)
)
# every bit of AccessLevel that lets a client change something (Part 3, 8.57)
_WRITE_BITS: Final = (
    ua.AccessLevel.CurrentWrite.mask | ua.AccessLevel.HistoryWrite.mask | ua.AccessLevel.StatusWrite.mask | ua.AccessLevel.TimestampWrite.mask
)
# checked against when a name is unknown, so that an unknown name costs what a wrong password does
_NOBODY: Final = hash_password("", salt=bytes(16))


@dataclass
class BenchUser(User):
    """An asyncua user with the bench role it was given: ``operator`` or ``observer``."""

    bench_role: str = "observer"


@dataclass(frozen=True)
class SecureSetup:
    """What a secure directory gives the gateway."""

    certificate: Path  # the gateway's application-instance certificate (PEM)
    key: Path  # its private key (PEM)
    application_uri: str  # the URI the certificate names, which the server must announce
    ca: x509.Certificate  # the bench's CA
    trusted: tuple[x509.Certificate, ...]  # client application certificates trusted as they are
    passwords: dict[str, PasswordUser]  # the password file's users by name


def may_write(user: User, *, secure: bool) -> bool:
    """Whether ``user`` may write at all: anyone in plain mode, only an operator in secure mode.

    The server's own internal session is Admin (its status and the mirrored values); no
    client is ever Admin here, since the user manager gives BenchUsers only.
    """
    if not secure or user.role == UserRole.Admin:
        return True
    return isinstance(user, BenchUser) and user.bench_role == "operator"


def user_access_level(event: ServerItemCallback, _dispatcher: object = None) -> None:
    """asyncua's PostRead hook: an observer's reads of UserAccessLevel lose every write bit (op/* read-only to it).

    The results are replaced in the list asyncua answers with; an operator's, and every
    other attribute, are left as read.
    """
    if may_write(event.user, secure=True):
        return
    results = event.response_params
    for i, item in enumerate(event.request_params.NodesToRead):
        result = results[i]
        if item.AttributeId != ua.AttributeIds.UserAccessLevel or result.Value is None or result.Value.Value is None:
            continue
        results[i] = dataclasses.replace(result, Value=ua.Variant(result.Value.Value & ~_WRITE_BITS, ua.VariantType.Byte))


def load_secure(directory: Path) -> SecureSetup:
    """The gateway's certificate, the CA, the trusted certificates and the users of a secure directory.

    Raises:
        UserError: a file missing or invalid, naming it and how to make it.
    """
    certificate, key, ca_path = directory / f"{OPCUA_SERVER}.pem", directory / f"{OPCUA_SERVER}-key.pem", directory / CA_CERTIFICATE
    for path in (ca_path, certificate, key):
        if not path.is_file():
            raise UserError(
                f"secure directory {str(directory)!r} has no {path.name}: make it with "
                f"`hil-bench make-certs {directory} --kind opcua` (or make-certs {directory} for a new bench)"
            )
    ca = _certificate(ca_path)
    if ca.subject.rfc4514_string() != f"CN={CA_NAME}":
        raise UserError(f"{ca_path} is not a CA made by hil-bench make-certs")
    uris = _certificate(certificate).extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    application_uri = next(iter(uris.get_values_for_type(x509.UniformResourceIdentifier)), None)
    if application_uri is None:
        raise UserError(f"{certificate} names no application URI: make it again with make-certs --kind opcua")
    passwords_file = directory / PASSWORDS
    try:
        passwords = parse_passwords(passwords_file.read_text(encoding="utf-8")) if passwords_file.is_file() else {}
    except (ValueError, UnicodeDecodeError) as error:
        raise UserError(f"{passwords_file}: {error}") from None
    trusted_dir = directory / TRUSTED_DIR
    trusted = tuple(
        _certificate(path) for path in sorted(trusted_dir.glob("*")) if path.suffix.lower() in (".pem", ".der")
    ) if trusted_dir.is_dir() else ()
    return SecureSetup(certificate, key, application_uri, ca, trusted, passwords)


def secure_internal_server(setup: SecureSetup) -> InternalServer:
    """An asyncua internal server whose sessions are secure mode's: trusted channels, the bench's users."""
    return _SecureInternalServer(setup)


class _UserManager:
    """asyncua's user manager: the password file and the CA's user certificates, each user with its role."""

    def __init__(self, setup: SecureSetup) -> None:
        """Users of ``setup``."""
        self._setup = setup

    def get_user(
        self, iserver: InternalServer, username: str | None = None, password: str | None = None, certificate: Any = None
    ) -> User | None:
        """The bench user a token proves, or None (asyncua answers BadUserAccessDenied).

        asyncua passes a user-name token's name and password with the channel's certificate,
        and an X.509 token's verified certificate alone (DER).
        """
        if username is not None:
            known = self._setup.passwords.get(username)
            good = check_password(password or "", known.hashed if known else _NOBODY)
            return BenchUser(role=UserRole.User, name=username, bench_role=known.role) if known and good else None
        if certificate is None:
            return None
        found = certificate_user(x509.load_der_x509_certificate(bytes(certificate)), self._setup.ca, _now())
        if found is None:
            return None
        name, role = found
        return BenchUser(role=UserRole.User, name=name, bench_role=role)


class _SecureInternalServer(InternalServer):
    """asyncua's internal server with secure mode's sessions and users."""

    def __init__(self, setup: SecureSetup) -> None:
        """Sessions and users checked against ``setup``."""
        super().__init__(user_manager=_UserManager(setup))  # type: ignore[arg-type]
        self.bench_anchors = (setup.ca, *setup.trusted)

    def create_session(self, name: str, user: User = User(role=UserRole.Anonymous), external: bool = False) -> InternalSession:
        """A session that activates only over a trusted secure channel."""
        return _SecureSession(self, self.aspace, self.subscription_service, name, user=user, external=external)


class _SecureSession(InternalSession):
    """A session activated only over a channel with a client certificate the bench trusts."""

    def activate_session(self, params: ua.ActivateSessionParameters, peer_certificate: bytes | None) -> ua.ActivateSessionResult:
        """asyncua's activation, after the channel's checks."""
        if not peer_certificate:  # a channel with policy None (asyncua gives b""): only discovery goes over it
            raise ServiceError(ua.StatusCodes.BadSecurityModeRejected)
        anchors = self.iserver.bench_anchors  # type: ignore[attr-defined]
        if not is_trusted(x509.load_der_x509_certificate(bytes(peer_certificate)), anchors, _now()):
            raise ServiceError(ua.StatusCodes.BadCertificateUntrusted)
        return super().activate_session(params, peer_certificate)


async def validate_client_certificate(cert: x509.Certificate, app: ua.ApplicationDescription, *, anchors: tuple[x509.Certificate, ...]) -> None:
    """CreateSession's check of a client's certificate: trusted, and naming the application URI the client announces.

    Raises:
        ServiceError: BadCertificateUntrusted or BadCertificateUriInvalid.
    """
    if not is_trusted(cert, anchors, _now()):
        raise ServiceError(ua.StatusCodes.BadCertificateUntrusted)
    try:
        uris = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value.get_values_for_type(
            x509.UniformResourceIdentifier
        )
    except x509.ExtensionNotFound:
        uris = []
    if app.ApplicationUri not in uris:
        raise ServiceError(ua.StatusCodes.BadCertificateUriInvalid)


def _certificate(path: Path) -> x509.Certificate:
    """A PEM or DER certificate; an unreadable one is a UserError."""
    data = path.read_bytes()
    try:
        return x509.load_pem_x509_certificate(data) if b"-----BEGIN" in data else x509.load_der_x509_certificate(data)
    except ValueError:
        raise UserError(f"{path} is not a certificate (PEM or DER)") from None


def _now() -> datetime.datetime:
    """The time certificates are checked at."""
    return datetime.datetime.now(datetime.timezone.utc)
