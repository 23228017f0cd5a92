"""Roles of the bench's processes, and how a writer says which role it writes as.

Roles: ``operator`` (the panel and the command-line tools), ``plant`` (the real-time plant
client), ``controller`` (the tag server itself), ``logger`` (the CSV tag logger, read-only).

A write carries its writer's identity in the zenoh attachment of the ``put`` (cyclic write)
or of the ``get`` (acknowledged write): the UTF-8 JSON object
``{"role": "plant", "client": "<id>"}``. No attachment means ``operator``. On plain TCP the
claim is trusted as sent (the bench runs on loopback by default). In secure mode
(protocol.security) the writer's rights come from the common name of its TLS certificate,
enforced by zenoh's access control on each receiving node; the claim can then only narrow
them, since the server still checks the claimed role against the catalogue.
"""

from __future__ import annotations

from typing import Final, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from protocol._wire import Payload, first_error, payload_bytes
from protocol.errors import DecodeError

__all__ = [
    "DEFAULT_WRITER",
    "ROLES",
    "Role",
    "WriterIdentity",
    "decode_identity",
    "encode_identity",
]

Role = Literal["operator", "plant", "controller", "logger"]
ROLES: Final[tuple[Role, ...]] = get_args(Role)

_MAX_ATTACHMENT_BYTES: Final = 1024  # an identity is two short strings; more is not one


class WriterIdentity(BaseModel):
    """Who writes: the role claimed (or authenticated) and a free client id for logs."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    role: Role = Field(description="Role the writer writes as; decides which tags it may write (no unit).")
    client: str | None = Field(
        default=None,
        min_length=1,
        max_length=128,
        description="Free identifier of the writing process, for logs and events (no unit).",
    )


DEFAULT_WRITER: Final = WriterIdentity(role="operator")


def encode_identity(role: Role, client: str | None = None) -> bytes:
    """The attachment bytes by which a writer declares its role.

    Args:
        role: the role to write as.
        client: an optional identifier of the writing process.

    Returns:
        UTF-8 JSON ``{"role": ..., "client": ...}`` to pass as ``attachment=``.
    """
    return WriterIdentity(role=role, client=client).model_dump_json(exclude_none=True).encode()


def decode_identity(attachment: Payload | None) -> WriterIdentity:
    """The identity a write's attachment declares; no attachment means ``operator``.

    Args:
        attachment: ``sample.attachment`` / ``query.attachment`` (zenoh ZBytes), raw bytes,
            or None.

    Raises:
        DecodeError: the attachment is not a valid identity object (answer BadDecodingError).
    """
    if attachment is None:
        return DEFAULT_WRITER
    raw = payload_bytes(attachment, _MAX_ATTACHMENT_BYTES)
    try:
        return WriterIdentity.model_validate_json(raw)
    except ValidationError as error:
        raise DecodeError(f"invalid identity attachment: {first_error(error)}") from None
