"""The automation section of a ship file: every tuning parameter of the paper's controller.

``AutomationConfig`` is the validated ``[automation]`` section (pydantic, ``extra="forbid"``,
frozen). Engineering units are used where the paper and the ship file use them (shaft speed
in rpm, lever in %, lever ramps in %/s, delta_rpm and n_th in rpm) and are converted to SI
once, when the controller's parameters are built (``server_controller.shaftline``).

The offline ``--set KEY=VALUE`` option names a parameter as ``tuning_parameter_names`` does and
sets it with ``set_by_dotted_name`` (``ParameterNameError``, ``ParameterValueError``);
``parameter_count`` counts the numbers each scheme needs tuned (paper sections 3 and 5).
"""

from __future__ import annotations

import difflib
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field, ValidationError, ValidationInfo, field_validator, model_validator

from protocol.errors import plain_reason
from runtime.section import Section
from ships import read_ship_data

__all__ = [
    "AutomationConfig",
    "CombinatorConfig",
    "CombinatorTableConfig",
    "CrashStopConfig",
    "LimitsConfig",
    "ParameterCount",
    "ParameterNameError",
    "ParameterValueError",
    "PitchReductionConfig",
    "PitchServoConfig",
    "RampsConfig",
    "SlamStartConfig",
    "SpeedRegulationConfig",
    "TorqueProtectionConfig",
    "load_automation_config",
    "parameter_count",
    "set_by_dotted_name",
    "tuning_parameter_names",
]

N_LEVER_STEPS = 21  # telegraph: zero thrust, 10 ahead, 10 astern (paper section 3)
N_RPM_SLOPES = 10  # per direction, one per lever-magnitude step interval (paper section 3)
N_PITCH_SLOPES = 20  # one per lever step interval (paper section 3)

Tuning = Literal["standard", "adaptive", "adaptive_primary"]


def _tag(kind: Tuning) -> dict[str, Any]:
    """Schema tag saying which scheme's tuning effort a field belongs to (for ``parameter_count``)."""
    return {"tuning": kind}


def _gain(description: str, kind: Tuning) -> Any:
    """A PID gain field: non-negative, tagged with the scheme whose tuning effort it is (``_tag``)."""
    return Field(ge=0.0, description=description, json_schema_extra=_tag(kind))


_TRACKING = (
    "back-calculation gain kaw tracking the output actually applied (1/s); omitted: Ki/Kp, i.e. a "
    "tracking time constant equal to Ti, for which back-calculation is the external reset feedback "
    "of override control and a losing or saturated PID takes over exactly when its error crosses zero"
)


