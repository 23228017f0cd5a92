"""One ship stepped one fixed step at a time, for the real-time plant: the numpy reference or its compiled kernel.

Both keep the plant state between steps and give the same ``PlantOutputs`` (B = 1) for the same
inputs, to rounding (``client_plant.kernel`` mirrors ``client_plant.plant.step``; tests pin the
two). The compiled one costs some 10 us a step where the numpy one costs about 0.6 ms, which is
what lets a plant step at 1 kHz and many benches share a machine; the numpy one needs no
compilation (``--model numpy``, the reference to check the kernel against).

The kernel is loaded (from numba's cache, or compiled once, some 6 s) when the stepper is made,
by one step of a scratch copy: before the plant opens its session, so that no step waits for it.
"""

from __future__ import annotations

import math
from typing import Literal, Protocol

import numpy as np

from client_plant import plant as P
from client_plant._runner_io import FieldMap
from protocol.datavalue import Scalar

__all__ = ["MODELS", "CompiledStepper", "ReferenceStepper", "Stepper", "compiles_first", "make_stepper"]

MODELS = ("compiled", "numpy")
"""The steppers by name: the compiled kernel (default) or the numpy reference."""


class Stepper(Protocol):
    """One ship's plant, stepped by its fixed step."""

    @property
    def state(self) -> P.PlantState:
        """The state now (B = 1)."""
        ...

    def step(self, inputs: P.PlantInputs) -> P.PlantOutputs:
        """Advance one step with ``inputs``; the outputs at the step's start (B = 1)."""
        ...

    def step_fields(self, inputs: P.PlantInputs, fields: FieldMap) -> tuple[float, list[Scalar]]:
        """Advance one step with ``inputs``; the time (s) of the outputs at its start and ``fields.values`` of them."""
        ...


class ReferenceStepper:
    """The numpy model, ``client_plant.plant.step``."""

    def __init__(self, params: P.PlantParams, state: P.PlantState) -> None:
        """Start from ``state`` with ``params`` (B = 1)."""
        self._params, self._state = params, state

    @property
    def state(self) -> P.PlantState:
        """The state now (B = 1)."""
        return self._state

    def step(self, inputs: P.PlantInputs) -> P.PlantOutputs:
        """Advance one step with ``inputs``; the outputs at the step's start (B = 1)."""
        self._state, out = P.step(self._params.step, self._state, inputs, self._params)
        return out

    def step_fields(self, inputs: P.PlantInputs, fields: FieldMap) -> tuple[float, list[Scalar]]:
        """Advance one step with ``inputs``; the time (s) of the outputs at its start and ``fields.values`` of them."""
        out = self.step(inputs)
        return float(out.time[0]), fields.values(out)


class CompiledStepper:
    """The compiled kernel, ``client_plant.kernel.plant_step``, on the state row it keeps."""

    def __init__(self, params: P.PlantParams, state: P.PlantState) -> None:
        """Start from ``state`` with ``params`` (B = 1); loads or compiles the kernel at once."""
        from client_plant import _kernel_fields, kernel
        from runtime.kernel_cache import refresh_kernel_caches

        refresh_kernel_caches(kernel.KERNEL_MODULES)  # before the kernel's first call loads it from numba's cache

        if params.batch != 1:
            raise ValueError(f"a stepper steps one ship, got a batch of {params.batch}")
        self._kernel, self._fields_kernel = kernel, _kernel_fields
        self._dt = params.step
        self._records = kernel.pack_params(params)  # passed whole: numba copies a record passed alone
        self._x = kernel.pack_state(state)[0]
        self._out = np.zeros((1, kernel.OUT_SIZE))
        self._step_row(self._x.copy(), 0.0, 0.0, 0.0, 0.0, 0.0)  # load or compile now, not in the first step
        self._fields: FieldMap | None = None  # the map the field arguments below are of
        self._field_args: tuple[np.ndarray, np.ndarray, float, float] = (np.zeros(0), np.zeros(0), 1.0, 0.0)
        self._values = np.zeros(_kernel_fields.FIELD_SIZE)
        self._step_fields(self._x.copy(), (0.0,) * 5, np.full(self._values.size, -np.inf), np.full(self._values.size, np.inf))

    @property
    def state(self) -> P.PlantState:
        """The state now (B = 1)."""
        return self._kernel.unpack_state(self._x[None, :])

    def _step_row(self, x: np.ndarray, s_port: float, s_stbd: float, u_port: float, u_stbd: float, rudder: float) -> None:
        self._kernel.plant_step_of(self._dt, x, s_port, s_stbd, u_port, u_stbd, rudder, self._records, 0, self._out[0])

    def step(self, inputs: P.PlantInputs) -> P.PlantOutputs:
        """Advance one step with ``inputs``; the outputs at the step's start (B = 1)."""
        self._step_row(self._x, *_commands(inputs))
        return self._kernel.unpack_outputs(self._out)

    def step_fields(self, inputs: P.PlantInputs, fields: FieldMap) -> tuple[float, list[Scalar]]:
        """Advance one step with ``inputs``; the time (s) of the outputs at its start and ``fields.values`` of them.

        One compiled call for the step and the conversion (``client_plant._kernel_fields``).
        """
        if fields is not self._fields:
            self._fields = fields
            low, high = np.ascontiguousarray(fields.low), np.ascontiguousarray(fields.high)  # one compiled layout
            self._field_args = (low, high, math.cos(fields.initial_heading), math.sin(fields.initial_heading))
        low, high, cos_heading, sin_heading = self._field_args
        time = self._fields_kernel.plant_step_fields(
            self._dt, self._x, *_commands(inputs), self._records, 0, self._out[0], low, high, cos_heading, sin_heading,
            self._values,
        )
        values = self._values.tolist()
        flags = len(values) - self._fields_kernel.FIELD_FLAGS
        return time, [*values[:flags], *(v > 0.5 for v in values[flags:])]

    def _step_fields(self, x: np.ndarray, commands: tuple[float, ...], low: np.ndarray, high: np.ndarray) -> None:
        """Load or compile the step-and-fields kernel on a scratch state."""
        self._fields_kernel.plant_step_fields(self._dt, x, *commands, self._records, 0, self._out[0], low, high, 1.0, 0.0, self._values)


def _commands(inputs: P.PlantInputs) -> tuple[float, float, float, float, float]:
    """The kernel's command arguments: engine signals S and pitch commands u (port, stbd), rudder order (rad)."""
    signal, pitch = inputs.engine_signal, inputs.pitch_command
    return (
        float(signal[0, 0]), float(signal[0, 1]), float(pitch[0, 0]), float(pitch[0, 1]),
        float(np.asarray(inputs.rudder_order).reshape(-1)[0]),
    )


def compiles_first(model: str) -> bool:
    """Whether making the stepper ``model`` names compiles its kernels first (seconds, once: not in numba's cache)."""
    if model != "compiled":
        return False
    from client_plant import kernel
    from runtime.kernel_cache import kernels_cached

    return not kernels_cached(kernel.KERNEL_MODULES)


def make_stepper(model: Literal["compiled", "numpy"], params: P.PlantParams, state: P.PlantState) -> Stepper:
    """The stepper ``model`` names (one of ``MODELS``), started from ``state``.

    Raises:
        ValueError: an unknown model name.
    """
    if model == "compiled":
        return CompiledStepper(params, state)
    if model == "numpy":
        return ReferenceStepper(params, state)
    raise ValueError(f"unknown plant model {model!r}; expected one of {', '.join(MODELS)}")
