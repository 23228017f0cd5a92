"""The map of an FMU plant: which FMU input takes which command, which FMU output feeds which field tag.

A TOML file, validated by pydantic, then checked against the tag catalogue and the FMU's
model description (``check_map``)::

    step_s = 0.01                       # optional: the communication step (s); default the FMU's
                                        # DefaultExperiment stepSize, else the ship file's plant.step
    stop_s = 3600.0                     # optional: the stop time (s) the FMU is told; default none

    [[input]]                           # FMU input = tag value * scale + offset
    tag = "ctrl/port/engine_signal"     # a command: ctrl/<side>/engine_signal|pitch_command, op/rudder
    unit = "%"                          # optional: must be the tag's catalogue unit
    variable = "Float64_continuous_input"
    scale = 1.0
    offset = 0.0

    [[output]]                          # tag value = FMU output * scale + offset
    variable = "Float64_continuous_output"
    tag = "field/port/shaft_speed"      # a field/* tag the plant writes
    unit = "rpm"
    scale = 1.0

    [parameters]                        # FMU parameters set before initialisation (start values)
    Float64_fixed_parameter = 1.0

A numeric field tag takes a Real (FMI 3: Float64) output, a flag tag
(``governor_limit``, ``overspeed_trip``) a Boolean one; inputs are Real. Field tags the map
leaves out are not written (they stay BadWaitingForInitialData on the server).

Pure: no FMU is loaded here, only its model description read (``fmpy.read_model_description``).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from client_plant._runner_io import COMMAND_TAGS, FIELD_NUMERIC, FieldMap
from protocol.tag_table import default_catalogue
from runtime.errors import UserError, describe_validation_error

__all__ = ["COMMAND_TAGS", "FmuMap", "MapInput", "MapOutput", "check_map", "load_map"]

_REAL_TYPES = frozenset({"Real", "Float64"})  # FMI 2 Real, FMI 3 Float64 (no Float32: read as Float64 it would not be)


class _Entry(BaseModel):
    """One connection between a tag and an FMU variable, with its scaling."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    tag: str = Field(description="The bench tag's path (no unit).")
    variable: str = Field(min_length=1, description="The FMU variable's name (no unit).")
    unit: str | None = Field(default=None, description="The tag's unit, checked against the catalogue (no unit).")
    scale: float = Field(default=1.0, allow_inf_nan=False, description="Gain of the conversion (1).")
    offset: float = Field(default=0.0, allow_inf_nan=False, description="Offset of the conversion, in the target's unit.")


class MapInput(_Entry):
    """An FMU input fed by a command: FMU value = tag value * scale + offset."""


class MapOutput(_Entry):
    """A field tag fed by an FMU output: tag value = FMU value * scale + offset."""


class FmuMap(BaseModel):
    """The whole map: inputs, outputs, parameters and an optional communication step."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)
    step_s: float | None = Field(default=None, gt=0.0, le=0.05, description="Communication step (s); None: the FMU's or the ship's.")
    stop_s: float | None = Field(default=None, gt=0.0, description="The FMU's stop time (s), told at its set-up; None: open-ended.")
    inputs: tuple[MapInput, ...] = Field(default=(), alias="input", description="FMU inputs from commands.")
    outputs: tuple[MapOutput, ...] = Field(default=(), alias="output", min_length=1, description="Field tags from FMU outputs.")
    parameters: dict[str, float | bool | int] = Field(default_factory=dict, description="FMU start values (the variable's unit).")


def load_map(path: Path) -> FmuMap:
    """The map file at ``path``, validated.

    Raises:
        UserError: missing, not TOML or not a valid map (one line).
    """
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise UserError(f"map {path}: cannot read: {error.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise UserError(f"map {path}: not TOML: {error}") from None
    try:
        return FmuMap.model_validate(data)
    except ValidationError as error:
        raise UserError(f"map {path}: {describe_validation_error(error)}") from None


def check_map(fmu_map: FmuMap, variables: dict[str, Any], where: str) -> None:
    """Check every tag against the catalogue and every variable against the FMU's ``variables`` (by name).

    Args:
        fmu_map: the validated map.
        variables: the FMU's model variables by name (fmpy ``ScalarVariable``: type, causality).
        where: the map's name for the message.

    Raises:
        UserError: the first unknown tag or variable, wrong causality, type or unit, or a tag mapped twice.
    """
    catalogue = default_catalogue()
    fields = FieldMap.from_catalogue(catalogue)
    for i, entry in enumerate(fmu_map.inputs, 1):
        name = f"map {where}: input {i} ({entry.tag} -> {entry.variable})"
        if entry.tag not in COMMAND_TAGS:
            raise UserError(f"{name}: {entry.tag!r} is not a command tag; one of {', '.join(COMMAND_TAGS)}")
        _check_variable(name, entry.variable, variables, "input", _REAL_TYPES)
        _check_unit(name, entry, catalogue[entry.tag].unit)
    seen: set[str] = set()
    for i, entry in enumerate(fmu_map.outputs, 1):
        name = f"map {where}: output {i} ({entry.variable} -> {entry.tag})"
        if entry.tag not in fields.paths:
            raise UserError(f"{name}: {entry.tag!r} is not a field tag of the plant (hil-bench tags 'field/**')")
        if entry.tag in seen:
            raise UserError(f"{name}: {entry.tag!r} is fed twice")
        seen.add(entry.tag)
        flag = fields.paths.index(entry.tag) >= FIELD_NUMERIC
        _check_variable(name, entry.variable, variables, "output", {"Boolean"} if flag else _REAL_TYPES)
        _check_unit(name, entry, catalogue[entry.tag].unit)
    for variable, value in fmu_map.parameters.items():
        name = f"map {where}: parameter {variable!r}"
        _check_variable(name, variable, variables, "parameter", _REAL_TYPES | {"Integer", "Int32", "Boolean"})
        if isinstance(value, float) and not math.isfinite(value):
            raise UserError(f"{name}: {value} is not a finite number")


def _check_variable(name: str, variable: str, variables: dict[str, Any], causality: str, types: frozenset[str] | set[str]) -> None:
    """One variable's existence, causality and type; a UserError naming the mismatch."""
    found = variables.get(variable)
    if found is None:
        raise UserError(f"{name}: the FMU has no variable {variable!r}")
    if found.causality != causality:
        raise UserError(f"{name}: {variable!r} has causality {found.causality!r}, expected {causality}")
    if found.type not in types:
        raise UserError(f"{name}: {variable!r} is of type {found.type}, expected {' or '.join(sorted(types))}")


def _check_unit(name: str, entry: _Entry, unit: str) -> None:
    """The entry's unit, if given, is the tag's."""
    if entry.unit is not None and entry.unit != unit:
        raise UserError(f"{name}: unit {entry.unit!r} given, but {entry.tag} is in {unit!r}")
