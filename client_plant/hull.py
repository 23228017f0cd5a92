"""Hull of a twin-screw ship: calm-water resistance, propulsion factors, masses, manoeuvring forces.

Body frame: x forward, y to starboard, z down, origin amidships on the centreline (where
Clarke's derivatives are referred); ``nu = (u, v, r)`` (m/s, m/s, rad/s), r positive turning
to starboard.

Resistance (surge), ahead: Holtrop & Mennen (1982) as re-analysed by Holtrop (1984)::

    R = R_F (1 + k1) + R_APP + R_W + R_TR + R_A

frictional resistance by the ITTC-57 line with Holtrop's form factor, appendages by
Holtrop's equivalent form factor ``(1 + k2)_eq`` on their own wetted area, wave resistance by
the 1984 formulas (with the 1984 interpolation between Fn 0.40 and 0.55), immersed transom,
and correlation allowance. No bulbous bow (``c2 = 1``, ``R_B = 0``): a frigate's sonar dome is
counted as an appendage. Holtrop's L (waterline length) is taken equal to L_pp (*ours*: a
frigate's waterline ends close to both perpendiculars). Holtrop & Mennen (1982) give, for
"container ships, destroyer types", the range Fn <= 0.45, 0.55 <= C_P <= 0.67,
6.0 <= L/B <= 9.5, 3.0 <= B/T <= 4.0; :func:`holtrop_range_violations` names what falls outside.

Calibration (*ours*): the run-time resistance is ``resistance_factor`` times Holtrop's at every
speed, the one number that brings a ship's powering to what built ships of its type need (the
ship file gives the anchors); Holtrop's own scatter for fast transom-stern hulls is of that order.

Run time (*ours*): ``R(u) = k(|u|) u |u|`` with ``k = R / u^2`` tabulated at construction on a
uniform grid from 0 to ``resistance_table_max_speed`` and interpolated linearly; beyond the
grid k is held (R grows as u^2). R is zero at rest, C1 through u = 0 and opposes the motion.
Astern (u < 0) ``R = c_astern k(|u|) u |u|``: a reading of ours, since Holtrop covers ahead
motion only; see ``HullConfig.astern_resistance_factor``.

Hull-propeller factors: Holtrop's (1984) twin-screw formulas::

    w = 0.3095 C_B + 10 C_V C_B - 0.23 D / sqrt(B T),   C_V = (1 + k1) C_F + C_A
    t = 0.325 C_B - 0.1885 D / sqrt(B T)

w is evaluated once at ``wake_reference_speed`` (its Reynolds dependence through C_V is
weak: 0.046 to 0.048 from 10 to 27 kn for the reference ship). In turns the wake at the
propeller falls with the local drift angle (MMG standard method, Yasukawa & Yoshimura 2015)::

    w_P = w_P0 exp(-4 beta_P^2),   beta_P = beta - x'_P r',   beta = atan(-v / |u|),
    x'_P = x_P / L,   r' = r L / U,   U = sqrt(u^2 + v^2)

Other quadrants (*ours*): when the local flow at a propeller comes from astern (u_i < 0) the
propeller lies upstream of the hull and sees undisturbed water, w = 0 (see
``client_plant.ship_motion.advance_speeds``). The thrust deduction t is kept in all four
quadrants: a reversed propeller pushes its jet forward onto the hull, whose raised pressure on
the afterbody opposes the astern thrust as the suction of an ahead propeller opposes the ahead
thrust; no data distinguish the two here, and t is small (0.06).

Masses: m = rho C_B L B T; x_G = lcb L / 100 (level trim, centre of gravity above the centre of
buoyancy); I_z = m (k_zz^2 + x_G^2) about the origin. Added masses: surge by Soding (1982)
``-X_udot = 2.7 rho V^(5/3) / L^2``; sway and yaw by Clarke, Gedling & Hine (1983)::

    -Y'_vdot = pi (T/L)^2 (1 + 0.16 C_B B/T - 5.1 (B/L)^2)
    -Y'_rdot = pi (T/L)^2 (0.67 B/L - 0.0033 (B/T)^2)
    -N'_vdot = pi (T/L)^2 (1.1 B/L - 0.041 B/T)
    -N'_rdot = pi (T/L)^2 (1/12 + 0.017 C_B B/T - 0.33 B/L)

with Y'_vdot = Y_vdot / (0.5 rho L^3), Y'_rdot, N'_vdot over 0.5 rho L^4, N'_rdot over
0.5 rho L^5. The added-mass matrix of an ideal fluid is symmetric; the two regressions for the
coupling differ (both are small), so their mean is used for Y_rdot = N_vdot (*ours*).

Linear manoeuvring derivatives (Clarke, Gedling & Hine 1983, prime system, U the speed)::

    -Y'_v = pi (T/L)^2 (1 + 0.40 C_B B/T)
    -Y'_r = pi (T/L)^2 (-1/2 + 2.2 B/L - 0.080 B/T)
    -N'_v = pi (T/L)^2 (1/2 + 2.4 T/L)
    -N'_r = pi (T/L)^2 (1/4 + 0.039 B/T - 0.56 B/L)

with Y_v = 0.5 rho L^2 U Y'_v, Y_r and N_v = 0.5 rho L^3 U (.)', N_r = 0.5 rho L^4 U N'_r.
These are captive-test derivatives: they hold the whole linear hydrodynamic force, the
added-mass (Munk) part included. The motion equations carry that part in C_A(nu) (Fossen 2011,
ch. 6), so the damping here is Clarke's minus the added-mass Coriolis force linear in (v, r)::

    Y_H = Y_v v + (Y_r - X_udot u) r
    N_H = (N_v - (Y_vdot - X_udot) u) v + (N_r - Y_rdot u) r

and the sum with -C_A(nu) nu gives back exactly Clarke's linear model ahead. Astern (*ours*)
the derivatives keep their ahead values, with U = sqrt(u^2 + v^2) as ahead: Clarke's regressions
are for ahead motion; this keeps sway and yaw damped astern (a real ship is usually directionally
unstable astern; the bench does not study astern steering).

Cross-flow drag (strip theory, Fossen 2011 sec. 6.4, 2D coefficient after Hoerner 1965)::

    Y_cf = -0.5 rho T C_D,2D  int_{-L/2}^{L/2} |v + x r| (v + x r) dx
    N_cf = -0.5 rho T C_D,2D  int_{-L/2}^{L/2} x |v + x r| (v + x r) dx

integrated by the midpoint rule on 20 strips; it carries the nonlinear sway and yaw damping
that makes a tight turning circle settle.

Surge: X_H = -R(u). The speed loss in turns comes from the Coriolis terms of the motion
equations (-m22 v r - m23 r^2 on the right-hand side), not from extra X derivatives.

The run-time functions (:func:`resistance`, :func:`propeller_wake_fraction`,
:func:`hull_forces`) take one ship's ``HullParams`` (from :func:`hull_params`) and floats,
compiled or run as written (``runtime.jit``); the Holtrop, Soding and Clarke functions are the
construction-time side, over numpy arrays.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator

from runtime.section import Section
from runtime.jit import inline_kernel
from runtime.scalar import maximum, minimum

__all__ = [
    "HullConfig",
    "HullParams",
    "HoltropForm",
    "HoltropResistance",
    "PropulsionFactors",
    "holtrop_form",
    "holtrop_resistance",
    "holtrop_range_violations",
    "twin_screw_propulsion_factors",
    "surge_added_mass",
    "clarke_derivatives",
    "hull_params",
    "resistance",
    "propeller_wake_fraction",
    "hull_forces",
]

FloatArray = npt.NDArray[np.float64]

_TABLE_POINTS = 401  # nodes of the resistance table: 0.04 m/s steps up to 16 m/s
_CROSSFLOW_STRIPS = 20  # as Fossen's crossFlowDrag; the midpoint rule is then within 0.5 % (a multiple of 4: the sums)
_SPEED_FLOOR = 1e-3  # m/s: keeps r' = r L / U finite at rest (w_P then tends to 0)


class HullConfig(Section):
    """Hull of one ship: principal particulars, form coefficients, appendages, propeller positions."""

    length_pp: float = Field(gt=0, description="length between perpendiculars L_pp (m), also Holtrop's L")
    beam: float = Field(gt=0, description="moulded beam B (m)")
    draught: float = Field(gt=0, description="design draught T (m), level trim")
    block_coefficient: float = Field(gt=0.3, lt=0.9, description="block coefficient C_B (-)")
    midship_coefficient: float = Field(gt=0.5, le=1.0, description="midship section coefficient C_M (-)")
    waterplane_coefficient: float = Field(gt=0.5, le=1.0, description="waterplane area coefficient C_WP (-)")
    lcb: float = Field(
        ge=-5.0, le=5.0,
        description="longitudinal centre of buoyancy lcb (% of L_pp, positive forward of amidships)",
    )
    transom_area: float = Field(ge=0, description="immersed transom area at rest A_T (m2)")
    stern_shape_parameter: float = Field(
        ge=-25.0, le=10.0,
        description="Holtrop's C_stern (-): -25 pram with gondola, -10 V sections, 0 normal, +10 U sections",
    )
    appendage_wetted_area: float = Field(ge=0, description="wetted area of all appendages S_APP (m2)")
    appendage_form_factor: float = Field(
        ge=1.0, le=5.0, description="Holtrop's equivalent appendage form factor (1 + k2)_eq (-)"
    )
    yaw_radius_of_gyration: float = Field(gt=0, description="radius of gyration in yaw about G, k_zz (m)")
    propeller_x: float = Field(
        description="longitudinal position of the propellers x_P (m, positive forward of amidships)"
    )
    propeller_y: float = Field(
        gt=0, description="lateral offset of each propeller |y_P| (m); port at -y_P, starboard at +y_P"
    )
    propeller_diameter: float = Field(
        gt=0, description="propeller diameter D (m), as in the propeller's config"
    )
    wake_reference_speed: float = Field(
        gt=0, description="ship speed at which Holtrop's wake fraction is evaluated (m/s)"
    )
    astern_resistance_factor: float = Field(
        ge=1.0, le=3.0,
        description="resistance going astern over that ahead at the same speed (-)",
    )
    resistance_factor: float = Field(
        default=1.0, ge=0.5, le=2.0,
        description=(
            "calibration of Holtrop's ahead resistance to the ship's powering (-): the run-time resistance is "
            "this times Holtrop's, at every speed; 1 is Holtrop alone"
        ),
    )
    crossflow_drag_coefficient: float = Field(
        gt=0, description="2D cross-flow drag coefficient C_D,2D of the hull sections (-)"
    )
    resistance_table_max_speed: float = Field(
        default=16.0, gt=0, description="upper end of the tabulated resistance (m/s); k = R/u^2 held beyond"
    )
    water_density: float = Field(default=1025.0, gt=0, description="sea water density rho (kg/m3)")
    kinematic_viscosity: float = Field(
        default=1.1883e-6, gt=0, description="sea water kinematic viscosity nu (m2/s)"
    )
    gravity: float = Field(default=9.80665, gt=0, description="acceleration of gravity g (m/s2)")

    @model_validator(mode="after")
    def _check_form(self) -> HullConfig:
        """The prismatic coefficient is below 1 and above 1/4 (Holtrop's L_R needs 4 C_P - 1 > 0)."""
        prismatic = self.block_coefficient / self.midship_coefficient
        if not 0.25 < prismatic < 1.0:
            raise ValueError(f"prismatic coefficient C_B/C_M = {prismatic:.3f} must lie in (0.25, 1)")
        if self.block_coefficient > self.waterplane_coefficient:
            raise ValueError("block coefficient cannot exceed the waterplane coefficient")
        return self


class HoltropForm(NamedTuple):
    """Speed-independent quantities of Holtrop's method for one hull."""

    volume: float  # displacement volume V (m3)
    prismatic: float  # C_P (-)
    wetted_surface: float  # S (m2)
    form_factor: float  # 1 + k1 (-)
    entrance_half_angle: float  # i_E (deg)
    correlation_allowance: float  # C_A (-)


class HoltropResistance(NamedTuple):
    """Components of the ahead resistance (N) and the friction coefficient at given speeds."""

    frictional: np.ndarray  # R_F (1 + k1)
    appendage: np.ndarray  # R_APP
    wave: np.ndarray  # R_W
    transom: np.ndarray  # R_TR
    correlation: np.ndarray  # R_A
    total: np.ndarray  # R
    friction_coefficient: np.ndarray  # C_F (-), ITTC-57


class PropulsionFactors(NamedTuple):
    """Holtrop's twin-screw wake fraction and thrust deduction."""

    wake_fraction: float  # w (-)
    thrust_deduction: float  # t (-)


def holtrop_form(config: HullConfig) -> HoltropForm:
    """Holtrop's hull-form quantities: volume, C_P, S, 1 + k1, i_E and C_A (L_R only on the way to 1 + k1 and i_E).

    ``L_R = L (1 - C_P + 0.06 C_P lcb / (4 C_P - 1))``;
    ``1 + k1 = 0.93 + 0.487118 c14 (B/L)^1.06806 (T/L)^0.46106 (L/L_R)^0.121563
    (L^3/V)^0.36486 (1 - C_P)^-0.604247``, ``c14 = 1 + 0.011 C_stern``;
    ``S = L (2T + B) sqrt(C_M) (0.453 + 0.4425 C_B - 0.2862 C_M - 0.003467 B/T + 0.3696 C_WP)``;
    ``i_E = 1 + 89 exp(-(L/B)^0.80856 (1 - C_WP)^0.30484 (1 - C_P - 0.0225 lcb)^0.6367
    (L_R/B)^0.34574 (100 V/L^3)^0.16302)``;
    ``C_A = 0.006 (L + 100)^-0.16 - 0.00205 + 0.003 sqrt(L/7.5) C_B^4 c2 (0.04 - c4)``,
    ``c4 = min(T_F/L, 0.04)``, c2 = 1 (no bulb).
    """
    L, B, T = config.length_pp, config.beam, config.draught
    cb, cm, cwp, lcb = (
        config.block_coefficient, config.midship_coefficient, config.waterplane_coefficient, config.lcb,
    )
    volume = cb * L * B * T
    cp = cb / cm
    run = L * (1.0 - cp + 0.06 * cp * lcb / (4.0 * cp - 1.0))
    c14 = 1.0 + 0.011 * config.stern_shape_parameter
    form = 0.93 + 0.487118 * c14 * (B / L) ** 1.06806 * (T / L) ** 0.46106 * (L / run) ** 0.121563 * (
        L**3 / volume
    ) ** 0.36486 * (1.0 - cp) ** -0.604247
    surface = L * (2.0 * T + B) * math.sqrt(cm) * (
        0.453 + 0.4425 * cb - 0.2862 * cm - 0.003467 * B / T + 0.3696 * cwp
    )
    entrance = 1.0 + 89.0 * math.exp(
        -((L / B) ** 0.80856) * (1.0 - cwp) ** 0.30484 * (1.0 - cp - 0.0225 * lcb) ** 0.6367
        * (run / B) ** 0.34574 * (100.0 * volume / L**3) ** 0.16302
    )
    c4 = min(T / L, 0.04)
    correlation = 0.006 * (L + 100.0) ** -0.16 - 0.00205 + 0.003 * math.sqrt(L / 7.5) * cb**4 * (0.04 - c4)
    return HoltropForm(volume, cp, surface, form, entrance, correlation)


def _wave_resistance(froude: np.ndarray, config: HullConfig, form: HoltropForm) -> np.ndarray:
    """Holtrop (1984) wave resistance R_W (N) at Froude numbers > 0.

    ``R_Wa = c1 c2 c5 V rho g exp(m1 Fn^d + m4 cos(lambda Fn^-2))`` for Fn <= 0.40,
    ``R_Wb = c17 c2 c5 V rho g exp(m3 Fn^d + m4 cos(lambda Fn^-2))`` for Fn >= 0.55,
    ``R_W = R_Wa(0.40) + (10 Fn - 4) (R_Wb(0.55) - R_Wa(0.40)) / 1.5`` between, d = -0.9,
    ``m4 = 0.4 c15 exp(-0.034 Fn^-3.29)``.
    """
    L, B, T = config.length_pp, config.beam, config.draught
    vol, cp, cm = form.volume, form.prismatic, config.midship_coefficient
    b_l = B / L
    c7 = 0.229577 * b_l ** (1.0 / 3.0) if b_l < 0.11 else (b_l if b_l < 0.25 else 0.5 - 0.0625 * L / B)
    c1 = 2223105.0 * c7**3.78613 * (T / B) ** 1.07961 * (90.0 - form.entrance_half_angle) ** -1.37565
    c5 = 1.0 - 0.8 * config.transom_area / (B * T * cm)
    c16 = 8.07981 * cp - 13.8673 * cp**2 + 6.984388 * cp**3 if cp < 0.8 else 1.73014 - 0.7067 * cp
    m1 = 0.0140407 * L / T - 1.75254 * vol ** (1.0 / 3.0) / L - 4.79323 * b_l - c16
    slenderness = L**3 / vol
    if slenderness < 512.0:
        c15 = -1.69385
    elif slenderness < 1726.91:
        c15 = -1.69385 + (L / vol ** (1.0 / 3.0) - 8.0) / 2.36
    else:
        c15 = 0.0
    lam = 1.446 * cp - 0.03 * L / B if L / B < 12.0 else 1.446 * cp - 0.36
    c17 = 6919.3 * cm**-1.3346 * (vol / L**3) ** 2.00977 * (L / B - 2.0) ** 1.40692
    m3 = -7.2035 * b_l**0.326869 * (T / B) ** 0.605375
    weight = c5 * vol * config.water_density * config.gravity  # c2 = 1: no bulb

    def branch(c: float, m: float, fn: np.ndarray) -> np.ndarray:  # (c1, m1) up to Fn 0.40, (c17, m3) from 0.55
        m4 = 0.4 * c15 * np.exp(-0.034 * fn**-3.29)
        return c * weight * np.exp(m * fn**-0.9 + m4 * np.cos(lam * fn**-2.0))

    fn = np.maximum(froude, 1e-3)  # R_W at Fn 1e-3 is below 1e-300 N: the floor only avoids 0**-x
    at_040, at_055 = branch(c1, m1, np.array(0.40)), branch(c17, m3, np.array(0.55))
    middle = at_040 + (10.0 * fn - 4.0) * (at_055 - at_040) / 1.5
    above = np.where(fn >= 0.55, branch(c17, m3, np.maximum(fn, 0.55)), middle)
    return np.where(fn <= 0.40, branch(c1, m1, np.minimum(fn, 0.40)), above)


def holtrop_resistance(speed: npt.ArrayLike, config: HullConfig) -> HoltropResistance:
    """Full Holtrop-Mennen evaluation of the ahead resistance at speeds >= 0 (m/s).

    ``R_F = 0.5 rho V^2 S C_F``, ``C_F = 0.075 / (log10 Rn - 2)^2``;
    ``R_APP = 0.5 rho V^2 S_APP (1 + k2)_eq C_F``;
    ``R_TR = 0.5 rho V^2 A_T c6``, ``c6 = 0.2 (1 - 0.2 Fn_T)`` for Fn_T < 5 else 0,
    ``Fn_T = V / sqrt(2 g A_T / (B + B C_WP))``; ``R_A = 0.5 rho V^2 S C_A``.
    Zero at V = 0, and for V < 0 (not a speed this regression knows). For construction and
    reports, not for the time step.
    """
    v_in = np.asarray(speed, dtype=float)
    form = holtrop_form(config)
    L, rho, g = config.length_pp, config.water_density, config.gravity
    moving = v_in > 0.0
    v = np.where(moving, v_in, 0.0)
    v_safe = np.where(moving, v_in, 1.0)
    reynolds = v_safe * L / config.kinematic_viscosity
    cf = np.where(moving, 0.075 / (np.log10(reynolds) - 2.0) ** 2, 0.0)
    q = 0.5 * rho * v**2
    frictional = q * form.wetted_surface * cf * form.form_factor
    appendage = q * config.appendage_wetted_area * config.appendage_form_factor * cf
    wave = np.where(moving, _wave_resistance(v_safe / math.sqrt(g * L), config, form), 0.0)
    area = config.transom_area
    # transom depth scale 2 A_T / (B (1 + C_WP)); with no transom R_TR = 0 whatever Fn_T is
    depth = 2.0 * area / (config.beam * (1.0 + config.waterplane_coefficient))
    transom_froude = v / math.sqrt(g * max(depth, 1e-12))
    c6 = np.where(transom_froude < 5.0, 0.2 * (1.0 - 0.2 * transom_froude), 0.0)
    transom = q * area * c6
    correlation = q * form.wetted_surface * form.correlation_allowance
    total = frictional + appendage + wave + transom + correlation
    return HoltropResistance(frictional, appendage, wave, transom, correlation, total, cf)


def holtrop_range_violations(config: HullConfig, max_speed: float) -> tuple[str, ...]:
    """What lies outside Holtrop & Mennen's (1982) range for destroyer types, as readable strings."""
    form = holtrop_form(config)
    checks = {
        "Fn": (max_speed / math.sqrt(config.gravity * config.length_pp), 0.0, 0.45),
        "C_P": (form.prismatic, 0.55, 0.67),
        "L/B": (config.length_pp / config.beam, 6.0, 9.5),
        "B/T": (config.beam / config.draught, 3.0, 4.0),
    }
    return tuple(
        f"{name} = {value:.3f} outside [{lo}, {hi}]"
        for name, (value, lo, hi) in checks.items()
        if not lo <= value <= hi
    )


def twin_screw_propulsion_factors(config: HullConfig) -> PropulsionFactors:
    """Holtrop's (1984) twin-screw w and t (formulas in the module docstring), w at ``wake_reference_speed``."""
    form = holtrop_form(config)
    cb = config.block_coefficient
    d_ratio = config.propeller_diameter / math.sqrt(config.beam * config.draught)
    cf = float(holtrop_resistance(config.wake_reference_speed, config).friction_coefficient)
    viscous = form.form_factor * cf + form.correlation_allowance
    wake = 0.3095 * cb + 10.0 * viscous * cb - 0.23 * d_ratio
    deduction = 0.325 * cb - 0.1885 * d_ratio
    return PropulsionFactors(wake, deduction)


def surge_added_mass(config: HullConfig) -> float:
    """Soding's (1982) surge added mass ``-X_udot = 2.7 rho V^(5/3) / L^2`` (kg)."""
    volume = holtrop_form(config).volume
    return 2.7 * config.water_density * volume ** (5.0 / 3.0) / config.length_pp**2


def clarke_derivatives(config: HullConfig) -> dict[str, float]:
    """Clarke, Gedling & Hine (1983) nondimensional derivatives (prime system, -) by name.

    Keys: ``Yvdot, Yrdot, Nvdot, Nrdot, Yv, Yr, Nv, Nr``; formulas in the module docstring.
    """
    L, B, T, cb = config.length_pp, config.beam, config.draught, config.block_coefficient
    s = math.pi * (T / L) ** 2
    return {
        "Yvdot": -s * (1.0 + 0.16 * cb * B / T - 5.1 * (B / L) ** 2),
        "Yrdot": -s * (0.67 * B / L - 0.0033 * (B / T) ** 2),
        "Nvdot": -s * (1.1 * B / L - 0.041 * B / T),
        "Nrdot": -s * (1.0 / 12.0 + 0.017 * cb * B / T - 0.33 * B / L),
        "Yv": -s * (1.0 + 0.40 * cb * B / T),
        "Yr": -s * (-0.5 + 2.2 * B / L - 0.080 * B / T),
        "Nv": -s * (0.5 + 2.4 * T / L),
        "Nr": -s * (0.25 + 0.039 * B / T - 0.56 * B / L),
    }


class HullParams(NamedTuple):
    """Hull parameters of one ship, made by :func:`hull_params`: floats, tables read-only 1-D float64 arrays."""

    length_pp: float  # L (m)
    draught: float  # T (m)
    mass: float  # m (kg)
    x_g: float  # x_G (m)
    inertia_z: float  # I_z about the origin (kg m2)
    x_udot: float  # X_udot (kg), negative
    y_vdot: float  # Y_vdot (kg), negative
    y_rdot: float  # Y_rdot = N_vdot (kg m), symmetric mean
    n_rdot: float  # N_rdot (kg m2), negative
    y_v: float  # Y_v / U = 0.5 rho L^2 Y'_v (kg/m)
    y_r: float  # Y_r / U = 0.5 rho L^3 Y'_r (kg)
    n_v: float  # N_v / U = 0.5 rho L^3 N'_v (kg)
    n_r: float  # N_r / U = 0.5 rho L^4 N'_r (kg m)
    crossflow_gain: float  # 0.5 rho T C_D,2D (kg/m2)
    strip_start: float  # the aft end of the strips, -L/2 (m)
    strip_width: float  # strip width L/20 (m)
    resistance_k: FloatArray  # k = R/u^2 at the table nodes (kg/m), shape (401,)
    resistance_step: float  # table spacing (m/s)
    astern_resistance_factor: float  # c_astern (-)
    wake_fraction: float  # w_P0 (-)
    thrust_deduction: float  # t (-)
    propeller_x: float  # x_P (m)
    propeller_y: float  # |y_P| (m)
    propeller_diameter: float  # D (m)
    water_density: float  # rho (kg/m3)


def hull_params(config: HullConfig) -> HullParams:
    """The hull parameters of one ship; the Holtrop resistance is tabulated here, once."""
    L, T, rho = config.length_pp, config.draught, config.water_density
    form = holtrop_form(config)
    mass = rho * form.volume
    x_g = config.lcb * L / 100.0
    d = clarke_derivatives(config)
    scale = 0.5 * rho * L**3  # the prime system's mass unit (kg)
    nodes = np.linspace(0.0, config.resistance_table_max_speed, _TABLE_POINTS)
    total = config.resistance_factor * holtrop_resistance(nodes, config).total
    k = np.empty_like(nodes)
    k[1:] = total[1:] / nodes[1:] ** 2
    k[0] = k[1]  # R/u^2 at rest is a limit; R(0) = 0 whatever value is held here
    k.flags.writeable = False  # the table is shared by every step
    factors = twin_screw_propulsion_factors(config)
    return HullParams(
        **config.floats_for(HullParams),
        mass=float(mass),
        x_g=float(x_g),
        inertia_z=float(mass * (config.yaw_radius_of_gyration**2 + x_g**2)),
        x_udot=float(-surge_added_mass(config)),
        y_vdot=float(scale * d["Yvdot"]),
        y_rdot=float(scale * L * 0.5 * (d["Yrdot"] + d["Nvdot"])),
        n_rdot=float(scale * L**2 * d["Nrdot"]),
        y_v=float(scale / L * d["Yv"]),
        y_r=float(scale * d["Yr"]),
        n_v=float(scale * d["Nv"]),
        n_r=float(scale * L * d["Nr"]),
        crossflow_gain=float(0.5 * rho * T * config.crossflow_drag_coefficient),
        strip_start=float(-0.5 * L),
        strip_width=float(L / _CROSSFLOW_STRIPS),
        resistance_k=k,
        resistance_step=float(nodes[1] - nodes[0]),
        wake_fraction=float(factors.wake_fraction),
        thrust_deduction=float(factors.thrust_deduction),
    )


@inline_kernel
def resistance(u: float, hull: HullParams) -> float:
    """Hull resistance R (N) at surge speed u (m/s), positive opposing ahead motion: ``R = c k(|u|) u |u|``.

    c and the table of k as the module docstring's "Run time" gives them; the surge force on the
    hull is -R. NaN at a NaN speed (which has no table node: nothing is read).
    """
    if math.isnan(u):
        return u
    speed = abs(u)
    table = hull.resistance_k
    last = table.shape[0] - 1
    s = minimum(speed / hull.resistance_step, float(last))
    j = min(math.floor(s), last - 1)
    f = s - j
    k0 = table[j]
    k = k0 + f * (table[j + 1] - k0)
    factor = hull.astern_resistance_factor if u < 0.0 else 1.0
    return factor * k * u * speed


@inline_kernel
def propeller_wake_fraction(u: float, v: float, r: float, hull: HullParams) -> float:
    """Effective wake fraction w_P (-) at the propellers at nu = (u, v, r), with the drift/yaw correction.

    ``w_P = w_P0 exp(-4 beta_P^2)``, ``beta_P = atan2(-v, |u|) - (x_P / L) r L / U``
    (MMG, Yasukawa & Yoshimura 2015), U floored at 1 mm/s. Holds for flow from ahead; astern
    the caller sets w = 0.
    """
    speed = maximum(math.hypot(u, v), _SPEED_FLOOR)
    beta = math.atan2(-v, abs(u))
    beta_p = beta - hull.propeller_x * r / speed
    return hull.wake_fraction * math.exp(-4.0 * (beta_p * beta_p))


@inline_kernel
def _strip(hull: HullParams, j: int) -> float:
    """The midpoint x (m) of strip ``j``: ``-L/2 + (L/20) (j + 1/2)``."""
    return hull.strip_start + hull.strip_width * (j + 0.5)


@inline_kernel
def _crossflow_sums(v: float, r: float, hull: HullParams) -> tuple[float, float]:
    """Midpoint-rule sums over the strips of ``|v + x r| (v + x r) dx`` and of x times it (m3/s2, m4/s2)."""
    # Four partial sums of each, not one: without reassociation (no fastmath) every addition of a
    # single sum waits for the one before; four run side by side (2.5x faster for 20 strips).
    d0 = d1 = d2 = d3 = m0 = m1 = m2 = m3 = 0.0
    for j in range(0, _CROSSFLOW_STRIPS, 4):
        x0, x1, x2, x3 = _strip(hull, j), _strip(hull, j + 1), _strip(hull, j + 2), _strip(hull, j + 3)
        l0, l1, l2, l3 = v + x0 * r, v + x1 * r, v + x2 * r, v + x3 * r
        f0, f1, f2, f3 = l0 * abs(l0), l1 * abs(l1), l2 * abs(l2), l3 * abs(l3)
        d0, d1, d2, d3 = d0 + f0, d1 + f1, d2 + f2, d3 + f3
        m0, m1, m2, m3 = m0 + x0 * f0, m1 + x1 * f1, m2 + x2 * f2, m3 + x3 * f3
    w = hull.strip_width
    return w * ((d0 + d1) + (d2 + d3)), w * ((m0 + m1) + (m2 + m3))


@inline_kernel
def hull_forces(u: float, v: float, r: float, hull: HullParams) -> tuple[float, float, float]:
    """Hull forces tau_H = (X_H, Y_H, N_H) (N, N, N m) at nu = (u, v, r), C_A's share excluded.

    ``X_H = -R(u)``, Clarke's linear damping at U = sqrt(u^2 + v^2) and the cross-flow drag by
    strips (formulas in the module docstring).
    """
    speed = math.hypot(u, v)
    y_lin = hull.y_v * speed * v + (hull.y_r * speed - hull.x_udot * u) * r
    n_lin = (hull.n_v * speed - (hull.y_vdot - hull.x_udot) * u) * v + (hull.n_r * speed - hull.y_rdot * u) * r
    drag, moment = _crossflow_sums(v, r, hull)
    return -resistance(u, hull), y_lin - hull.crossflow_gain * drag, n_lin - hull.crossflow_gain * moment
