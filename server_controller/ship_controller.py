"""The ship's propulsion controller: two shaftlines controlled independently, one ship or a batch.

One bridge lever and one mode selector per ship drive both shaftlines; each side (0 port,
1 starboard) has its own ramps, combinator state, governor PIDs with min-select, pitch
reduction (the paper: in tight turns the two shaftlines load differently) and adaptive logic,
all stepped by ``shaftline_step`` with the ship's one ``ShaftlineParams``.

``ship_step`` is the cycle of one ship; ``ShipController`` is the thin class the tag server
and the offline runs hold: B ships' states and parameters in ``runtime.jit.ship_list``s that
one compiled call per cycle steps in place (``_ships_step``), ``reset`` and live tuning
between cycles.

Rows, for the offline driver and the recording: measurements ``MEAS_SIZE`` floats, each
``ShaftMeasurements`` field in order with 2 slots [port, starboard]; outputs ``OUT_SIZE``
floats, each ``ShaftlineOutputs`` field in order with 2 slots.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
import numpy.typing as npt

from runtime import jit, kernel_cache
from runtime.jit import MODELS, inline_kernel, kernel, list_get, list_set, ship_list
from runtime.kernel_cache import refresh_kernel_caches
from server_controller.config import AutomationConfig
from server_controller.shaftline import (
    REV_S_PER_RPM,
    ShaftlineOutputs,
    ShaftlineParams,
    ShaftlineState,
    ShaftMeasurements,
    shaftline_params,
    shaftline_reset,
    shaftline_step,
)

__all__ = [
    "KERNEL_MODULES",
    "MEAS_SIZE",
    "MODELS",
    "OUTPUT_FIELDS",
    "OUT_SIZE",
    "Resume",
    "ShipController",
    "ShipState",
    "compiles_first",
    "make_controller",
    "output_field",
    "outputs_of",
    "ship_step",
    "ship_step_row",
]

_N_SIDES = 2  # port, starboard

KERNEL_MODULES = (
    "runtime.scalar",
    "server_controller.blocks",
    "server_controller.adaptive",
    "server_controller.shaftline",
    "server_controller.ship_controller",
)
"""The modules of the controller's numba-cached code."""

refresh_kernel_caches(KERNEL_MODULES)  # before any kernel is loaded from numba's cache: the first call loads it

OUTPUT_FIELDS: tuple[str, ...] = ShaftlineOutputs._fields
MEAS_SIZE = _N_SIDES * len(ShaftMeasurements._fields)
OUT_SIZE = _N_SIDES * len(OUTPUT_FIELDS)
_INT_OUTPUTS = ("selected", "logic", "logic_phase")
_BOOL_OUTPUTS = ("idle_forced",)
_OUTPUT_INDEX = {name: j for j, name in enumerate(OUTPUT_FIELDS)}


class ShipState(NamedTuple):
    """Both shaftlines' states of one ship."""

    port: ShaftlineState
    starboard: ShaftlineState


@dataclass(frozen=True)
class Resume:
    """The adaptive logics under way when a controller stopped, per side, NaN where none was: taken up again at its warm restart."""

    crash_stop_pitch: npt.ArrayLike = np.nan
    """The crash stop's pitch setpoint (P/D): ``adaptive.crash_stop_resume``."""
    slam_start_speed: npt.ArrayLike = np.nan
    """The slam start's shaft speed setpoint (rev/s), n_bar's start: ``adaptive.slam_start_resume``."""


# ------------------------------------------------------------------------ the cycle


@inline_kernel
def _side(meas: np.ndarray, i: int) -> ShaftMeasurements:
    """Side ``i``'s measurements from a measurement row."""
    return ShaftMeasurements(meas[i], meas[2 + i], meas[4 + i], meas[6 + i], meas[8 + i])


@inline_kernel
def ship_step(
    dt: float, state: ShipState, lever_pct: float, mode: float, meas: np.ndarray, params: ShaftlineParams
) -> tuple[ShipState, tuple[ShaftlineOutputs, ShaftlineOutputs]]:
    """One cycle of ``dt`` (s) of one ship: lever (%), mode, a measurement row in; (port, starboard) outputs out."""
    port, o0 = shaftline_step(dt, state.port, lever_pct, mode, _side(meas, 0), params)
    stbd, o1 = shaftline_step(dt, state.starboard, lever_pct, mode, _side(meas, 1), params)
    return ShipState(port, stbd), (o0, o1)


@inline_kernel
def ship_step_row(
    dt: float, state: ShipState, lever_pct: float, mode: float, meas: np.ndarray, params: ShaftlineParams, out: np.ndarray
) -> ShipState:
    """``ship_step`` with its outputs written into the output row ``out`` (the batch drivers' record)."""
    state, (o0, o1) = ship_step(dt, state, lever_pct, mode, meas, params)
    for j in range(len(o0)):
        out[2 * j] = o0[j]
        out[2 * j + 1] = o1[j]
    return state


