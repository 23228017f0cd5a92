"""Aero-derivative two-shaft gas turbine with free power turbine: gas power, PT line, fuel schedules.

Mean-value model of one shaftline's gas turbine, its governor in ``client_plant.governor``.
x = N_gg, the gas-generator speed as a fraction of its speed at rated power; nu = n / n_rated
the power-turbine (PT) speed fraction; torques as fractions of Q_rated, fuel flow as a fraction
of the rated fuel flow::

    gas power  g(x) = g_i + (1 - g_i) ((x - x_i) / (1 - x_i))^p   above GG idle x_i,
               g(x) = g_i (x - x_s) / (x_i - x_s)                 below, 0 under x_s
    PT torque  QE = Q_rated g(N_gg) (k - (k - 1) nu)              free power turbine, stall ratio k
    Willans    phi_ss(x) = phi_0 + (1 - phi_0) g(x)               fuel that holds N_gg steady
    GG         N_gg' = (N_ss(phi) - N_gg) / tau_gg,  N_ss the inverse of phi_ss
    envelope   min(QE_lim, max power line 1/nu, PT line at N_gg,max), not below zero
    fuel path  u >= phi_idle = phi_ss(x_i), u <= phi_ss(N_gg at the envelope torque);
               phi = u + K_f (u - phi_ss(N_gg)) within the schedules
               [max(phi_ss - decel margin, phi_idle), min(phi_ss + accel margin, fuel_max)]

Readings that the paper does not make (ours, change them here):
- The torque is not clipped at the envelope: when the PT speed is pulled down faster than the
  gas generator can follow (tau_gg), QE rises along the turbine characteristic above the
  envelope for a few seconds, as a real one does.
- The power is quasi-steady in N_gg (fuel matched to the GG speed, which the schedules keep
  within a margin); with the fuel shut off by a trip the flame goes out and the PT torque drops
  to zero at once while the GG coasts down (tau_rundown).
- No starting system: after the trip's reset the gas turbine relights at once.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pydantic import Field, model_validator

from client_plant.governor import FuelPath, KindShare, check_protection_speeds, lag_step, power_line
from runtime.section import Section
from runtime.jit import inline_kernel, kernel
from runtime.scalar import clip, maximum, minimum

__all__ = [
    "GasTurbineConfig",
    "GasTurbineParams",
    "fuel_steady_ngg",
    "gas_generator_step",
    "gas_power",
    "gas_turbine_params",
    "gas_turbine_share",
    "gt_envelope",
    "gt_max_torque",
    "gt_steady_fuel",
    "gt_steady_ngg",
    "gt_torque",
    "limit_ngg",
    "ngg_for_power",
    "power_for_torque",
    "pt_line",
    "willans_fuel",
]


class GasTurbineConfig(Section):
    """Aero-derivative two-shaft gas turbine with free power turbine (defaults: LM1600 class)."""

    rated_power: float = Field(
        14.0e6, gt=0, description="max continuous power at the PT shaft (W); LM1600 14.9 MW ISO, less installation losses"
    )
    rated_speed: float = Field(7000.0 / 60.0, gt=0, description="rated power-turbine speed (rev/s); 7000 rpm")
    gear_ratio: float = Field(
        41.15, gt=0, description="reduction gear ratio i = power-turbine speed / shaft speed (-) of this installation"
    )
    idle_speed: float = Field(
        2800.0 / 60.0,
        gt=0,
        description="PT speed setpoint at S = 0 (rev/s); 2800 rpm = 40 %, the diesel's propeller idle (80 rpm) through 35:1",
    )
    max_torque: float = Field(
        1.0, gt=0, description="max continuous PT torque QE_lim, fraction of rated torque (-)"
    )
    stall_torque_ratio: float = Field(
        2.0, gt=1, description="PT torque at standstill over torque at rated speed, same gas generator state (-)"
    )
    ngg_idle: float = Field(
        0.65, gt=0, lt=1, description="gas-generator idle speed, fraction of its speed at rated power (-)"
    )
    ngg_max: float = Field(
        1.03, ge=1, description="max gas-generator speed (its speed limiter), fraction of rated-power speed (-)"
    )
    ngg_self_sustaining: float = Field(
        0.5, gt=0, description="GG speed below which it yields no gas power, fraction (-); run-down only"
    )
    gas_power_at_idle: float = Field(
        0.03, gt=0, lt=1, description="PT power at rated PT speed with the GG at idle, fraction of rated (-)"
    )
    gas_power_exponent: float = Field(
        1.5, gt=0, description="exponent p of the gas-power line g(N_gg) above idle (-)"
    )
    fuel_at_zero_power: float = Field(
        0.15,
        ge=0,
        lt=1,
        description="Willans-line intercept: fuel flow at zero gas power, fraction of rated fuel flow (-)",
    )
    sfc: float = Field(
        0.235 / 3.6e6,
        gt=0,
        description="specific fuel consumption at rated power (kg/J); 235 g/kWh = 36 % thermal efficiency",
    )
    fuel_max: float = Field(1.2, gt=1, description="fuel-valve full opening, fraction of rated fuel flow (-)")
    flameout_fuel: float = Field(
        0.5,
        gt=0,
        lt=1,
        description="fuel flow below which the combustor flames out and the PT gives no torque, "
        "fraction of the GG idle fuel (-); reached only when the trip shuts the fuel off",
    )
    fuel_valve_time_constant: float = Field(0.05, gt=0, description="fuel metering valve lag (s)")
    gg_time_constant: float = Field(
        1.5, gt=0, description="gas-generator speed lag behind its fuel-steady speed (s)"
    )
    gg_rundown_time_constant: float = Field(
        20.0, gt=0, description="gas-generator coast-down lag with the fuel shut off (s)"
    )
    accel_fuel_margin: float = Field(
        0.10,
        gt=0,
        description="acceleration schedule: max fuel above the steady fuel at the current N_gg, fraction of rated (-)",
    )
    decel_fuel_margin: float = Field(
        0.15,
        gt=0,
        description="deceleration schedule: max fuel below the steady fuel at the current N_gg, fraction of rated (-)",
    )
    fuel_control_gain: float = Field(
        2.0,
        ge=0,
        description="fuel control's N_gg loop gain K_f (-): phi = u + K_f (u - phi_ss(N_gg)), "
        "GG lag seen by the governor tau_gg / (1 + K_f)",
    )
    governor_kp: float = Field(
        1.0,
        gt=0,
        description="governor proportional gain (-): fuel fraction per rated-speed fraction; with "
        "ki, damping ratio >= 0.5 for PT-referred shaft starting times 1.3-3 s, light to heavy pitch",
    )
    governor_ki: float = Field(
        0.3, ge=0, description="governor integral gain (1/s): fuel fraction per rated-speed fraction and s"
    )
    overspeed_cutoff_speed: float = Field(
        1.06, gt=1, description="PT overspeed: fuel to the deceleration floor, fraction of rated speed (-)"
    )
    overspeed_release_speed: float = Field(
        1.02, gt=0, description="speed below which the cut-off releases (hysteresis), fraction of rated (-)"
    )
    overspeed_trip_speed: float = Field(
        1.10, gt=1, description="PT overspeed trip (fuel shut off, latched), fraction of rated speed (-)"
    )
    inertia: float = Field(30.0, gt=0, description="power-turbine rotor inertia, at PT speed (kg m2)")
    coupling_inertia: float = Field(
        5.0, ge=0, description="high-speed coupling shaft inertia, at PT speed (kg m2)"
    )

    @model_validator(mode="after")
    def _check_ordering(self) -> GasTurbineConfig:
        """Speeds and limits in the order the governor needs."""
        if not self.idle_speed < self.rated_speed:
            raise ValueError("need idle_speed < rated_speed")
        if not self.ngg_self_sustaining < self.ngg_idle:
            raise ValueError("need ngg_self_sustaining < ngg_idle")
        check_protection_speeds(
            self.overspeed_release_speed, self.overspeed_cutoff_speed, self.overspeed_trip_speed
        )
        return self


class GasTurbineParams(NamedTuple):
    """Gas turbine data of one shaftline (``gas_turbine_params``); fractions of the rated point; the last fields derived."""

    rated_torque: float  # Q_rated = P_rated / (2 pi n_rated) (N m)
    rated_speed: float  # PT n_rated (rev/s)
    max_torque: float  # QE_lim (-)
    stall_torque_ratio: float  # k (-)
    ngg_idle: float  # x_i (-)
    ngg_max: float  # GG speed limiter (-)
    ngg_self_sustaining: float  # x_s (-)
    gas_power_at_idle: float  # g_i (-)
    gas_power_exponent: float  # p (-)
    fuel_at_zero_power: float  # phi_0 (-)
    fuel_valve_time_constant: float  # (s)
    gg_time_constant: float  # tau_gg (s)
    gg_rundown_time_constant: float  # tau_rundown (s)
    accel_fuel_margin: float  # (-)
    decel_fuel_margin: float  # (-)
    fuel_control_gain: float  # K_f (-)
    flameout_fuel: float  # (-) of idle fuel
    fuel_flow_rated: float  # sfc * P_rated (kg/s)
    gas_power_at_max: float  # g(N_gg,max) (-)
    idle_fuel: float  # phi_idle = phi_ss(N_gg,idle) (-)


def gas_turbine_params(c: GasTurbineConfig) -> GasTurbineParams:
    """The gas turbine's parameters from its config section (its fields of the same name as floats), with g(N_gg,max) and the idle fuel derived."""
    base = GasTurbineParams(
        **c.floats_for(GasTurbineParams),
        rated_torque=c.rated_power / (math.tau * c.rated_speed),
        fuel_flow_rated=float(c.sfc * c.rated_power),
        gas_power_at_max=0.0,
        idle_fuel=0.0,
    )
    return base._replace(
        gas_power_at_max=float(gas_power(base.ngg_max, base)),
        idle_fuel=float(gt_steady_fuel(base.ngg_idle, base)),
    )


