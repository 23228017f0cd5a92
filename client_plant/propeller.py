"""Quasi-steady four-quadrant open-water model of a controllable pitch propeller (CPP).

Thrust and torque hold in all four quadrants (ahead/astern rotation, ahead/astern advance)
and at every pitch from full astern to full ahead, continuous in beta and in pitch.

Variables: hydrodynamic pitch angle ``beta = atan2(Va, 0.7 pi n D)``, relative speed at 0.7R
``Vr^2 = Va^2 + (0.7 pi n D)^2``, ``CT* = T / (0.5 rho Vr^2 A0)``,
``CQ* = Q / (0.5 rho Vr^2 A0 D)``, ``A0 = pi D^2 / 4``; in the first quadrant
``J = Va / (n D) = 0.7 pi tan(beta)`` and ``KT = CT* pi (J^2 + 0.49 pi^2) / 8`` (same for KQ).
T is positive ahead; Q is the absorbed torque, positive in normal ahead running (as KQ).

1. Design-pitch curve. The Wageningen polynomials (Oosterveld & van Oossanen 1975) on the first
   quadrant, ``0 <= beta <= beta_0`` (``beta_0`` their zero-thrust angle), the four-quadrant
   Fourier set of the same blade elsewhere, joined by raised-cosine (C1) windows that lie
   outside that range: ``[-w_lo, 0]`` and ``[beta_0, beta_0 + w_hi]``. Within
   ``[0, beta_0]`` the design curve is the polynomial itself, so the first quadrant at design
   pitch matches the B-series polynomials (the Fourier set alone is 5 % low at bollard and
   up to 14 % high near J = 1.3 for the P/D 1.4 set).
2. Equivalent section at 0.7R. The blade force at 0.7R is resolved into lift CL (normal to the
   relative flow) and drag CD (along it)::

       CT*        = CL cos(beta) - CD sin(beta)
       CQ* / 0.35 = CL sin(beta) + CD cos(beta)      (0.35 D = 0.7 R, the lever of the force)

   i.e. ``CT* + i CQ*/0.35 = (CL + i CD) exp(i beta)``. The section's pitch angle is
   ``theta = atan(P/D / (0.7 pi))`` and its attack angle ``alpha = theta - beta``. Inverting
   the rotation along the design curve, ``alpha = theta_d - beta`` over the whole circle,
   gives ``CL(alpha)``, ``CD(alpha)``, tabulated once on a periodic grid. At any pitch theta:
   ``alpha = theta - beta``, look up CL, CD and rotate back with the actual beta. At design
   pitch this gives back the design curve (up to the grid's linear interpolation).

Assumptions (readings of ours, not the paper's; the paper only says "open water diagrams"):

- Single equivalent section. A CPP blade turned to another pitch is a rigid rotation about the
  spindle: every radius changes its pitch angle by the same amount, so the turned blade is not
  a B-series blade of another (constant) P/D. The whole blade is represented by its 0.7R
  section, with the induced velocities folded into CL and CD at the design loading. The model
  is therefore best near design pitch and approximate at low pitch, where a real CPP loses
  efficiency because its tip and root are loaded in opposite senses (more torque, less thrust
  than this model gives near zero pitch).
- Negative pitch. A blade turned through zero keeps its section, camber on the same side; at
  negative pitch the section works at the negative attack angles that the design data hold
  (the design curve's quadrants beyond zero thrust). No symmetry between ahead and astern pitch
  is assumed.
- alpha is a flow angle relative to the chord over the full circle: the sign of n does not
  matter to the section; reversed rotation is simply beta in the second and third quadrants.
- Quasi-steady open water: no wake, no thrust deduction, no unsteady or ventilation effects
  here (the wake enters through the caller's advance speed Va).

Validation and known bias (numbers from the tests). The P/D 1.4 blade turned to
theta(P/D 1.0), against the independent B4-70 P/D 1.0 four-quadrant set: zero-thrust beta
26.2 vs 25.0 deg, the CT* and CQ* curves correlate at 0.99 over the whole circle, but bollard
CT* is 27 % high (CQ* 23 %). The P/D 1.0 blade turned up to P/D 1.4 finds the P/D 1.4 set's
zero-thrust beta (33.7 deg) but 37 % less bollard thrust. Both follow from the single
section: CL(alpha) carries the induced inflow of the design-curve state it was read from
(beta = theta_d - alpha), not that of the actual state. Actuator-disc momentum theory puts
the effective attack angle of the P/D 1.0 bollard state at 10.8 deg, against 13.4 deg in the
design state of the same geometric alpha (beta = 8 deg): a ratio of 1.24, near the thrust's
1.27. The same holds at negative pitch, where CL comes from the design blade's windmilling
states: at full astern (P/D -1.0) the bollard CT* (-0.39) is 1.2 times the full-ahead one
(0.33) at about the same torque, whereas real CPPs usually give less thrust astern than
ahead. Below design pitch (the whole hub range here, design being full ahead), read bollard
and low-speed thrust, astern above all, as upper estimates.

Code (one ship): the run-time equations are scalar functions decorated with
``runtime.jit.kernel`` (compiled by numba, or run as written with ``HIL_BENCH_PURE=1``) over
floats and the ship's ``PropellerParams``: ``section``, ``open_water``, ``thrust_torque``,
``thrust_torque_at``, ``zero_thrust_pitch_ratio``. The design-time code that builds the section
table from the polynomials and the Fourier sets is ordinary numpy, as are the analysis helpers
over arrays (``open_water_curves``, ``kt_kq``, ``section_lift_drag``), which only loop over the
scalar functions.
"""

