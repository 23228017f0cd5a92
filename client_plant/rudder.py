"""Spade rudders behind the propellers: inflow with the propeller race, normal force, hull interaction.

The MMG standard method (Yasukawa & Yoshimura 2015), one rudder behind each propeller, with
the readings below where a twin-screw ship or the other quadrants need them.

Sign convention, kept everywhere: **rudder angle delta > 0 = rudder to starboard (trailing
edge to starboard), which turns the ship to starboard (r > 0)**. This is MMG's convention:
the rudder's normal force F_N > 0 then points to port and aft, and ``Y_R < 0``, ``N_R > 0``.

Inflow (per side; u_R positive when the water passes the rudder from ahead)::

    u_race = Va + kappa (sqrt(Va^2 + 8 T+ / (rho pi D^2)) - |Va|),   T+ = max(T, 0)
    s      = eta u_race |u_race| + (1 - eta) Va |Va|,   eta = min(D / H_R, 1)
    u_R    = eps sign(s) sqrt(|s|)
    v_R    = gamma_R (v + l_R r)

The square root is the far race speed of momentum theory (``sqrt(1 + 8 K_T / (pi J^2))`` of
MMG times Va), so the rudder is fed at bollard (Va = 0) too. kappa is the share of the far
race increment reached at the rudder, eps = (1 - w_R)/(1 - w_P). Readings of ours: with
reversed thrust (T < 0) the race is not accelerated towards the rudder (u_race = Va); the
squares keep their signs (``x |x|``), so with the flow from astern (Va < 0) u_R changes sign
with it and stays continuous; for Va >= 0 this is MMG's ``u_R^2 = eps^2 (eta u_race^2 +
(1 - eta) Va^2)``. v_R is the rudder's lateral velocity
through the water, straightened by gamma_R; MMG writes it as ``-U gamma_R beta_R`` with
``beta_R = beta - l'_R r'``, the same thing.

Normal force (Fujii's lift slope, as in MMG), effective angle of attack alpha_R::

    sin(alpha_R) = (u_R sin(delta) + v_R cos(delta)) / U_R,   U_R = sqrt(u_R^2 + v_R^2)
    F_N = 0.5 rho A_R U_R^2 C_N(alpha_R),   f_alpha = 6.13 Lambda / (Lambda + 2.25)

(for u_R > 0 this is MMG's ``alpha_R = delta - atan(v_R^MMG / u_R)``; with flow from astern it
is the angle between the flow and the chord line, either way along the chord). Stall
(*ours*): ``C_N = f_alpha sin(alpha)`` up to the stall angle (35 deg), then a linear fade over
``stall_width`` to a constant post-stall ``C_N,ps`` (a low-aspect-ratio flat plate normal to
the flow has C_N about 1.2, Hoerner 1965). The same C_N serves a rudder met from astern
(*ours*; a trailing edge leading lowers the real lift slope).

Forces on the ship per side, the hull's induced share included (MMG), y_i = -y_R port, +y_R
starboard::

    X_R = -(1 - t_R) F_N sin(delta)
    Y_R = -(1 + a_H) F_N cos(delta)
    N_R = -(x_R + a_H x_H) F_N cos(delta) - y_i X_R

One side per call (``PORT``, ``STARBOARD``), one ship's parameters (both rudders alike, from
:func:`rudder_params`) and floats; compiled or run as written (``runtime.jit``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field

from runtime.section import Section
from runtime.jit import inline_kernel
from runtime.scalar import clip, maximum, minimum, sign

__all__ = [
    "PORT",
    "STARBOARD",
    "RudderConfig",
    "RudderParams",
    "RudderInflow",
    "RudderForces",
    "fujii_lift_slope",
    "rudder_params",
    "side_sign",
    "normal_force_coefficient",
    "rudder_inflow",
    "rudder_forces",
]

PORT = 0
"""Side index of the port shaftline, propeller and rudder (y_i = -|y|)."""
STARBOARD = 1
"""Side index of the starboard shaftline, propeller and rudder (y_i = +|y|)."""

_SPEED_FLOOR = 1e-9  # m/s: the attack angle of a rudder at rest is taken as 0


class RudderConfig(Section):
    """One spade rudder (both sides alike) and its MMG interaction coefficients."""

    area: float = Field(gt=0, description="lateral area of one rudder A_R (m2)")
    span: float = Field(gt=0, description="span (height) of one rudder H_R (m)")
    x: float = Field(
        description="longitudinal position of the rudders x_R (m, positive forward of amidships)"
    )
    y: float = Field(gt=0, description="lateral offset of each rudder |y_R| (m); port at -y, starboard at +y")
    steering_resistance_deduction: float = Field(
        ge=0, lt=1, description="t_R (-): share of F_N sin(delta) lost to the hull in surge"
    )
    hull_force_factor: float = Field(
        ge=0, lt=1, description="a_H (-): lateral force induced on the hull per unit rudder force"
    )
    hull_force_x: float = Field(
        description="x_H (m, positive forward of amidships): where the hull's induced force acts"
    )
    wake_ratio: float = Field(gt=0, description="eps = (1 - w_R)/(1 - w_P) (-)")
    race_factor: float = Field(
        ge=0, le=1, description="kappa (-): share of the far propeller-race increment reached at the rudder"
    )
    flow_straightening: float = Field(
        ge=0, le=1, description="gamma_R (-): flow-straightening factor on the lateral inflow"
    )
    straightening_x: float = Field(
        description="l_R (m, positive forward): effective position for the lateral inflow v + l_R r"
    )
    stall_angle: float = Field(gt=0, lt=1.5, description="angle of attack where the rudder stalls (rad)")
    stall_width: float = Field(
        gt=0, lt=0.5, description="angle over which C_N fades to its post-stall value (rad)"
    )
    post_stall_normal_coefficient: float = Field(
        gt=0, description="normal-force coefficient C_N,ps beyond stall (-)"
    )


class RudderParams(NamedTuple):
    """Rudder parameters of one ship (both rudders alike), made by :func:`rudder_params`."""

    area: float  # A_R (m2)
    span: float  # H_R (m)
    lift_slope: float  # f_alpha (-), Fujii, from Lambda = H_R^2 / A_R
    x: float  # x_R (m)
    y: float  # |y_R| (m)
    steering_resistance_deduction: float  # t_R (-)
    hull_force_factor: float  # a_H (-)
    hull_force_x: float  # x_H (m)
    wake_ratio: float  # eps (-)
    race_factor: float  # kappa (-)
    flow_straightening: float  # gamma_R (-)
    straightening_x: float  # l_R (m)
    stall_angle: float  # (rad)
    stall_width: float  # (rad)
    post_stall_normal_coefficient: float  # C_N,ps (-)


class RudderInflow(NamedTuple):
    """Inflow at one rudder: axial u_R and lateral v_R (m/s)."""

    u: float  # u_R (m/s), positive with the flow from ahead
    v: float  # v_R (m/s), rudder's lateral velocity through the water, positive to starboard


class RudderForces(NamedTuple):
    """Forces on the ship from one rudder (MMG, hull share included)."""

    x: float  # X_R (N)
    y: float  # Y_R (N)
    n: float  # N_R (N m) about the origin
    normal_force: float  # F_N (N), positive to port for delta > 0
    attack_angle: float  # alpha_R (rad)


def fujii_lift_slope(aspect_ratio: ArrayLike) -> np.ndarray:
    """Fujii's normal-force slope ``f_alpha = 6.13 Lambda / (Lambda + 2.25)`` (-) per rad."""
    lam = np.asarray(aspect_ratio, dtype=float)
    return 6.13 * lam / (lam + 2.25)


