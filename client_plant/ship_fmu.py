"""The bench's ship as an FMI 2.0 co-simulation slave (pythonfmu): the script ``export-fmu`` packages.

Inputs are the commands in their tags' units (``port_engine_signal`` %, ``port_pitch_command`` %,
the same for ``stbd``, ``rudder_order`` deg); outputs are the field tags (``port_shaft_speed``
rpm, ..., ``ship_speed`` kn: each ``field/<a>/<b>`` as ``<a>_<b>``, the catalogue's unit in its
description); the main ship parameters (``shaftline.propeller_inertia``, ...) are fixed
parameters, their start values the ship file's. The ship file is ``resources/ship.toml``.

Outputs at a communication point t are the plant's outputs at the start of its step from t with
the inputs set at t, as the bench's plant reports them (``client_plant.plant.plant_step``): read
before ``doStep``, they are computed by that step's first sub-step, which ``doStep`` then keeps.
A communication step of k plant steps runs k steps (a step that is not a multiple is cut into
equal sub-steps no longer than the plant's).
"""

from __future__ import annotations

import math
import os
import sys
import tomllib
from pathlib import Path
from typing import Any

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

if "client_plant" not in sys.modules:  # loaded by an FMU importer: our packages are in the FMU's resources
    os.environ.setdefault("HIL_BENCH_PURE", "1")  # numba's cache would not survive the FMU's extraction

# after the choice above: runtime.jit reads it at its import
import numpy as np  # noqa: E402

from client_plant import plant as P  # noqa: E402
from client_plant._runner_io import FIELD_NUMERIC, FieldMap  # noqa: E402
from client_plant.config import PlantConfig  # noqa: E402
from client_plant.stepper import PlantStepper, rest_state  # noqa: E402
from protocol.tag_table import default_catalogue  # noqa: E402
from runtime.jit import ship_list  # noqa: E402

__all__ = ["COMMANDS", "PARAMETERS", "HilBenchShip", "output_name"]

COMMANDS = (
    ("port_engine_signal", "ctrl/port/engine_signal"),
    ("stbd_engine_signal", "ctrl/stbd/engine_signal"),
    ("port_pitch_command", "ctrl/port/pitch_command"),
    ("stbd_pitch_command", "ctrl/stbd/pitch_command"),
    ("rudder_order", "op/rudder"),
)
"""Each FMU input and the tag it is (same unit)."""

PARAMETERS = (
    "shaftline.propeller_inertia",
    "shaftline.shaft_inertia",
    "shaftline.gear_efficiency",
    "shaftline.friction_static",
    "shaftline.friction_viscous",
    "hull.resistance_factor",
    "propeller.diameter",
    "prime_mover.gear_ratio",
    "prime_mover.rated_power",
    "steering_gear.rate",
)
"""The main ship parameters an importer may set, dotted paths into the ship file's [plant] section."""


def output_name(path: str) -> str:
    """The FMU output of field tag ``path``: ``field/port/shaft_speed`` -> ``port_shaft_speed``."""
    return path.removeprefix("field/").replace("/", "_")


