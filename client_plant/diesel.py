"""High-speed diesel: mean-value torque map, friction, fuel-actuator lag, boost and smoke limiter.

Mean-value model (no crank-angle or thermodynamic-cycle detail) of one shaftline's diesel, its
governor in ``client_plant.governor``. Speeds as fractions of the rated speed (nu = n / n_rated),
torques as fractions of the MCR torque Q_MCR, fuel as a fraction of the MCR fuel per cycle::

    QE = Q_MCR (f (1 + f_f1) eta(nu) - Q_f(nu))        fuel per cycle f, friction Q_f
    eta(nu) = (1 - c (nu - nu*)^2) / (1 - c (1 - nu*)^2)   indicated-efficiency factor, 1 at rated
    Q_f(nu) = f0 sgn(nu) + (f1 - f0) nu |nu|
    envelope QE_max(nu) = min(max torque curve, max power line 1/nu)
    torque limiter u_Q(nu) = (QE_max + Q_f) / ((1 + f1) eta), also the injection quantity limit
    smoke limiter u_b = b0 + (b1 - b0) boost,   boost' = (f - boost) / tau_b
    fuel actuator f' = (u - f) / (tau_rack + tau_d(n)),  tau_d = 1 / (2 n) + 1 / (z n)

Readings that the paper does not make (ours, change them here):
- The torque limiter is also enforced at injection (the quantity limit of an electronic
  governor), so QE never exceeds the envelope, even while the speed moves along the max power
  line.
- The boost is a first-order lag of the injected fuel (the load the turbocharger sees); the
  steady low-speed torque shortfall of turbocharging is carried by the envelope's torque curve,
  so the smoke limiter binds only in transients.
- The combustion delay is folded into the fuel-actuator lag (see ``diesel_lag``).
- No starting system: below its minimum firing speed the engine does not fire; a tripped engine
  coasts, and after the trip's reset it fires again if it still turns above that speed.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pydantic import Field, model_validator

from client_plant.governor import FuelPath, KindShare, check_protection_speeds, lag_step, power_line
from runtime.section import Section
from runtime.jit import inline_kernel
from runtime.scalar import clip, maximum, minimum

__all__ = [
    "DieselConfig",
    "DieselMap",
    "DieselParams",
    "boost_step",
    "diesel_brake_torque",
    "diesel_burnt",
    "diesel_envelope",
    "diesel_friction",
    "diesel_lag",
    "diesel_map",
    "diesel_max_torque",
    "diesel_params",
    "diesel_share",
    "diesel_steady_fuel",
    "diesel_torque",
    "diesel_torque_gain",
    "smoke_limit",
]

# Speed (fraction of rated) over which the Coulomb friction goes smoothly through zero, so the
# shaft right-hand side stays continuous at standstill: a numerical regularisation (1 % of
# 1150 rpm = 11.5 rpm, far below any firing speed), not physics.
_FRICTION_SMOOTHING = 0.01

# eta is within a few % of 1 over the running range; this floor (-) only keeps the inverse map
# (fuel for a torque) finite far outside it with an extreme curvature.
_ETA_FLOOR = 1e-3


class DieselConfig(Section):
    """High-speed naval diesel with its electronic governor (defaults: MTU 20V 8000 M91L class)."""

    rated_power: float = Field(10.0e6, gt=0, description="MCR power P_MCR (W); MTU 20V 8000 M91L: 10 000 kW")
    rated_speed: float = Field(
        1150.0 / 60.0, gt=0, description="rated engine speed at MCR (rev/s); 1150 rpm"
    )
    gear_ratio: float = Field(
        6.76, gt=0, description="reduction gear ratio i = engine speed / shaft speed (-) of this installation"
    )
    idle_speed: float = Field(
        450.0 / 60.0,
        gt=0,
        description="idle speed, governor setpoint at S = 0 (rev/s); 450 rpm = 39 % of rated, "
        "the low idle of large high-speed diesels (35-45 %)",
    )
    min_firing_speed: float = Field(
        250.0 / 60.0,
        gt=0,
        description="speed below which the engine does not fire and stalls (rev/s); 250 rpm, ours",
    )
    cylinders: int = Field(20, ge=1, description="number of cylinders (-), four-stroke")
    torque_limit_at_idle: float = Field(
        0.5, gt=0, le=1, description="max torque curve at idle speed, fraction of MCR torque (-)"
    )
    torque_limit_knee_speed: float = Field(
        0.75,
        gt=0,
        le=1,
        description="speed from which the max torque curve is flat at the MCR torque QE_lim, "
        "fraction of rated speed (-)",
    )
    friction_at_zero_speed: float = Field(
        0.04, ge=0, description="friction torque near zero speed, fraction of MCR torque (-)"
    )
    friction_at_rated_speed: float = Field(
        0.10,
        ge=0,
        description="friction torque at rated speed, fraction of MCR torque (-); fmep about 3 bar "
        "against bmep 30 bar, mechanical efficiency 0.91",
    )
    efficiency_peak_speed: float = Field(
        0.8, gt=0, description="speed of best indicated efficiency, fraction of rated speed (-)"
    )
    efficiency_curvature: float = Field(
        0.2,
        ge=0,
        lt=1,
        description="curvature c of eta(nu) = 1 - c (nu - nu_peak)^2, normalised to 1 at rated (-)",
    )
    fuel_max: float = Field(
        1.1, gt=1, description="fuel-rack stop, fraction of the MCR fuel per cycle (-)"
    )
    rack_time_constant: float = Field(
        0.1,
        gt=0,
        description="fuel-actuator lag without combustion delay (s); electro-hydraulic rack or "
        "common-rail quantity command with ECU filtering",
    )
    boost_time_constant: float = Field(
        3.0, gt=0, description="turbocharger (charge-air pressure) lag behind the engine load (s)"
    )
    smoke_fuel_at_zero_boost: float = Field(
        0.3,
        gt=0,
        description="smoke limit at zero boost, fraction of MCR fuel (-): air of an unboosted "
        "charge (1/pi_c, pi_c about 4.5) times lambda_MCR/lambda_smoke (about 1.3)",
    )
    smoke_fuel_at_full_boost: float = Field(
        1.3,
        gt=0,
        description="smoke limit at MCR boost, fraction of MCR fuel (-): lambda_MCR/lambda_smoke",
    )
    bsfc: float = Field(
        0.195 / 3.6e6,
        gt=0,
        description="specific fuel consumption at MCR (kg/J); 195 g/kWh, Series 8000 (<190 g/kWh "
        "at its best point)",
    )
    governor_kp: float = Field(
        3.0,
        gt=0,
        description="governor proportional gain (-): fuel fraction per rated-speed fraction; with "
        "ki, damping ratio >= 0.5 for engine-referred shaft starting times 0.6-1.5 s, light to heavy pitch",
    )
    governor_ki: float = Field(
        4.0, ge=0, description="governor integral gain (1/s): fuel fraction per rated-speed fraction and s"
    )
    overspeed_cutoff_speed: float = Field(
        1.10, gt=1, description="overspeed fuel cut-off, fraction of rated speed (-)"
    )
    overspeed_release_speed: float = Field(
        1.05, gt=0, description="speed below which the cut-off releases (hysteresis), fraction of rated (-)"
    )
    overspeed_trip_speed: float = Field(
        1.15, gt=1, description="overspeed trip (shutdown, latched), fraction of rated speed (-)"
    )
    inertia: float = Field(
        200.0,
        gt=0,
        description="rotating inertia of the engine with flywheel and damper, at engine speed (kg m2)",
    )
    coupling_inertia: float = Field(
        60.0, ge=0, description="inertia of the highly flexible coupling, at engine speed (kg m2)"
    )

    @model_validator(mode="after")
    def _check_ordering(self) -> DieselConfig:
        """Speeds and limits in the order the governor needs."""
        if not self.min_firing_speed < self.idle_speed < self.rated_speed:
            raise ValueError("need min_firing_speed < idle_speed < rated_speed")
        if self.torque_limit_knee_speed <= self.idle_speed / self.rated_speed:
            raise ValueError("torque_limit_knee_speed must lie above idle speed")
        check_protection_speeds(
            self.overspeed_release_speed, self.overspeed_cutoff_speed, self.overspeed_trip_speed
        )
        if self.smoke_fuel_at_full_boost < 1.0:
            raise ValueError("smoke limit at full boost below MCR fuel: the engine could never reach MCR")
        return self


class DieselParams(NamedTuple):
    """Diesel data of one shaftline (``diesel_params``); fractions of the MCR point; the last fields derived."""

    rated_torque: float  # Q_MCR = P_MCR / (2 pi n_rated) (N m)
    rated_speed: float  # n_rated (rev/s)
    idle_speed: float  # n_idle (rev/s)
    min_firing_speed: float  # (rev/s)
    cylinders: float  # z (-), four-stroke
    torque_limit_at_idle: float  # max torque curve at idle (-)
    torque_limit_knee_speed: float  # nu from which the max torque curve is flat (-)
    friction_at_zero_speed: float  # f0 (-)
    friction_at_rated_speed: float  # f1 (-)
    efficiency_peak_speed: float  # nu* (-)
    efficiency_curvature: float  # c (-)
    rack_time_constant: float  # tau_rack (s)
    boost_time_constant: float  # tau_b (s)
    smoke_fuel_at_zero_boost: float  # b0 (-)
    smoke_fuel_at_full_boost: float  # b1 (-)
    fuel_flow_rated: float  # bsfc * P_MCR (kg/s)
    idle_fraction: float  # n_idle / n_rated (-)
    efficiency_norm: float  # 1 / (1 - c (1 - nu*)^2) (-)


def diesel_params(c: DieselConfig) -> DieselParams:
    """The diesel's parameters from its config section: its fields of the same name as floats, then the derived ones."""
    return DieselParams(
        **c.floats_for(DieselParams),
        rated_torque=c.rated_power / (math.tau * c.rated_speed),
        fuel_flow_rated=float(c.bsfc * c.rated_power),
        idle_fraction=float(c.idle_speed / c.rated_speed),
        efficiency_norm=1.0 / (1.0 - c.efficiency_curvature * (1.0 - c.efficiency_peak_speed) ** 2),
    )