def rudder_params(config: RudderConfig) -> RudderParams:
    """The rudder parameters of one ship; Fujii's slope from the aspect ratio H_R^2 / A_R."""
    slope = float(fujii_lift_slope(config.span**2 / config.area))
    return RudderParams(lift_slope=slope, **config.floats_for(RudderParams))


@inline_kernel
def side_sign(side: int) -> float:
    """y_i / |y| (-): -1.0 port (side 0), +1.0 starboard (side 1)."""
    return -1.0 if side == PORT else 1.0


@inline_kernel
def normal_force_coefficient(alpha: float, rudder: RudderParams) -> float:
    """Normal-force coefficient C_N(alpha) (-) at the attack angle alpha (rad), odd in alpha, with the stall fade.

    ``C_N = (1 - s) f_alpha sin(alpha) + s C_N,ps sign(alpha)``,
    ``s = clip((|alpha| - alpha_stall) / stall_width, 0, 1)``.
    """
    fade = clip((abs(alpha) - rudder.stall_angle) / rudder.stall_width, 0.0, 1.0)
    attached = rudder.lift_slope * math.sin(alpha)
    return (1.0 - fade) * attached + fade * rudder.post_stall_normal_coefficient * sign(alpha)


@inline_kernel
def rudder_inflow(
    va: float, thrust: float, v: float, r: float, rudder: RudderParams, rho: float, diameter: float
) -> RudderInflow:
    """Axial and lateral inflow at one rudder, with the propeller race from momentum theory.

    Args:
        va: advance speed of the propeller ahead of the rudder (m/s).
        thrust: thrust of that propeller T (N), positive ahead.
        v: sway velocity of the ship at the origin (m/s).
        r: yaw rate (rad/s).
        rudder: the rudders.
        rho: water density (kg/m3).
        diameter: propeller diameter D (m).

    Returns:
        u_R and v_R (m/s) (formulas in the module docstring).
    """
    ahead_thrust = maximum(thrust, 0.0)
    loading = 8.0 * ahead_thrust / (rho * math.pi * (diameter * diameter))
    race = va + rudder.race_factor * (math.sqrt(va * va + loading) - abs(va))
    eta = minimum(diameter / rudder.span, 1.0)
    mean_square = eta * (race * abs(race)) + (1.0 - eta) * (va * abs(va))  # signed squares, x |x|
    u_r = rudder.wake_ratio * sign(mean_square) * math.sqrt(abs(mean_square))
    v_r = rudder.flow_straightening * (v + rudder.straightening_x * r)
    return RudderInflow(u_r, v_r)