from __future__ import annotations

import math
from typing import Callable, Literal, NamedTuple, Sequence

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike
from pydantic import BaseModel, ConfigDict, Field, model_validator

from client_plant._propeller_data import (
    FOUR_QUADRANT_SETS,
    KQ_POLYNOMIAL,
    KT_POLYNOMIAL,
    FourQuadrantSet,
)
from runtime.jit import inline_kernel
from runtime.scalar import sign

__all__ = [
    "PropellerConfig",
    "PropellerParams",
    "propeller_params",
    "section",
    "open_water",
    "thrust_torque",
    "thrust_torque_at",
    "zero_thrust_pitch_ratio",
    "pitch_angle",
    "pitch_ratio_from_angle",
    "section_lift_drag",
    "open_water_curves",
    "kt_kq",
    "b_series_kt_kq",
    "fourier_open_water",
    "design_open_water",
]

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]

# 0.7R radius over the diameter: the lever arm of the tangential force in CQ* (-).
_LEVER = 0.35

# Circumferential speed of the 0.7R section per unit n D: Vt = 0.7 pi n D (-); also
# P/D = 0.7 pi tan(theta).
_PITCH_SCALE = 0.7 * math.pi

# Attack-angle grid of the section table (rad): 0.1 deg. Linear interpolation on it is within
# about 2e-5 of the directly evaluated design curve in CT* (checked in the tests), and the
# table stays small (3600 complex nodes, 58 kB per blade); evaluating the blended design curve
# directly (31 harmonics and the polynomial) cost 15 times more for one ship, 90 times more
# for a batch of 300 (measured on the earlier numpy batch code).
_ALPHA_NODES = 3600  # grid intervals over one period (-)
_ALPHA_STEP = 2.0 * math.pi / _ALPHA_NODES  # (rad)

# Grid positions alpha / alpha_step beyond which the lookup gives NaN (-): 2**52, where a
# float64 has no fraction of a grid step left (|alpha| about 8e12 rad) and before the node
# number overflows an int64.
_GRID_LIMIT = 2.0**52