# ----------------------------------------------------------------------------------------------
# Gas generator and power turbine (x = N_gg, nu: fraction of rated PT speed, torques as fractions of Q_rated)
# ----------------------------------------------------------------------------------------------


@inline_kernel
def gas_power(x: float, g: GasTurbineParams) -> float:
    """Gas power g(x) (-): g_i + (1 - g_i) ((x - x_i)/(1 - x_i))^p above idle, linear to 0 at x_s below."""
    g_i = g.gas_power_at_idle
    if x >= g.ngg_idle:
        above = (maximum(x - g.ngg_idle, 0.0) / (1.0 - g.ngg_idle)) ** g.gas_power_exponent
        return g_i + (1.0 - g_i) * above
    return g_i * maximum(x - g.ngg_self_sustaining, 0.0) / (g.ngg_idle - g.ngg_self_sustaining)


@inline_kernel
def ngg_for_power(power: float, g: GasTurbineParams) -> float:
    """Inverse of g(x): the N_gg (-) giving gas power power (-); power <= 0 maps to the self-sustaining speed."""
    g_i = g.gas_power_at_idle
    if power >= g_i:
        root = (maximum(power - g_i, 0.0) / (1.0 - g_i)) ** (1.0 / g.gas_power_exponent)
        return g.ngg_idle + (1.0 - g.ngg_idle) * root
    return g.ngg_self_sustaining + (g.ngg_idle - g.ngg_self_sustaining) * maximum(power, 0.0) / g_i