@kernel
def _ships_step(dt: float, states: Any, lever_pct: np.ndarray, mode: np.ndarray, meas: np.ndarray, params: Any,
               out: np.ndarray) -> None:  # fmt: skip
    """One cycle of every ship of a batch: ``states[b]`` advanced in place, its outputs in ``out[b]``."""
    for b in range(len(states)):
        states[b] = ship_step_row(dt, states[b], lever_pct[b], mode[b], meas[b], params[b], out[b])


# ------------------------------------------------------------------------ rows


def output_field(rows: np.ndarray, name: str, copy: bool = True) -> np.ndarray:
    """The field ``name`` of output rows (..., OUT_SIZE) as (..., 2), int64 or bool where that field is.

    Raises:
        KeyError: not a ``ShaftlineOutputs`` field.
    """
    j = 2 * _OUTPUT_INDEX[name]
    return _typed(name, rows[..., j : j + 2], copy)


def _typed(name: str, a: np.ndarray, copy: bool) -> np.ndarray:
    """An output field's slots as its type: int64 codes, a bool flag, or float64 (a copy, or a view)."""
    if name in _INT_OUTPUTS:
        return a.astype(np.int64)
    if name in _BOOL_OUTPUTS:
        return a != 0.0
    return a.copy() if copy else a


def outputs_of(rows: np.ndarray, copy: bool = True) -> ShaftlineOutputs:
    """Output rows (..., OUT_SIZE) as ``ShaftlineOutputs`` of arrays (..., 2): copies, or views of ``rows``."""
    fields = (rows.copy() if copy else rows).reshape(rows.shape[:-1] + (len(OUTPUT_FIELDS), _N_SIDES))
    return ShaftlineOutputs(*(_typed(name, fields[..., j, :], False) for j, name in enumerate(OUTPUT_FIELDS)))


# ------------------------------------------------------------------------ the class


