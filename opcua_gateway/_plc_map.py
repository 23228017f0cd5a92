"""The map of ``controller --external``: which PLC variable is which bench tag, and how its value is scaled (pure).

A TOML file, checked whole before anything starts (:func:`load_plc_map`); the PLC's side of it
(each node there, a Variable of a type that fits) is checked once the PLC is reached
(``opcua_gateway.external``). Every mistake is one line naming the file and the entry.

::

    [plc]
    exchange = "subscription"   # or "read": the commands read back every cycle
    timeout_s = 1.0             # no answer for longer (wall s): the PLC is lost
    reconnect_s = 1.0           # between two attempts to reach a lost PLC (wall s)
    # publishing_interval_ms = 50   # subscription; default the bench's wall period

    [plc.heartbeat]             # optional: a variable the PLC's program changes every scan
    node = "nsu=urn:example:plc;s=Heartbeat"
    timeout_s = 1.0             # unchanged for longer (wall s): the PLC's program has stopped

    [[input]]                   # the bench writes the tag's value to the node every cycle
    tag = "field/port/shaft_speed"
    node = "nsu=urn:example:plc;s=In.PortShaftSpeed"
    unit = "rev/s"              # the node's unit: the tag's rpm converted

    [[output]]                  # the bench takes the node's value as the tag's every cycle
    tag = "ctrl/port/engine_signal"
    node = "ns=3;s=Out.PortEngineSignal"
    unit = "1"                  # a fraction 0..1 for the tag's %

Entries (``[[input]]``: any tag but ctrl/*, which the PLC produces; ``[[output]]``: ctrl/*
tags, and at least the plant's four commands, ``ctrl/<side>/engine_signal`` and
``ctrl/<side>/pitch_command``): ``tag``, ``node`` (an OPC UA NodeId string, ``ns=<index>;...``
or ``nsu=<namespace URI>;...``, the URI resolved on every connection since a PLC may renumber
its namespaces when it is reprogrammed) and at most one scaling:

- none: the node holds the tag's value in the tag's unit;
- ``unit = "U"``: the node's value is in unit U, converted linearly from the tag's
  (:data:`UNITS`: rpm, rev/s, rad/s, deg/s; N m, kN m, MN m; N, kN, MN; W, kW, MW; m/s, kn,
  km/h; rad, deg; m, km, nmi; s, ms, min, h; 1 and %);
- ``range = [LOW, HIGH]``: the node's raw span of the tag's EU range, e.g. a Siemens analog
  word ``[0, 27648]``, or ``[0, 100]`` for % of range;
- ``invert = true`` (a Boolean tag): the node holds the opposite (an active-low contact).

Types: a Double tag takes a Double, Float or integer node (rounded and clipped to its type when
written); an Int32 or UInt32 tag also a Boolean node (0/1); a Boolean tag a Boolean or integer
node (non-zero is true); a String tag a String node. A value the bench takes outside its tag's
EU range, or not finite, marks the tag BadOutOfRange and is not taken.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Final, Literal

from asyncua import ua
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from protocol.catalogue import Catalogue, DataType, TagDescriptor, check_value
from protocol.datavalue import Scalar
from protocol.status import StatusCode
from protocol.tag_table import PLANT_COMMANDS
from runtime.errors import UserError, describe_validation_error

__all__ = [
    "UNITS",
    "Exchange",
    "Heartbeat",
    "MapEntry",
    "PlcMap",
    "Scaling",
    "ValueCodec",
    "fits",
    "load_plc_map",
    "parse_node_id",
    "value_codec",
]

Exchange = Literal["subscription", "read"]

# (dimension, SI value of one unit): a unit converts to those of its dimension. Angular speeds
# and yaw rates are one dimension (rad/s), the ratio "1" and "%" another.
UNITS: Final = MappingProxyType(
    {
        "1": ("ratio", 1.0),
        "%": ("ratio", 0.01),
        "rpm": ("angular velocity", 2.0 * math.pi / 60.0),
        "rev/s": ("angular velocity", 2.0 * math.pi),
        "rad/s": ("angular velocity", 1.0),
        "deg/s": ("angular velocity", math.pi / 180.0),
        "N m": ("torque", 1.0),
        "kN m": ("torque", 1.0e3),
        "MN m": ("torque", 1.0e6),
        "N": ("force", 1.0),
        "kN": ("force", 1.0e3),
        "MN": ("force", 1.0e6),
        "W": ("power", 1.0),
        "kW": ("power", 1.0e3),
        "MW": ("power", 1.0e6),
        "m/s": ("speed", 1.0),
        "kn": ("speed", 1852.0 / 3600.0),
        "km/h": ("speed", 1.0 / 3.6),
        "rad": ("angle", 1.0),
        "deg": ("angle", math.pi / 180.0),
        "m": ("length", 1.0),
        "km": ("length", 1.0e3),
        "nmi": ("length", 1852.0),
        "s": ("time", 1.0),
        "ms": ("time", 1.0e-3),
        "min": ("time", 60.0),
        "h": ("time", 3600.0),
    }
)
_NUMERIC: Final = frozenset({"Double", "Int32", "UInt32"})
_FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


# --------------------------------------------------------------------------- the file


class _EntryFile(BaseModel):
    """One ``[[input]]`` or ``[[output]]`` as written."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    tag: str = Field(description="The bench's tag path, e.g. 'field/port/shaft_speed' (no unit).")
    node: str = Field(min_length=1, description="The PLC variable's NodeId, 'ns=N;s=...' or 'nsu=URI;s=...' (no unit).")
    unit: str | None = Field(default=None, description="The node's unit, converted from the tag's (no unit).")
    range: tuple[_FiniteFloat, _FiniteFloat] | None = Field(
        default=None, description="The node's raw span of the tag's EU range [low, high] (the node's unit)."
    )
    invert: bool = Field(default=False, description="A Boolean node holding the opposite of the tag (no unit).")


