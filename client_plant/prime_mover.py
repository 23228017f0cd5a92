"""Prime movers with their governors, one per shaftline: a high-speed diesel or a two-shaft gas turbine.

Mean-value models (no crank-angle or thermodynamic-cycle detail) over one shaftline of one
ship, floats and NamedTuples, compiled by ``runtime.jit.kernel`` (or run as written with
``HIL_BENCH_PURE=1``). The plant integrates the shaft; the prime mover receives its output speed
n_engine (rev/s at the engine flange, = gear ratio * propeller shaft speed) and returns the brake
torque QE (N m at the engine flange). Both kinds share one step: ``prime_mover_step`` selects
the kind of the ship on its flag ``is_gas_turbine``, takes that kind's share (its torque and the
bounds on the fuel path: ``client_plant.diesel``, ``client_plant.gas_turbine``), runs the
governor (``client_plant.governor``) and the lags.

Signal path, per shaftline: the speed setpoint, the PI governor, its limiters, the GT's fuel
control and the overspeed protections as drawn in ``client_plant.governor`` (which says too why
the governor can never stop the engine by itself), then the fuel actuator (a saturation, then a
first-order lag) and the engine's torque (``client_plant.diesel``, ``client_plant.gas_turbine``).
Normalised: nu = n / n_rated, q = Q / Q_rated, fuel as a fraction of the fuel at the rating point.
The engine's load diagram is ``envelope``'s.

Readings that the paper does not make (ours): each where it is made, in ``client_plant.governor``,
``client_plant.diesel`` and ``client_plant.gas_turbine``; and here, the lags stepped exactly,
exp(-dt / tau) taken at each step (the diesel's fuel lag moves with the speed). Neither kind has
a starting system, so a plant at rest starts from ``stopped_state``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal, NamedTuple

import numpy as np
import numpy.typing as npt
from pydantic import Field

from client_plant.diesel import (
    DieselConfig,
    DieselParams,
    boost_step,
    diesel_brake_torque,
    diesel_envelope,
    diesel_friction,
    diesel_max_torque,
    diesel_params,
    diesel_share,
    diesel_steady_fuel,
)
from client_plant.gas_turbine import (
    GasTurbineConfig,
    GasTurbineParams,
    gas_generator_step,
    gas_power,
    gas_turbine_params,
    gas_turbine_share,
    gt_envelope,
    gt_max_torque,
    gt_steady_fuel,
    gt_steady_ngg,
    gt_torque,
)
from client_plant.governor import (
    GovernorParams,
    GovernorState,
    governor_step,
    lag_step,
    power_line,
)
from runtime.section import Section
from runtime.jit import inline_kernel

__all__ = [
    "DieselConfig",
    "GasTurbineConfig",
    "PrimeMoverConfig",
    "PrimeMoverOutputs",
    "PrimeMoverParams",
    "PrimeMoverState",
    "brake_torque",
    "envelope",
    "envelope_fraction",
    "governor_params",
    "initial_state",
    "max_power_line",
    "max_torque_curve",
    "prime_mover_params",
    "prime_mover_step",
    "reset_trip",
    "rotating_inertia",
    "speed_curve",
    "stopped_state",
    "zero_fuel_torque",
]


class PrimeMoverConfig(Section):
    """Prime mover of one shaftline: its kind and both kinds' data (only the selected one is used)."""

    kind: Literal["diesel", "gas_turbine"] = Field("diesel", description="which prime mover drives the shaft (-)")
    diesel: DieselConfig = Field(default_factory=DieselConfig, description="diesel engine data (SI)")
    gas_turbine: GasTurbineConfig = Field(default_factory=GasTurbineConfig, description="gas turbine data (SI)")

    @property
    def selected(self) -> DieselConfig | GasTurbineConfig:
        """The subsection of the selected kind."""
        return self.gas_turbine if self.kind == "gas_turbine" else self.diesel