class ShipController:
    """Both shaftlines of B ship variants; inputs per ship (B,), measurements and outputs per side (B, 2)."""

    def __init__(
        self,
        params: Sequence[ShaftlineParams],
        lever_pct: npt.ArrayLike = 0.0,
        mode: npt.ArrayLike = 0,
        engine_signal: npt.ArrayLike | None = None,
    ) -> None:
        """The controller of one ship per parameter set, reset steady (``reset``; default zero thrust in cruising mode).

        Raises:
            ValueError: no ship, or ships of different cycle times.
        """
        times = {p.cycle_time for p in params}
        if len(times) != 1:
            raise ValueError(f"all ships of a batch must share one cycle time, got {sorted(times) or 'no ship'}")
        self.batch = len(params)
        self._params = ship_list(params)
        # the same parameters as Python objects: read back from the ship list they would be unboxed
        # one by one (some 45 us a ship); no kernel writes them, only set_tuning, which keeps both
        self._in_force = tuple(params)
        self._states: Any = None
        self._meas = np.zeros((self.batch, MEAS_SIZE))
        self._out = np.zeros((self.batch, OUT_SIZE))
        self.reset(lever_pct, mode, engine_signal)

    @classmethod
    def from_configs(cls, configs: Sequence[AutomationConfig]) -> ShipController:
        """One ship per config (a batch of variants)."""
        return cls([shaftline_params(c) for c in configs])

    @property
    def params(self) -> tuple[ShaftlineParams, ...]:
        """The parameters in force of each ship (after any ``set_tuning``)."""
        return self._in_force

    @property
    def cycle_time(self) -> float:
        """The configured controller cycle time dt (s), shared by the batch."""
        return float(self._in_force[0].cycle_time)

    @property
    def kernel_data(self) -> tuple[Any, Any]:
        """The ship lists (states, parameters) that a compiled driver steps in place, ``ship_step`` per ship."""
        return self._states, self._params

    def reset(
        self,
        lever_pct: npt.ArrayLike = 0.0,
        mode: npt.ArrayLike = 0,
        engine_signal: npt.ArrayLike | None = None,
        resume: Resume | None = None,
    ) -> None:
        """Steady start at lever ``lever_pct`` (%, (B,)), ``mode`` ((B,)) and governor signal ((B, 2), scalar, None: steady).

        ``resume`` (its fields (B, 2)): the adaptive logics under way to take up again (``shaftline_reset``).
        """
        b_, s_ = self.batch, _N_SIDES
        lever = np.broadcast_to(np.asarray(lever_pct, dtype=np.float64).reshape(-1), (b_,))
        mode_ = np.broadcast_to(np.asarray(mode, dtype=np.float64).reshape(-1), (b_,))
        signal = np.broadcast_to(np.nan if engine_signal is None else np.asarray(engine_signal, dtype=np.float64), (b_, s_))
        r = resume or Resume()
        crash = np.broadcast_to(np.asarray(r.crash_stop_pitch, dtype=np.float64), (b_, s_))
        slam = np.broadcast_to(np.asarray(r.slam_start_speed, dtype=np.float64), (b_, s_))
        self._states = ship_list([
            ShipState(*(
                shaftline_reset(float(lever[b]), float(mode_[b]), float(signal[b, i]), float(crash[b, i]),
                                float(slam[b, i]), p)
                for i in range(s_)
            ))
            for b, p in enumerate(self.params)
        ])  # fmt: skip

    def set_tuning(
        self,
        *,
        delta_rpm: float | None = None,
        threshold_rpm: float | None = None,
        delta_phi: float | None = None,
        adaptive: bool | None = None,
    ) -> None:
        """Change the operator's tuning between two cycles, every ship and side, keeping every state.

        Args:
            delta_rpm: slam-start speed tolerance delta_rpm (rpm).
            threshold_rpm: crash-stop threshold n_th (rpm).
            delta_phi: largest pitch reduction delta_phi (P/D).
            adaptive: adaptive logics enabled.
        """
        tuned = []
        for b, p in enumerate(self._in_force):
            slam, crash, red = p.slam_start, p.crash_stop, p.pitch_reduction
            if delta_rpm is not None:
                slam = slam._replace(delta_speed=float(delta_rpm) * REV_S_PER_RPM)
            if threshold_rpm is not None:
                crash = crash._replace(threshold_speed=float(threshold_rpm) * REV_S_PER_RPM)
            if delta_phi is not None:
                red = red._replace(delta_phi=float(delta_phi))
            on = p.adaptive if adaptive is None else bool(adaptive)
            tuned.append(p._replace(slam_start=slam, crash_stop=crash, pitch_reduction=red, adaptive=on))
            list_set(self._params, b, tuned[-1])
        self._in_force = tuple(tuned)

    def step(
        self,
        dt: float,
        lever_pct: npt.ArrayLike,
        mode: npt.ArrayLike,
        meas: ShaftMeasurements,
        held: tuple[bool, bool] = (False, False),
    ) -> ShaftlineOutputs:
        """Advance one cycle.

        Args:
            dt: cycle time (s), normally ``cycle_time``.
            lever_pct: bridge lever (%), shape (B,) or scalar.
            mode: 0 cruising, 1 manoeuvring, shape (B,) or scalar.
            meas: measurements, each of shape (B, 2) (or broadcast to it).
            held: per side (port, starboard), a degraded shaftline whose every block keeps its
                state this cycle (its measurements cannot be used); its outputs are not to be sent.

        Returns:
            Commands and internal signals, each of shape (B, 2).
        """
        lever = np.broadcast_to(np.asarray(lever_pct, dtype=np.float64).reshape(-1), (self.batch,))
        mode_ = np.broadcast_to(np.asarray(mode, dtype=np.float64).reshape(-1), (self.batch,))
        for j, value in enumerate(meas):  # each (B, 2), (2,) or a scalar, into the measurement rows
            self._meas[:, 2 * j : 2 * j + 2] = value
        before = [list_get(self._states, b) for b in range(self.batch)] if any(held) else []
        _ships_step(float(dt), self._states, np.ascontiguousarray(lever), np.ascontiguousarray(mode_), self._meas,
                   self._params, self._out)  # fmt: skip
        for b, old in enumerate(before):  # the held sides' states put back: frozen integrators and ramps
            new = list_get(self._states, b)
            list_set(self._states, b, ShipState(*(o if h else n for o, n, h in zip(old, new, held, strict=True))))
        return outputs_of(self._out)


# ------------------------------------------------------------------------ making one


def compiles_first(model: str = "compiled") -> bool:
    """Whether making the controller compiles its code first (seconds, once: not in numba's cache)."""
    return kernel_cache.compiles_first(model, KERNEL_MODULES, __name__)


def make_controller(model: Literal["compiled", "numpy"], config: AutomationConfig) -> ShipController:
    """The controller of one ship, its code loaded (or compiled) by one scratch cycle, reset to a steady start at lever 0.

    ``model`` must name how this process imported the models: "compiled", or "numpy" with
    ``HIL_BENCH_PURE=1`` (the same source run uncompiled).

    Raises:
        ValueError: an unknown model name, or one this process's models were not imported as.
    """
    jit.check_model(model, "controller")
    controller = ShipController([shaftline_params(config)])
    controller.step(controller.cycle_time, 0.0, 0, ShaftMeasurements(0.0, 0.0, 0.0, 0.0))
    controller.reset(0.0, 0)
    return controller