class _HeartbeatFile(BaseModel):
    """``[plc.heartbeat]`` as written."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    node: str = Field(min_length=1, description="A variable the PLC's program changes every scan (no unit).")
    timeout_s: float = Field(default=1.0, gt=0.0, le=60.0, description="Unchanged for longer (wall s): the PLC is lost.")


class _PlcFile(BaseModel):
    """``[plc]`` as written."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    exchange: Exchange = Field(default="subscription", description="How the commands come: subscription or read (no unit).")
    timeout_s: float = Field(default=1.0, gt=0.0, le=60.0, description="No answer for longer (wall s): the PLC is lost.")
    reconnect_s: float = Field(default=1.0, gt=0.0, le=60.0, description="Between two attempts to reach a lost PLC (wall s).")
    publishing_interval_ms: float | None = Field(
        default=None, gt=0.0, le=60_000.0, description="Subscription's publishing interval (ms); None: the bench's wall period."
    )
    heartbeat: _HeartbeatFile | None = Field(default=None, description="The PLC's heartbeat, if it has one (no unit).")


class _MapFile(BaseModel):
    """The whole file as written."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    plc: _PlcFile = Field(default=_PlcFile(), description="How the bench exchanges with the PLC (no unit).")
    input: tuple[_EntryFile, ...] = Field(default=(), description="What the bench writes to the PLC (no unit).")
    output: tuple[_EntryFile, ...] = Field(min_length=1, description="What the bench takes from the PLC (no unit).")


# ------------------------------------------------------------------------- the result


@dataclass(frozen=True)
class Scaling:
    """The node's value of a tag's: ``node = tag * factor + offset`` (numbers), or ``node = tag != invert`` (Booleans)."""

    factor: float = 1.0
    offset: float = 0.0
    invert: bool = False

    def to_node(self, value: float) -> float:
        """The node's number of a tag's (EU)."""
        return value * self.factor + self.offset

    def to_tag(self, value: float) -> float:
        """The tag's number (EU) of a node's."""
        return (value - self.offset) / self.factor


@dataclass(frozen=True)
class MapEntry:
    """One entry of the map: the tag, the node as written and parsed, the scaling."""

    tag: TagDescriptor
    node: str  # as written
    node_id: ua.NodeId  # parsed; an ExpandedNodeId with its NamespaceUri for nsu=
    scaling: Scaling
    where: str  # "input 3 (field/port/shaft_speed)", for the messages

    @property
    def path(self) -> str:
        """The tag's path."""
        return self.tag.path