class HilBenchShip(Fmi2Slave):
    """The ship-propulsion HIL bench's twin-screw CPP ship, its built-in plant model."""

    author = "ship-propulsion-hil-bench"
    description = "Twin-screw CPP ship: prime movers, shaftlines, CPPs, 3-DOF hull (the HIL bench's plant)"

    def __init__(self, **kwargs: Any) -> None:
        """Register the variables; the ship's start values from ``resources/ship.toml``."""
        super().__init__(**kwargs)
        catalogue = default_catalogue()
        self._fields = FieldMap.from_catalogue(catalogue)
        self._section = _plant_section(self.resources)
        self._commands = {name: 0.0 for name, _ in COMMANDS}
        self._values = [0.0] * len(self._fields.paths)
        self._parameters = {path: value for path in PARAMETERS if (value := _number(self._section, path)) is not None}
        for name, tag in COMMANDS:
            self.register_variable(
                Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous, start=0.0,
                     description=f"{tag} ({catalogue[tag].unit})",
                     getter=lambda n=name: self._commands[n], setter=lambda v, n=name: self._set_command(n, v)),
                nested=False,
            )  # fmt: skip
        for k, path in enumerate(self._fields.paths):
            kind = Real if k < FIELD_NUMERIC else Boolean
            self.register_variable(
                kind(output_name(path), causality=Fmi2Causality.output, variability=Fmi2Variability.continuous
                     if k < FIELD_NUMERIC else Fmi2Variability.discrete,
                     description=f"{path} ({catalogue[path].unit})" if catalogue[path].unit else path,
                     getter=lambda k=k: self._output(k)),
                nested=False,
            )  # fmt: skip
        for path, start in self._parameters.items():
            self.register_variable(
                Real(path, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                     start=start, description=f"[plant] {path} of the ship file",
                     getter=lambda p=path: self._parameters[p], setter=lambda v, p=path: self._parameters.__setitem__(p, v)),
                nested=False,
            )  # fmt: skip
        self._output_slot = {var.value_reference: k for k, var in enumerate(v for v in self.vars.values() if v.causality == Fmi2Causality.output)}
        self._plant: Any = None
        self._held: Any = None  # the plant's inputs of the commands set, made once per change

    def exit_initialization_mode(self) -> None:
        """Build the plant from the ship with the parameters set, at rest (the bench's start state)."""
        section = dict(self._section)
        for path, value in self._parameters.items():
            section = _set(section, path, value)
        params = P.plant_params(PlantConfig.model_validate(section))
        self._plant = _Stepped(params, rest_state(params), self._fields)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Advance ``step_size`` (s) with the inputs held; False (fmi2Error) if the plant's outputs went non-finite."""
        self._plant.advance(self._inputs(), step_size)
        return self._plant.non_finite() is None

    def get_real(self, vrs: list[int]) -> list[float]:
        """Real values by reference; the outputs, which importers read together every step, in one look-up."""
        slots = self._output_slot
        if self._plant is None or not all(vr in slots for vr in vrs):
            return super().get_real(vrs)
        values = self._plant.values(self._inputs())
        return [values[slots[vr]] for vr in vrs]

    def _set_command(self, name: str, value: float) -> None:
        """An input; the outputs read next are computed with it."""
        if self._commands[name] == value:
            return  # set again unchanged, as importers do every step: the step made ahead stands
        self._commands[name] = float(value)
        self._held = None
        if self._plant is not None:
            self._plant.invalidate()

    def _output(self, k: int) -> float | bool:
        """Output ``k`` at the present communication point."""
        if self._plant is None:
            return 0.0
        return self._plant.values(self._inputs())[k]

    def _inputs(self) -> Any:
        """The plant's inputs from the FMU's (tag units to the model's), made once per change of a command."""
        if self._held is None:
            c = self._commands
            self._held = P.PlantInputs(
                engine_signal=np.array([[c["port_engine_signal"], c["stbd_engine_signal"]]]) / 100.0,
                pitch_command=np.array([[c["port_pitch_command"], c["stbd_pitch_command"]]]) / 100.0,
                rudder_order=np.array([math.radians(c["rudder_order"])]),
            )
        return self._held


class _Stepped(PlantStepper):
    """The plant of one ship, its outputs at the start of the next step computed once and kept."""

    def __init__(self, params: Any, state: Any, fields: FieldMap) -> None:
        """Start from ``state``; the code is loaded (or compiled) now, so that no doStep waits for it."""
        super().__init__(params, state)
        self._map = fields
        self._ahead: tuple[Any, list[float | bool]] | None = None  # (state before, values) of a step already made

    def invalidate(self) -> None:
        """Undo the step made ahead: its inputs changed."""
        if self._ahead is not None:
            self._states = ship_list([self._ahead[0]])
            self._ahead = None

    def values(self, inputs: Any) -> list[float | bool]:
        """The field values at the start of the next step with ``inputs``: that step made now, kept for ``advance``."""
        if self._ahead is None:
            self._ahead = (self.state, self.step_fields(inputs, self._map)[1])
        return self._ahead[1]

    def advance(self, inputs: Any, step_size: float) -> None:
        """``step_size`` (s) of plant steps with ``inputs``; a first step made ahead by ``values`` counts."""
        steps = max(1, math.ceil(step_size / self._dt - 1e-9))
        dt = self._dt
        if abs(steps * self._dt - step_size) > 1e-9 * max(step_size, 1.0):
            self.invalidate()  # sub-steps shorter than the plant's: the step made ahead does not count
            dt = step_size / steps
        elif self._ahead is not None:
            steps -= 1
        self._ahead = None
        for _ in range(steps):
            self.step_fields(inputs, self._map, dt)


def _plant_section(resources: str | None) -> dict[str, Any]:
    """The [plant] section of the FMU's ship file."""
    with open(Path(resources or ".") / "ship.toml", "rb") as file:
        return tomllib.load(file)["plant"]


def _number(section: dict[str, Any], path: str) -> float | None:
    """The number at the dotted ``path`` of ``section``, as a float; None where there is none."""
    node: Any = section
    try:
        for key in path.split("."):
            node = node[key]
    except KeyError:
        return None
    return float(node) if isinstance(node, (int, float)) else None


def _set(section: dict[str, Any], path: str, value: float) -> dict[str, Any]:
    """A copy of ``section`` with the dotted ``path`` set to ``value``."""
    head, _, rest = path.partition(".")
    if not rest:
        return {**section, head: value}
    return {**section, head: _set(section[head], rest, value)}
