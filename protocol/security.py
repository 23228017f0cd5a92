"""Secure mode: TLS with mutual authentication, and each process's rights taken from its certificate.

A secure directory (``hil-bench make-certs DIR``) holds the bench's own certificate authority
and one certificate per process kind, its common name (CN) saying what it is:

=======================  ==============================================================
file                     what
=======================  ==============================================================
``ca.pem``               the bench's CA certificate, the one trust anchor of every process
``<name>.pem`` / ``.key``  certificate and private key of ``controller``, ``plant``,
                         ``panel`` (the operator's panel and tools), ``logger``, ``router``
``ca.key``               the CA's private key, only to issue more certificates; keep it
                         off the bench hosts
=======================  ==============================================================

With ``secure`` given, :func:`protocol.session.make_config` makes every link TLS 1.3 with
mutual authentication (zenoh's rustls; a peer without a certificate of this CA is refused
at the handshake) and adds zenoh access control, the same on every process: each node
checks what arrives on each link against the CN of the certificate at its other end.

- ``controller`` and ``router``: everything under ``hil/<bench>/**`` (the router passes on
  what it has already checked at its own ingress);
- ``plant``: puts on exactly the write keys of the tags the catalogue lets the plant write
  (field/* and diag/plant/*, none of the operator's op/*) and on ``writes`` (its step's write batch, whose entries
  the server judges against the same rights), its alarms and fault events under ``event/plant/**``, the
  fault service (``fault``) and its liveliness token ``alive/plant``;
- ``panel``: puts and acknowledged-write queries on the operator's write keys (op/*), reads
  (queries on ``tag/**`` and ``browse``), fault requests to the plant (``fault``), its token
  ``alive/operator``;
- ``logger``: reads and subscriptions only, its token ``alive/logger``;
- everyone: subscriptions and liveliness subscriptions and queries (all tags are readable).

Every right is on the keys of one bench, ``hil/<bench>/...`` (the ``bench`` given, the
process's ``--bench``), never ``hil/*``, and is granted to that bench's certificates only:
a certificate's CN names its bench (:func:`common_name`: ``panel`` for the default bench,
``panel@<bench>`` for another, ``make-certs --bench``), so two benches whose certificates one
CA issued do not get each other's control, a panel of one bench is nobody at the other.
A process refuses to start with a certificate of another bench (it would be denied
everything, silently).

So a panel that writes field/*, or that publishes a forged ctrl/* value to the plant, is
dropped at the receiving node whatever its write's attachment claims; the role in the
attachment can only narrow what the certificate allows, since the server still checks the
claimed role against the catalogue. Measured with zenoh 1.10.2: a denied acknowledged
write returns at once with no reply (the receiving node drops the query), so the tools
report it as refused by access control.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.x509.oid import NameOID
from types import MappingProxyType
from typing import Final

from protocol.catalogue import ACCESS_WRITERS, Catalogue
from protocol.tag_table import default_catalogue
from protocol.errors import ZenohConfigError
from protocol.keys import DEFAULT_BENCH, KEY_ROOT

__all__ = [
    "CA_CERTIFICATE",
    "CA_KEY",
    "CERT_NAMES",
    "SecureFiles",
    "access_control",
    "common_name",
    "secure_files",
    "secure_settings",
]

CA_CERTIFICATE: Final = "ca.pem"
CA_KEY: Final = "ca.key"

# The configuration role of each process -> the name (CN and file stem) of its certificate.
CERT_NAMES: Final[Mapping[str, str]] = MappingProxyType(
    {"controller": "controller", "plant": "plant", "operator": "panel", "logger": "logger", "router": "router"}
)

_ALL: Final = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)
_LISTENING: Final = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")


@dataclass(frozen=True)
class SecureFiles:
    """The files one process uses in secure mode."""

    ca: Path  # the bench CA's certificate (PEM)
    certificate: Path  # this process's certificate (PEM), CN = common_name
    key: Path  # its private key (PEM)
    common_name: str  # what the certificate says this process is


def common_name(name: str, bench: str = DEFAULT_BENCH) -> str:
    """The CN of certificate ``name`` (CERT_NAMES) of ``bench``: the name alone for the default bench, else ``name@bench``."""
    return name if bench == DEFAULT_BENCH else f"{name}@{bench}"


def secure_files(directory: str | Path, role: str, bench: str = DEFAULT_BENCH) -> SecureFiles:
    """The CA, certificate and key of ``role`` of ``bench`` in a secure directory.

    Raises:
        ZenohConfigError: an unknown role, a file missing (naming it and how to make it), or
            a certificate of another bench.
    """
    name = CERT_NAMES.get(role)
    if name is None:
        raise ZenohConfigError(f"no certificate for role {role!r}: expected one of {', '.join(CERT_NAMES)}")
    folder = Path(directory)
    if not folder.is_dir():
        raise ZenohConfigError(
            f"secure directory {str(folder)!r} does not exist: create it with `hil-bench make-certs {folder}`"
        )
    files = SecureFiles(folder / CA_CERTIFICATE, folder / f"{name}.pem", folder / f"{name}.key", common_name(name, bench))
    for path in (files.ca, files.certificate, files.key):
        if not path.is_file():
            raise ZenohConfigError(
                f"secure directory {str(folder)!r} has no {path.name}: copy it from the directory "
                "`hil-bench make-certs` wrote"
            )
    found = _certificate_name(files.certificate)
    if found != files.common_name:
        raise ZenohConfigError(
            f"{files.certificate} is not bench {bench!r}'s {name} certificate (its CN is {found!r}, expected "
            f"{files.common_name!r}): make this bench's with `hil-bench make-certs DIR --bench {bench}`"
        )
    return files


def _certificate_name(path: Path) -> str:
    """The CN of a PEM certificate ('' if it has none or is not a certificate)."""
    try:
        cert = x509.load_pem_x509_certificate(path.read_bytes())
    except (OSError, ValueError):
        return ""
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if names else ""


def secure_settings(
    files: SecureFiles, catalogue: Catalogue | None = None, bench: str = DEFAULT_BENCH
) -> dict[str, object]:
    """The zenoh settings of secure mode: TLS with mutual authentication, and access control on ``bench``'s keys."""
    ca, cert, key = (str(p.resolve()) for p in (files.ca, files.certificate, files.key))
    return {
        "transport/link/tls/root_ca_certificate": ca,
        "transport/link/tls/listen_certificate": cert,
        "transport/link/tls/listen_private_key": key,
        "transport/link/tls/connect_certificate": cert,
        "transport/link/tls/connect_private_key": key,
        "transport/link/tls/enable_mtls": True,
        # The certificates name the hosts they serve (make-certs --host): the name is checked.
        "transport/link/tls/verify_name_on_connect": True,
        "access_control": access_control(catalogue or default_catalogue(), bench),
    }


