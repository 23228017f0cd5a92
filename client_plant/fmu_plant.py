"""A co-simulation FMU (FMI 2.0 or 3.0, through fmpy) as the real-time plant's model.

``FmuStepper`` has the interface of ``client_plant.stepper.PlantStepper`` (``state.time``,
``step_fields``): each plant step it sets the mapped FMU inputs from the commands held, reads
the mapped outputs (the outputs at the step's start, as the built-in plant reports them) and
advances the FMU by one communication step, the plant's step. The map (``client_plant.fmu_map``)
says which variable is which tag; field tags it leaves out come back NaN, which the runner does
not write. A step whose status is Error or Fatal raises ``PlantStepError`` naming the call.

Everything wrong with the FMU is found in ``open_fmu``, before the plant goes on the network:
not an FMU, no co-simulation interface, no binary for this platform, a map that does not fit.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import tempfile
import weakref
from pathlib import Path
from typing import Any, NamedTuple

import fmpy
from fmpy.fmi1 import FMICallException
from fmpy.model_description import ModelDescription

from client_plant._runner_io import FIELD_NUMERIC, FieldMap
from client_plant.fmu_map import FmuMap, check_map, load_map
from client_plant.plant import PlantInputs
from client_plant.stepper import PlantStepError
from protocol.datavalue import Scalar
from runtime.errors import UserError

__all__ = ["FmuState", "FmuStepper", "check_fmu", "input_tag_values", "open_fmu", "read_fmu"]


class FmuState(NamedTuple):
    """What the runner reads of an FMU plant's state: its time."""

    time: float  # communication point now (s)


def read_fmu(path: Path) -> ModelDescription:
    """The model description of a co-simulation FMU this host can run.

    Raises:
        UserError: not a readable FMU, not FMI 2.0/3.0, no co-simulation, no binary for this platform.
    """
    name = f"fmu {path}"
    if not path.is_file():
        raise UserError(f"{name}: no such file")
    try:
        description = fmpy.read_model_description(str(path))
        platforms = fmpy.supported_platforms(str(path))
    except Exception as error:  # noqa: BLE001  fmpy raises bare Exception (a bad XML) beside BadZipFile, OSError, KeyError
        raise UserError(f"{name}: not an FMU ({_first_line(error)})") from None
    if description.fmiVersion not in ("2.0", "3.0"):
        raise UserError(f"{name}: FMI {description.fmiVersion}; the bench runs FMI 2.0 and 3.0 co-simulation FMUs")
    if description.coSimulation is None:
        raise UserError(f"{name}: no co-simulation interface (model exchange only); the bench steps co-simulation FMUs")
    here = fmpy.platform  # fmpy names FMI 3's platform tuples (x86_64-linux) as FMI 2's (linux64)
    if here not in platforms:
        shipped = ", ".join(p for p in platforms if p not in ("c-code",)) or "none"
        raise UserError(f"{name}: no binary for this platform ({here}); it has: {shipped}")
    return description