@dataclass(frozen=True)
class Heartbeat:
    """The PLC's heartbeat: a node that changes every scan, and how long it may stand still."""

    node: str
    node_id: ua.NodeId
    timeout_s: float


@dataclass(frozen=True)
class PlcMap:
    """A checked map (module docstring)."""

    source: Path
    inputs: tuple[MapEntry, ...]
    outputs: tuple[MapEntry, ...]
    exchange: Exchange
    timeout_s: float
    reconnect_s: float
    publishing_interval_ms: float | None
    heartbeat: Heartbeat | None

    def error(self, what: str) -> UserError:
        """A user error about this map: one line naming its file."""
        return UserError(f"map {self.source}: {what}")


def load_plc_map(path: Path, catalogue: Catalogue) -> PlcMap:
    """The map in ``path``, checked against the bench's ``catalogue``.

    Raises:
        UserError: no such file, not TOML, an unknown key, an unknown tag, a tag on the wrong
            side, a tag or node twice, a plant command missing, a NodeId that does not parse,
            a unit or range that does not fit its tag (one line each).
    """
    try:
        text = Path(path).read_bytes()
    except OSError as error:
        raise UserError(f"map {path}: cannot read it: {error.strerror or error}") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise UserError(f"map {path}: not a TOML file: {error}") from None
    try:
        written = _MapFile.model_validate(data)
    except ValidationError as error:
        raise UserError(f"map {path}: {describe_validation_error(error)}") from None

    def fail(what: str) -> UserError:
        return UserError(f"map {path}: {what}")

    inputs = tuple(_entry(e, f"input {i + 1}", catalogue, fail) for i, e in enumerate(written.input))
    outputs = tuple(_entry(e, f"output {i + 1}", catalogue, fail) for i, e in enumerate(written.output))
    for entry in inputs:
        if entry.path.startswith("ctrl/"):
            raise fail(f"{entry.where}: ctrl/* tags are the PLC's outputs, the bench does not write them to it")
    for entry in outputs:
        if not entry.path.startswith("ctrl/"):
            raise fail(f"{entry.where}: an output is a ctrl/* tag (the commands the PLC gives the bench)")
    _unique(outputs, lambda e: e.path, "tag", fail)
    _unique((*inputs, *outputs), _node_key, "node", fail)
    missing = [p for p in PLANT_COMMANDS if p not in {e.path for e in outputs}]
    if missing:
        raise fail(f"no output for {', '.join(missing)}: the plant is driven by them")
    beat = written.plc.heartbeat
    heartbeat = None
    if beat is not None:
        heartbeat = Heartbeat(beat.node, _node_id(beat.node, "plc.heartbeat", fail), beat.timeout_s)
    plc = written.plc
    return PlcMap(
        Path(path), inputs, outputs, plc.exchange, plc.timeout_s, plc.reconnect_s, plc.publishing_interval_ms, heartbeat
    )


def _unique(entries: tuple[MapEntry, ...], key: Callable[[MapEntry], object], what: str, fail: Callable[[str], UserError]) -> None:
    """Refuse a tag (or node) named by two entries."""
    seen: dict[object, MapEntry] = {}
    for entry in entries:
        first = seen.setdefault(key(entry), entry)
        if first is not entry:
            named = entry.path if what == "tag" else entry.node
            raise fail(f"{entry.where}: the {what} {named} is already {first.where}'s")