# Blending windows between the polynomial and the Fourier set (rad), outside [0, beta_0].
# Figures below are for the P/D 1.4 pair; the P/D 1.0 pair behaves alike.
# Low side, [-5 deg, 0], i.e. J down to -0.19 (beta < 0 is the fourth quadrant): the cubic in J
# is extrapolated only slightly, and at -5 deg the two curves are still 0.016 apart in CT*
# (0.017 at beta = 0), before the Fourier set's ringing dip near -10 deg (31 harmonics) opens
# the gap to 0.065. The blend adds a slope of at most gap * pi / (2 w), here 0.005 per deg,
# about the curves' own slope there (0.004-0.006 per deg); 3 deg would nearly double it, and
# wider windows would reach the ringing and extrapolate the polynomial further.
_BLEND_LOW = np.deg2rad(5.0)
# High side, [beta_0, beta_0 + 2 deg]: J up to 1.61 for P/D 1.4 (1.16 for P/D 1.0), where the
# polynomial's KT is about -0.05, still the smooth, falling continuation of the measured
# points near zero thrust it was fitted on. Beyond beta_0 the two curves part at about 0.007 in
# CT* per deg, so the blend's added slope (gap * pi / (2 w)) hardly depends on the width;
# the narrowest window then extrapolates least. With 2 deg the blended CT* falls at 0.009 to
# 0.020 per deg through the window (the Fourier set alone: 0.010 to 0.016): monotone, one
# zero crossing.
_BLEND_HIGH = np.deg2rad(2.0)

# Bisection steps for the zero-thrust pitch (-): the hub's range (about 57 deg) / 2**48 is far
# below rounding.
_BISECTION_STEPS = 48

_FourQuadrantSetName = Literal["b4-70_pd1.0", "b4-70_pd1.4"]


def _polynomial_arrays(terms: Sequence[tuple[float, int, int, int, int]]) -> np.ndarray:
    """Coefficients and exponents (C, s, t, u, v) as an array of shape (5, n_terms)."""
    return np.array(terms, dtype=float).T.copy()


_KT_TERMS = _polynomial_arrays(KT_POLYNOMIAL)
_KQ_TERMS = _polynomial_arrays(KQ_POLYNOMIAL)


class PropellerConfig(BaseModel):
    """One controllable pitch propeller: B-series blade, diameter, pitch range, data set."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # Bounds on Z, AE/A0 and design P/D: the polynomials' range (Oosterveld & van Oossanen 1975).
    blades: int = Field(ge=2, le=7, description="number of blades Z (-)")
    area_ratio: float = Field(ge=0.30, le=1.05, description="expanded blade area ratio AE/A0 (-)")
    diameter: float = Field(gt=0, description="propeller diameter D (m)")
    design_pitch_ratio: float = Field(
        ge=0.5,
        le=1.4,
        description="design pitch P/D at 0.7R (-), the pitch of the blade as built; the "
        "B-series polynomials hold for 0.5 to 1.4",
    )
    pitch_ratio_min: float = Field(
        lt=0, description="full astern pitch setting of the hub, P/D at 0.7R (-)"
    )
    pitch_ratio_max: float = Field(
        gt=0, description="full ahead pitch setting of the hub, P/D at 0.7R (-)"
    )
    four_quadrant_set: _FourQuadrantSetName = Field(
        description="four-quadrant Fourier set (-) of the design blade, measured on the same "
        "Z and AE/A0 at a P/D close to the design pitch"
    )

    @model_validator(mode="after")
    def _check_consistency(self) -> PropellerConfig:
        """The pitch range holds the design pitch and the data set describes the design blade."""
        if not self.pitch_ratio_min < self.design_pitch_ratio <= self.pitch_ratio_max:
            raise ValueError("need pitch_ratio_min < design_pitch_ratio <= pitch_ratio_max")
        data = FOUR_QUADRANT_SETS[self.four_quadrant_set]
        if self.blades != data.blades or abs(self.area_ratio - data.area_ratio) > 1e-9:
            raise ValueError(
                f"set {data.name} is for Z = {data.blades}, AE/A0 = {data.area_ratio}"
            )
        # The blend joins the polynomial and the set near zero thrust: both must describe
        # nearly the same blade (0.1 in P/D moves the zero-thrust beta by about 2 deg).
        if abs(self.design_pitch_ratio - data.pitch_ratio) > 0.1:
            raise ValueError(f"set {data.name} is for P/D {data.pitch_ratio}")
        return self


class PropellerParams(NamedTuple):
    """Propeller of one ship: its scalars and its design blade's section table; made by ``propeller_params``.

    ``section_table[j]`` holds ``CL + i CD`` (-) at ``alpha_j = j * alpha_step``, j = 0 .. N
    (node N repeats node 0, the period 2 pi). The array is read-only and shared by every
    ship whose blade is alike (same Z, AE/A0, design P/D and four-quadrant set).
    """

    blades: float  # Z (-)
    area_ratio: float  # AE/A0 (-)
    diameter: float  # D (m)
    disc_area: float  # A0 = pi D^2 / 4 (m2)
    design_pitch_ratio: float  # P/D at 0.7R (-)
    pitch_ratio_min: float  # full astern P/D (-)
    pitch_ratio_max: float  # full ahead P/D (-)
    section_table: ComplexArray  # CL + i CD (-), complex128, N + 1 nodes
    alpha_step: float  # grid step of the table (rad)


# Section tables already built, by blade (_blade_key): building one evaluates the blended
# design curve at 3601 angles, so ships with the same blade share one read-only array.
_SECTION_TABLES: dict[tuple[int, float, float, str], ComplexArray] = {}


def propeller_params(config: PropellerConfig) -> PropellerParams:
    """The parameters of one propeller; its section table built once per distinct blade."""
    diameter = float(config.diameter)
    return PropellerParams(
        blades=float(config.blades),
        area_ratio=float(config.area_ratio),
        diameter=diameter,
        disc_area=math.pi * diameter**2 / 4.0,
        design_pitch_ratio=float(config.design_pitch_ratio),
        pitch_ratio_min=float(config.pitch_ratio_min),
        pitch_ratio_max=float(config.pitch_ratio_max),
        section_table=_shared_section_table(config),
        alpha_step=_ALPHA_STEP,
    )


def _blade_key(config: PropellerConfig) -> tuple[int, float, float, str]:
    """What the section table depends on: Z, AE/A0, design P/D and data set."""
    return (config.blades, config.area_ratio, config.design_pitch_ratio, config.four_quadrant_set)


def _shared_section_table(config: PropellerConfig) -> ComplexArray:
    """The section table of the config's blade, built on first use, read-only."""
    key = _blade_key(config)
    table = _SECTION_TABLES.get(key)
    if table is None:
        table = np.ascontiguousarray(_section_table(config), dtype=np.complex128)
        table.flags.writeable = False
        _SECTION_TABLES[key] = table
    return table