@inline_kernel
def rudder_forces(
    delta: float, u_r: float, v_r: float, side: int, rudder: RudderParams, rho: float
) -> RudderForces:
    """Forces X_R, Y_R, N_R on the ship from one rudder (formulas in the module docstring).

    Args:
        delta: rudder angle (rad), positive to starboard (turns the ship to starboard).
        u_r: axial inflow u_R (m/s), from :func:`rudder_inflow`.
        v_r: lateral inflow v_R (m/s), from :func:`rudder_inflow`.
        side: 0 port (y_i = -y_R), 1 starboard (y_i = +y_R).
        rudder: the rudders.
        rho: water density (kg/m3).

    Returns:
        X_R (N), Y_R (N), N_R (N m) about the origin, F_N (N) and alpha_R (rad).
    """
    speed = math.hypot(u_r, v_r)
    sin_d, cos_d = math.sin(delta), math.cos(delta)
    normal_velocity = u_r * sin_d + v_r * cos_d
    alpha = math.asin(clip(normal_velocity / maximum(speed, _SPEED_FLOOR), -1.0, 1.0))
    dynamic = 0.5 * rho * rudder.area * (speed * speed)
    f_n = dynamic * normal_force_coefficient(alpha, rudder)
    x = -(1.0 - rudder.steering_resistance_deduction) * f_n * sin_d
    cos_term = f_n * cos_d
    y = -(1.0 + rudder.hull_force_factor) * cos_term
    side_y = rudder.y * side_sign(side)
    n = -(rudder.x + rudder.hull_force_factor * rudder.hull_force_x) * cos_term - side_y * x
    return RudderForces(x, y, n, f_n, alpha)
