"""The prime mover's speed governor with its limiters and overspeed protections, one shaftline.

Normalised as in ``client_plant.prime_mover``: speeds as fractions of the rated speed
(nu = n / n_rated), fuel as a fraction of the fuel at the rating point. One step of the
governor, between the engine kind's share of the step (``client_plant.diesel.diesel_share``,
``client_plant.gas_turbine.gas_turbine_share``: its torque and the bounds it sets on the fuel
path, ``FuelPath``) and the fuel actuator's lag::

    S in [0, 1] -> speed setpoint  n_set = n_idle + S (n_rated - n_idle)
      -> PI speed governor         u = Kp e + I,  e = (n_set - n) / n_rated,
                                   I' = Ki e + (Ki / Kp) (u_applied - u)   (back-calculation)
      -> governor limiters         u_lo <= u <= u_hi: the torque limiter u_Q(n), the diesel's
                                   smoke limiter u_b(boost), the GT's GG idle fuel phi_idle
      -> GT fuel control           phi = u + K_f (u - phi_ss(N_gg)), clipped to the
                                   deceleration / acceleration schedules [c_lo, c_hi]
                                   (the identity for a diesel: K_f = phi_ss = 0)
      -> overspeed protections     cut-off: fuel to its lower bound c_lo above nu_co, with
                                   hysteresis (released below nu_rel); trip: fuel 0 above
                                   nu_trip, latched until the operator's reset

The back-calculation takes the fuel actually commanded, referred back through the fuel control
(the limiters, the schedules, the cut-off and the trip), so the integrator never winds up. The
governor can never stop the engine by itself: its setpoint is at least idle speed and its least
fuel holds idle; only the trip shuts the fuel off.

Reading that the paper does not make (ours, change it here): the torque limiter is a fuel limit
from the steady torque map (the kinds give it as ``FuelPath.u_hi``), not a torque feedback loop.

Also here, for both kinds: the exact first-order lag step (``lag_step``) and the max power line
(``power_line``) that both envelopes take.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from runtime.jit import inline_kernel
from runtime.scalar import clip, maximum, minimum

__all__ = [
    "FuelPath",
    "GovernorOutputs",
    "GovernorParams",
    "GovernorState",
    "KindShare",
    "check_protection_speeds",
    "governor_step",
    "lag_step",
    "power_line",
    "signal_for_speed",
    "speed_setpoint",
]

_STANDSTILL = 1e-9  # speed fraction (-) below which the max power line is taken as infinite


class GovernorParams(NamedTuple):
    """Governor data of one shaftline's prime mover, of its selected kind (``client_plant.prime_mover.governor_params``)."""

    rated_speed: float  # n_rated (rev/s at the engine)
    idle_speed: float  # n_idle, the setpoint at S = 0 (rev/s)
    kp: float  # Kp (-): fuel fraction per rated-speed fraction
    ki: float  # Ki (1/s): fuel fraction per rated-speed fraction and s
    cutoff_speed: float  # overspeed cut-off nu_co (-) of rated
    release_speed: float  # cut-off release nu_rel (-) of rated
    trip_speed: float  # overspeed trip nu_trip (-) of rated
    fuel_max: float  # fuel actuator saturation (-) of rated fuel


class GovernorState(NamedTuple):
    """The governor's state: its integral term and the protections' latches (0.0 / 1.0)."""

    integrator: float  # I (-, fuel fraction)
    cutoff: float  # overspeed cut-off latch (hysteresis)
    tripped: float  # overspeed trip latch


class FuelPath(NamedTuple):
    """The bounds an engine kind sets on the fuel path at one instant (-, fractions of rated fuel)."""

    u_lo: float  # least governor output: 0 (diesel), GG idle fuel (GT)
    u_hi: float  # torque limiter u_Q, and the diesel's smoke limiter u_b, under the saturation
    lead: float  # fuel-control gain K_f, 0 for a diesel
    steady: float  # fuel phi_ss(N_gg) that holds the current N_gg (GT), 0 for a diesel
    c_lo: float  # GT deceleration schedule, 0 for a diesel (the cut-off's fuel)
    c_hi: float  # GT acceleration schedule, the actuator saturation for a diesel


class KindShare(NamedTuple):
    """One engine kind's share of a prime-mover step, at the state of its start."""

    torque: float  # QE, brake torque (N m at the engine flange)
    burnt: float  # fuel burnt (-): diesel injected quantity per cycle, GT fuel flow
    flow: float  # fuel mass flow (kg/s)
    tau: float  # fuel-actuator time constant (s)
    fuel_path: FuelPath  # the bounds on the governor's fuel path