# ----------------------------------------------------------------------------------------------
# Run time: one ship, scalars
# ----------------------------------------------------------------------------------------------


@inline_kernel
def pitch_angle(pitch_ratio: float) -> float:
    """Pitch angle of the 0.7R section, ``theta = atan(P/D / (0.7 pi))`` (rad), P/D (-) at 0.7R."""
    return math.atan(pitch_ratio / _PITCH_SCALE)


@inline_kernel
def pitch_ratio_from_angle(theta: float) -> float:
    """Inverse of :func:`pitch_angle`: ``P/D = 0.7 pi tan(theta)`` (-), theta in rad."""
    return _PITCH_SCALE * math.tan(theta)


@inline_kernel
def section(alpha: float, prop: PropellerParams) -> tuple[float, float]:
    """Equivalent 0.7R section characteristic (CL, CD) (-) of the design blade at attack angle alpha (rad).

    Linear interpolation on the periodic grid of ``prop.section_table``; alpha of any period.
    CL and CD are on the CT* normalisation (0.5 rho Vr^2 A0). NaN at a NaN or infinite angle
    (and beyond 2**52 grid steps, where the angle has no position within a step left): never a
    read outside the table.
    """
    table = prop.section_table
    nodes = table.shape[0] - 1
    x = alpha / prop.alpha_step
    if not abs(x) < _GRID_LIMIT:
        return math.nan, math.nan
    node = math.floor(x)
    frac = x - node
    # node is an integer: its modulo (floor semantics) is exact, so node 0 and node N (the
    # same angle) agree.
    j = node % nodes
    lower = table[j]
    upper = table[j + 1]
    return lower.real + frac * (upper.real - lower.real), lower.imag + frac * (upper.imag - lower.imag)


