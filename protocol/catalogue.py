"""The tag catalogue: every node's path, data type, access, unit, EU range and description.

One :class:`TagDescriptor` per tag, gathered in an ordered, immutable :class:`Catalogue`
(a read-only mapping from path to descriptor); :func:`check_write` decides a write's StatusCode.
The bench's own tags are a table apart, ``protocol.tag_table.default_catalogue``.

Who may write (``access``):

- ``"operator"``: ``op/*``, written by operator clients (panel, tools) or by the plant;
- ``"plant"``: ``field/*`` and ``diag/plant/*``, written by the plant only;
- ``"none"``: ``ctrl/*`` and ``diag/ctrl/*``, set by the controller inside the server and
  never through the Write service.

Writer roles are ``operator``, ``plant``, ``controller`` and ``logger`` (protocol.roles).
A client says it is the plant in the zenoh attachment of its write (``put`` or ``get``):
UTF-8 JSON ``{"role": "plant", "client": "<id>"}`` (``roles.encode_identity``); a write with
no attachment is an operator's. The claim is trusted on plain TCP; in secure mode the
writer's certificate bounds it (protocol.security).

:func:`check_write` answers, in this order: unknown path -> BadNodeIdUnknown; access
``"none"`` -> BadNotWritable; writer not allowed -> BadUserAccessDenied; wrong JSON type ->
BadTypeMismatch; outside the EU range (or the data type's range), or not finite ->
BadOutOfRange; else Good.

Type rules (JSON values against OPC UA built-in types): a Boolean takes only true/false (not
0/1); Double takes any finite number but not a boolean; Int32 and UInt32 take integers and
integral numbers (``2.0``: JSON clients such as JavaScript cannot tell them apart), not
``2.5``; String takes only strings. ``null`` is a type mismatch everywhere.

Browse descriptors (the JSON of ``hil/<bench>/browse``, DESIGN.md): one object per node with
``path``, ``data_type``, ``access``, ``unit``, ``eu_range`` (``[low, high]`` or null),
``description``, ``owner`` and ``enum_strings`` (null unless an enumeration). The browse
reply is one JSON array of them, in catalogue order (:func:`encode_browse`,
:func:`decode_browse`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Iterator, Mapping
from types import MappingProxyType
from typing import Annotated, Final, Literal, NamedTuple, TypeAlias

import pydantic_core
import zenoh
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, field_validator, model_validator

from protocol._wire import Payload, first_error, payload_bytes
from protocol.datavalue import Scalar
from protocol.errors import CatalogueError, DecodeError, EncodeError, UnknownTagError
from protocol.keys import validate_pattern, validate_tag_path
from protocol.roles import Role
from protocol.status import StatusCode

__all__ = [
    "ACCESS_WRITERS",
    "DATA_TYPES",
    "DISPLAY_DECIMALS",
    "MAX_BROWSE_BYTES",
    "SIDES",
    "UINT32_MAX",
    "Access",
    "Catalogue",
    "DataType",
    "Owner",
    "PlainBounds",
    "TagDescriptor",
    "check_value",
    "check_write",
    "checked_write",
    "coerce_value",
    "decode_browse",
    "encode_browse",
    "format_number",
    "plain_bounds",
    "write_access",
]

# Ours: the resolution an operator reads each unit at, finer than its instruments' last digit
# would be on a real bridge (a log shows the small changes a study looks for), coarse enough
# that a value at rest reads 0.00 kn and not 3.502e-05.
DISPLAY_DECIMALS: Final = {
    "%": 1,
    "rpm": 1,
    "P/D": 3,
    "kn": 2,
    "deg": 1,
    "deg/s": 2,
    "kN m": 1,
    "kN": 1,
    "kW": 0,
    "m": 1,
    "s": 2,
    "ms": 3,
}
"""Decimals a number of each unit is shown with (the panel, the tools); 4 significant digits for other units."""


def format_number(value: float, unit: str) -> str:
    """A number as the bench shows it: to ``DISPLAY_DECIMALS[unit]`` decimals, never ``-0.00``, without the unit.

    A unit not in the table: 4 significant digits, in plain notation from 0.001 to a million.
    """
    if not math.isfinite(value):
        return str(value)
    decimals = DISPLAY_DECIMALS.get(unit)
    if decimals is not None:
        text = f"{value:.{decimals}f}"
    elif value == 0.0 or 1e-3 <= abs(value) < 1e6:
        text = f"{value:.4g}" if abs(value) < 1e4 else f"{value:.0f}"
    else:
        text = f"{value:.3e}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text

DataType: TypeAlias = Literal["Double", "Int32", "UInt32", "Boolean", "String"]
Access: TypeAlias = Literal["operator", "plant", "none"]
Owner: TypeAlias = Literal["controller", "plant"]

DATA_TYPES: Final[tuple[DataType, ...]] = ("Double", "Int32", "UInt32", "Boolean", "String")
SIDES: Final = ("port", "stbd")  # shaftline 0 and 1 (docs/models.md)

ACCESS_WRITERS: Final[Mapping[Access, frozenset[Role]]] = MappingProxyType(
    {
        # the plant needs none of the operator's orders: least privilege (issue 20)
        "operator": frozenset({"operator"}),
        "plant": frozenset({"plant"}),
        "none": frozenset(),
    }
)

UINT32_MAX: Final = 2**32 - 1
"""The largest UInt32: the bench's counter tags (cycles, steps, overruns, rejections) stop there rather than wrap."""
# The value range of each integer built-in type (OPC UA Part 6, 5.1.2).
_INT_LIMITS: Final = MappingProxyType({"Int32": (-(2**31), 2**31 - 1), "UInt32": (0, UINT32_MAX)})

