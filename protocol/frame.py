"""Frames: many tags in one message. The cycle frame (the server's DataValues) and the write batch (a client's writes).

Published by the tag server on ``hil/<bench>/frame/<group>`` (``protocol.keys.frame_key``)
each cycle, right after the control step and before the per-tag DataValues, so a client that
needs a whole group at once (the plant, the four ctrl/* commands of a cycle) gets it in one
message, as an OPC UA PubSub DataSetMessage carries a data set, instead of waiting for the
tags one put at a time. Wire format (UTF-8 JSON, ``application/json``): an object whose keys
are tag paths and whose values are the DataValues the tags carry on their own keys, byte for
byte::

    {"ctrl/logic": {"value": 1, "status": "Good", ...}, "ctrl/port/engine_signal": {...}, ...}

The per-tag keys stay the source of truth for everything else (the panel, the logger, Read);
a frame and the tag publications of the same cycle carry the same DataValues (same ``seq``).

The write batch is the Write service for many tags in one ``put`` on ``hil/<bench>/writes``,
as an OPC UA Write request carries many WriteValues: an object whose keys are tag paths and
whose values are write requests, ``{"field/port/shaft_speed": {"value": 120.5}, ...}``. The
server judges every entry as it judges a write on ``hil/<bench>/write/<path>`` (its own
StatusCode, a rejection event each), in the batch's order. The plant writes its step's 40
tags so: one message instead of 40, and the server judges the 40 in about 0.3 ms instead of
0.5 (14 us each; measured on the 2-core bench machine).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pydantic_core
from pydantic import TypeAdapter, ValidationError

from protocol._wire import Payload, first_error, parsed_json, payload_bytes
from protocol.datavalue import MAX_PAYLOAD_BYTES, DataValue, Scalar, WriteRequest, write_request_object
from protocol.errors import DecodeError, EncodeError
from protocol.keys import validate_tag_path
from protocol.status import StatusCode

__all__ = ["decode_frame", "decode_write_batch", "encode_frame", "encode_write_batch", "encode_write_values"]

_FRAME = TypeAdapter(dict[str, DataValue])
_BATCH = TypeAdapter(dict[str, WriteRequest])


def encode_frame(items: Sequence[tuple[str, bytes]]) -> bytes:
    """The frame of ``(path, encoded DataValue)`` pairs, in their order; the DataValues are spliced, not re-encoded."""
    return b"{" + b",".join(pydantic_core.to_json(path) + b":" + payload for path, payload in items) + b"}"


def decode_frame(data: Payload) -> dict[str, DataValue]:
    """The DataValues of a frame by tag path.

    Raises:
        DecodeError: anything but an object of valid tag paths to valid DataValues, at most
            ``MAX_PAYLOAD_BYTES``.
    """
    raw = payload_bytes(data, MAX_PAYLOAD_BYTES)
    try:
        frame = _FRAME.validate_json(raw, strict=True)
    except ValidationError as error:
        raise DecodeError(f"invalid frame: {first_error(error)}") from None
    for path in frame:
        try:
            validate_tag_path(path)
        except ValueError as error:
            raise DecodeError(f"invalid frame: {error}") from None
    return frame


def encode_write_batch(items: Sequence[tuple[str, bytes]]) -> bytes:
    """The write batch of ``(path, encoded write request)`` pairs (``encode_write_request``), in their order."""
    return encode_frame(items)


def encode_write_values(items: Sequence[tuple[str, Scalar | None, StatusCode | None]]) -> bytes:
    """The write batch of ``(path, value, status)`` writes, in their order: the bytes of ``encode_write_batch`` of their
    ``encode_write_request``, encoded in one pass (the plant writes 40 tags a step).

    Raises:
        EncodeError: a value or status ``encode_write_request`` refuses, or a path given twice.
    """
    batch = {
        # a finite float with no status is already what the check gives (the plant's field values, 30 a step)
        path: {"value": value} if status is None and type(value) is float and math.isfinite(value) else write_request_object(value, status)
        for path, value, status in items
    }
    if len(batch) != len(items):
        raise EncodeError("a write batch names each tag once")
    try:
        return pydantic_core.to_json(batch)
    except pydantic_core.PydanticSerializationError as error:
        raise EncodeError(f"cannot encode: {error}") from None


def decode_write_batch(data: Payload, max_entries: int | None = None) -> dict[str, WriteRequest]:
    """The write requests of a batch by key, in the batch's order; the keys are checked by the judge, not here.

    A number too large for a double decodes to infinity, for the judge to refuse as
    BadOutOfRange, as in ``decode_write_request``. ``max_entries``: a batch of more entries
    (a batch names each tag once, so more than the catalogue has) is refused before any is
    validated, so that 4,000 bogus entries cost one parse, not 4,000 judgements.

    Raises:
        DecodeError: anything but an object of write requests, at most ``MAX_PAYLOAD_BYTES``;
            BadTooManyOperations beyond ``max_entries``.
    """
    parsed = parsed_json(data, MAX_PAYLOAD_BYTES, "invalid write batch")
    if max_entries is not None and isinstance(parsed, dict) and len(parsed) > max_entries:
        raise DecodeError(
            f"invalid write batch: {len(parsed)} entries, at most {max_entries} (one per tag)",
            StatusCode.BadTooManyOperations,
        )
    try:
        return _BATCH.validate_python(parsed, strict=True)
    except ValidationError as error:
        raise DecodeError(f"invalid write batch: {first_error(error)}") from None
