"""CPP pitch change mechanism: a reduced model derived from the paper's eqs. 11-12.

The paper models the blade about its spindle and the oil in the servo cylinder:

    (11)  I_b phi''        = Q_hyd + Q_s + Q_phi
    (12)  (V_c / B) p'     = q_i - C_ip p - A x_p'

with the yoke moving the blades through a crank pin of radius r_c (x_p' = r_c theta', theta the
blade angle) and the yoke force shared by the Z blades (Q_hyd = A p r_c / Z per blade).

Both equations carry fast modes. The oil column and the blade inertia form a hydraulic spring-
mass of natural frequency w_h = sqrt(B A^2 / (V_c m_eq)), m_eq = Z I_b / r_c^2, and the
pressure relaxes through leakage with tau_p = V_c / (B C_ip). For the reference hub
(`hydraulic_natural_frequency`) w_h is about 170 rad/s, a period of 35 ms, while pitch moves
over 10-30 s. Setting I_b -> 0 and V_c / B -> 0 (singular perturbation: the fast modes have
settled at every plant step) turns (11) and (12) into algebraic relations:

    p_load = -Z (Q_s + Q_phi) / (A r_c)        pressure that holds the blades against the load
    theta' = (q_i - C_ip p_load) / (A r_c)     the piston moves with the net flow

The valve meters the pump flow; by the orifice law the flow through it falls with the load
pressure that opposes the motion and rises when the load helps:

    q_i = q_max u sqrt(clip(1 - sign(u) p_load / p_s, 0, 2)),   |q_i| <= q_pump

so the pitch rate is limited by the pump flow (|u| = 1 and no load: theta' = q_max/(A r_c)) and
slowed by the hydrodynamic spindle load and the blade-bearing friction. Above the relief
pressure p_s the blade cannot be moved against the load: it stalls (q_i = 0), and leakage
lets it creep back, as a real hub does.

Loads per blade about the spindle axis (sign: positive towards higher pitch):
- hydrodynamic spindle torque Q_sh = -k_sh D T / Z: the blade's centre of pressure lies
  forward of the spindle axis, so an ahead thrust turns the blade towards lower pitch
  (k_sh dimensionless, the chordwise offset of the centre of pressure as a fraction of D);
- centrifugal twisting moment Q_cf = -k_cf (2 pi n)^2 sin(2 theta): turns the blade towards
  zero pitch (the classic propeller blade twisting moment, proportional to the square of the
  rotational speed);
- blade-bearing friction Q_phi: Coulomb, of magnitude mu r_b F_c with the blade centrifugal
  force F_c = m_b r_g (2 pi n)^2, opposing the commanded motion.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pydantic import Field

from client_plant.propeller import pitch_angle, pitch_ratio_from_angle
from runtime.section import Section
from runtime.jit import inline_kernel
from runtime.scalar import clip

__all__ = [
    "PitchMechanismConfig",
    "PitchMechanismParams",
    "PitchRate",
    "hydraulic_natural_frequency",
    "pitch_mechanism_params",
    "pitch_rate",
    "pressure_time_constant",
    "step_pitch",
    "step_pitch_at",
]

# Command magnitude below which the friction direction is blended smoothly (valve dead zone
# handled by the servo loop; this only keeps the model continuous through u = 0).
_U_SMOOTH = 0.02


class PitchMechanismConfig(Section):
    """Hub servo, oil system and blade loads of the pitch change mechanism."""

    yoke_area: float = Field(gt=0, description="servo piston (yoke) effective area A (m2)")
    crank_radius: float = Field(gt=0, description="crank pin radius r_c from spindle axis (m)")
    max_valve_flow: float = Field(gt=0, description="valve flow q_max at full opening and no load (m3/s)")
    pump_flow: float = Field(gt=0, description="pump capacity |q_i| limit (m3/s)")
    supply_pressure: float = Field(gt=0, description="pump supply / relief pressure p_s (Pa)")
    leakage: float = Field(ge=0, description="internal leakage coefficient C_ip (m3/(s Pa))")
    spindle_load_coefficient: float = Field(
        ge=0, description="k_sh: hydrodynamic spindle torque per blade = k_sh D T / Z (-)"
    )
    centrifugal_twist_coefficient: float = Field(
        ge=0, description="k_cf: centrifugal twisting moment per blade = k_cf omega^2 sin(2 theta) (kg m2)"
    )
    bearing_friction: float = Field(
        ge=0, description="mu r_b: blade bearing friction arm = friction coefficient x bearing radius (m)"
    )
    blade_mass: float = Field(gt=0, description="mass of one blade m_b (kg)")
    blade_cg_radius: float = Field(gt=0, description="radius of the blade centre of gravity r_g (m)")
    blade_inertia: float = Field(gt=0, description="blade inertia about its spindle I_b (kg m2), for the reduction check")
    oil_bulk_modulus: float = Field(gt=0, description="effective oil bulk modulus B (Pa), for the reduction check")
    chamber_volume: float = Field(gt=0, description="servo chamber volume V_c (m3), for the reduction check")


class PitchMechanismParams(NamedTuple):
    """Pitch mechanism parameters of one ship (SI, as ``PitchMechanismConfig``); blades Z and diameter D come with them."""

    yoke_area: float  # A (m2)
    crank_radius: float  # r_c (m)
    max_valve_flow: float  # q_max (m3/s)
    pump_flow: float  # q_pump (m3/s)
    supply_pressure: float  # p_s (Pa)
    leakage: float  # C_ip (m3/(s Pa))
    spindle_load_coefficient: float  # k_sh (-)
    centrifugal_twist_coefficient: float  # k_cf (kg m2)
    bearing_friction: float  # mu r_b (m)
    blade_mass: float  # m_b (kg)
    blade_cg_radius: float  # r_g (m)
    blade_inertia: float  # I_b (kg m2)
    oil_bulk_modulus: float  # B (Pa)
    chamber_volume: float  # V_c (m3)
    blades: float  # Z (-)
    diameter: float  # D (m)
    pitch_angle_min: float  # theta at the astern stop (rad)
    pitch_angle_max: float  # theta at the ahead stop (rad)


class PitchRate(NamedTuple):
    """Pitch angle rate and the hub's state behind it."""

    theta_dot: float  # blade angle rate at 0.7R (rad/s)
    load_pressure: float  # p_load (Pa), positive when the load pushes towards lower pitch
    stalled: bool  # the load exceeds what the supply pressure can move