class PrimeMoverParams(NamedTuple):
    """Prime-mover parameters of one ship (``prime_mover_params``); the top-level fields are of the selected kind."""

    is_gas_turbine: float  # kind flag, 1.0 gas turbine, 0.0 diesel
    rated_power: float  # P_MCR or P_rated (W)
    rated_speed: float  # (rev/s at the engine)
    rated_torque: float  # QE_lim, the torque at the rating point (N m)
    inertia: float  # engine or PT rotor (kg m2 at engine speed)
    coupling_inertia: float  # (kg m2 at engine speed)
    governor: GovernorParams  # of the selected kind
    diesel: DieselParams
    gas_turbine: GasTurbineParams


class PrimeMoverState(NamedTuple):
    """Governor and engine state of one shaftline; latches are 0.0 / 1.0."""

    integrator: float  # governor integral term I (-, fuel fraction)
    fuel: float  # fuel-actuator position (-): diesel rack, GT fuel valve
    boost: float  # diesel charge-air boost, 0 at none, 1 at MCR (-); held for a GT
    gas_generator_speed: float  # GT N_gg, fraction of rated-power speed (-); held for a diesel
    cutoff: float  # overspeed cut-off latch (hysteresis)
    tripped: float  # overspeed trip latch


class PrimeMoverOutputs(NamedTuple):
    """What the prime mover gives the shaft and the field I/O in one step; flags are 0.0 / 1.0."""

    torque: float  # QE, brake torque at the engine flange (N m)
    power: float  # brake power QE 2 pi n (W)
    fuel: float  # fuel burnt: diesel injected quantity per cycle, GT fuel flow (-, of rated)
    fuel_flow: float  # fuel mass flow (kg/s)
    fuel_demand: float  # governor PI output u before its limiters (-)
    fuel_limit: float  # governor's upper limit on u: torque limiter, diesel smoke limiter (-)
    speed_setpoint: float  # n_set (rev/s at the engine)
    boost: float  # diesel boost (-), 0 for a GT
    gas_generator_speed: float  # GT N_gg (-), 0 for a diesel
    at_torque_limit: float  # governor saturation: torque, smoke or acceleration limit clips the fuel
    overspeed_cutoff: float  # overspeed cut-off in force
    tripped: float  # overspeed trip latched


def governor_params(c: DieselConfig | GasTurbineConfig) -> GovernorParams:
    """The governor of a prime mover's selected config section (``PrimeMoverConfig.selected``)."""
    return GovernorParams(
        rated_speed=float(c.rated_speed),
        idle_speed=float(c.idle_speed),
        kp=float(c.governor_kp),
        ki=float(c.governor_ki),
        cutoff_speed=float(c.overspeed_cutoff_speed),
        release_speed=float(c.overspeed_release_speed),
        trip_speed=float(c.overspeed_trip_speed),
        fuel_max=float(c.fuel_max),
    )


def prime_mover_params(config: PrimeMoverConfig) -> PrimeMoverParams:
    """One ship's prime-mover parameters: both kinds' data, the kind flag and top-level fields of the selected one."""
    sel = config.selected
    diesel, gas_turbine = diesel_params(config.diesel), gas_turbine_params(config.gas_turbine)
    is_gt = config.kind == "gas_turbine"
    return PrimeMoverParams(
        **sel.floats_for(PrimeMoverParams),  # rated power and speed, the inertias
        is_gas_turbine=1.0 if is_gt else 0.0,
        rated_torque=gas_turbine.rated_torque if is_gt else diesel.rated_torque,
        governor=governor_params(sel),
        diesel=diesel,
        gas_turbine=gas_turbine,
    )


# ----------------------------------------------------------------------------------------------
# States
# ----------------------------------------------------------------------------------------------