def _node_key(entry: MapEntry) -> tuple[object, ...]:
    """What makes two entries' nodes the same: namespace (index or URI), kind and identifier."""
    node = entry.node_id
    return (getattr(node, "NamespaceUri", None) or node.NamespaceIndex, type(node.Identifier).__name__, node.Identifier)


def parse_node_id(text: str) -> ua.NodeId:
    """An OPC UA NodeId string (``ns=2;s=Name``, ``i=2258``, ``nsu=URI;s=Name``) parsed.

    Raises:
        ValueError: it does not parse.
    """
    try:
        node = ua.NodeId.from_string(text)
    except (ua.UaStringParsingError, ValueError, TypeError) as error:
        raise ValueError(f"{text!r} is not an OPC UA NodeId (ns=N;s=NAME, ns=N;i=NUMBER or nsu=URI;s=NAME): {error}") from None
    if isinstance(node, ua.ExpandedNodeId) and node.ServerIndex:
        raise ValueError(f"{text!r} names another server (srv=); the bench reaches one")
    return node


def _node_id(text: str, where: str, fail: Callable[[str], UserError]) -> ua.NodeId:
    """parse_node_id, its error one line about the entry."""
    try:
        return parse_node_id(text)
    except ValueError as error:
        raise fail(f"{where}: {error}") from None


def _entry(written: _EntryFile, where: str, catalogue: Catalogue, fail: Callable[[str], UserError]) -> MapEntry:
    """One entry checked against the catalogue, with its scaling."""
    descriptor = catalogue.get(written.tag)
    if descriptor is None:
        raise fail(f"{where}: no tag {written.tag!r} in the bench's catalogue (hil-bench tags lists them)")
    where = f"{where} ({written.tag})"
    node_id = _node_id(written.node, where, fail)
    return MapEntry(descriptor, written.node, node_id, _scaling(written, descriptor, where, fail), where)


def _scaling(written: _EntryFile, tag: TagDescriptor, where: str, fail: Callable[[str], UserError]) -> Scaling:
    """The entry's scaling (module docstring), refused where it does not fit the tag."""
    given = [name for name in ("unit", "range") if getattr(written, name) is not None] + (["invert"] if written.invert else [])
    if len(given) > 1:
        raise fail(f"{where}: give one of unit, range and invert, not {' and '.join(given)}")
    if written.invert:
        if tag.data_type != "Boolean":
            raise fail(f"{where}: invert is for a Boolean tag; {tag.path} is a {tag.data_type}")
        return Scaling(invert=True)
    if written.unit is not None:
        if tag.data_type not in _NUMERIC:
            raise fail(f"{where}: a unit is for a number; {tag.path} is a {tag.data_type}")
        ours, theirs = UNITS.get(tag.unit), UNITS.get(written.unit)
        if ours is None:
            raise fail(f"{where}: {tag.path}'s unit {tag.unit!r} converts to no other; give range or no scaling")
        same = [u for u, (dimension, _) in UNITS.items() if dimension == ours[0]]
        if theirs is None or theirs[0] != ours[0]:
            raise fail(f"{where}: unit {written.unit!r} is not one {tag.path} ({tag.unit}) converts to: {', '.join(same)}")
        return Scaling(factor=ours[1] / theirs[1])
    if written.range is not None:
        if tag.data_type not in _NUMERIC or tag.eu_range is None:
            raise fail(f"{where}: range maps the tag's EU range, and {tag.path} has none")
        low, high = written.range
        if low == high:
            raise fail(f"{where}: range [{low:g}, {high:g}] spans nothing")
        eu_low, eu_high = tag.eu_range
        factor = (high - low) / (eu_high - eu_low)
        return Scaling(factor=factor, offset=low - eu_low * factor)
    return Scaling()


# --------------------------------------------------------------- values on the PLC's nodes