class GovernorOutputs(NamedTuple):
    """What one governor step commands and shows; flags 0.0 / 1.0."""

    fuel_command: float  # fuel command to the actuator (-), before its lag
    fuel_demand: float  # PI output u before the limiters (-)
    speed_setpoint: float  # n_set (rev/s at the engine)
    at_torque_limit: float  # the torque, smoke or acceleration limit clips the fuel
    overspeed_cutoff: float  # the cut-off in force
    tripped: float  # the trip latched


def check_protection_speeds(release: float, cutoff: float, trip: float) -> None:
    """Check 1 < release < cut-off < trip speed, each (-) of rated (the two kinds' config validators).

    Raises:
        ValueError: the speeds are out of order.
    """
    if not 1.0 < release < cutoff < trip:
        raise ValueError("need 1 < overspeed_release_speed < overspeed_cutoff_speed < overspeed_trip_speed")


# ----------------------------------------------------------------------------------------------
# Shared by both kinds
# ----------------------------------------------------------------------------------------------


@inline_kernel
def power_line(nu: float) -> float:
    """Max power line as a torque fraction (-), 1/nu; infinite at standstill (nu <= 1e-9)."""
    if nu > _STANDSTILL:
        return 1.0 / nu
    return math.inf


@inline_kernel
def lag_step(x: float, target: float, tau: float, dt: float) -> float:
    """Exact step over dt (s) of x' = (target - x) / tau (tau in s) with the target held: stable for any dt."""
    return target + (x - target) * math.exp(-dt / tau)


# ----------------------------------------------------------------------------------------------
# The governor
# ----------------------------------------------------------------------------------------------


@inline_kernel
def speed_setpoint(signal: float, params: GovernorParams) -> float:
    """Governor speed setpoint n_set = n_idle + S (n_rated - n_idle) (rev/s), S (-) clipped to [0, 1]."""
    s = clip(signal, 0.0, 1.0)
    return params.idle_speed + s * (params.rated_speed - params.idle_speed)


@inline_kernel
def signal_for_speed(n_engine: float, params: GovernorParams) -> float:
    """Engine signal S (-) whose setpoint is n_engine (rev/s), clipped to [0, 1]."""
    return clip((n_engine - params.idle_speed) / (params.rated_speed - params.idle_speed), 0.0, 1.0)


@inline_kernel
def governor_step(
    dt: float,
    state: GovernorState,
    signal: float,
    n_engine: float,
    path: FuelPath,
    params: GovernorParams,
) -> tuple[GovernorState, GovernorOutputs]:
    """Advance the governor by dt (s): the fuel command for the actuator, from the setpoint through the protections.

    Args:
        dt: time step (s); the integrator is stepped by Euler (needs dt << Kp/Ki).
        state: the governor's state at the start of the step.
        signal: engine signal S (-) from the automation, clipped to [0, 1].
        n_engine: engine (GT: power-turbine) speed (rev/s).
        path: the bounds the engine's kind sets on the fuel path at the start of the step.
        params: the governor's parameters.

    Returns:
        The state at the end of the step (the latches as they stand over it), and the outputs.
    """
    p = params
    n_set = speed_setpoint(signal, p)
    error = (n_set - n_engine) / p.rated_speed
    demand = p.kp * error + state.integrator
    nu = n_engine / p.rated_speed
    cut = nu > p.cutoff_speed or (state.cutoff > 0.5 and nu > p.release_speed)  # with hysteresis
    trip = state.tripped > 0.5 or nu > p.trip_speed  # latched
    governed = maximum(minimum(demand, path.u_hi), path.u_lo)
    # GT fuel control: an N_gg loop in fuel terms (phi_ss(N_gg) is the fuel that holds the GG
    # where it is); it speeds the GG up by 1 + K_f, and the schedules bind on large steps.
    led = governed + path.lead * (governed - path.steady)
    controlled = maximum(minimum(led, path.c_hi), path.c_lo)
    if trip:
        command, applied = 0.0, 0.0
    elif cut:
        command, applied = path.c_lo, path.u_lo
    else:
        # Back-calculation from the fuel actually commanded, referred back through the fuel control.
        command, applied = controlled, (controlled + path.lead * path.steady) / (1.0 + path.lead)
    integrator = state.integrator + dt * p.ki * (error + (applied - demand) / p.kp)
    limited = (demand > path.u_hi or led > path.c_hi) and not cut and not trip
    cutoff, tripped = 1.0 if cut else 0.0, 1.0 if trip else 0.0
    out = GovernorOutputs(
        fuel_command=command,
        fuel_demand=demand,
        speed_setpoint=n_set,
        at_torque_limit=1.0 if limited else 0.0,
        overspeed_cutoff=cutoff,
        tripped=tripped,
    )
    return GovernorState(integrator, cutoff, tripped), out
