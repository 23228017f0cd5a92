"""DataValue, the write request and the write reply, and their JSON codecs.

Wire format (UTF-8 JSON, zenoh encoding ``application/json``; DESIGN.md):

- DataValue: ``{"value": ..., "status": "Good", "source_ts": <unix s>, "server_ts": <unix s>,
  "seq": <int>}``; ``status`` is a StatusCode name, and a Bad value is ``null``.
- Write request: ``{"value": ...}``.
- Write reply: ``{"status": "<StatusCode name>", "message": "..."}``.

A value is a JSON scalar: a boolean, an integer, a finite number or a string (tags are
scalars, OPC UA built-in types Boolean, Int32, UInt32, Double, String). NaN and Infinity are
not JSON, so they never go on the wire: ``encode*`` refuse them (EncodeError), ``decode*``
reject the tokens (DecodeError). A DataValue cannot hold a non-finite value at all. A write
of a non-finite value made in-process, or one that arrives as a finite literal too large for
a double (``1e400`` parses to infinity), reaches ``catalogue.check_write``, which answers
BadOutOfRange.

Every decoding failure raises :class:`protocol.errors.DecodeError`, whose ``status`` is the
StatusCode to answer with (BadDecodingError; BadEncodingLimitsExceeded for a payload over
``MAX_PAYLOAD_BYTES``). Decoding is strict: an object with exactly the listed keys, no
coercion (``"1"`` is not a number, ``true`` is not 1, ``1.0`` is not a sequence number),
valid UTF-8, at most 64 KiB, nesting refused. Duplicate keys are valid JSON (RFC 8259 says
names SHOULD be unique); the last one wins, as in every common parser.

Speed, measured on the bench machine (2 cores, shared, Python 3.11, pydantic-core 2.50;
medians over 7 x 50 000 calls, ranges over loaded and quiet runs): ``encode`` 1.3-2.9 us,
``decode`` 3-7 us per DataValue. pydantic-core's Rust JSON is the fastest path both ways:
``json.dumps`` of the same hand-built dict costs 5-9 us (float formatting dominates),
``model_dump_json`` 3-8 us, and ``json.loads`` alone, with no validation, 3-6 us.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Final, TypeAlias, TypeVar

import pydantic_core
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_serializer,
    field_validator,
)

from protocol._wire import Payload, first_error, parsed_json, payload_bytes
from protocol.errors import DecodeError, EncodeError
from protocol.status import StatusCode, is_bad

__all__ = [
    "JSON_ENCODING",
    "MAX_PAYLOAD_BYTES",
    "DataValue",
    "Payload",
    "Scalar",
    "WriteReply",
    "WriteRequest",
    "decode",
    "decode_write_reply",
    "decode_write_request",
    "encode",
    "encode_fields",
    "encode_write_reply",
    "encode_write_request",
    "write_request_object",
    "write_value",
]

Scalar: TypeAlias = bool | int | float | str

JSON_ENCODING: Final = "application/json"  # zenoh encoding of every payload of the contract

# Ours: a DataValue is ~120 bytes and a string tag a few hundred; 64 KiB keeps a message in
# one zenoh batch (at most 65535 bytes) and bounds what a peer can make us parse.
MAX_PAYLOAD_BYTES: Final = 65_536

# Integers on the wire: Int64 through UInt64 covers every integer built-in type of OPC UA.
_INT_MIN: Final = -(2**63)
_INT_MAX: Final = 2**64 - 1
_SEQ_MAX: Final = 2**63 - 1  # a signed 64-bit counter: never wraps in practice

_Timestamp = Annotated[
    float,
    Field(
        strict=True,
        allow_inf_nan=False,
        ge=0.0,
        description="Unix time (s), UTC seconds since 1970-01-01T00:00:00Z.",
    ),
]

_BY_NAME: Final = {code.name: code for code in StatusCode}


def _check_scalar(value: object, *, allow_non_finite: bool) -> Scalar | None:
    """A JSON scalar as the contract allows it, or ValueError.

    bool is tested first because it is an int subclass; subclasses of int, float and str
    (IntEnum, numpy.float64) are narrowed to the builtin so that they encode as plain JSON.
    """
    kind = type(value)
    if value is None or kind is bool:
        return value  # type: ignore[return-value]
    if kind is float or isinstance(value, float):
        number = float(value)  # type: ignore[arg-type]
        if not allow_non_finite and not math.isfinite(number):
            raise ValueError("a value must be finite: NaN and Infinity are not JSON")
        return number
    if isinstance(value, int):
        integer = int(value)
        if not _INT_MIN <= integer <= _INT_MAX:
            raise ValueError(f"an integer value must lie in [-2**63, 2**64 - 1], got {integer}")
        return integer
    if isinstance(value, str):
        text = str(value)
        if not text.isascii():
            try:
                text.encode("utf-8")
            except UnicodeEncodeError:
                raise ValueError("a string value must be valid Unicode (no lone surrogates)") from None
        return text
    raise ValueError(f"a value must be a JSON scalar (bool, int, float, str or null), got {kind.__name__}")


def _check_status(value: object, info: ValidationInfo) -> StatusCode:
    """A StatusCode from its name (JSON) or from a StatusCode, number or name (Python)."""
    if type(value) is str:
        try:
            return _BY_NAME[value]
        except KeyError:
            raise ValueError(f"unknown StatusCode name {value!r}") from None
    if info.mode == "python" and isinstance(value, int) and not isinstance(value, bool):
        try:
            return StatusCode(value)
        except ValueError:
            raise ValueError(f"unknown StatusCode 0x{value:08X}") from None
    raise ValueError("status must be an OPC UA StatusCode name such as 'Good'")


class DataValue(BaseModel):
    """A tag's value with its quality and timestamps, as OPC UA's DataValue.

    ``value`` is null whenever ``status`` is Bad (enforced); a Good or Uncertain value may
    still be null (a String tag with no text yet, say).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    value: Scalar | None = Field(
        description="The tag's value in the tag's engineering unit (see the catalogue); null when Bad."
    )
    status: StatusCode = Field(
        default=StatusCode.Good,
        description="OPC UA StatusCode of the value (no unit); the name on the wire.",
    )
    source_ts: _Timestamp = Field(description="Source timestamp (s, Unix time): when the value was produced.")
    server_ts: _Timestamp = Field(description="Server timestamp (s, Unix time): when the server took the value.")
    seq: int = Field(
        strict=True,
        ge=0,
        le=_SEQ_MAX,
        description="Per-tag publication counter (no unit): +1 on every publication, to detect losses.",
    )

    @field_validator("value", mode="plain")
    @classmethod
    def _value_is_finite_scalar(cls, value: object) -> Scalar | None:
        """Only JSON scalars, finite numbers, valid Unicode."""
        return _check_scalar(value, allow_non_finite=False)

    @field_validator("status", mode="plain")
    @classmethod
    def _status_from_name(cls, value: object, info: ValidationInfo) -> StatusCode:
        """Names on the wire, StatusCode members (or numbers) in Python; Bad means no value.

        The null check sits here rather than in a model validator because it is measurably
        cheaper; ``value`` is validated first (field order), so it is in ``info.data``.
        """
        status = _check_status(value, info)
        if info.data.get("value") is not None and is_bad(status):
            raise ValueError(f"a {status.name} DataValue must have a null value (OPC UA Part 4, 7.7.1)")
        return status

    @field_serializer("status")
    def _status_name(self, status: StatusCode) -> str:
        """The StatusCode's name, as on the wire."""
        return status.name