@inline_kernel
def initial_state(params: PrimeMoverParams, n_engine: float, load_torque: float = 0.0) -> PrimeMoverState:
    """Steady state at engine speed n_engine (rev/s) delivering brake torque load_torque (N m).

    The governor is taken at zero error (its setpoint at n_engine, see
    ``client_plant.governor.signal_for_speed``) and the torque is clipped to the envelope, so a
    load above it gives no steady state. A diesel's N_gg slot holds the GT data's GG idle.
    """
    g = params.gas_turbine
    if params.is_gas_turbine > 0.5:
        x = gt_steady_ngg(load_torque, n_engine, g)
        fuel = gt_steady_fuel(x, g)
        return PrimeMoverState(fuel, fuel, 0.0, x, 0.0, 0.0)
    fuel = diesel_steady_fuel(load_torque, n_engine, params.diesel)
    return PrimeMoverState(fuel, fuel, fuel, g.ngg_idle, 0.0, 0.0)


@inline_kernel
def stopped_state(params: PrimeMoverParams) -> PrimeMoverState:
    """Engine shut down: no fuel, GG at rest, the trip latch set so it stays off until ``reset_trip``.

    A running gas turbine always turns its free power turbine (GG idle gives stall torque),
    so a plant at rest needs this state rather than ``initial_state`` at n = 0.
    """
    return PrimeMoverState(0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


@inline_kernel
def reset_trip(state: PrimeMoverState) -> PrimeMoverState:
    """Operator reset of the overspeed trip latch; the cut-off latch is left as it is."""
    return PrimeMoverState(state.integrator, state.fuel, state.boost, state.gas_generator_speed, state.cutoff, 0.0)


@inline_kernel
def rotating_inertia(params: PrimeMoverParams) -> float:
    """Engine (or PT rotor) plus coupling inertia at engine speed (kg m2), for the plant to reflect."""
    return params.inertia + params.coupling_inertia


# ----------------------------------------------------------------------------------------------
# The load diagram
# ----------------------------------------------------------------------------------------------


@inline_kernel
def max_torque_curve(n_engine: float, params: PrimeMoverParams) -> float:
    """Max torque curve of the load diagram at n_engine (rev/s), without the power line (N m): the selected kind's."""
    nu = n_engine / params.rated_speed
    if params.is_gas_turbine > 0.5:
        return params.rated_torque * gt_max_torque(nu, params.gas_turbine)
    return params.rated_torque * diesel_max_torque(nu, params.diesel)


@inline_kernel
def max_power_line(n_engine: float, params: PrimeMoverParams) -> float:
    """Torque on the max power line at n_engine (rev/s), P_max / (2 pi n) (N m); infinite at n = 0."""
    return params.rated_torque * power_line(n_engine / params.rated_speed)


@inline_kernel
def envelope(n_engine: float, params: PrimeMoverParams) -> float:
    """Engine load diagram: the max brake torque QE_max(n) the governor allows at n_engine (rev/s) (N m).

    QE_max(n) = min(max torque curve, P_max / (2 pi n)), not below zero: the envelope the
    kind's torque limiter takes.
    """
    nu = n_engine / params.rated_speed
    if params.is_gas_turbine > 0.5:
        return params.rated_torque * gt_envelope(nu, params.gas_turbine)
    return params.rated_torque * diesel_envelope(nu, params.diesel)


@inline_kernel
def envelope_fraction(n_engine: float, torque: float, params: PrimeMoverParams) -> float:
    """Where a working point (n_engine rev/s, torque N m) sits in the load diagram: QE / QE_max(n) (-), inf at QE_max = 0."""
    env = envelope(n_engine, params)
    if env > 0.0:
        return torque / env
    return math.inf


@inline_kernel
def zero_fuel_torque(n_engine: float, params: PrimeMoverParams) -> float:
    """Brake torque at n_engine (rev/s) with no fuel and, for a GT, the gas generator stopped (N m): the least QE."""
    if params.is_gas_turbine > 0.5:
        return 0.0
    return -params.rated_torque * diesel_friction(n_engine / params.rated_speed, params.diesel)


def speed_curve(
    curve: Callable[[float, PrimeMoverParams], float], n_engine: npt.ArrayLike, params: PrimeMoverParams
) -> npt.NDArray[np.float64]:
    """A load-diagram kernel (``envelope``, ``max_torque_curve``, ...) at each speed of an array (rev/s): N m, same shape.

    For the analysis plots; a plain loop over the scalar kernel, never a second implementation.
    """
    n = np.asarray(n_engine, dtype=np.float64)
    return np.array([curve(float(v), params) for v in n.ravel()], dtype=np.float64).reshape(n.shape)


# ----------------------------------------------------------------------------------------------
# The step
# ----------------------------------------------------------------------------------------------


@inline_kernel
def brake_torque(state: PrimeMoverState, n_engine: float, params: PrimeMoverParams) -> float:
    """Brake torque QE (N m at the engine flange) of a state at engine speed n_engine (rev/s)."""
    if params.is_gas_turbine > 0.5:
        g = params.gas_turbine
        return gt_torque(gas_power(state.gas_generator_speed, g), state.fuel, n_engine / g.rated_speed, g)
    return diesel_brake_torque(state.fuel, n_engine, params.diesel)


@inline_kernel
def prime_mover_step(
    dt: float,
    state: PrimeMoverState,
    signal: float,
    n_engine: float,
    params: PrimeMoverParams,
) -> tuple[PrimeMoverState, PrimeMoverOutputs]:
    """Advance the governor and engine by dt (s); the outputs belong to the start of the step.

    Args:
        dt: time step (s); the lags are stepped exactly, the integrator by Euler (needs dt << Kp/Ki).
        state: state at the start of the step.
        signal: engine signal S (-) from the automation, clipped to [0, 1].
        n_engine: engine (GT: power-turbine) speed (rev/s), from the plant's shaft.
        params: the ship's prime-mover parameters.

    Returns:
        The state at the end of the step, and the outputs: QE acts on the shaft over the step.
    """
    p = params
    is_gt = p.is_gas_turbine > 0.5
    if is_gt:
        share = gas_turbine_share(state.fuel, state.gas_generator_speed, n_engine, p.gas_turbine, p.governor.fuel_max)
    else:
        share = diesel_share(state.fuel, state.boost, n_engine, p.diesel, p.governor.fuel_max)
    governed, gov = governor_step(
        dt, GovernorState(state.integrator, state.cutoff, state.tripped), signal, n_engine, share.fuel_path, p.governor
    )
    fuel = lag_step(state.fuel, gov.fuel_command, share.tau, dt)
    # The slow state of the kind: the diesel's boost lags the fuel burnt, the GT's N_gg the fuel
    # flow's steady speed (a coast-down once tripped); the other kind's is held.
    if is_gt:
        boost = state.boost
        x = gas_generator_step(dt, state.gas_generator_speed, state.fuel, governed.tripped > 0.5, p.gas_turbine)
    else:
        boost = boost_step(dt, state.boost, share.burnt, p.diesel)
        x = state.gas_generator_speed
    new = PrimeMoverState(governed.integrator, fuel, boost, x, governed.cutoff, governed.tripped)
    out = PrimeMoverOutputs(
        torque=share.torque,
        power=share.torque * math.tau * n_engine,  # 2 pi n_engine (rad/s)
        fuel=share.burnt,
        fuel_flow=share.flow,
        fuel_demand=gov.fuel_demand,
        fuel_limit=share.fuel_path.u_hi,
        speed_setpoint=gov.speed_setpoint,
        boost=0.0 if is_gt else state.boost,
        gas_generator_speed=state.gas_generator_speed if is_gt else 0.0,
        at_torque_limit=gov.at_torque_limit,
        overspeed_cutoff=gov.overspeed_cutoff,
        tripped=gov.tripped,
    )
    return new, out