MAX_BROWSE_BYTES: Final = 1_048_576  # ours: ~90 descriptors take ~25 KiB; room for growth

_FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]


class TagDescriptor(BaseModel):
    """One node of the catalogue: what it is, who writes it, in what unit and range."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    path: str = Field(description="Tag path under hil/<bench>/tag/, e.g. 'field/port/shaft_speed' (no unit).")
    data_type: DataType = Field(description="OPC UA built-in type name of the value (no unit).")
    access: Access = Field(description="Who may write through the Write service: operator, plant or none (no unit).")
    unit: str = Field(
        max_length=16,
        description="Engineering unit of the value as shown, e.g. 'rpm', '%', 'kn', 'kN m', 'P/D'; '1' if none.",
    )
    eu_range: tuple[_FiniteFloat, _FiniteFloat] | None = Field(
        default=None,
        description="Engineering-unit range [low, high] in 'unit', both ends allowed; null if unbounded.",
    )
    description: str = Field(min_length=1, max_length=400, description="What the tag is (no unit).")
    owner: Owner = Field(description="Process that produces the value: controller or plant (no unit).")
    enum_strings: tuple[str, ...] | None = Field(
        default=None,
        description="Names of an Int32 enumeration's values 0, 1, ... (no unit); null if not an enumeration.",
    )

    @field_validator("path")
    @classmethod
    def _path_is_one_tag(cls, path: str) -> str:
        """A concrete tag path of the key layout."""
        return validate_tag_path(path)

    @model_validator(mode="before")
    @classmethod
    def _enum_range(cls, data: object) -> object:
        """An enumeration's EU range is [0, n - 1] unless given."""
        if isinstance(data, dict) and data.get("enum_strings") and data.get("eu_range") is None:
            data = {**data, "eu_range": (0.0, float(len(data["enum_strings"]) - 1))}
        return data

    @model_validator(mode="after")
    def _consistent(self) -> TagDescriptor:
        """Ranges only on numbers, low < high, enumerations on Int32 only and in range."""
        if self.eu_range is not None:
            low, high = self.eu_range
            if self.data_type in ("Boolean", "String"):
                raise ValueError(f"{self.path}: a {self.data_type} tag has no EU range")
            if not low < high:
                raise ValueError(f"{self.path}: eu_range low {low} must be below high {high}")
        if self.enum_strings is not None:
            if self.data_type != "Int32" or not self.enum_strings:
                raise ValueError(f"{self.path}: enum_strings need a non-empty list on an Int32 tag")
            if self.eu_range != (0.0, float(len(self.enum_strings) - 1)):
                raise ValueError(f"{self.path}: an enumeration's eu_range is [0, {len(self.enum_strings) - 1}]")
        return self

    def browse(self) -> dict[str, object]:
        """The browse descriptor of this node, a JSON-ready dict (DESIGN.md)."""
        return self.model_dump(mode="json")


_DESCRIPTORS: Final = TypeAdapter(tuple[TagDescriptor, ...])


