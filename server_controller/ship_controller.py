"""The ship's propulsion controller: two shaftlines controlled independently, stepped as (B, 2) arrays.

One bridge lever and one mode selector per ship (shape (B,)) drive both shaftlines; each
side (0 port, 1 starboard) has its own ramps, combinator state, governor PIDs with
min-select, pitch reduction (the paper: in tight turns the two shaftlines load
differently) and adaptive logic. The measurements it reads per side are those a real
automation CPU reads (``ShaftMeasurements``: shaft speed, pitch, engine torque, shaft
torque, engine speed); never the ship's speed or the thrust.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from server_controller.adaptive import Resume
from server_controller.config import AutomationConfig
from server_controller.shaftline import ShaftlineController, ShaftlineOutputs, ShaftlineParams, ShaftMeasurements

__all__ = ["N_SIDES", "ShipController"]

N_SIDES = 2  # port, starboard


class ShipController:
    """Both shaftlines of B ship variants; inputs per ship (B,), measurements and outputs per side (B, 2)."""

    def __init__(self, params: ShaftlineParams, batch: int) -> None:
        """Create the controller of ``batch`` ships with parameters of shape (B, 1) or scalars."""
        self.params = params
        self.batch = batch
        self._shaftlines = ShaftlineController(params, (batch, N_SIDES))

    @classmethod
    def from_configs(cls, configs: Sequence[AutomationConfig]) -> ShipController:
        """One ship per config (a batch of variants)."""
        return cls(ShaftlineParams.from_configs(configs), len(configs))

    @property
    def cycle_time(self) -> float:
        """The configured controller cycle time dt (s), shared by the batch."""
        return self.params.cycle_time

    def reset(
        self,
        lever_pct: npt.ArrayLike = 0.0,
        mode: npt.ArrayLike = 0,
        engine_signal: npt.ArrayLike | None = None,
        resume: Resume | None = None,
    ) -> None:
        """Steady start at lever ``lever_pct`` (%, (B,)), ``mode`` ((B,)) and governor signal ((B, 2) or scalar).

        ``resume`` (its fields (B, 2)): the adaptive logics under way to take up again (``ShaftlineController.reset``).
        """
        self._shaftlines.reset(self._per_side(lever_pct), self._per_side(mode), engine_signal, resume)

    def set_tuning(
        self,
        *,
        delta_rpm: float | None = None,
        threshold_rpm: float | None = None,
        delta_phi: float | None = None,
        adaptive: bool | None = None,
    ) -> None:
        """Change delta_rpm (rpm), n_th (rpm), delta_phi (P/D) or the adaptive switch live, both sides."""
        self._shaftlines.set_tuning(
            delta_rpm=delta_rpm, threshold_rpm=threshold_rpm, delta_phi=delta_phi, adaptive=adaptive
        )
        self.params = self._shaftlines.params

    def step(
        self, dt: float, lever_pct: npt.ArrayLike, mode: npt.ArrayLike, meas: ShaftMeasurements
    ) -> ShaftlineOutputs:
        """Advance one cycle.

        Args:
            dt: cycle time (s), normally ``cycle_time``.
            lever_pct: bridge lever (%), shape (B,) or scalar.
            mode: 0 cruising, 1 manoeuvring, shape (B,) or scalar.
            meas: measurements, each of shape (B, 2).

        Returns:
            Commands and internal signals, each of shape (B, 2).
        """
        return self._shaftlines.step(dt, self._per_side(lever_pct), self._per_side(mode), meas)

    def _per_side(self, per_ship: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """A per-ship input (B,) or scalar, repeated on both sides: (B, 2)."""
        a = np.asarray(per_ship, dtype=np.float64)
        if a.ndim == 1:
            a = a[:, None]
        return np.broadcast_to(a, (self.batch, N_SIDES))