class CombinatorTableConfig(Section):
    """One combinator law: shaft speed and pitch at the 21 lever steps -100, -90, ..., +100 %."""

    shaft_speed_rpm: tuple[float, ...] = Field(
        description="commanded shaft speed n_c at each lever step, -100 % ... +100 %, 21 values (rpm at the propeller)",
        json_schema_extra=_tag("standard"),
    )
    pitch_ratio: tuple[float, ...] = Field(
        description="commanded pitch phi_c at each lever step, -100 % ... +100 %, 21 values (P/D at 0.7R, -)",
        json_schema_extra=_tag("standard"),
    )

    @field_validator("shaft_speed_rpm", "pitch_ratio")
    @classmethod
    def _length(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        """Exactly one value per telegraph step."""
        if len(v) != N_LEVER_STEPS:
            raise ValueError(
                f"needs exactly {N_LEVER_STEPS} values (lever -100 % ... +100 % in steps of 10 %), got {len(v)}"
            )
        return v

    @field_validator("shaft_speed_rpm")
    @classmethod
    def _speed_shape(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        """Shaft speed positive, not rising toward zero thrust: non-increasing astern, non-decreasing ahead."""
        if min(v) <= 0.0:
            raise ValueError("shaft speeds must be positive (a CPP shaft keeps turning ahead at zero thrust)")
        astern, ahead = v[:11], v[10:]
        if any(b > a for a, b in pairwise(astern)) or any(b < a for a, b in pairwise(ahead)):
            raise ValueError("shaft speed must not increase from -100 % to 0 % nor decrease from 0 % to +100 %")
        return v

    @field_validator("pitch_ratio")
    @classmethod
    def _pitch_shape(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        """Pitch non-decreasing with the lever, astern at -100 % and ahead at +100 %."""
        if any(b < a for a, b in pairwise(v)):
            raise ValueError("pitch must be non-decreasing from -100 % to +100 %")
        if not v[0] < 0.0 < v[-1]:
            raise ValueError("pitch must be astern (< 0) at -100 % and ahead (> 0) at +100 %")
        return v


class CombinatorConfig(Section):
    """Combinator laws of both propulsion modes and the bumpless mode-change rates."""

    cruising: CombinatorTableConfig = Field(description="combinator law of the cruising mode (rpm, P/D)")
    manoeuvring: CombinatorTableConfig = Field(description="combinator law of the manoeuvring mode (rpm, P/D)")
    transfer_rate_rpm_per_s: float = Field(
        gt=0.0,
        description="rate of n_c from the old table to the new one after a mode change or a hand-back (rpm/s)",
    )
    transfer_rate_pitch_per_s: float = Field(
        gt=0.0,
        description="rate of phi_c from the old table to the new one after a mode change or a hand-back (P/D per s)",
    )


class RampsConfig(Section):
    """The lever ramps ahead of the combinator (paper Fig. 1), slopes in lever % per second."""

    rpm_acceleration_pct_per_s: tuple[float, ...] = Field(
        description="rpm channel, lever moving away from zero: slope per |lever| interval 0-10, ..., 90-100 % (%/s)",
        json_schema_extra=_tag("standard"),
    )
    rpm_deceleration_pct_per_s: tuple[float, ...] = Field(
        description="rpm channel, lever moving toward zero: slope per |lever| interval 0-10, ..., 90-100 % (%/s)",
        json_schema_extra=_tag("standard"),
    )
    pitch_pct_per_s: tuple[float, ...] = Field(
        description="pitch channel, both directions: slope per lever interval -100..-90, ..., +90..+100 % (%/s)",
        json_schema_extra=_tag("standard"),
    )

    @field_validator("rpm_acceleration_pct_per_s", "rpm_deceleration_pct_per_s", "pitch_pct_per_s")
    @classmethod
    def _slopes(cls, v: tuple[float, ...], info: ValidationInfo) -> tuple[float, ...]:
        """Ten positive slopes per rpm channel, twenty for the pitch channel."""
        n = N_PITCH_SLOPES if info.field_name == "pitch_pct_per_s" else N_RPM_SLOPES
        if len(v) != n:
            raise ValueError(f"needs exactly {n} slopes, got {len(v)}")
        if min(v) <= 0.0:
            raise ValueError("slopes must be positive")
        return v


class SpeedRegulationConfig(Section):
    """S1, shaft speed regulation (eq. 2, e1 = n_c - n), and its optional feedforward (ours)."""

    kp: float = _gain("proportional gain Kp (governor signal per rev/s of shaft speed error, 1/(rev/s))", "standard")
    ki: float = _gain("integral gain Ki (1/(rev/s s))", "standard")
    kd: float = _gain("derivative gain Kd, on the measured shaft speed (s/(rev/s))", "standard")
    derivative_filter_s: float = Field(ge=0.0, description="time constant of the derivative filter (s)")
    tracking_gain_per_s: float | None = Field(default=None, ge=0.0, description=_TRACKING)
    feedforward: bool = Field(
        description=(
            "add S_ff = (n_c gear - n_idle) / (n_rated - n_idle), the steady governor signal for n_c, to the PID "
            "(ours; false = the paper's pure PID) (dimensionless switch)"
        )
    )
    gear_ratio: float = Field(gt=0.0, description="reduction gear ratio, engine speed / shaft speed (dimensionless)")
    engine_idle_rpm: float = Field(gt=0.0, description="engine speed at governor signal S = 0 (rpm at the engine)")
    engine_rated_rpm: float = Field(gt=0.0, description="engine speed at governor signal S = 1 (rpm at the engine)")

    @model_validator(mode="after")
    def _speeds(self) -> SpeedRegulationConfig:
        """Idle below rated."""
        if not self.engine_idle_rpm < self.engine_rated_rpm:
            raise ValueError("engine_idle_rpm must be below engine_rated_rpm")
        return self


class TorqueProtectionConfig(Section):
    """A governor torque protection PID (S2: e2 = QE_lim - QE, eq. 3; S3: e3 = QS_lim - QS, eq. 4)."""

    kp: float = _gain("proportional gain Kp (governor signal per N m of torque error, 1/(N m))", "standard")
    ki: float = _gain("integral gain Ki (1/(N m s))", "standard")
    kd: float = _gain("derivative gain Kd, on the measured torque (s/(N m))", "standard")
    derivative_filter_s: float = Field(ge=0.0, description="time constant of the derivative filter (s)")
    tracking_gain_per_s: float | None = Field(default=None, ge=0.0, description=_TRACKING)


class PitchReductionConfig(Section):
    """Pitch reduction for shaft over-torque (eqs. 5-7): PID on QS - QS_lim, output in [0, delta_phi]."""

    kp: float = _gain("proportional gain Kp (P/D per N m of shaft over-torque, 1/(N m))", "standard")
    ki: float = _gain("integral gain Ki (P/D per N m s, 1/(N m s))", "standard")
    kd: float = _gain("derivative gain Kd, on the measured shaft torque (P/D s per N m, s/(N m))", "standard")
    derivative_filter_s: float = Field(ge=0.0, description="time constant of the derivative filter (s)")
    tracking_gain_per_s: float | None = Field(default=None, ge=0.0, description=_TRACKING)
    delta_phi: float = Field(gt=0.0, description="largest pitch reduction delta_phi (P/D, dimensionless)")


class LimitsConfig(Section):
    """Machinery limits the controller protects (and the thrust limit the KPIs refer to)."""

    engine_torque_limit_nm: float = Field(
        gt=0.0, description="QE_lim, maximum continuous engine torque (N m at the engine)"
    )
    shaft_torque_limit_nm: float = Field(
        gt=0.0, description="QS_lim, maximum shaftline torque (N m at the propeller shaft)"
    )
    thrust_bearing_limit_n: float = Field(
        gt=0.0, description="thrust-bearing limit, the 100 % of the thrust KPIs; not used for control (N)"
    )


class PitchServoConfig(Section):
    """Pitch servo loop: proportional valve command with a dead band."""

    gain_per_pitch_ratio: float = Field(
        gt=0.0, description="valve opening per P/D of pitch error (1/(P/D), dimensionless)"
    )
    dead_band_pitch_ratio: float = Field(
        ge=0.0, description="pitch error below which the valve stays shut (P/D, dimensionless)"
    )


class SlamStartConfig(Section):
    """Slam start adaptive logic (paper 3.1, Figs. 3-4, eq. 8)."""

    trigger_below_pct: float = Field(
        gt=-100.0,
        lt=100.0,
        description="the lever must come from a value strictly below this to trigger (lever %, paper: 70)",
    )
    trigger_window_s: float = Field(
        ge=0.0,
        description="'suddenly': +100 % reached at most this long after the last lever sample below the threshold, "
        "0 = within one cycle (s)",
    )
    delta_rpm: float = Field(
        gt=0.0,
        description="speed tolerance delta_rpm of eq. 8 (rpm at the propeller)",
        json_schema_extra=_tag("adaptive_primary"),
    )
    rpm_ramp_rpm_per_s: float = Field(
        gt=0.0,
        description="slope of the rpm setpoint ramp n_bar(t) to its maximum (rpm/s)",
        json_schema_extra=_tag("adaptive"),
    )
    kp: float = _gain("proportional gain of the pitch-increment PID (P/D per rev/s, s/rev)", "adaptive")
    ki: float = _gain("integral gain of the pitch-increment PID (P/D per rev/s per s, 1/rev)", "adaptive")
    kd: float = _gain("derivative gain of the pitch-increment PID (P/D s per rev/s, s^2/rev)", "adaptive")


class CrashStopConfig(Section):
    """Crash stop adaptive logic (paper 3.2, Figs. 7-8)."""

    trigger_above_pct: float = Field(
        gt=-100.0,
        lt=100.0,
        description="the lever must come from a value strictly above this to trigger (lever %, paper: 20)",
    )
    trigger_window_s: float = Field(
        ge=0.0,
        description="-100 % reached at most this long after the last lever sample above the threshold, "
        "0 = within one cycle (s)",
    )
    threshold_rpm: float = Field(
        gt=0.0,
        description="shaft speed threshold n_th (rpm at the propeller)",
        json_schema_extra=_tag("adaptive_primary"),
    )
    idle_band_rpm: float = Field(
        default=0.0,
        ge=0.0,
        description="hysteresis of the idle switch: once idling above n_th, the engine idles until the shaft "
        "falls below n_th minus this (rpm at the propeller; 0: the paper's bare switch)",
    )
    kp: float = _gain("proportional gain of the pitch PID on n - n_th (P/D per rev/s, s/rev)", "adaptive")
    ki: float = _gain("integral gain of the pitch PID on n - n_th (P/D per rev/s per s, 1/rev)", "adaptive")
    kd: float = _gain("derivative gain of the pitch PID on n - n_th (P/D s per rev/s, s^2/rev)", "adaptive")


class AutomationConfig(Section):
    """The ``[automation]`` section: the propulsion controller of one ship (both shaftlines)."""

    cycle_time_s: float = Field(default=0.05, gt=0.0, le=1.0, description="controller cycle time dt (s)")
    adaptive: bool = Field(
        default=True,
        description="enable the slam-start and crash-stop logics; false = the paper's standard scheme (switch)",
    )
    zero_thrust_pitch_ratio: float = Field(
        description="phi_0, zero-thrust pitch where the adaptive logics hand over to or from the combinator (P/D, -)",
        json_schema_extra=_tag("adaptive"),
    )
    combinator: CombinatorConfig = Field(description="combinator laws of both modes (rpm, P/D)")
    ramps: RampsConfig = Field(description="lever ramps (%/s)")
    speed_regulation: SpeedRegulationConfig = Field(description="S1, shaft speed PID (governor signal per rev/s)")
    engine_torque_protection: TorqueProtectionConfig = Field(
        description="S2, engine torque PID (governor signal per N m)"
    )
    shaft_torque_protection: TorqueProtectionConfig = Field(
        description="S3, shaft torque PID (governor signal per N m)"
    )
    pitch_reduction: PitchReductionConfig = Field(description="pitch reduction PID (P/D per N m)")
    limits: LimitsConfig = Field(description="torque and thrust limits (N m, N)")
    pitch_servo: PitchServoConfig = Field(description="pitch servo law (valve opening per P/D)")
    slam_start: SlamStartConfig = Field(description="slam start logic (rpm, P/D)")
    crash_stop: CrashStopConfig = Field(description="crash stop logic (rpm, P/D)")

    @model_validator(mode="after")
    def _consistent(self) -> AutomationConfig:
        """Cross-section checks: tables above idle, phi_0 inside the pitch range, delta_phi small."""
        sr = self.speed_regulation
        idle_shaft_rpm = sr.engine_idle_rpm / sr.gear_ratio
        rated_shaft_rpm = sr.engine_rated_rpm / sr.gear_ratio
        for name in ("cruising", "manoeuvring"):
            table: CombinatorTableConfig = getattr(self.combinator, name)
            # The governor cannot hold less than idle nor more than rated speed: such a table
            # point would only saturate S1.
            speeds = table.shaft_speed_rpm
            if min(speeds) < idle_shaft_rpm * (1.0 - 1e-9) or max(speeds) > rated_shaft_rpm * (1.0 + 1e-9):
                raise ValueError(
                    f"combinator.{name}.shaft_speed_rpm must lie within the governor range "
                    f"{idle_shaft_rpm:.1f}-{rated_shaft_rpm:.1f} rpm (engine idle/rated over the gear ratio)"
                )
            if not table.pitch_ratio[0] < self.zero_thrust_pitch_ratio < table.pitch_ratio[-1]:
                raise ValueError(
                    f"zero_thrust_pitch_ratio must lie between the -100 % and +100 % pitch of combinator.{name}"
                )
            if not self.pitch_reduction.delta_phi < table.pitch_ratio[-1]:
                raise ValueError(
                    f"pitch_reduction.delta_phi must be smaller than the full-ahead pitch of combinator.{name}"
                )
        return self


# ----------------------------------------------------------------------------- loading


def load_automation_config(path: str | Path | None = None) -> AutomationConfig:
    """Read and validate the ``[automation]`` section of a ship file (TOML, its ``base`` chain merged).

    Raises:
        ShipFileError: the file cannot be read; ParameterNameError: no [automation] section;
        ValidationError: the section is invalid.
    """
    path, data = read_ship_data(path)
    if "automation" not in data:
        raise ParameterNameError("automation", "missing section [automation]")
    return AutomationConfig.model_validate(data["automation"])


# ---------------------------------------------------------------------- dotted names


class ParameterNameError(KeyError):
    """A dotted parameter name that the automation config does not have."""

    def __init__(self, key: str, message: str) -> None:
        """Record the offending ``key`` and a readable message."""
        super().__init__(key)
        self.key = key
        self.message = message

    def __str__(self) -> str:
        """The message (KeyError would show only the quoted key)."""
        return self.message


class ParameterValueError(ValueError):
    """A value that the automation config rejects for a given dotted name."""

    def __init__(self, key: str, message: str) -> None:
        """Record the offending ``key`` and a readable message."""
        super().__init__(message)
        self.key = key


def _leaves(data: Any, prefix: str) -> list[str]:
    """Dotted names of every scalar inside ``data`` (list and tuple items as ``name.i``)."""
    if isinstance(data, Mapping):
        return [name for k, v in data.items() for name in _leaves(v, f"{prefix}{k}.")]
    if isinstance(data, (list, tuple)):
        return [name for i, v in enumerate(data) for name in _leaves(v, f"{prefix}{i}.")]
    return [prefix[:-1]]


def tuning_parameter_names(config: AutomationConfig) -> list[str]:
    """Every settable dotted name of ``config``, e.g. ``slam_start.delta_rpm``, ``ramps.pitch_pct_per_s.7``.

    A whole list can also be set by its own name (``ramps.pitch_pct_per_s``) with a list value.
    """
    return _leaves(config.model_dump(), "")


def set_by_dotted_name(config: AutomationConfig, key: str, value: Any) -> AutomationConfig:
    """A new config with ``key`` (dotted name, list items by index) set to ``value``, re-validated.

    Values are validated as the ship file's are (a string such as ``"1.5"`` is accepted for a
    number), and the whole config is checked again, so cross-section rules hold.

    Raises:
        ParameterNameError: ``key`` is not a parameter (the message suggests close names).
        ParameterValueError: ``value`` is rejected; the message names ``key`` and the reason.
    """
    names = tuning_parameter_names(config)
    lists = {head for head, _, tail in (name.rpartition(".") for name in names) if tail.isdigit()}  # settable whole
    if key not in {*names, *lists}:
        close = difflib.get_close_matches(key, names, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ParameterNameError(key, f"unknown automation parameter '{key}'{hint}")
    data = config.model_dump(mode="json")  # a fresh copy, tuples as lists: items can be assigned
    *path, last = key.split(".")
    node: Any = data
    for part in path:
        node = node[int(part)] if isinstance(node, list) else node[part]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = list(value) if isinstance(value, tuple) else value
    try:
        return AutomationConfig.model_validate(data)
    except ValidationError as exc:
        reasons = "; ".join(_reason(err, key) for err in exc.errors())
        raise ParameterValueError(key, f"invalid value {value!r} for automation parameter '{key}': {reasons}") from exc


def _reason(detail: Any, key: str) -> str:
    """Why a --set value was refused, naming the field only where it is not the parameter set."""
    where = ".".join(str(part) for part in detail["loc"])
    return plain_reason(detail) if where in ("", key) else f"{where}: {plain_reason(detail)}"


# ------------------------------------------------------------------ parameter count


@dataclass(frozen=True)
class ParameterCount:
    """How many numbers each scheme asks the automation designer to estimate (paper 3 and 5).

    ``standard`` counts the combinator points of every mode, the ramp slopes and the Kp, Ki,
    Kd of S1, S2, S3 and of the pitch reduction, as held by the config. ``adaptive`` counts
    what the adaptive logics add in their place (delta_rpm, n_th, phi_0, the n_bar slope and
    the gains of their two pitch PIDs); ``adaptive_primary`` only delta_rpm and n_th, the one
    parameter per manoeuvre that the paper tunes. ``reduction`` = 1 - adaptive / standard.
    """

    combinator_points: int
    ramp_slopes: int
    pid_gains: int
    standard: int
    adaptive: int
    adaptive_primary: int
    reduction: float


def _count_tagged(values: BaseModel) -> Counter[str]:
    """Count the tagged numbers per tuning kind, and the standard ones per group."""
    counts: Counter[str] = Counter()
    for name, info in type(values).model_fields.items():
        value = getattr(values, name)
        if isinstance(value, BaseModel):
            counts.update(_count_tagged(value))
            continue
        extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
        kind = extra.get("tuning")
        if kind is None:
            continue
        n = len(value) if isinstance(value, tuple) else 1
        counts[str(kind)] += n
        if kind == "standard":
            group = {CombinatorTableConfig: "combinator", RampsConfig: "ramps"}.get(type(values), "gains")
            counts[f"standard:{group}"] += n
    return counts


def parameter_count(config: AutomationConfig) -> ParameterCount:
    """Count the standard scheme's and the adaptive logic's tuning parameters from ``config``'s fields."""
    c = _count_tagged(config)
    standard, adaptive = c["standard"], c["adaptive"] + c["adaptive_primary"]
    return ParameterCount(
        combinator_points=c["standard:combinator"],
        ramp_slopes=c["standard:ramps"],
        pid_gains=c["standard:gains"],
        standard=standard,
        adaptive=adaptive,
        adaptive_primary=c["adaptive_primary"],
        reduction=1.0 - adaptive / standard if standard else 0.0,
    )
