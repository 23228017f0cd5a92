"""The tag catalogue: every node's path, data type, access, unit, EU range and description.

One :class:`TagDescriptor` per tag, gathered in an ordered, immutable :class:`Catalogue`
(a read-only mapping from path to descriptor). :func:`default_catalogue` builds the
bench's catalogue from a table; :func:`check_write` decides a write's StatusCode.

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
    "MAX_BROWSE_BYTES",
    "SIDES",
    "Access",
    "Catalogue",
    "DataType",
    "Owner",
    "TagDescriptor",
    "check_value",
    "check_write",
    "checked_write",
    "coerce_value",
    "decode_browse",
    "default_catalogue",
    "encode_browse",
]

DataType: TypeAlias = Literal["Double", "Int32", "UInt32", "Boolean", "String"]
Access: TypeAlias = Literal["operator", "plant", "none"]
Owner: TypeAlias = Literal["controller", "plant"]

DATA_TYPES: Final[tuple[DataType, ...]] = ("Double", "Int32", "UInt32", "Boolean", "String")
SIDES: Final = ("port", "stbd")  # shaftline 0 and 1 (docs/models.md)

ACCESS_WRITERS: Final[Mapping[Access, frozenset[Role]]] = MappingProxyType(
    {
        "operator": frozenset({"operator", "plant"}),
        "plant": frozenset({"plant"}),
        "none": frozenset(),
    }
)

# The value range of each integer built-in type (OPC UA Part 6, 5.1.2).
_INT_LIMITS: Final = MappingProxyType({"Int32": (-(2**31), 2**31 - 1), "UInt32": (0, 2**32 - 1)})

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
    writers = ACCESS_WRITERS[descriptor.access]
    if not writers:
        return StatusCode.BadNotWritable, None
    if writer_role not in writers:
        return StatusCode.BadUserAccessDenied, None
    return _checked(descriptor, value)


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
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return StatusCode.BadTypeMismatch, None
    if data_type == "Double":
        number = _as_float(value)
        if number is None:
            return StatusCode.BadOutOfRange, None
        return _in_range(descriptor, number)
    return _checked_integer(descriptor, value)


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


# ---------------------------------------------------------------------------------------
# The default catalogue, as a table. '{side}' in a path or description expands to 'port'
# and 'stbd'. Symbols are the paper's (Altosole & Martelli 2017, PAPER_NOTES.md).
# ---------------------------------------------------------------------------------------


class _Row(NamedTuple):
    """One line of the table: a tag (or one per side) before expansion."""

    path: str
    data_type: DataType
    unit: str
    eu_range: tuple[float, float] | None
    description: str
    enum_strings: tuple[str, ...] | None = None


class _Section(NamedTuple):
    """Rows that share who writes them and who owns them."""

    access: Access
    owner: Owner
    rows: tuple[_Row, ...]


_LOGICS: Final = ("standard", "slam_start", "crash_stop")
_MODES: Final = ("cruising", "manoeuvring")
_PIDS: Final = ("S1", "S2", "S3")  # speed regulation, engine torque, shaft torque (eq. 1)

# Range reasoning (ours: the paper gives its results in % of maxima and no ship data):
# - shaft speed: a frigate's CPP shaft runs up to about 150-200 rpm and never reverses
#   (pitch reverses the thrust); +-300 rpm leaves room for overspeed and for a plant
#   variant with a reversing shaft.
# - pitch P/D at 0.7 R: a CPP runs from about -1.0 (full astern) to about 1.5 (full ahead);
#   +-2 holds every blade design.
# - torques: on the shaft (eq. 10, 2 pi Ip n' = QE + QP + Qf) 16 MW at 150 rpm is about
#   1000 kN m per shaft; +-3000 kN m is three times that, and the sign is free because a
#   windmilling propeller drives the shaft. The engine torque is read at the engine flange
#   (what the engine control reports and QE_lim is set on), far inside the same range.
# - thrust: about 700 kN per shaft at full speed and more in bollard or crash-stop
#   conditions; +-2000 kN.
# - engine speed: prime mover output speed, up to about 3600 rpm for a gas turbine's power
#   turbine (lower for diesels, shaft speed for electric motors); up to 6000 rpm, and down
#   to -500 rpm so that a model's undershoot near standstill is not refused.
# - engine power: up to 40 MW for the largest naval gas turbines on one shaft; 50 MW, and
#   -10 MW for an engine driven backwards by a windmilling propeller.
# - positions: +-1e7 m (10 000 km) around the start, more than a day at 30 kn.
_OPERATOR_ROWS: Final = (
    _Row(
        "op/lever",
        "Double",
        "%",
        (-100.0, 100.0),
        "Bridge lever L: -100 % full astern to +100 % full ahead (21 telegraph steps).",
    ),
    _Row("op/mode", "Int32", "1", None, "Propulsion mode: selects the combinator tables and ramps.", _MODES),
    _Row(
        "op/adaptive",
        "Boolean",
        "1",
        None,
        "Adaptive logics enabled: slam start and crash stop take over on their triggers.",
    ),
    # 35 deg: the usual hard-over helm angle (SOLAS II-1 reg. 29 tests 35 deg either side).
    _Row("op/rudder", "Double", "deg", (-35.0, 35.0), "Helm order: rudder angle commanded, positive to starboard."),
    # 0-60 rpm: the paper tunes delta_rpm by simulation and gives no value; a third of a
    # frigate's maximum shaft speed bounds every sensible tolerance.
    _Row(
        "op/tuning/delta_rpm",
        "Double",
        "rpm",
        (0.0, 60.0),
        "Slam start speed tolerance delta_rpm: pitch grows only while n_bar - n - delta_rpm < 0 (eq. 8).",
    ),
    # 0-250 rpm: the threshold lies between idle and maximum shaft speed (about 150-200 rpm).
    _Row(
        "op/tuning/n_th",
        "Double",
        "rpm",
        (0.0, 250.0),
        "Crash stop shaft speed threshold n_th: the pitch freezes and the engine idles while n > n_th.",
    ),
    # 0-0.5 P/D: a third of a full-ahead pitch; more would be a reversal, not a reduction.
    _Row(
        "op/tuning/delta_phi",
        "Double",
        "P/D",
        (0.0, 0.5),
        "Maximum pitch reduction delta_phi for shaft over-torque (eqs. 5-7).",
    ),
)

_CONTROLLER_ROWS: Final = (
    _Row(
        "ctrl/logic",
        "Int32",
        "1",
        None,
        "Ship-level summary of the shaftlines' active logics (the most severe one).",
        _LOGICS,
    ),
)

_CONTROLLER_SIDE_ROWS: Final = (
    _Row("ctrl/{side}/logic", "Int32", "1", None, "Active control logic of the {side} shaftline.", _LOGICS),
    _Row(
        "ctrl/{side}/engine_signal",
        "Double",
        "%",
        (0.0, 100.0),
        "Governor setpoint S = min(S1, S2, S3) of the {side} engine (eqs. 1-4).",
    ),
    _Row(
        "ctrl/{side}/pitch_command",
        "Double",
        "%",
        (-100.0, 100.0),
        "Pitch servo valve command of the {side} pitch change mechanism.",
    ),
    _Row(
        "ctrl/{side}/shaft_speed_setpoint",
        "Double",
        "rpm",
        (-300.0, 300.0),
        "Commanded shaft speed n_c of the {side} shaftline.",
    ),
    _Row(
        "ctrl/{side}/pitch_setpoint",
        "Double",
        "P/D",
        (-2.0, 2.0),
        "Pitch setpoint phi = phi_c - phi_r of the {side} propeller (P/D at 0.7 R).",
    ),
    _Row(
        "ctrl/{side}/pitch_reduction",
        "Double",
        "P/D",
        (0.0, 0.5),
        "Pitch reduction phi_r in [0, delta_phi] of the {side} propeller (eqs. 5-7).",
    ),
    _Row(
        "ctrl/{side}/selected_pid",
        "Int32",
        "1",
        None,
        "Governor PID that wins the min-select on the {side} shaftline: S1 speed, S2 engine torque, S3 shaft torque.",
        _PIDS,
    ),
    _Row(
        "ctrl/{side}/lever_ramped",
        "Double",
        "%",
        (-100.0, 100.0),
        "Lever signal after the ramps, input of the {side} combinator.",
    ),
)

_FIELD_SIDE_ROWS: Final = (
    _Row(
        "field/{side}/shaft_speed",
        "Double",
        "rpm",
        (-300.0, 300.0),
        "Shaft speed n of the {side} shaftline, positive ahead.",
    ),
    _Row(
        "field/{side}/pitch",
        "Double",
        "P/D",
        (-2.0, 2.0),
        "Measured pitch of the {side} propeller (P/D at 0.7 R), positive ahead.",
    ),
    _Row("field/{side}/engine_speed", "Double", "rpm", (-500.0, 6000.0), "Output speed of the {side} prime mover."),
    _Row(
        "field/{side}/engine_torque",
        "Double",
        "kN m",
        (-3000.0, 3000.0),
        "Engine brake torque QE of the {side} prime mover at its output flange (S2's feedback, against QE_lim).",
    ),
    _Row(
        "field/{side}/shaft_torque",
        "Double",
        "kN m",
        (-3000.0, 3000.0),
        "Shaft torque QS of the {side} shaftline (the S3 protection's feedback).",
    ),
    _Row(
        "field/{side}/thrust",
        "Double",
        "kN",
        (-2000.0, 2000.0),
        "Propeller thrust T of the {side} shaftline, positive pushing ahead.",
    ),
    _Row("field/{side}/engine_power", "Double", "kW", (-10000.0, 50000.0), "Brake power of the {side} prime mover."),
    _Row(
        "field/{side}/fuel_rack", "Double", "%", (0.0, 100.0), "Fuel rack (governor output) of the {side} prime mover."
    ),
    _Row(
        "field/{side}/governor_limit",
        "Boolean",
        "1",
        None,
        "The {side} governor is on a limit (torque or power limiter active).",
    ),
    _Row(
        "field/{side}/overspeed_trip",
        "Boolean",
        "1",
        None,
        "The {side} engine's overspeed protection has tripped (fuel cut off).",
    ),
    # 40 deg: a few degrees past the 35 deg helm limit, where the mechanical stops sit.
    _Row(
        "field/{side}/rudder_angle",
        "Double",
        "deg",
        (-40.0, 40.0),
        "Actual angle of the {side} rudder, positive to starboard.",
    ),
)

_FIELD_SHIP_ROWS: Final = (
    # -20..40 kn: a frigate tops out near 30 kn ahead and makes far less astern.
    _Row("field/ship/speed", "Double", "kn", (-20.0, 40.0), "Ship speed: surge speed u, positive ahead."),
    _Row("field/ship/heading", "Double", "deg", (0.0, 360.0), "Heading psi, clockwise from north, in [0, 360)."),
    # +-20 deg/s: ten times a frigate's steady turning rate at full speed.
    _Row("field/ship/yaw_rate", "Double", "deg/s", (-20.0, 20.0), "Yaw rate r, positive turning to starboard."),
    _Row("field/ship/x", "Double", "m", (-1.0e7, 1.0e7), "North position of the ship from its start point."),
    _Row("field/ship/y", "Double", "m", (-1.0e7, 1.0e7), "East position of the ship from its start point."),
    _Row(
        "field/ship/distance",
        "Double",
        "m",
        (-1.0e7, 1.0e7),
        "Head reach: distance run along the initial heading since the start of the run.",
    ),
)

# Times in ms: up to 60 s, far beyond any cycle (the bench runs 10-50 ms); counters are
# UInt32 with no EU range (about 500 days at 100 Hz before they wrap).
_PLANT_DIAG_ROWS: Final = (
    _Row("diag/plant/sim_time_s", "Double", "s", (0.0, 1.0e7), "Simulated time since the start of the run."),
    _Row("diag/plant/step_count", "UInt32", "1", None, "Physics steps taken since the start."),
    _Row("diag/plant/overruns", "UInt32", "1", None, "Steps that finished after their deadline."),
    _Row(
        "diag/plant/jitter_p50_ms",
        "Double",
        "ms",
        (0.0, 60000.0),
        "Median lateness of a step's start on its ideal time.",
    ),
    _Row("diag/plant/jitter_p99_ms", "Double", "ms", (0.0, 60000.0), "99th percentile lateness of a step's start."),
    _Row("diag/plant/jitter_max_ms", "Double", "ms", (0.0, 60000.0), "Largest lateness of a step's start."),
    _Row(
        "diag/plant/step_time_ms",
        "Double",
        "ms",
        (0.0, 1000.0),
        "Configured fixed physics step h (10 ms at the default 100 Hz).",
    ),
    _Row(
        "diag/plant/time_scale",
        "Double",
        "1",
        (0.0, 1000.0),
        "Simulated seconds per wall-clock second (1 = real time).",
    ),
)

_CONTROLLER_DIAG_ROWS: Final = (
    _Row("diag/ctrl/cycle_count", "UInt32", "1", None, "Control cycles run since the start."),
    _Row("diag/ctrl/overruns", "UInt32", "1", None, "Cycles that finished after their deadline."),
    _Row(
        "diag/ctrl/cycle_time_ms",
        "Double",
        "ms",
        (0.0, 1000.0),
        "Configured control cycle time (50 ms at the default 20 Hz).",
    ),
    _Row("diag/ctrl/exec_time_ms", "Double", "ms", (0.0, 60000.0), "Execution time of the last control cycle."),
    _Row("diag/ctrl/jitter_p99_ms", "Double", "ms", (0.0, 60000.0), "99th percentile lateness of a cycle's start."),
    # 1e7 ms (about 3 h): the age keeps growing while the plant is away.
    _Row("diag/ctrl/field_age_ms", "Double", "ms", (0.0, 1.0e7), "Age of the newest field value the last cycle used."),
    _Row(
        "diag/ctrl/plant_alive",
        "Boolean",
        "1",
        None,
        "The plant's liveliness token is present and its field values are fresh.",
    ),
    _Row("diag/ctrl/write_rejects", "UInt32", "1", None, "Writes rejected since the start (any client)."),
)


def _per_side(rows: tuple[_Row, ...]) -> tuple[_Row, ...]:
    """The rows expanded for each shaftline, all of port's then all of starboard's."""
    return tuple(
        row._replace(path=row.path.format(side=side), description=row.description.format(side=side))
        for side in SIDES
        for row in rows
    )


_TABLE: Final = (
    _Section("operator", "controller", _OPERATOR_ROWS),
    _Section("none", "controller", _CONTROLLER_ROWS + _per_side(_CONTROLLER_SIDE_ROWS)),
    _Section("plant", "plant", _per_side(_FIELD_SIDE_ROWS) + _FIELD_SHIP_ROWS),
    _Section("plant", "plant", _PLANT_DIAG_ROWS),
    _Section("none", "controller", _CONTROLLER_DIAG_ROWS),
)


def default_catalogue() -> Catalogue:
    """The bench's catalogue: operator inputs, controller outputs, field I/O, diagnostics."""
    return Catalogue(
        TagDescriptor(
            path=row.path,
            data_type=row.data_type,
            access=section.access,
            unit=row.unit,
            eu_range=row.eu_range,
            description=row.description,
            owner=section.owner,
            enum_strings=row.enum_strings,
        )
        for section in _TABLE
        for row in section.rows
    )