# ----------------------------------------------------------------------------------------------
# The torque map (nu: fraction of rated speed, torques as fractions of Q_MCR)
# ----------------------------------------------------------------------------------------------


@inline_kernel
def diesel_max_torque(nu: float, d: DieselParams) -> float:
    """Max torque curve (-): linear from the torque at idle to the knee speed, flat at QE_lim = Q_MCR above."""
    rise = (nu - d.idle_fraction) / (d.torque_limit_knee_speed - d.idle_fraction)
    q = d.torque_limit_at_idle + (1.0 - d.torque_limit_at_idle) * rise
    return clip(q, d.torque_limit_at_idle, 1.0)


@inline_kernel
def diesel_envelope(nu: float, d: DieselParams) -> float:
    """Envelope QE_max / Q_MCR (-): min(max torque curve, max power line 1/nu)."""
    return minimum(diesel_max_torque(nu, d), power_line(nu))


@inline_kernel
def diesel_friction(nu: float, d: DieselParams) -> float:
    """Friction torque (-) opposing rotation: Q_f = f0 sgn(nu) + (f1 - f0) nu |nu|, sgn smoothed over 1 % of rated."""
    sgn = clip(nu / _FRICTION_SMOOTHING, -1.0, 1.0)
    return d.friction_at_zero_speed * sgn + (d.friction_at_rated_speed - d.friction_at_zero_speed) * nu * abs(nu)