@inline_kernel
def _open_water_at(beta: float, theta: float, prop: PropellerParams) -> tuple[float, float]:
    """``open_water`` at the blade pitch angle theta (rad) instead of P/D."""
    cl, cd = section(theta - beta, prop)
    cos_b, sin_b = math.cos(beta), math.sin(beta)
    # CT* + i CQ*/0.35 = (CL + i CD) exp(i beta)
    return cl * cos_b - cd * sin_b, _LEVER * (cl * sin_b + cd * cos_b)


@inline_kernel
def open_water(beta: float, pitch_ratio: float, prop: PropellerParams) -> tuple[float, float]:
    """Four-quadrant open-water coefficients (CT*, CQ*) (-) at any pitch.

    ``alpha = theta - beta``, ``CT* + i CQ*/0.35 = (CL(alpha) + i CD(alpha)) exp(i beta)``.

    Args:
        beta: hydrodynamic pitch angle atan2(Va, 0.7 pi n D) (rad), any period.
        pitch_ratio: P/D at 0.7R (-).
        prop: the propeller.
    """
    return _open_water_at(beta, pitch_angle(pitch_ratio), prop)


@inline_kernel
def thrust_torque_at(n: float, va: float, theta: float, prop: PropellerParams, rho: float) -> tuple[float, float]:
    """:func:`thrust_torque` at the blade pitch angle theta = atan(P/D / 0.7 pi) (rad), shared with the pitch step."""
    v_t = _PITCH_SCALE * n * prop.diameter
    beta = math.atan2(va, v_t)  # atan2(0, 0) = 0: finite at rest, and Vr = 0 there
    cl, cd = section(theta - beta, prop)
    dynamic = 0.5 * rho * prop.disc_area * math.hypot(va, v_t)
    # T + i Q/(0.35 D) = dynamic (Vt + i Va)(CL + i CD)
    thrust = dynamic * (v_t * cl - va * cd)
    torque = dynamic * (v_t * cd + va * cl)
    return thrust, _LEVER * prop.diameter * torque


@inline_kernel
def thrust_torque(n: float, va: float, pitch_ratio: float, prop: PropellerParams, rho: float) -> tuple[float, float]:
    """Propeller thrust T (N) and absorbed torque Q (N m), quasi-steady, all four quadrants.

    ``T + i Q/(0.35 D) = 0.5 rho A0 Vr (Vt + i Va) (CL + i CD)``, Vt = 0.7 pi n D, which is
    ``T = CT* 0.5 rho Vr^2 A0`` and ``Q = CQ* 0.5 rho Vr^2 A0 D``. Zero at n = Va = 0, and
    continuous (with zero slope) through n = 0 at Va = 0.

    Args:
        n: shaft speed (rev/s), positive ahead rotation.
        va: advance speed at the propeller (m/s), positive ahead.
        pitch_ratio: P/D at 0.7R (-).
        prop: the propeller.
        rho: water density (kg/m3).

    Returns:
        (T, Q): thrust (N), positive ahead; absorbed torque (N m), positive in normal ahead
        running (the shaft sees QP = -Q).
    """
    return thrust_torque_at(n, va, pitch_angle(pitch_ratio), prop, rho)


@inline_kernel
def zero_thrust_pitch_ratio(beta: float, prop: PropellerParams) -> float:
    """Zero-thrust pitch phi_0 (P/D at 0.7R, -) at a given beta (rad), within the hub's range.

    Bisection on theta over [theta(pitch_ratio_min), theta(pitch_ratio_max)] of
    ``CT*(beta, theta) = 0``. At bollard (beta = 0) this is the phi_0 the controller uses.
    NaN where the thrust does not change sign within the hub's range (e.g. a windmilling
    propeller at beta near 90 deg, where no pitch of the hub gives zero thrust), or at a NaN beta.
    """
    lo = pitch_angle(prop.pitch_ratio_min)
    hi = pitch_angle(prop.pitch_ratio_max)
    f_lo = _open_water_at(beta, lo, prop)[0]
    if not f_lo * _open_water_at(beta, hi, prop)[0] <= 0.0:
        return math.nan
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        f_mid = _open_water_at(beta, mid, prop)[0]
        if sign(f_mid) == sign(f_lo):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return pitch_ratio_from_angle(0.5 * (lo + hi))


# ----------------------------------------------------------------------------------------------
# Analysis over arrays: loops over the scalar functions
# ----------------------------------------------------------------------------------------------