_INTEGER_LIMITS: Final = MappingProxyType(
    {
        ua.VariantType.SByte: (-(2**7), 2**7 - 1),
        ua.VariantType.Byte: (0, 2**8 - 1),
        ua.VariantType.Int16: (-(2**15), 2**15 - 1),
        ua.VariantType.UInt16: (0, 2**16 - 1),
        ua.VariantType.Int32: (-(2**31), 2**31 - 1),
        ua.VariantType.UInt32: (0, 2**32 - 1),
        ua.VariantType.Int64: (-(2**63), 2**63 - 1),
        ua.VariantType.UInt64: (0, 2**64 - 1),
    }
)
_FLOATS: Final = frozenset({ua.VariantType.Float, ua.VariantType.Double})


def fits(data_type: DataType, variant: ua.VariantType) -> bool:
    """True if a node of ``variant`` can carry a tag of ``data_type`` (module docstring)."""
    integer, floating, boolean = variant in _INTEGER_LIMITS, variant in _FLOATS, variant is ua.VariantType.Boolean
    if data_type == "Double":
        return integer or floating
    if data_type in ("Int32", "UInt32"):
        return integer or floating or boolean
    if data_type == "Boolean":
        return boolean or integer
    return variant is ua.VariantType.String


def _what_fits(data_type: DataType) -> str:
    """The node types a tag of ``data_type`` takes, for a message."""
    return {
        "Double": "Double, Float or an integer type",
        "Int32": "an integer type, Double, Float or Boolean",
        "UInt32": "an integer type, Double, Float or Boolean",
        "Boolean": "Boolean or an integer type",
        "String": "String",
    }[data_type]


@dataclass(frozen=True)
class ValueCodec:
    """A map entry on its node: the tag's value as the node's, and back (``value_codec``)."""

    entry: MapEntry
    variant: ua.VariantType

    def to_node(self, value: Scalar) -> Scalar:
        """The node's value (Python type of its variant) of the tag's value (EU)."""
        scaling, variant = self.entry.scaling, self.variant
        if isinstance(value, bool):
            flag = value != scaling.invert
            if variant is ua.VariantType.Boolean:
                return flag
            return float(flag) if variant in _FLOATS else int(flag)
        if isinstance(value, str):
            return value
        number = scaling.to_node(float(value))
        if variant is ua.VariantType.Boolean:
            return number != 0.0
        if variant in _FLOATS:
            return number
        low, high = _INTEGER_LIMITS[variant]
        return int(min(max(round(number), low), high)) if math.isfinite(number) else 0

    def to_tag(self, raw: object) -> Scalar | StatusCode:
        """The tag's value (EU, its type) of the node's ``raw`` value, or the StatusCode why there is none.

        BadTypeMismatch for a value of another type than the node's (an array, a null),
        BadOutOfRange for one outside the tag's EU range or not finite.
        """
        tag, scaling = self.entry.tag, self.entry.scaling
        if raw is None or isinstance(raw, (list, tuple, bytes)):
            return StatusCode.BadTypeMismatch
        value: Scalar
        if tag.data_type == "String":
            if not isinstance(raw, str):
                return StatusCode.BadTypeMismatch
            value = raw
        elif isinstance(raw, bool):
            value = (raw != scaling.invert) if tag.data_type == "Boolean" else int(raw)
        elif not isinstance(raw, (int, float)):
            return StatusCode.BadTypeMismatch
        elif tag.data_type == "Boolean":
            value = (raw != 0) != scaling.invert
        else:
            number = scaling.to_tag(float(raw))
            if not math.isfinite(number):
                return StatusCode.BadOutOfRange
            value = number if tag.data_type == "Double" else round(number)
        status = check_value(tag, value)
        return value if status is StatusCode.Good else status


def value_codec(entry: MapEntry, variant: ua.VariantType) -> ValueCodec:
    """The codec of ``entry`` on a node of ``variant``.

    Raises:
        ValueError: the node's type cannot carry the tag (one line naming both).
    """
    if not fits(entry.tag.data_type, variant):
        raise ValueError(
            f"{entry.where}: node {entry.node} is a {variant.name}; {entry.path} is a {entry.tag.data_type} "
            f"(takes {_what_fits(entry.tag.data_type)})"
        )
    return ValueCodec(entry, variant)