@inline_kernel
def diesel_torque_gain(nu: float, d: DieselParams) -> float:
    """Torque per unit fuel (-): (Q_i / Q_MCR) eta(nu) (module doc), Q_i = Q_MCR (1 + f1) so that f = 1 gives MCR."""
    off = nu - d.efficiency_peak_speed
    eta = (1.0 - d.efficiency_curvature * (off * off)) * d.efficiency_norm
    return (1.0 + d.friction_at_rated_speed) * maximum(eta, _ETA_FLOOR)


class DieselMap(NamedTuple):
    """The torque map at one speed: QE = Q_MCR (gain f - friction) (``diesel_map``)."""

    gain: float  # torque per unit fuel (-)
    friction: float  # Q_f (-)
    fuel_limit: float  # torque limiter u_Q: the fuel giving the envelope torque (-)
    firing: bool  # the engine turns fast enough to fire


@inline_kernel
def diesel_map(nu: float, d: DieselParams) -> DieselMap:
    """The map at speed fraction nu (-); u_Q = (QE_max + Q_f) / gain, not below 0."""
    gain = diesel_torque_gain(nu, d)
    friction = diesel_friction(nu, d)
    fuel_limit = maximum((diesel_envelope(nu, d) + friction) / gain, 0.0)
    return DieselMap(gain, friction, fuel_limit, nu * d.rated_speed >= d.min_firing_speed)


