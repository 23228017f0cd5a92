"""The cycle frame: one group's DataValues of one control cycle in a single message.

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
"""

from __future__ import annotations

from collections.abc import Sequence

import pydantic_core
from pydantic import TypeAdapter, ValidationError

from protocol._wire import Payload, first_error, payload_bytes
from protocol.datavalue import MAX_PAYLOAD_BYTES, DataValue
from protocol.errors import DecodeError
from protocol.keys import validate_tag_path

__all__ = ["decode_frame", "encode_frame"]

_FRAME = TypeAdapter(dict[str, DataValue])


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