def pitch_mechanism_params(
    config: PitchMechanismConfig, blades: float, diameter: float, pitch_ratio_min: float, pitch_ratio_max: float
) -> PitchMechanismParams:
    """The parameters of one hub, with the propeller data the loads need."""
    return PitchMechanismParams(
        **config.floats_for(PitchMechanismParams),
        blades=float(blades),
        diameter=float(diameter),
        pitch_angle_min=pitch_angle(float(pitch_ratio_min)),
        pitch_angle_max=pitch_angle(float(pitch_ratio_max)),
    )


def hydraulic_natural_frequency(p: PitchMechanismParams) -> float:
    """w_h = sqrt(B A^2 / (V_c m_eq)), m_eq = Z I_b / r_c^2 (rad/s): the mode the reduction drops."""
    m_eq = p.blades * p.blade_inertia / p.crank_radius**2
    return math.sqrt(p.oil_bulk_modulus * p.yoke_area**2 / (p.chamber_volume * m_eq))


def pressure_time_constant(p: PitchMechanismParams) -> float:
    """tau_p = V_c / (B C_ip) (s), the pressure relaxation with the yoke blocked (inf without leakage)."""
    return p.chamber_volume / (p.oil_bulk_modulus * p.leakage) if p.leakage > 0.0 else math.inf


@inline_kernel
def pitch_rate(u: float, theta: float, n: float, thrust: float, p: PitchMechanismParams) -> PitchRate:
    """Quasi-static blade angle rate theta' (rad/s) of the reduced eqs. 11-12.

    Args:
        u: pitch servo valve command in [-1, 1], positive towards higher pitch.
        theta: blade pitch angle at 0.7R (rad).
        n: shaft speed (rev/s).
        thrust: propeller thrust T (N).
        p: pitch mechanism parameters.
    """
    u = clip(u, -1.0, 1.0)
    w = 2.0 * math.pi * n
    omega2 = w * w
    q_spindle = -p.spindle_load_coefficient * p.diameter * thrust / p.blades
    q_twist = -p.centrifugal_twist_coefficient * omega2 * math.sin(2.0 * theta)
    friction = p.bearing_friction * p.blade_mass * p.blade_cg_radius * omega2
    direction = math.tanh(u / _U_SMOOTH)
    # Q_phi opposes the commanded motion; p_load > 0 means the loads push towards lower pitch.
    load_pressure = -p.blades * (q_spindle + q_twist - friction * direction) / (p.yoke_area * p.crank_radius)
    margin = 1.0 - direction * load_pressure / p.supply_pressure
    q_valve = p.max_valve_flow * u * math.sqrt(clip(margin, 0.0, 2.0))
    q_in = clip(q_valve, -p.pump_flow, p.pump_flow)
    # Leakage lets the loads push the piston back (load_pressure > 0 -> pitch creeps down).
    theta_dot = (q_in - p.leakage * load_pressure) / (p.yoke_area * p.crank_radius)
    return PitchRate(theta_dot, load_pressure, margin <= 0.0)


@inline_kernel
def step_pitch_at(dt: float, theta: float, u: float, n: float, thrust: float, p: PitchMechanismParams) -> float:
    """The pitch ratio P/D at the end of a plant step of ``dt`` (s) from blade angle ``theta`` (rad); the hub's stops bound it.

    Takes theta rather than P/D so that the plant step shares the one atan with the propeller.
    """
    rate = pitch_rate(u, theta, n, thrust, p)
    return pitch_ratio_from_angle(clip(theta + dt * rate.theta_dot, p.pitch_angle_min, p.pitch_angle_max))


@inline_kernel
def step_pitch(dt: float, pitch_ratio: float, u: float, n: float, thrust: float, p: PitchMechanismParams) -> float:
    """The pitch ratio P/D at the end of a plant step of ``dt`` (s), from P/D ``pitch_ratio``."""
    return step_pitch_at(dt, pitch_angle(pitch_ratio), u, n, thrust, p)