class Catalogue(Mapping[str, TagDescriptor]):
    """An ordered, immutable mapping from tag path to descriptor, with wildcard matching."""

    __slots__ = ("_by_path", "_keys")

    def __init__(self, descriptors: Iterable[TagDescriptor]) -> None:
        """Gather descriptors in the order given.

        Raises:
            CatalogueError: two descriptors share a path, or an item is not a TagDescriptor.
        """
        by_path: dict[str, TagDescriptor] = {}
        for descriptor in descriptors:
            if not isinstance(descriptor, TagDescriptor):
                raise CatalogueError(f"not a TagDescriptor: {descriptor!r}")
            if descriptor.path in by_path:
                raise CatalogueError(f"duplicate tag path {descriptor.path!r}")
            by_path[descriptor.path] = descriptor
        self._by_path: Mapping[str, TagDescriptor] = MappingProxyType(by_path)
        # Matching goes through zenoh so that '*' and '**' mean exactly what they mean on the wire.
        self._keys: tuple[tuple[zenoh.KeyExpr, TagDescriptor], ...] = tuple(
            (zenoh.KeyExpr(path), descriptor) for path, descriptor in by_path.items()
        )

    def __getitem__(self, path: str) -> TagDescriptor:
        """The descriptor of ``path``.

        Raises:
            UnknownTagError: no such tag (a KeyError, so ``get`` and ``in`` work).
        """
        try:
            return self._by_path[path]
        except (KeyError, TypeError):
            raise UnknownTagError(f"unknown tag path {path!r}") from None

    def get(self, path: str, default: TagDescriptor | None = None) -> TagDescriptor | None:  # type: ignore[override]
        """The descriptor of ``path``, ``default`` if there is none: one lookup, for the judge's 40 a plant step."""
        try:
            return self._by_path.get(path, default)
        except TypeError:  # an unhashable key names no tag, as with Mapping.get
            return default

    def __iter__(self) -> Iterator[str]:
        """The tag paths, in catalogue order."""
        return iter(self._by_path)

    def __len__(self) -> int:
        """The number of tags."""
        return len(self._by_path)

    def __repr__(self) -> str:
        """A short summary: the number of tags."""
        return f"Catalogue({len(self)} tags)"

    def match(self, pattern: str) -> tuple[TagDescriptor, ...]:
        """The descriptors whose paths match a zenoh pattern (``*`` one chunk, ``**`` any), in order.

        Raises:
            KeyLayoutError: the pattern is not valid.
        """
        selector = zenoh.KeyExpr(validate_pattern(pattern))
        return tuple(descriptor for key, descriptor in self._keys if selector.includes(key))

    def browse(self) -> list[dict[str, object]]:
        """The browse descriptors of every node, in order (JSON-ready dicts)."""
        return [descriptor.browse() for descriptor in self._by_path.values()]


def encode_browse(catalogue: Catalogue | Iterable[TagDescriptor]) -> bytes:
    """The browse reply: one JSON array of node descriptors, in order.

    Raises:
        EncodeError: the array would exceed MAX_BROWSE_BYTES.
    """
    payload = pydantic_core.to_json([descriptor.browse() for descriptor in _values(catalogue)])
    if len(payload) > MAX_BROWSE_BYTES:
        raise EncodeError(f"browse reply of {len(payload)} bytes exceeds {MAX_BROWSE_BYTES}")
    return payload


def decode_browse(data: Payload) -> Catalogue:
    """The catalogue in a browse reply.

    Raises:
        DecodeError: not a JSON array of valid, distinct descriptors.
    """
    raw = payload_bytes(data, MAX_BROWSE_BYTES)
    try:
        return Catalogue(_DESCRIPTORS.validate_json(raw))
    except ValidationError as error:
        raise DecodeError(f"invalid browse reply: {first_error(error)}") from None
    except CatalogueError as error:
        raise DecodeError(f"invalid browse reply: {error}") from None


def check_write(descriptor: TagDescriptor | None, value: object, writer_role: str) -> StatusCode:
    """The StatusCode of a write of ``value`` to the tag ``descriptor`` by ``writer_role``.

    Args:
        descriptor: the tag written, or None when the path is not in the catalogue
            (``catalogue.get(path)``).
        value: the value as decoded from JSON (or given in-process).
        writer_role: the writer's role (``roles.decode_identity(...).role``); an unknown
            role may write nothing.

    Returns:
        BadNodeIdUnknown, BadNotWritable, BadUserAccessDenied, BadTypeMismatch,
        BadOutOfRange, or Good, checked in that order.
    """
    if descriptor is None:
        return StatusCode.BadNodeIdUnknown
    return checked_write(descriptor, value, writer_role)[0]


def checked_write(descriptor: TagDescriptor, value: object, writer_role: str) -> tuple[StatusCode, Scalar | None]:
    """``check_write``'s StatusCode for a catalogue tag, and with Good the value in its canonical type (``coerce_value``).

    One pass for the server's judge, which needs both: a write batch of the plant's 38 tags
    arrives 5 times a controller cycle.
    """
    access = write_access(descriptor, writer_role)
    if access is not StatusCode.Good:
        return access, None
    return _checked(descriptor, value)


