"""One ship's controller cycle through the compiled kernel, for the tag server: ``ShipController``'s API on the kernel.

``CompiledShipController`` steps ``server_controller.kernel.controller_step`` on a state row it
keeps, and goes through a reference ``ShipController`` for what is not a cycle: ``reset`` (the
reference resets, its state is packed into the row) and ``set_tuning`` (the reference takes the
new parameters, they are packed into the record). The outputs are the reference's
``ShaftlineOutputs`` (B = 1), to rounding (tests pin the kernel to the reference). A cycle costs
some 20 us instead of 1-2 ms.

The kernel is loaded (from numba's cache, or compiled once, some 8 s) when the controller is
made, by one cycle of a scratch copy.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from server_controller.adaptive import Resume
from server_controller.config import AutomationConfig
from server_controller.shaftline import (
    ShaftlineOutputs,
    ShaftlineParams,
    ShaftMeasurements,
)
from server_controller.ship_controller import ShipController

__all__ = ["MODELS", "CompiledShipController", "compiles_first", "make_controller"]

MODELS = ("compiled", "numpy")
"""The controllers by name: the compiled kernel (default) or the numpy reference."""


class CompiledShipController:
    """``ShipController`` of one ship whose ``step`` runs the compiled kernel."""

    def __init__(self, reference: ShipController) -> None:
        """Take over ``reference`` (B = 1) in its current state; loads or compiles the kernel at once."""
        from runtime.kernel_cache import refresh_kernel_caches
        from server_controller import kernel

        refresh_kernel_caches(kernel.KERNEL_MODULES)  # before the kernel's first call loads it from numba's cache
        if reference.batch != 1:
            raise ValueError(f"a compiled controller runs one ship, got a batch of {reference.batch}")
        self._kernel = kernel
        self._ref = reference
        self._records = kernel.pack_params(reference.params)  # passed whole: numba copies a record passed alone
        self._x = kernel.pack_state(reference)[0]
        self._meas = np.zeros(kernel.MEAS_SIZE)
        self._out = np.zeros((1, kernel.OUT_SIZE))
        kernel.controller_step_of(self.cycle_time, 0.0, 0.0, self._meas, self._x.copy(), self._records, 0, self._out[0])

    @property
    def cycle_time(self) -> float:
        """The configured controller cycle time (s)."""
        return self._ref.cycle_time

    @property
    def params(self) -> ShaftlineParams:
        """The parameters in force (after any ``set_tuning``)."""
        return self._ref.params

    def reset(
        self,
        lever_pct: npt.ArrayLike = 0.0,
        mode: npt.ArrayLike = 0,
        engine_signal: npt.ArrayLike | None = None,
        resume: Resume | None = None,
    ) -> None:
        """``ShipController.reset``: a steady start at ``lever_pct`` (%), ``mode`` and governor signal, ``resume``'s logics taken up again."""
        self._ref.reset(lever_pct, mode, engine_signal, resume)
        self._x = self._kernel.pack_state(self._ref)[0]

    def set_tuning(
        self,
        *,
        delta_rpm: float | None = None,
        threshold_rpm: float | None = None,
        delta_phi: float | None = None,
        adaptive: bool | None = None,
    ) -> None:
        """``ShipController.set_tuning``: delta_rpm (rpm), n_th (rpm), delta_phi (P/D) or the adaptive switch, live."""
        self._ref.set_tuning(delta_rpm=delta_rpm, threshold_rpm=threshold_rpm, delta_phi=delta_phi, adaptive=adaptive)
        self._records = self._kernel.pack_params(self._ref.params)

    def step(
        self, dt: float, lever_pct: npt.ArrayLike, mode: npt.ArrayLike, meas: ShaftMeasurements
    ) -> ShaftlineOutputs:
        """``ShipController.step`` of one cycle dt (s): lever (%), mode and measurements (1, 2) in, outputs (1, 2) out."""
        k, m = self._kernel, self._meas
        for first, value in (
            (k.M_SHAFT_SPEED, meas.shaft_speed),
            (k.M_PITCH, meas.pitch),
            (k.M_ENGINE_TORQUE, meas.engine_torque),
            (k.M_SHAFT_TORQUE, meas.shaft_torque),
            (k.M_ENGINE_SPEED, meas.engine_speed),
        ):
            m[first : first + 2] = np.broadcast_to(np.asarray(value, dtype=np.float64).reshape(-1), (2,))
        lever = float(np.asarray(lever_pct, dtype=np.float64).reshape(-1)[0])
        mode_ = float(np.asarray(mode, dtype=np.float64).reshape(-1)[0])
        k.controller_step_of(dt, lever, mode_, m, self._x, self._records, 0, self._out[0])
        return k.unpack_outputs(self._out)


def compiles_first(model: str) -> bool:
    """Whether making the controller ``model`` names compiles its kernels first (seconds, once: not in numba's cache)."""
    if model != "compiled":
        return False
    from runtime.kernel_cache import kernels_cached
    from server_controller import kernel

    return not kernels_cached(kernel.KERNEL_MODULES)


def make_controller(model: Literal["compiled", "numpy"], config: AutomationConfig) -> ShipController | CompiledShipController:
    """The controller ``model`` names (one of ``MODELS``) of one ship, reset to a steady start at lever 0, cruising.

    Raises:
        ValueError: an unknown model name.
    """
    if model not in MODELS:
        raise ValueError(f"unknown controller model {model!r}; expected one of {', '.join(MODELS)}")
    reference = ShipController.from_configs([config])
    reference.reset(0.0, 0)
    return CompiledShipController(reference) if model == "compiled" else reference
