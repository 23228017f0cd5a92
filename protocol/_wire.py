"""Helpers shared by the codecs: payload bytes under a size limit, short messages from pydantic errors."""

from __future__ import annotations

from typing import Protocol, TypeAlias

import pydantic_core
from pydantic import ValidationError

from protocol.errors import DecodeError, plain_reason
from protocol.status import StatusCode

__all__ = ["Payload", "first_error", "parsed_json", "payload_bytes"]


class _HasToBytes(Protocol):
    def to_bytes(self) -> bytes: ...


# What the decoders read: raw bytes, or zenoh's ZBytes (``sample.payload``) as it comes.
Payload: TypeAlias = bytes | bytearray | memoryview | _HasToBytes


def payload_bytes(data: Payload, limit: int) -> bytes:
    """The payload as bytes, or DecodeError (BadEncodingLimitsExceeded when over ``limit`` bytes)."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        raw = bytes(data)
    elif hasattr(data, "to_bytes"):
        raw = data.to_bytes()
    else:
        raise DecodeError(f"a payload must be bytes, got {type(data).__name__}")
    if len(raw) > limit:
        raise DecodeError(f"payload of {len(raw)} bytes exceeds {limit}", status=StatusCode.BadEncodingLimitsExceeded)
    return raw


def first_error(error: ValidationError) -> str:
    """A one-line summary of a pydantic validation error, fit for a message on the wire."""
    first = error.errors(include_url=False, include_input=False)[0]
    where = ".".join(str(part) for part in first["loc"])
    return f"{where}: {plain_reason(first)}" if where else plain_reason(first)


def parsed_json(data: Payload, limit: int, what: str = "") -> object:
    """The payload parsed as strict JSON (no NaN or Infinity tokens), or DecodeError ("<what>: invalid JSON: ...").

    A number too large for a double parses to infinity, for the caller's checks to refuse.
    """
    raw = payload_bytes(data, limit)
    try:
        return pydantic_core.from_json(raw, allow_inf_nan=False)
    except ValueError as error:
        raise DecodeError(f"{what}{': ' if what else ''}invalid JSON: {error}") from None