def write_access(descriptor: TagDescriptor, writer_role: str) -> StatusCode:
    """Whether ``writer_role`` may write the tag at all: Good, BadNotWritable or BadUserAccessDenied."""
    writers = ACCESS_WRITERS[descriptor.access]
    if not writers:
        return StatusCode.BadNotWritable
    if writer_role not in writers:
        return StatusCode.BadUserAccessDenied
    return StatusCode.Good


class PlainBounds(NamedTuple):
    """A tag's value check worked out ahead: a value of exactly ``kind`` in [low, high] is Good as it stands."""

    kind: type
    low: float
    high: float


def plain_bounds(descriptor: TagDescriptor) -> PlainBounds | None:
    """The bounds within which a value of the tag's own Python type passes ``check_value`` unchanged; None for a String.

    What ``_checked`` decides for such a value, ahead of it: a NaN or an infinity fails the
    comparison (a Double without an EU range is bounded by the largest double), an integer
    is held to its type's range and the EU range at once. Any other value is for
    ``checked_write`` to judge (a property test holds the two equal).
    """
    data_type = descriptor.data_type
    if data_type == "Boolean":
        return PlainBounds(bool, 0.0, 1.0)
    if data_type == "String":
        return None
    low, high = descriptor.eu_range if descriptor.eu_range is not None else (-sys.float_info.max, sys.float_info.max)
    if data_type == "Double":
        return PlainBounds(float, low, high)
    type_low, type_high = _INT_LIMITS[data_type]
    return PlainBounds(int, max(low, type_low), min(high, type_high))


def check_value(descriptor: TagDescriptor, value: object) -> StatusCode:
    """Good if ``value`` fits the tag's data type and EU range, else why not.

    Returns:
        BadTypeMismatch, BadOutOfRange or Good (access is not checked here).
    """
    status, _ = _checked(descriptor, value)
    return status


def coerce_value(descriptor: TagDescriptor, value: object) -> Scalar:
    """The value in the tag's canonical Python type (float for Double, int for Int32, ...).

    Raises:
        CatalogueError: the value does not pass check_value.
    """
    status, canonical = _checked(descriptor, value)
    if status is not StatusCode.Good or canonical is None:
        raise CatalogueError(f"{descriptor.path}: {value!r} is not a valid value ({status.name})")
    return canonical


def _checked(descriptor: TagDescriptor, value: object) -> tuple[StatusCode, Scalar | None]:
    """The StatusCode of a value against a descriptor, and the value in canonical type if Good."""
    data_type = descriptor.data_type
    if data_type == "Boolean":
        return (StatusCode.Good, value) if type(value) is bool else (StatusCode.BadTypeMismatch, None)
    if data_type == "String":
        return (StatusCode.Good, str(value)) if isinstance(value, str) else (StatusCode.BadTypeMismatch, None)
    # a float is a number at once: the plant writes 30 of them a step
    if type(value) is not float and (isinstance(value, bool) or not isinstance(value, (int, float))):
        return StatusCode.BadTypeMismatch, None
    if data_type == "Double":
        number = _as_float(value)  # type: ignore[arg-type]
        if number is None:
            return StatusCode.BadOutOfRange, None
        return _in_range(descriptor, number)
    return _checked_integer(descriptor, value)  # type: ignore[arg-type]


def _checked_integer(descriptor: TagDescriptor, value: int | float) -> tuple[StatusCode, Scalar | None]:
    """An Int32/UInt32 write: integral, within the type's range and the EU range."""
    if isinstance(value, float):
        if not math.isfinite(value):
            return StatusCode.BadOutOfRange, None
        if not value.is_integer():
            return StatusCode.BadTypeMismatch, None
    integer = int(value)
    low, high = _INT_LIMITS[descriptor.data_type]
    if not low <= integer <= high:
        return StatusCode.BadOutOfRange, None
    status, _ = _in_range(descriptor, float(integer))
    return status, (integer if status is StatusCode.Good else None)


def _as_float(value: int | float) -> float | None:
    """The number as a finite float, or None if it is not finite or overflows a double."""
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def _in_range(descriptor: TagDescriptor, number: float) -> tuple[StatusCode, float | None]:
    """Good and the number if it lies in the EU range (both ends included), else BadOutOfRange."""
    if descriptor.eu_range is not None:
        low, high = descriptor.eu_range
        if not low <= number <= high:
            return StatusCode.BadOutOfRange, None
    return StatusCode.Good, number


def _values(catalogue: Catalogue | Iterable[TagDescriptor]) -> Iterable[TagDescriptor]:
    """The descriptors of a catalogue, or the iterable itself."""
    return catalogue.values() if isinstance(catalogue, Catalogue) else catalogue