class WriteRequest(BaseModel):
    """The payload of a write to ``hil/<bench>/write/<path>``: the value to write."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    value: Scalar | None = Field(
        description=(
            "Value to write, in the tag's engineering unit (see the catalogue). Type and range "
            "are checked by catalogue.check_write, not here."
        )
    )
    status: StatusCode | None = Field(
        default=None,
        description="The value's StatusCode as its source reports it, e.g. BadSensorFailure (plant only); None: Good.",
    )

    @field_validator("value", mode="plain")
    @classmethod
    def _value_is_scalar(cls, value: object) -> Scalar | None:
        """A JSON scalar; non-finite floats pass so that check_write answers BadOutOfRange."""
        return write_value(value)

    @field_validator("status", mode="plain")
    @classmethod
    def _status_from_name(cls, value: object, info: ValidationInfo) -> StatusCode | None:
        """A StatusCode name on the wire; a Bad one carries no value, as in a DataValue."""
        if value is None:
            return None
        status = _check_status(value, info)
        if info.data.get("value") is not None and is_bad(status):
            raise ValueError(f"a {status.name} write must have a null value (OPC UA Part 4, 7.7.1)")
        return status


def write_value(value: object) -> Scalar | None:
    """A write request's value as ``WriteRequest`` checks it: a JSON scalar, non-finite floats passing; else ValueError."""
    return _check_scalar(value, allow_non_finite=True)


class WriteReply(BaseModel):
    """The reply to an acknowledged write: the StatusCode and a human-readable message."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    status: StatusCode = Field(description="OPC UA StatusCode of the write (no unit); the name on the wire.")
    message: str = Field(default="", max_length=1024, description="Human-readable detail (no unit).")

    @field_validator("status", mode="plain")
    @classmethod
    def _status_from_name(cls, value: object, info: ValidationInfo) -> StatusCode:
        """Names on the wire; StatusCode members (or numbers) in Python."""
        return _check_status(value, info)

    @field_serializer("status")
    def _status_name(self, status: StatusCode) -> str:
        """The StatusCode's name, as on the wire."""
        return status.name


def encode(dv: DataValue) -> bytes:
    """The DataValue as the contract's UTF-8 JSON bytes.

    Raises:
        EncodeError: a field holds a non-finite float or invalid Unicode (only possible for
            an object built with ``model_construct``, which skips validation).
    """
    value = dv.value
    if type(value) is float and not math.isfinite(value):
        raise EncodeError("a non-finite value cannot be encoded: NaN and Infinity are not JSON")
    if not (math.isfinite(dv.source_ts) and math.isfinite(dv.server_ts)):
        raise EncodeError("a non-finite timestamp cannot be encoded")
    payload = {
        "value": value,
        "status": dv.status.name,
        "source_ts": dv.source_ts,
        "server_ts": dv.server_ts,
        "seq": dv.seq,
    }
    return _to_json(payload)