@inline_kernel
def pt_line(nu: float, g: GasTurbineParams) -> float:
    """Free-power-turbine line (-): torque per unit gas power, k - (k - 1) nu (k at stall, 1 at rated)."""
    return g.stall_torque_ratio - (g.stall_torque_ratio - 1.0) * nu


@inline_kernel
def willans_fuel(power: float, g: GasTurbineParams) -> float:
    """The Willans line phi_0 + (1 - phi_0) power (-): fuel flow for a gas power (-)."""
    return g.fuel_at_zero_power + (1.0 - g.fuel_at_zero_power) * power


@inline_kernel
def gt_steady_fuel(x: float, g: GasTurbineParams) -> float:
    """Fuel flow (-) that holds N_gg = x (-) steady, phi_ss(x) = phi_0 + (1 - phi_0) g(x)."""
    return willans_fuel(gas_power(x, g), g)


@inline_kernel
def fuel_steady_ngg(fuel: float, g: GasTurbineParams) -> float:
    """N_ss(phi) (-): the N_gg at which the fuel flow fuel (-) is steady, inverse of the Willans line."""
    return ngg_for_power((fuel - g.fuel_at_zero_power) / (1.0 - g.fuel_at_zero_power), g)


@inline_kernel
def gt_max_torque(nu: float, g: GasTurbineParams) -> float:
    """Max torque curve (-), without the power line: min(QE_lim, PT line at max N_gg), not below zero."""
    return maximum(minimum(g.max_torque, g.gas_power_at_max * pt_line(nu, g)), 0.0)


