"""One ship stepped one fixed step at a time, for the real-time plant.

``PlantStepper`` keeps the ship's state in a ``runtime.jit.ship_list`` that one compiled call a
step advances in place (``client_plant.plant.plants_step``), and for the field tags converts
the step's outputs in the same call (``client_plant._runner_io.field_values``). The model is
the plant's one source: compiled (``--model compiled``, the default) or, with the models
imported uncompiled (``--model numpy``, ``HIL_BENCH_PURE=1``), the same functions run by Python.

The code is loaded (from numba's cache, or compiled once) when the stepper is made, by one
step of a scratch copy: before the plant opens its session, so that no step waits for it. On
a first run the steps (``compile_steps``) compile in a child meanwhile (client_plant.first_compile).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from client_plant import plant as P
from client_plant import prime_mover as pm
from client_plant.propeller import zero_thrust_pitch_ratio
from client_plant._runner_io import FIELD_NUMERIC, FIELD_SIZE, FieldMap, field_scalars, field_values
from protocol.datavalue import Scalar
from runtime import jit, kernel_cache
from runtime.jit import MODELS, kernel, list_get, ship_list
from runtime.kernel_cache import refresh_kernel_caches

__all__ = [
    "KERNEL_MODULES", "MODELS", "PlantStepError", "PlantStepper", "compile_lists", "compile_steps", "compiles_first",
    "make_stepper", "rest_state",
]

KERNEL_MODULES = (*P.KERNEL_MODULES, "client_plant._runner_io", "client_plant.stepper")
"""The real-time plant's numba-cached code."""


class PlantStepError(RuntimeError):
    """A step the plant's model could not make (an FMU call returning Error or Fatal): the plant stops."""


refresh_kernel_caches(KERNEL_MODULES)  # before any kernel is loaded from numba's cache: the first call loads it


@kernel
def _step_fields(
    dt: float, states: object, commands: np.ndarray, params: object, rows: np.ndarray, low: np.ndarray,
    high: np.ndarray, cos_heading: float, sin_heading: float, values: np.ndarray,
) -> float:  # fmt: skip
    """One step of the ship, then its field values; the time (s) of the step's outputs."""
    P.plants_step(dt, states, commands, params, rows)
    return field_values(rows[0], low, high, cos_heading, sin_heading, values)


class PlantStepper:
    """One ship's plant, stepped by its fixed step."""

    def __init__(self, params: P.PlantParams, state: P.PlantState) -> None:
        """Start from ``state``; loads (or compiles) the code at once, on a scratch copy."""
        self._dt = params.step
        self._params = ship_list([params])
        self._states = ship_list([state])
        self._commands = np.zeros((1, 5))
        self._rows = np.zeros((1, P.OUT_SIZE))
        self._values = np.zeros(FIELD_SIZE)
        scratch = ship_list([state])
        wide = np.full(FIELD_NUMERIC, np.inf)
        _step_fields(self._dt, scratch, self._commands, self._params, self._rows, -wide, wide, 1.0, 0.0, self._values)

    @property
    def state(self) -> P.PlantState:
        """The state now."""
        return list_get(self._states, 0)

    def step(self, inputs: P.PlantInputs) -> P.PlantOutputs:
        """Advance one step with ``inputs``; the outputs at the step's start (B = 1)."""
        P.plants_step(self._dt, self._states, P.commands_of(inputs, 1, self._commands), self._params, self._rows)
        return P.outputs_of(self._rows)

    def non_finite(self) -> str | None:
        """The first output of the last step that is NaN or infinite, named (plant.output_name); None if all are finite.

        The outputs are the state at the step's start and what follows from it: a state gone
        non-finite shows here one step later at most.
        """
        row = self._rows[0]
        if np.isfinite(row).all():
            return None
        return P.output_name(int(np.flatnonzero(~np.isfinite(row))[0]))

    def step_fields(self, inputs: P.PlantInputs, fields: FieldMap, dt: float | None = None) -> tuple[float, list[Scalar]]:
        """Advance one step of ``dt`` (s; None: the plant's) with ``inputs``; the time (s) of the outputs at its start and the field tag values of them."""
        time = _step_fields(
            self._dt if dt is None else dt, self._states, P.commands_of(inputs, 1, self._commands), self._params, self._rows,
            *fields.kernel_args, self._values,
        )
        return time, field_scalars(self._values)


def rest_state(params: P.PlantParams) -> P.PlantState:
    """The plant's start state: at rest, engines at idle, propellers at the zero-thrust pitch (client_plant.runner)."""
    n_idle = params.prime_mover.governor.idle_speed / params.shaftline.gear_ratio  # rev/s at the propeller
    phi_0 = float(zero_thrust_pitch_ratio(0.0, params.propeller))  # at bollard, beta = 0
    return P.initial_state(params, n_idle, phi_0, 0.0)


def compile_steps(params: P.PlantParams) -> P.PlantState:
    """The plant's steps (``plant_steps``) compiled, or loaded, for ``params``' types, by one step of a scratch state; that state."""
    zero, engine = (0.0, 0.0), pm.PrimeMoverState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    state = P.PlantState((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 1.0), (1.0, 1.0), zero, (engine, engine), 0.0)
    loads = P.Loads(zero, zero, zero, zero)
    P.plant_steps(params.step, state, P.PlantInputs(zero, zero, 0.0), params, loads, np.zeros((1, P.OUT_SIZE)))
    return state


def compile_lists(params: P.PlantParams, state: P.PlantState) -> None:
    """The stepper's ship lists compiled, or loaded, for ``params`` and ``state``: all it compiles besides the steps and its own call."""
    ship_list([params])
    ship_list([state])


def compiles_first(model: str = "compiled") -> bool:
    """Whether making the stepper compiles its code first (seconds, once: not in numba's cache)."""
    return kernel_cache.compiles_first(model, KERNEL_MODULES, __name__)


def make_stepper(model: Literal["compiled", "numpy"], params: P.PlantParams, state: P.PlantState) -> PlantStepper:
    """The stepper of one ship from ``state``; ``model`` must name how this process imported the models.

    Raises:
        ValueError: an unknown model name, or one this process's models were not imported as.
    """
    jit.check_model(model, "plant")
    return PlantStepper(params, state)