class FmuStepper:
    """A co-simulation FMU stepped by its communication step, inputs and outputs through a map."""

    def __init__(self, path: Path, description: ModelDescription, fmu_map: FmuMap, step: float) -> None:
        """Extract, instantiate and initialise the FMU at time 0 with the map's parameters."""
        self.step_size = step  # the communication step (s)
        self._name = path.name
        self._v3 = description.fmiVersion == "3.0"
        variables = {v.name: v for v in description.modelVariables}
        self._inputs = [(e.tag, variables[e.variable].valueReference, e.scale, e.offset) for e in fmu_map.inputs]
        self._outputs = [(e.tag, variables[e.variable].valueReference, e.scale, e.offset, variables[e.variable].type) for e in fmu_map.outputs]
        self._names = {variables[e.variable].valueReference: f"{e.variable} ({e.tag})" for e in fmu_map.outputs}
        self._last: dict[int, float] = {}  # the mapped real outputs last read, by value reference
        self._real_refs = [ref for _, ref, _, _, kind in self._outputs if kind != "Boolean"]
        self._flag_refs = [ref for _, ref, _, _, kind in self._outputs if kind == "Boolean"]
        # the FMI 2 calls of every step through arrays made once
        self._out_refs = (ctypes.c_uint * len(self._real_refs))(*self._real_refs)
        self._out_values = (ctypes.c_double * len(self._real_refs))()
        self._in_refs = (ctypes.c_uint * len(self._inputs))(*(ref for _, ref, _, _ in self._inputs))
        self._in_values = (ctypes.c_double * len(self._inputs))()
        self._ranges: dict[int, tuple[float, float]] = {}
        unzipped = fmpy.extract(str(path), tempfile.mkdtemp(prefix="hil-bench-fmu-"))
        self._finalizer = weakref.finalize(self, shutil.rmtree, unzipped, True)
        kind = fmpy.fmi3.FMU3Slave if self._v3 else fmpy.fmi2.FMU2Slave
        self._fmu: Any = kind(
            guid=description.guid,
            unzipDirectory=unzipped,
            modelIdentifier=description.coSimulation.modelIdentifier,
            instanceName="plant",
        )
        self._time = 0.0
        self._call("instantiate", self._fmu.instantiate)
        if not self._v3:
            self._call("setupExperiment", lambda: self._fmu.setupExperiment(startTime=0.0, stopTime=fmu_map.stop_s))
            self._call("enterInitializationMode", self._fmu.enterInitializationMode)
        else:
            self._call("enterInitializationMode", lambda: self._fmu.enterInitializationMode(startTime=0.0, stopTime=fmu_map.stop_s))
        for variable, value in fmu_map.parameters.items():
            self._set_start(variables[variable], value)
        self._call("exitInitializationMode", self._fmu.exitInitializationMode)
        self._fields: FieldMap | None = None
        self._slots: list[tuple[int, int, float, float, bool]] = []

    @property
    def state(self) -> FmuState:
        """The state now: the FMU's time."""
        return FmuState(self._time)

    def step_fields(self, inputs: PlantInputs, fields: FieldMap) -> tuple[float, list[Scalar]]:
        """Set the inputs, read the outputs, advance one step; the time (s) of the outputs and the field values.

        Raises:
            PlantStepError: an FMU call returned Error or Fatal.
        """
        if self._inputs:
            commands = input_tag_values(inputs)
            for k, (tag, _, scale, offset) in enumerate(self._inputs):
                self._in_values[k] = commands[tag] * scale + offset
            self._call("set inputs", self._set_inputs)
        out = self.outputs(fields)
        time = self._time
        self._call("doStep", lambda: self._fmu.doStep(currentCommunicationPoint=time, communicationStepSize=self.step_size))
        self._time = time + self.step_size
        return time, out

    def outputs(self, fields: FieldMap) -> list[Scalar]:
        """The field values of the mapped outputs now (NaN where unmapped), with the inputs last set.

        Raises:
            PlantStepError: an FMU call returned Error or Fatal.
        """
        if fields is not self._fields:
            self._slots = self._slots_of(fields)
            self._fields = fields
        out: list[Scalar] = [math.nan] * len(fields.paths)
        reals, flags = self._read()
        self._last = reals
        for slot, ref, scale, offset, flag in self._slots:
            if flag:
                out[slot] = bool(flags[ref])
            else:
                value = reals[ref] * scale + offset
                low, high = self._ranges[slot]
                out[slot] = low if value < low else high if value > high else value
        return out

    def non_finite(self) -> str | None:
        """The first mapped output last read that is NaN or infinite, named by its FMU variable and tag; None if all are finite.

        Only the mapped outputs count: the field tags the map leaves out are NaN by design.
        """
        bad = next((ref for ref, value in self._last.items() if not math.isfinite(value)), None)
        return None if bad is None else self._names[bad]

    def close(self) -> None:
        """Terminate and free the FMU, remove its extracted files."""
        try:
            self._fmu.terminate()
            self._fmu.freeInstance()
        except (FMICallException, OSError):
            pass  # a failed FMU may refuse to terminate: its files go anyway
        self._finalizer()

    def _slots_of(self, fields: FieldMap) -> list[tuple[int, int, float, float, bool]]:
        """Each output's slot in ``fields``, value reference, scaling and whether it is a flag; the slots' EU ranges kept."""
        self._ranges = {k: (float(fields.low[k]), float(fields.high[k])) for k in range(FIELD_NUMERIC)}
        return [(fields.paths.index(tag), ref, scale, offset, fields.paths.index(tag) >= FIELD_NUMERIC) for tag, ref, scale, offset, _ in self._outputs]

    def _read(self) -> tuple[dict[int, float], dict[int, bool]]:
        """The mapped outputs now, reals and booleans by value reference."""
        reals: dict[int, float] = {}
        flags: dict[int, bool] = {}
        if self._real_refs:
            if self._v3:
                got = self._call("get outputs", lambda: self._fmu.getFloat64(self._real_refs))
            else:
                self._call("get outputs", lambda: self._fmu.fmi2GetReal(self._fmu.component, self._out_refs, len(self._real_refs), self._out_values))
                got = self._out_values
            reals = dict(zip(self._real_refs, got))
        if self._flag_refs:
            got = self._call("get outputs", lambda: self._fmu.getBoolean(self._flag_refs))
            flags = dict(zip(self._flag_refs, got))
        return reals, flags

    def _set_inputs(self) -> None:
        """The mapped inputs from ``self._in_values``; FMI 2 through the arrays made once."""
        if self._v3:
            self._set_real(list(self._in_refs), list(self._in_values))
        else:
            self._fmu.fmi2SetReal(self._fmu.component, self._in_refs, len(self._inputs), self._in_values)

    def _set_real(self, refs: list[int], values: list[float]) -> None:
        """Real inputs by value reference."""
        if self._v3:
            self._fmu.setFloat64(refs, values)
        else:
            self._fmu.setReal(refs, values)

    def _set_start(self, variable: Any, value: float | bool | int) -> None:
        """A parameter's value, in the setter of its type."""
        ref = [variable.valueReference]
        if variable.type == "Boolean":
            self._call(f"set {variable.name}", lambda: self._fmu.setBoolean(ref, [bool(value)]))
        elif variable.type in ("Integer", "Int32"):
            setter = self._fmu.setInt32 if self._v3 else self._fmu.setInteger
            self._call(f"set {variable.name}", lambda: setter(ref, [int(value)]))
        else:
            self._call(f"set {variable.name}", lambda: self._set_real(ref, [float(value)]))

    def _call(self, what: str, call: Any) -> Any:
        """``call()``; an FMU status Error or Fatal as a PlantStepError naming the FMU, the call and the time."""
        try:
            return call()
        except FMICallException as error:
            raise PlantStepError(f"FMU {self._name}: {what} at t = {self._time:.3f} s: {error}") from None


