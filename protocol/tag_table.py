"""The bench's tags, as a table: operator inputs, controller outputs, field I/O, diagnostics.

Each row names a tag (or one per shaftline, ``{side}`` expanding to port and stbd), its data
type, engineering unit, EU range and description; a section gives its rows' access and owner.
:func:`default_catalogue` builds the ``protocol.catalogue.Catalogue`` of them. Symbols are the
paper's (Altosole & Martelli 2017, PAPER_NOTES.md).
"""

from __future__ import annotations

from typing import Final, NamedTuple

from protocol.catalogue import SIDES, Access, Catalogue, DataType, Owner, TagDescriptor

__all__ = ["OPERATOR_TAGS", "PLANT_COMMANDS", "default_catalogue"]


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
# UInt32 with no EU range, stopping at UINT32_MAX (about 500 days at 100 Hz).
_PLANT_DIAG_ROWS: Final = (
    _Row("diag/plant/sim_time_s", "Double", "s", (0.0, 1.0e7), "Simulated time since the start of the run."),
    _Row("diag/plant/step_count", "UInt32", "1", None, "Physics steps taken since the start."),
    _Row(
        "diag/plant/command_seq",
        "UInt32",
        "1",
        None,
        "Controller cycle (the seq of its ctrl/* values) whose commands this step held; 0 before the first.",
    ),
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
    _Row(
        "diag/ctrl/writes_dropped",
        "UInt32",
        "1",
        None,
        "Cyclic writes dropped unjudged since the start: older puts on a tag superseded by a newer one, or puts "
        "on no tag, left over when a cycle's write budget ran out (a flood).",
    ),
    _Row(
        "diag/ctrl/ship",
        "String",
        "1",
        None,
        "Ship file the controller runs: its name and the hash of its content (ships.ship_identity).",
    ),
)


def _per_side(rows: tuple[_Row, ...]) -> tuple[_Row, ...]:
    """The rows expanded for each shaftline, all of port's then all of starboard's."""
    return tuple(
        row._replace(path=row.path.format(side=side), description=row.description.format(side=side))
        for side in SIDES
        for row in rows
    )


OPERATOR_TAGS: Final = tuple(row.path for row in _OPERATOR_ROWS)
"""The bridge's orders, every operator tag (op/*), in catalogue order."""
PLANT_COMMANDS: Final = tuple(f"ctrl/{side}/{name}" for side in SIDES for name in ("engine_signal", "pitch_command"))
"""The controller's outputs the plant is driven by (the helm order op/rudder aside): each side's engine signal and pitch command."""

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
