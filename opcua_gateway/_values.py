"""Values across the gateway (pure): the bench's DataValue as OPC UA's, a client's write as the bench's.

- :func:`ua_datavalue`: a bench DataValue (``protocol.datavalue``) as an OPC UA DataValue with
  the same value, StatusCode and source and server timestamps: the gateway stamps nothing.
  A Bad value is null, as on the bench.
- :func:`ua_status`: a bench StatusCode as OPC UA's. The bench's codes carry the numbers of
  the specification (``protocol.status``), so the word goes across unchanged; asyncua's own
  table is not consulted where it departs from the specification.
- :func:`write_request_value`: what a client's WriteValue asks the bench to write, or the
  StatusCode that refuses it before it goes to the bench: BadNotWritable for any attribute but
  Value, BadWriteNotSupported for an index range or a written status, BadTypeMismatch for a
  value the bench's JSON cannot carry (an array, a ByteString, a null ...).

- :func:`communication_lost`: a tag's value once the bench's tag server has gone (its
  liveliness token deleted), until it is back and read again.

A written source timestamp is ignored rather than refused: asyncua's own clients stamp every
write, and the bench stamps the accepted value itself (its DataValue's source_ts).
"""

from __future__ import annotations

from datetime import datetime, timezone
from types import MappingProxyType
from typing import Final

from asyncua import ua

from opcua_gateway._address_space import VARIANT_TYPES
from protocol.catalogue import DataType
from protocol.datavalue import DataValue, Scalar
from protocol.status import StatusCode, is_bad

__all__ = ["FLOAT_VARIANTS", "INTEGER_VARIANTS", "WAITING", "bench_scalar", "communication_lost", "ua_datavalue", "ua_status", "ua_time", "write_request_value"]

# Integer variants carry integers, float variants floats: what the bench's JSON takes of each.
INTEGER_VARIANTS: Final = frozenset(
    {
        ua.VariantType.SByte,
        ua.VariantType.Byte,
        ua.VariantType.Int16,
        ua.VariantType.UInt16,
        ua.VariantType.Int32,
        ua.VariantType.UInt32,
        ua.VariantType.Int64,
        ua.VariantType.UInt64,
    }
)
FLOAT_VARIANTS: Final = frozenset({ua.VariantType.Float, ua.VariantType.Double})
_SCALAR_KINDS: Final = MappingProxyType(
    {ua.VariantType.Boolean: bool, ua.VariantType.String: str, **{v: int for v in INTEGER_VARIANTS}, **{v: float for v in FLOAT_VARIANTS}}
)


def ua_status(code: StatusCode) -> ua.StatusCode:
    """The OPC UA StatusCode of a bench StatusCode (the same 32-bit word)."""
    return ua.StatusCode(int(code))


def ua_time(unix_s: float) -> datetime:
    """A bench timestamp (Unix s, UTC) as the aware datetime asyncua encodes."""
    return datetime.fromtimestamp(unix_s, tz=timezone.utc)


def ua_datavalue(dv: DataValue, data_type: DataType) -> ua.DataValue:
    """The OPC UA DataValue of a bench DataValue of a tag of ``data_type``: value, status and both timestamps kept."""
    if dv.value is None or is_bad(dv.status):
        variant = ua.Variant(None, ua.VariantType.Null)
    else:
        variant = ua.Variant(_typed(dv.value, data_type), VARIANT_TYPES[data_type])
    return ua.DataValue(
        variant,
        StatusCode=ua_status(dv.status),
        SourceTimestamp=ua_time(dv.source_ts),
        ServerTimestamp=ua_time(dv.server_ts),
    )


def communication_lost(last: ua.DataValue, now: datetime) -> ua.DataValue:
    """A tag's value once the bench's tag server is gone: the last value, Uncertain, its source time kept.

    A value that was usable becomes UncertainNoCommunicationLastUsableValue (Part 4, 7.39.2:
    the last usable value, its source no longer reached); a Bad one BadNoCommunication. The
    server timestamp is the gateway's, the moment it saw the server go: it is the gateway
    that says so.
    """
    usable = last.StatusCode is not None and not last.StatusCode.is_bad() and last.Value is not None
    if usable:
        status, value = StatusCode.UncertainNoCommunicationLastUsableValue, last.Value
    else:
        status, value = StatusCode.BadNoCommunication, ua.Variant(None, ua.VariantType.Null)
    return ua.DataValue(value, StatusCode=ua_status(status), SourceTimestamp=last.SourceTimestamp, ServerTimestamp=now)


def _typed(value: Scalar, data_type: DataType) -> Scalar:
    """The value in the Python type asyncua encodes for the variant (a Double's 50 as 50.0)."""
    if data_type == "Double":
        return float(value)
    if data_type in ("Int32", "UInt32"):
        return int(value)
    return value


def bench_scalar(variant: ua.Variant | None) -> Scalar | None:
    """The JSON scalar a variant carries for the bench, or None if it carries none (array, null, other types)."""
    if variant is None or variant.is_array or variant.Value is None:
        return None
    kind = _SCALAR_KINDS.get(variant.VariantType)
    value = variant.Value
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if kind is None or not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        return None
    return value  # type: ignore[no-any-return]  # a non-finite float goes on: the bench answers BadOutOfRange


def write_request_value(write: ua.WriteValue) -> Scalar | StatusCode:
    """The value a client's WriteValue asks the bench to write, or the StatusCode refusing it here (module docstring)."""
    if write.AttributeId != ua.AttributeIds.Value:
        return StatusCode.BadNotWritable
    if write.IndexRange:
        return StatusCode.BadWriteNotSupported
    data = write.Value
    if data is None:
        return StatusCode.BadTypeMismatch
    if data.StatusCode is not None and not data.StatusCode.is_good():
        return StatusCode.BadWriteNotSupported  # an operator writes values; the bench judges their quality
    value = bench_scalar(data.Value)
    return StatusCode.BadTypeMismatch if value is None else value


# The value a Variable holds until the bench's first DataValue of its tag arrives.
WAITING: Final = ua.DataValue(
    ua.Variant(None, ua.VariantType.Null), StatusCode=ua_status(StatusCode.BadWaitingForInitialData)
)