@inline_kernel
def gt_envelope(nu: float, g: GasTurbineParams) -> float:
    """Envelope QE_max / Q_rated (-): min(QE_lim, max power line, PT line at max N_gg), not below zero."""
    return minimum(gt_max_torque(nu, g), power_line(nu))


@inline_kernel
def power_for_torque(q: float, nu: float, g: GasTurbineParams) -> float:
    """Gas power g (-) that gives torque fraction q (-) at speed fraction nu (-); 0 beyond the runaway speed."""
    line = pt_line(nu, g)
    if line > 0.0:
        return q / line
    return 0.0


@inline_kernel
def limit_ngg(nu: float, g: GasTurbineParams) -> float:
    """N_gg (-) at which the PT gives the envelope torque at speed fraction nu (-), at most N_gg,max."""
    return minimum(ngg_for_power(power_for_torque(gt_envelope(nu, g), nu, g), g), g.ngg_max)


@inline_kernel
def gt_torque(power: float, fuel: float, nu: float, g: GasTurbineParams) -> float:
    """QE = Q_rated g (k - (k - 1) nu) (N m) of gas power g(N_gg) (-) with the flame lit, 0 after a flame-out.

    The gas power is taken quasi-steady in N_gg (the fuel matched to the GG speed): the fuel
    schedules keep the fuel within a margin of that, and only a fuel shut-off leaves it. It
    takes g(N_gg) rather than N_gg so that the step, which needs g(N_gg) for phi_ss too,
    evaluates the power law once.
    """
    if fuel >= g.flameout_fuel * g.idle_fuel:
        return g.rated_torque * power * pt_line(nu, g)
    return 0.0


# ----------------------------------------------------------------------------------------------
# At the PT flange (n_engine in rev/s, torques in N m)
# ----------------------------------------------------------------------------------------------


@inline_kernel
def gt_steady_ngg(load_torque: float, n_engine: float, g: GasTurbineParams) -> float:
    """N_gg (-) giving brake torque load_torque (N m) at PT speed n_engine (rev/s), within [GG idle, the envelope's]."""
    nu = n_engine / g.rated_speed
    x = ngg_for_power(power_for_torque(load_torque / g.rated_torque, nu, g), g)
    return clip(x, g.ngg_idle, limit_ngg(nu, g))


@kernel
def gas_turbine_share(
    fuel: float, x: float, n_engine: float, g: GasTurbineParams, fuel_max: float
) -> KindShare:
    """The gas turbine's share of a step at fuel flow (-), N_gg x (-), PT speed n_engine (rev/s); fuel_max (-) the valve open.

    The governor's output is bounded by [phi_idle, min(phi_ss(limit N_gg), fuel_max)] (never
    below GG idle; the torque limiter), the fuel control leads by K_f on phi_ss(N_gg) within the
    deceleration / acceleration schedules; the cut-off takes the fuel to the deceleration floor.
    """
    nu = n_engine / g.rated_speed
    power = gas_power(x, g)
    steady = willans_fuel(power, g)  # phi_ss(N_gg)
    return KindShare(
        torque=gt_torque(power, fuel, nu, g),
        burnt=fuel,
        flow=g.fuel_flow_rated * fuel,
        tau=g.fuel_valve_time_constant,
        fuel_path=FuelPath(
            u_lo=g.idle_fuel,
            u_hi=minimum(gt_steady_fuel(limit_ngg(nu, g), g), fuel_max),
            lead=g.fuel_control_gain,
            steady=steady,
            c_lo=maximum(steady - g.decel_fuel_margin, g.idle_fuel),
            c_hi=minimum(steady + g.accel_fuel_margin, fuel_max),
        ),
    )


@kernel
def gas_generator_step(dt: float, x: float, fuel: float, tripped: bool, g: GasTurbineParams) -> float:
    """N_gg (-) after dt (s) of N_gg' = (N_ss(phi) - N_gg) / tau_gg at fuel flow fuel (-); tripped, coasting over tau_rundown."""
    if tripped:  # flame out: the GG coasts down
        return lag_step(x, 0.0, g.gg_rundown_time_constant, dt)
    return lag_step(x, fuel_steady_ngg(fuel, g), g.gg_time_constant, dt)