def encode_fields(value: object, status: StatusCode, source_ts: float, server_ts: float, seq: int) -> bytes:
    """``encode(DataValue(...))`` of these fields, byte for byte, with the model's checks but no model built.

    For a server that publishes its whole address space every cycle (68 tags): the same
    bytes in a third of the time (1.6 against 5 us a tag, measured), and the same refusals.

    Raises:
        EncodeError: a field the DataValue model would refuse (a non-scalar or non-finite
            value, a value with a Bad status, a negative or non-finite timestamp, a ``seq``
            outside 0 to 2**63 - 1).
    """
    try:
        checked = _check_scalar(value, allow_non_finite=False)
    except ValueError as error:
        raise EncodeError(str(error)) from None
    if type(status) is not StatusCode:
        raise EncodeError(f"status must be a StatusCode, got {type(status).__name__}")
    if checked is not None and is_bad(status):
        raise EncodeError(f"a {status.name} DataValue must have a null value (OPC UA Part 4, 7.7.1)")
    if type(seq) is not int or not 0 <= seq <= _SEQ_MAX:
        raise EncodeError(f"seq must be an integer from 0 to 2**63 - 1, got {seq!r}")
    stamps = {"source_ts": _unix_time(source_ts), "server_ts": _unix_time(server_ts)}
    return _to_json({"value": checked, "status": status.name, **stamps, "seq": seq})


def _unix_time(stamp: object) -> float:
    """A timestamp as the DataValue model takes it: a finite float (or int) of at least 0, as a float."""
    if type(stamp) is int:
        stamp = float(stamp)
    if type(stamp) is not float or not (math.isfinite(stamp) and stamp >= 0.0):
        raise EncodeError(f"a timestamp must be a finite number of Unix time, at least 0: got {stamp!r}")
    return stamp


def decode(data: Payload) -> DataValue:
    """The DataValue in a payload of the contract's JSON.

    Raises:
        DecodeError: anything but a valid DataValue object (see the module docstring).
    """
    return _decode(DataValue, data)


def encode_write_request(value: Scalar | None, status: StatusCode | None = None) -> bytes:
    """The JSON payload ``{"value": ...}`` of a write, with ``"status"`` when one is given.

    Raises:
        EncodeError: ``value`` is not a JSON scalar, or is NaN or infinite, or has a Bad status.
    """
    return _to_json(write_request_object(value, status))


def write_request_object(value: Scalar | None, status: StatusCode | None = None) -> dict[str, Scalar | None]:
    """The JSON object ``encode_write_request`` encodes, with its checks: for a batch encoded in one pass.

    Raises:
        EncodeError: as ``encode_write_request``.
    """
    try:
        checked = _check_scalar(value, allow_non_finite=False)
    except ValueError as error:
        raise EncodeError(str(error)) from None
    if status is None:
        return {"value": checked}
    if checked is not None and is_bad(status):
        raise EncodeError(f"a {status.name} write must have a null value")
    return {"value": checked, "status": status.name}


def decode_write_request(data: Payload) -> WriteRequest:
    """The WriteRequest in a write's payload.

    A number too large for a double (``1e400``) decodes to infinity, for check_write to
    reject as BadOutOfRange; the tokens NaN and Infinity are not JSON and raise.

    Raises:
        DecodeError: anything but ``{"value": <JSON scalar>}``.
    """
    parsed = parsed_json(data, MAX_PAYLOAD_BYTES)
    try:
        return WriteRequest.model_validate(parsed, strict=True)
    except ValidationError as error:
        raise DecodeError(f"invalid write request: {first_error(error)}") from None


def encode_write_reply(status: StatusCode, message: str = "") -> bytes:
    """The JSON payload ``{"status": "<name>", "message": "..."}`` of a write's reply."""
    reply = WriteReply(status=status, message=message)
    return _to_json({"status": reply.status.name, "message": reply.message})


def decode_write_reply(data: Payload) -> WriteReply:
    """The WriteReply in an acknowledged write's reply (an ok or an error reply).

    Raises:
        DecodeError: anything but a valid reply object.
    """
    return _decode(WriteReply, data)


def _to_json(payload: dict[str, Any]) -> bytes:
    """Compact UTF-8 JSON of a small dict of already validated scalars."""
    try:
        return pydantic_core.to_json(payload)
    except pydantic_core.PydanticSerializationError as error:
        raise EncodeError(f"cannot encode: {error}") from None


_Message = TypeVar("_Message", DataValue, WriteReply)


def _decode(model: type[_Message], data: Payload) -> _Message:
    """Validate ``data`` as ``model`` straight from JSON, every failure as DecodeError."""
    raw = payload_bytes(data, MAX_PAYLOAD_BYTES)
    try:
        return model.model_validate_json(raw, strict=True)
    except ValidationError as error:
        raise DecodeError(f"invalid {model.__name__}: {first_error(error)}") from None
