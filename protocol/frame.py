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

The plant frame, ``hil/<bench>/frame/plant`` (``PLANT_FRAME``), is the server's
republication of the plant's write batches, one frame per batch, put as the server takes
the batch (``server_controller._server_intake``), not at its cycle: every field/* and
diag/plant/* value the plant exchanged, at the plant's rate (100 Hz at the default step,
where the cycle publishes the tags at 20 Hz), each with the plant's source timestamp, the
server's timestamp (the instant it held the value) and a ``seq`` counting the values the
server took of that tag. Same wire format as the cycle frame. The per-tag keys
``hil/<bench>/tag/field/...`` keep the cycle's values (their ``seq`` counting the cycles), so
a client that wants only those still has them; one that follows both streams tells the
cycle's repeats of a framed value from news with :class:`CycleRepeats`.

The write batch is the Write service for many tags in one ``put`` on ``hil/<bench>/writes``,
as an OPC UA Write request carries many WriteValues: an object whose keys are tag paths and
whose values are write requests, ``{"field/port/shaft_speed": {"value": 120.5}, ...}``. The
server judges every entry as it judges a write on ``hil/<bench>/write/<path>`` (its own
StatusCode, a rejection event each), in the batch's order. The plant writes its step's 40
tags so: one message instead of 40, and the server judges the 40 in about 0.3 ms instead of
0.5 (14 us each; measured on the 2-core bench machine).
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from typing import Final

import pydantic_core
from pydantic import TypeAdapter, ValidationError

from protocol._wire import Payload, first_error, parsed_json, payload_bytes
from protocol.datavalue import MAX_PAYLOAD_BYTES, DataValue, Scalar, WriteRequest, encode, write_request_object, write_value
from protocol.errors import DecodeError, EncodeError
from protocol.keys import validate_tag_path
from protocol.status import StatusCode

__all__ = [
    "PLANT_FRAME",
    "PLANT_GROUPS",
    "CycleRepeats",
    "decode_frame",
    "decode_write_batch",
    "decode_write_values",
    "encode_frame",
    "encode_write_batch",
    "encode_write_values",
    "is_plant_path",
    "split_frame",
]

PLANT_FRAME: Final = "plant"
"""The group of the plant frame, ``hil/<bench>/frame/plant``: the plant's write batches as the server took them."""
PLANT_GROUPS: Final = ("field/", "diag/plant/")
"""The tag paths a plant frame carries: the plant's field I/O and its own diagnostics."""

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
    return _validated_batch(_parsed_batch(data, max_entries))


def decode_write_values(data: Payload, max_entries: int | None = None) -> list[tuple[str, Scalar | None, StatusCode | None]]:
    """The ``(path, value, status)`` writes of a batch in its order, the inverse of ``encode_write_values``.

    ``decode_write_batch``'s checks and errors. A batch of plain values alone (each entry
    ``{"value": scalar}``, the plant's every step) is taken without building a WriteRequest an
    entry: judged on arrival, that is a third of the server's time on a batch.

    Raises:
        DecodeError: as ``decode_write_batch``.
    """
    parsed = _parsed_batch(data, max_entries)
    plain = _plain_writes(parsed)
    if plain is not None:
        return plain
    return [(path, request.value, request.status) for path, request in _validated_batch(parsed).items()]


def _parsed_batch(data: Payload, max_entries: int | None) -> object:
    """A batch's JSON, refused whole beyond ``max_entries`` entries (BadTooManyOperations)."""
    parsed = parsed_json(data, MAX_PAYLOAD_BYTES, "invalid write batch")
    if max_entries is not None and isinstance(parsed, dict) and len(parsed) > max_entries:
        raise DecodeError(
            f"invalid write batch: {len(parsed)} entries, at most {max_entries} (one per tag)",
            StatusCode.BadTooManyOperations,
        )
    return parsed


def _validated_batch(parsed: object) -> dict[str, WriteRequest]:
    """A parsed batch as WriteRequests (DecodeError naming the first fault)."""
    try:
        return _BATCH.validate_python(parsed, strict=True)
    except ValidationError as error:
        raise DecodeError(f"invalid write batch: {first_error(error)}") from None


def _plain_writes(parsed: object) -> list[tuple[str, Scalar | None, StatusCode | None]] | None:
    """The writes of a parsed batch whose every entry is ``{"value": scalar}``; None if any is more or wrong."""
    if type(parsed) is not dict:
        return None
    writes: list[tuple[str, Scalar | None, StatusCode | None]] = []
    for path, entry in parsed.items():
        if type(entry) is not dict or len(entry) != 1 or "value" not in entry:
            return None  # a status, an unknown field or no value: WriteRequest's validation says which
        try:
            writes.append((path, write_value(entry["value"]), None))
        except ValueError:
            return None  # and names the error
    return writes


def is_plant_path(path: str) -> bool:
    """True for a tag the plant frame carries (field/*, diag/plant/*)."""
    return path.startswith(PLANT_GROUPS)


# One entry of a frame as encode_frame splices it: a path, then a DataValue as our encoder
# writes it (protocol.datavalue.encode_fields: no nested object, a string value escaped).
_ENTRY: Final = re.compile(
    rb'"([A-Za-z0-9_.\-/]{1,200})":(\{"value":(?:null|true|false|[-+.eE0-9]{1,40}|"(?:[^"\\]|\\.)*"),'
    rb'"status":"[A-Za-z]{1,64}","source_ts":[-+.eE0-9]{1,40},"server_ts":[-+.eE0-9]{1,40},"seq":[0-9]{1,19}\})(,|\})'
)


def split_frame(data: bytes) -> list[tuple[str, bytes]]:
    """The ``(path, DataValue bytes)`` entries of a frame in their order, the DataValues not decoded (the logger's fast path).

    A frame as the server encodes it is cut at its entries' boundaries; any other valid frame
    is decoded and its DataValues re-encoded.

    Raises:
        DecodeError: not a valid frame (``decode_frame``).
    """
    if data.startswith(b"{") and len(data) > 2:
        entries: list[tuple[str, bytes]] = []
        at = 1
        while (match := _ENTRY.match(data, at)) is not None and _valid_path(path := match.group(1).decode("ascii")):
            entries.append((path, match.group(2)))
            at = match.end()
            if match.group(3) == b"}":
                if at == len(data):
                    return entries
                break
    return [(path, encode(dv)) for path, dv in decode_frame(data).items()]


@functools.lru_cache(maxsize=1024)
def _valid_path(path: str) -> bool:
    """True if ``path`` names one tag (cached: a frame carries the same forty paths every step)."""
    try:
        validate_tag_path(path)
    except ValueError:
        return False
    return True


class CycleRepeats:
    """Tells the cycle's republication of a plant value from news, for a client that follows both streams.

    A client subscribed to the plant frame and to the per-tag keys gets each plant value
    twice: in its frame, at once, and again when the next cycle publishes the tag. The cycle's
    sample repeats a framed one when it carries a source time older than the newest framed
    value of the tag, or the same time with the same status; it is news (kept) otherwise: a
    status the cycle decides (the plant lost: UncertainLastUsableValue), a tag no frame has
    carried yet. Not thread-safe: one per consumer.
    """

    def __init__(self) -> None:
        """No framed value yet."""
        self._newest: dict[str, tuple[float, StatusCode]] = {}

    def framed(self, path: str, dv: DataValue) -> None:
        """Note a value of ``path`` that came in a plant frame."""
        newest = self._newest.get(path)
        if newest is None or dv.source_ts >= newest[0]:
            self._newest[path] = (dv.source_ts, dv.status)

    def is_repeat(self, path: str, dv: DataValue) -> bool:
        """True if the cycle's sample ``dv`` of ``path`` only repeats a value already framed."""
        newest = self._newest.get(path)
        if newest is None:
            return False
        return dv.source_ts < newest[0] or (dv.source_ts == newest[0] and dv.status is newest[1])