def input_tag_values(inputs: PlantInputs) -> dict[str, float]:
    """The commands held, in their tags' units: engine signal and pitch command in %, helm order in deg."""
    values = {"op/rudder": math.degrees(float(inputs.rudder_order[0]))}
    for i, side in enumerate(("port", "stbd")):
        values[f"ctrl/{side}/engine_signal"] = 100.0 * float(inputs.engine_signal[0, i])
        values[f"ctrl/{side}/pitch_command"] = 100.0 * float(inputs.pitch_command[0, i])
    return values


def check_fmu(fmu: Path, map_path: Path) -> tuple[ModelDescription, FmuMap]:
    """The FMU's model description and its map, each checked against the other and the catalogue.

    Raises:
        UserError: a bad FMU or map (one line).
    """
    description = read_fmu(fmu)
    fmu_map = load_map(map_path)
    check_map(fmu_map, {v.name: v for v in description.modelVariables}, str(map_path))
    return description, fmu_map


def open_fmu(fmu: Path, map_path: Path, step: float | None, ship_step: float) -> FmuStepper:
    """The FMU plant of ``fmu`` through the map at ``map_path``, its step ``step``, else the map's, the FMU's or the ship's (s).

    Raises:
        UserError: a bad FMU or map (one line), or an FMU that fails to initialise.
    """
    description, fmu_map = check_fmu(fmu, map_path)
    default = description.defaultExperiment.stepSize if description.defaultExperiment else None
    chosen = step or fmu_map.step_s or (float(default) if default else None) or ship_step
    try:
        return FmuStepper(fmu, description, fmu_map, chosen)
    except PlantStepError as error:
        raise UserError(f"cannot start: {error}") from None
    except Exception as error:  # noqa: BLE001  fmpy's own (a library that does not load, an instance refused)
        raise UserError(f"cannot start: FMU {fmu.name}: {_first_line(error)}") from None


def _first_line(error: Exception) -> str:
    """The first line of an fmpy error's message, else the error's type (fmpy raises some with none)."""
    return str(error).splitlines()[0] if str(error) else type(error).__name__