def _elementwise(
    fn: Callable[..., tuple[float, float]], prop: PropellerParams, *args: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """``fn(*scalars, prop)`` -> (a, b) at every element of the broadcast ``args``, as two arrays."""
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in args))
    first = np.empty(arrays[0].shape)
    second = np.empty(arrays[0].shape)
    for index in np.ndindex(first.shape):
        first[index], second[index] = fn(*(float(a[index]) for a in arrays), prop)
    return first, second


def section_lift_drag(alpha: ArrayLike, prop: PropellerParams) -> tuple[FloatArray, FloatArray]:
    """:func:`section` over an array of attack angles alpha (rad): (CL, CD) (-), alpha's shape."""
    return _elementwise(section, prop, alpha)


def open_water_curves(
    beta: ArrayLike, pitch_ratio: ArrayLike, prop: PropellerParams
) -> tuple[FloatArray, FloatArray]:
    """:func:`open_water` over arrays of beta (rad) and P/D (-), broadcast together: (CT*, CQ*) (-)."""
    return _elementwise(open_water, prop, beta, pitch_ratio)


def kt_kq(J: ArrayLike, pitch_ratio: ArrayLike, prop: PropellerParams) -> tuple[FloatArray, FloatArray]:
    """First-quadrant KT, KQ (-) of the model (n > 0) from CT*, CQ* at ``beta = atan(J / 0.7 pi)``.

    Args:
        J: advance ratio Va / (n D) (-), any shape, broadcast with pitch_ratio.
        pitch_ratio: P/D at 0.7R (-).
        prop: the propeller.

    Returns:
        (KT, KQ), both (-).
    """
    j = np.asarray(J, dtype=float)
    ct, cq = open_water_curves(np.arctan2(j, _PITCH_SCALE), pitch_ratio, prop)
    factor = _kt_factor(j)
    return ct * factor, cq * factor


# ----------------------------------------------------------------------------------------------
# Design time: the B-series polynomials, the Fourier sets and the section table they make
# ----------------------------------------------------------------------------------------------


