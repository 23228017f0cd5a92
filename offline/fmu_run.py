"""``simulate --fmu``: the bench's controller against an FMU plant, offline, in the coupling's Python loop.

The FMU (``client_plant.fmu_plant``, through its map) stands where the built-in plant stands in
``offline.coupling.CoupledSystem``: each controller cycle samples it (the mapped measurements,
converted back from their tags' units: shaft and engine speed rpm -> rev/s, torques kN m -> N m)
and holds the cycle's commands over its m communication steps. The run starts from the FMU's
own start state, the lever at the manoeuvre's starting value for ``HOLD_S``, then the order,
until the duration; it writes ``timeseries.csv``: time, lever, each side's commands and every
mapped field tag, one row a controller cycle. No KPIs or figures: they need the built-in plant's
own signals.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Final

import numpy as np

from client_plant import plant as P
from client_plant._runner_io import RPM, FieldMap
from client_plant.fmu_map import FmuMap
from client_plant.fmu_plant import FmuStepper, open_fmu
from offline.coupling import CoupledSystem
from offline.manoeuvres import Manoeuvre
from protocol.datavalue import Scalar
from protocol.tag_table import default_catalogue
from runtime.errors import UserError

__all__ = ["HOLD_S", "MEASURED", "FmuPlant", "check_measured", "column_name", "run_fmu"]

HOLD_S: Final = 10.0
"""Simulated time (s) at the manoeuvre's starting lever before the order."""

MEASURED: Final = tuple(
    (f"field/{side}/{name}", scale)
    for name, scale in (("shaft_speed", 1 / RPM), ("pitch", 1.0), ("engine_torque", 1e3), ("shaft_torque", 1e3), ("engine_speed", 1 / RPM))
    for side in ("port", "stbd")
)  # fmt: skip
"""The field tags the controller samples, in its measurement row's order, and each one's scale to SI."""


class FmuPlant:
    """An FMU plant as the offline coupling's plant: one ship, sampled and stepped as ``client_plant.plant.Plant``."""

    batch = 1

    def __init__(self, stepper: FmuStepper, fields: FieldMap) -> None:
        """The FMU of ``stepper``, its outputs in ``fields``' order."""
        self._stepper = stepper
        self._fields = fields
        self._slots = [(fields.paths.index(path), scale) for path, scale in MEASURED]
        self.values: list[Scalar] = stepper.outputs(fields)

    @property
    def step_size(self) -> float:
        """The communication step (s)."""
        return self._stepper.step_size

    @property
    def states(self) -> tuple[Any, ...]:
        """The FMU's state now (its time)."""
        return (self._stepper.state,)

    def measure(self) -> np.ndarray:
        """The measurement row (1, MEAS_SIZE) of the outputs now, in SI."""
        self.values = self._stepper.outputs(self._fields)
        return np.array([[float(self.values[slot]) * scale for slot, scale in self._slots]])

    def step(self, commands: P.PlantInputs) -> list[Scalar]:
        """One communication step with ``commands``; the field values at its start."""
        _, self.values = self._stepper.step_fields(commands, self._fields)
        return self.values


def check_measured(fmu_map: FmuMap, where: Path) -> None:
    """The map feeds every measurement the controller samples.

    Raises:
        UserError: naming the ones it does not feed.
    """
    fed = {entry.tag for entry in fmu_map.outputs}
    missing = [path for path, _ in MEASURED if path not in fed]
    if missing:
        raise UserError(f"map {where}: the controller samples {', '.join(missing)}; map an FMU output to each")


def column_name(path: str, unit: str) -> str:
    """A field tag's timeseries column: ``field/port/thrust`` in kN -> ``port_thrust_kN``."""
    suffix = _UNIT_SUFFIXES.get(unit, unit.replace(" ", "").replace("/", "_"))
    return "_".join(part for part in (path.removeprefix("field/").replace("/", "_"), suffix) if part)


_UNIT_SUFFIXES: Final = {"P/D": "ratio", "%": "pct", "kN m": "kNm", "deg/s": "deg_s", "": "flag"}


def run_fmu(fmu: Path, map_path: Path, controller: Any, m: Manoeuvre, duration_s: float, out: Path, ship_step: float) -> Path:
    """Run ``m`` with ``controller`` against the FMU for ``duration_s`` (s); the timeseries.csv written in ``out``.

    The communication step is the map's, the FMU's default or ``ship_step`` (s), in that order.

    Raises:
        UserError: a bad FMU or map, a map without the measurements the controller samples, or a failed FMU call.
    """
    fields = FieldMap.from_catalogue(default_catalogue())
    stepper = open_fmu(fmu, map_path, None, ship_step)
    try:
        return _run(stepper, fields, map_path, controller, m, duration_s, out)
    finally:
        stepper.close()


def _run(stepper: FmuStepper, fields: FieldMap, map_path: Path, controller: Any, m: Manoeuvre, duration_s: float, out: Path) -> Path:
    """The run itself (``run_fmu``), the FMU open."""
    from client_plant.stepper import PlantStepError

    plant = FmuPlant(stepper, fields)
    system = CoupledSystem(controller, plant)  # type: ignore[arg-type]
    mapped = [k for k, v in enumerate(plant.values) if not (isinstance(v, float) and math.isnan(v))]
    path = out / "timeseries.csv"
    cycles = int(round(duration_s / controller.cycle_time))
    with path.open("w", newline="") as file:
        writer = csv.writer(file)
        units = {d.path: d.unit for d in default_catalogue().values()}
        writer.writerow(
            ["time_s", "lever_pct", "port_engine_signal_pct", "stbd_engine_signal_pct", "port_pitch_command_pct", "stbd_pitch_command_pct"]
            + [column_name(fields.paths[k], units[fields.paths[k]] or "") for k in mapped]
        )  # fmt: skip
        for k in range(cycles):
            t = k * controller.cycle_time
            lever = m.from_lever_pct if t < HOLD_S else m.to_lever_pct
            try:
                ctrl, outs = system.cycle(np.array([lever]), np.array([m.mode]), np.zeros(1))
            except PlantStepError as error:
                raise UserError(f"stopped at t = {t:.2f} s: {error}") from None
            first = outs[0]
            signal, pitch = 100.0 * np.asarray(ctrl.engine_signal)[0], 100.0 * np.asarray(ctrl.pitch_command)[0]
            writer.writerow([f"{t:.6g}", lever, *signal, *pitch, *(float(first[j]) for j in mapped)])  # flags as 0.0 / 1.0
    return path