def access_control(catalogue: Catalogue, bench: str = DEFAULT_BENCH) -> dict[str, object]:
    """Zenoh access-control rules giving each certificate CN the rights of its role on ``bench``'s keys (module docstring)."""
    root = f"{KEY_ROOT}/{bench}"
    rules = [
        _rule("egress", _ALL, [f"{KEY_ROOT}/**"], flow="egress"),
        _rule("trusted", _ALL, [f"{root}/**"]),
        _rule("listen", _LISTENING, [f"{root}/**"]),
        _rule("read", ("query",), [f"{root}/tag/**", f"{root}/browse"]),
    ]
    subjects = [{"id": name, "cert_common_names": [common_name(name, bench)]} for name in CERT_NAMES.values()]
    policies = [
        {"rules": ["egress"], "subjects": list(CERT_NAMES.values())},
        {"rules": ["trusted"], "subjects": ["controller", "router"]},
        {"rules": ["listen", "read"], "subjects": ["plant", "panel", "logger"]},
    ]
    for role, name in (("plant", "plant"), ("operator", "panel"), ("logger", "logger")):
        writes = _write_keys(catalogue, role, root)
        messages = ("put", "query") if role == "operator" else ("put",)
        own = [_rule(f"{name}-token", ("liveliness_token",), [f"{root}/alive/{role}"])]
        if role == "plant":  # its alarms and fault events, in a key space of its own; the fault service
            own.append(_rule("plant-events", ("put",), [f"{root}/event/plant/**"]))
            # its step's write batch: only the plant's certificate may put one, and the server
            # still judges each entry against the plant's rights in the catalogue
            own.append(_rule("plant-batch", ("put",), [f"{root}/writes"]))
            own.append(_rule("plant-faults", ("declare_queryable", "reply"), [f"{root}/fault"]))
        if role == "operator":  # fault injection is asked of the plant by an operator
            own.append(_rule("panel-faults", ("query",), [f"{root}/fault"]))
        if writes:
            own.append(_rule(f"{name}-write", messages, writes))
        rules += own
        policies.append({"rules": [r["id"] for r in own], "subjects": [name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def _write_keys(catalogue: Catalogue, role: str, root: str) -> list[str]:
    """The write keys (under ``root``, one bench's) of the tags that ``role`` may write."""
    return [f"{root}/write/{path}" for path, d in catalogue.items() if role in ACCESS_WRITERS[d.access]]


def _rule(rule_id: str, messages: tuple[str, ...], key_exprs: list[str], flow: str = "ingress") -> dict[str, object]:
    """One allow rule of zenoh's access control."""
    return {"id": rule_id, "messages": list(messages), "flows": [flow], "permission": "allow", "key_exprs": key_exprs}