def b_series_kt_kq(
    J: ArrayLike, pitch_ratio: ArrayLike, area_ratio: ArrayLike, blades: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Wageningen B-series polynomials, ``K = sum C J^s (P/D)^t (AE/A0)^u Z^v``.

    First quadrant only (Oosterveld & van Oossanen 1975, Rn = 2e6); elementwise, inputs
    broadcast together.

    Args:
        J: advance ratio Va / (n D) (-).
        pitch_ratio: P/D (-), constant over the radius as on a B-series blade.
        area_ratio: AE/A0 (-).
        blades: Z (-).

    Returns:
        (KT, KQ), both (-).
    """
    args = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (J, pitch_ratio, area_ratio, blades))
    )
    return _polynomial(_KT_TERMS, *args), _polynomial(_KQ_TERMS, *args)


def _polynomial(
    terms: np.ndarray, J: np.ndarray, pd: np.ndarray, ae: np.ndarray, z: np.ndarray
) -> np.ndarray:
    """Sum of ``C J^s (P/D)^t (AE/A0)^u Z^v`` over the terms, elementwise."""
    c, s, t, u, v = terms  # each of shape (n_terms,), broadcast along a trailing axis
    x = (J[..., None] ** s) * (pd[..., None] ** t) * (ae[..., None] ** u) * (z[..., None] ** v)
    return (c * x).sum(axis=-1)


def _kt_factor(J: ArrayLike) -> np.ndarray:
    """``KT / CT* = pi (J^2 + 0.49 pi^2) / 8`` (-), the same for KQ / CQ*."""
    return np.pi * (np.asarray(J, dtype=float) ** 2 + 0.49 * np.pi**2) / 8.0


def fourier_open_water(beta: ArrayLike, data: FourQuadrantSet) -> tuple[np.ndarray, np.ndarray]:
    """A four-quadrant Fourier set evaluated directly (all its harmonics; not for run time).

    ``CT*(beta) = ct_scale sum_k (A_T,k cos k beta + B_T,k sin k beta)``, CQ* likewise.

    Args:
        beta: hydrodynamic pitch angle (rad), any shape.
        data: the set.

    Returns:
        (CT*, CQ*), both (-).
    """
    b = np.asarray(beta, dtype=float)
    kb = b[..., None] * np.arange(len(data.cos_thrust))
    cos_kb, sin_kb = np.cos(kb), np.sin(kb)
    ct = data.ct_scale * (cos_kb @ np.array(data.cos_thrust) + sin_kb @ np.array(data.sin_thrust))
    cq = data.cq_scale * (cos_kb @ np.array(data.cos_torque) + sin_kb @ np.array(data.sin_torque))
    return ct, cq


def _zero_thrust_beta_polynomial(config: PropellerConfig) -> float:
    """``beta_0`` (rad) where the polynomial KT of the design blade falls to zero.

    KT is a cubic in J at fixed P/D, AE/A0, Z: its smallest positive real root is J_0.
    """
    c, s, t, u, v = _KT_TERMS
    weight = c * config.design_pitch_ratio**t * config.area_ratio**u * float(config.blades) ** v
    cubic = np.array([weight[s == p].sum() for p in (3, 2, 1, 0)])
    roots = np.roots(cubic)
    real = roots[(np.abs(roots.imag) < 1e-12) & (roots.real > 0)].real
    if real.size == 0:
        raise ValueError("the B-series polynomial has no zero-thrust advance ratio here")
    return float(np.arctan2(real.min(), _PITCH_SCALE))


def _raised_cosine(x: np.ndarray) -> np.ndarray:
    """C1 step from 1 at x <= 0 to 0 at x >= 1: ``(1 + cos(pi x)) / 2`` in between."""
    return 0.5 * (1.0 + np.cos(np.pi * np.clip(x, 0.0, 1.0)))


def design_open_water(beta: ArrayLike, config: PropellerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Design-pitch curve: polynomial on ``[0, beta_0]``, Fourier set elsewhere, C1 blends.

    ``C = w P + (1 - w) F``, with w = 1 on ``[0, beta_0]``, raised-cosine down to 0 over
    ``[-w_lo, 0]`` and ``[beta_0, beta_0 + w_hi]``, 0 elsewhere; P the polynomial in CT*, CQ*
    form, F the four-quadrant set. Evaluated directly (used once to build the section table).

    Args:
        beta: hydrodynamic pitch angle (rad), any shape, any period.
        config: the propeller.

    Returns:
        (CT*, CQ*) at design pitch, both (-).
    """
    b = np.angle(np.exp(1j * np.asarray(beta, dtype=float)))  # wrapped to (-pi, pi]
    beta_0 = _zero_thrust_beta_polynomial(config)
    weight = np.where(
        b < 0.0, _raised_cosine(-b / _BLEND_LOW), _raised_cosine((b - beta_0) / _BLEND_HIGH)
    )
    # Outside the windows the weight is 0: clip so that tan(beta) stays finite there.
    J = _PITCH_SCALE * np.tan(np.clip(b, -_BLEND_LOW, beta_0 + _BLEND_HIGH))
    kt, kq = b_series_kt_kq(J, config.design_pitch_ratio, config.area_ratio, config.blades)
    factor = _kt_factor(J)
    ct_f, cq_f = fourier_open_water(b, FOUR_QUADRANT_SETS[config.four_quadrant_set])
    ct = weight * kt / factor + (1.0 - weight) * ct_f
    cq = weight * kq / factor + (1.0 - weight) * cq_f
    return ct, cq


def _section_table(config: PropellerConfig) -> ComplexArray:
    """``CL + i CD`` on the periodic attack-angle grid, from the design curve.

    ``CL + i CD = (CT* + i CQ*/0.35) exp(-i beta)`` at ``beta = theta_d - alpha``.
    """
    alpha = np.arange(_ALPHA_NODES + 1) * _ALPHA_STEP
    beta = pitch_angle(float(config.design_pitch_ratio)) - alpha
    ct, cq = design_open_water(beta, config)
    table = (ct + 1j * cq / _LEVER) * np.exp(-1j * beta)
    table[-1] = table[0]  # exact periodicity, not just to rounding
    return table