@inline_kernel
def diesel_burnt(fuel: float, m: DieselMap) -> float:
    """Fuel burnt (-): the rack under the injection quantity limit u_Q; none below the firing speed."""
    if m.firing:
        return clip(fuel, 0.0, m.fuel_limit)
    return 0.0


@inline_kernel
def diesel_torque(burnt: float, m: DieselMap, d: DieselParams) -> float:
    """QE = Q_MCR (f (Q_i / Q_MCR) eta(nu) - Q_f(nu)) (N m) of the fuel burnt f (-)."""
    return d.rated_torque * (burnt * m.gain - m.friction)


@inline_kernel
def diesel_lag(nu: float, d: DieselParams) -> float:
    """Fuel-to-torque time constant (s): rack lag plus the mean combustion delay.

    Dead time of a four-stroke: half a revolution from injection to the power stroke plus half a
    firing interval 2 / (z n) waiting for the next injection, tau_d = 1 / (2 n) + 1 / (z n)
    (29 ms at 1150 rpm, 20 cylinders). It is folded into the lag, tau = tau_rack + tau_d: same
    mean delay, and at the governor's crossover (a few rad/s) omega tau_d < 0.2 rad, so the phase
    error of the fold is small. Below the minimum firing speed, n is taken at that speed.
    """
    n = maximum(nu * d.rated_speed, d.min_firing_speed)
    return d.rack_time_constant + 1.0 / (2.0 * n) + 1.0 / (d.cylinders * n)


@inline_kernel
def smoke_limit(boost: float, d: DieselParams) -> float:
    """Charge-air (smoke) limiter u_b = b0 + (b1 - b0) boost (-) of the boost (-, 0 none, 1 at MCR)."""
    return d.smoke_fuel_at_zero_boost + (d.smoke_fuel_at_full_boost - d.smoke_fuel_at_zero_boost) * boost


# ----------------------------------------------------------------------------------------------
# At the engine flange (n_engine in rev/s, torques in N m)
# ----------------------------------------------------------------------------------------------


@inline_kernel
def diesel_brake_torque(fuel: float, n_engine: float, d: DieselParams) -> float:
    """Brake torque QE (N m) with the rack at fuel (-) and the engine at n_engine (rev/s)."""
    m = diesel_map(n_engine / d.rated_speed, d)
    return diesel_torque(diesel_burnt(fuel, m), m, d)


@inline_kernel
def diesel_steady_fuel(load_torque: float, n_engine: float, d: DieselParams) -> float:
    """Rack (-) that gives brake torque load_torque (N m) at n_engine (rev/s), clipped to [0, u_Q]."""
    m = diesel_map(n_engine / d.rated_speed, d)
    return clip((load_torque / d.rated_torque + m.friction) / m.gain, 0.0, m.fuel_limit)


@inline_kernel
def diesel_share(fuel: float, boost: float, n_engine: float, d: DieselParams, fuel_max: float) -> KindShare:
    """The diesel's share of a step at rack fuel (-), boost (-) and n_engine (rev/s); fuel_max (-) the saturation.

    The governor's output is bounded by [0, min(u_Q, u_b, fuel_max)]; no fuel control
    (K_f = 0), the cut-off takes the fuel to 0, the actuator saturates at fuel_max.
    """
    nu = n_engine / d.rated_speed
    m = diesel_map(nu, d)
    burnt = diesel_burnt(fuel, m)
    u_hi = minimum(minimum(m.fuel_limit, smoke_limit(boost, d)), fuel_max)
    return KindShare(
        torque=diesel_torque(burnt, m, d),
        burnt=burnt,
        flow=d.fuel_flow_rated * burnt * maximum(nu, 0.0),
        tau=diesel_lag(nu, d),
        fuel_path=FuelPath(u_lo=0.0, u_hi=u_hi, lead=0.0, steady=0.0, c_lo=0.0, c_hi=fuel_max),
    )


@inline_kernel
def boost_step(dt: float, boost: float, burnt: float, d: DieselParams) -> float:
    """The boost (-) after dt (s) of boost' = (f - boost) / tau_b, f the fuel burnt (-) over the step."""
    return lag_step(boost, burnt, d.boost_time_constant, dt)
