"""Quasi-steady four-quadrant open-water model of a controllable pitch propeller (CPP).

Thrust and torque hold in all four quadrants (ahead/astern rotation, ahead/astern advance)
and at every pitch from full astern to full ahead, continuous in beta and in pitch.

Variables: hydrodynamic pitch angle ``beta = atan2(Va, 0.7 pi n D)``, relative speed at 0.7R
``Vr^2 = Va^2 + (0.7 pi n D)^2``, ``CT* = T / (0.5 rho Vr^2 A0)``,
``CQ* = Q / (0.5 rho Vr^2 A0 D)``, ``A0 = pi D^2 / 4``; in the first quadrant
``J = Va / (n D) = 0.7 pi tan(beta)`` and ``KT = CT* pi (J^2 + 0.49 pi^2) / 8`` (same for KQ).
T is positive ahead; Q is the absorbed torque, positive in normal ahead running (as KQ). The
pitch enters as the 0.7R section's pitch angle ``theta = atan(P/D / (0.7 pi))``.

The coefficients are a table over beta (1 deg, the whole circle) and theta (the hub's range,
at most 1 deg apart), looked up bilinearly; ``client_plant._propeller_build`` makes it once per
blade from the measured four-quadrant sets of the B4-70 (P/D 0.5, 0.8, 1.0, 1.2 and 1.4):
exact at those pitches, interpolated between them, and carried below P/D 0.5 to astern pitch by
a blade-element momentum model of the blade as built turned about its spindle (the P/D 0.5
set's departure from that model fading out by zero pitch). Its checks and their errors are in that module's doc, and
``hil-bench model-report`` writes them (``propeller_checks.csv`` and ``.png``).

Assumptions (readings of ours, not the paper's; the paper only says "open water diagrams"):

- The FPP blades of the sets stand for the CPP's blade at their pitches. A blade built at
  P/D 1.4 and turned to P/D 1.0 differs from one built at 1.0 by under 2 deg of pitch angle at
  any radius; turned to P/D 0.5 by up to 8.5 deg at the root, which the blade-element model
  puts at +1.8 % bollard thrust and +8 % bollard torque (``client_plant._propeller_build``).
- Quasi-steady open water: no wake, no thrust deduction, no unsteady or ventilation effects
  here (the wake enters through the caller's advance speed Va).
- Pitch beyond the hub's range (which the pitch mechanism's stops prevent) reads the nearest
  end of the table.

Code (one ship): the run-time equations are scalar functions decorated with
``runtime.jit.inline_kernel``, over floats and the ship's ``PropellerParams``: ``open_water``,
``thrust_torque``, ``thrust_torque_at``, ``zero_thrust_pitch_ratio``. The analysis helpers over arrays
(``open_water_curves``, ``kt_kq``) only loop over the scalar functions; the B-series polynomials
(``b_series_kt_kq``) and the Fourier sets (``fourier_open_water``) are evaluated directly.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator

from client_plant._propeller_build import (
    _PITCH_SCALE,
    BETA_NODES,
    coefficient_table,
    fourier_open_water,
    pitch_angle_of,
    theta_nodes,
)
from client_plant._propeller_data import KQ_POLYNOMIAL, KT_POLYNOMIAL
from runtime.section import Section
from runtime.jit import inline_kernel
from runtime.kernel_cache import stored_array
from runtime.scalar import sign

__all__ = [
    "PropellerConfig",
    "PropellerParams",
    "propeller_params",
    "open_water",
    "thrust_torque",
    "thrust_torque_at",
    "zero_thrust_pitch_ratio",
    "pitch_angle",
    "pitch_ratio_from_angle",
    "open_water_curves",
    "kt_kq",
    "b_series_kt_kq",
    "fourier_open_water",
]

FloatArray = npt.NDArray[np.float64]

_BETA_STEP = 2.0 * math.pi / BETA_NODES  # the table's step in beta (rad)

# Grid positions beta / beta_step beyond which the lookup gives NaN (-): 2**52, where a
# float64 has no fraction of a grid step left, and before the node number overflows an int64.
_GRID_LIMIT = 2.0**52

# Bisection steps for the zero-thrust pitch (-): the hub's range (about 57 deg) / 2**48 is far
# below rounding.
_BISECTION_STEPS = 48


_KT_TERMS = np.array(KT_POLYNOMIAL, dtype=float).T.copy()  # coefficients and exponents (C, s, t, u, v), (5, n_terms)
_KQ_TERMS = np.array(KQ_POLYNOMIAL, dtype=float).T.copy()


class PropellerConfig(Section):
    """One controllable pitch propeller: a Wageningen B4-70 blade, its diameter, design pitch and the hub's range."""

    # The four-quadrant sets the model is made from are of the B4-70 alone.
    blades: int = Field(ge=4, le=4, description="number of blades Z (-): 4, the blade of the four-quadrant sets")
    area_ratio: float = Field(
        ge=0.70, le=0.70, description="expanded blade area ratio AE/A0 (-): 0.70, the blade of the four-quadrant sets"
    )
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
        gt=0, le=1.4, description="full ahead pitch setting of the hub, P/D at 0.7R (-): at most 1.4, the "
        "higher of the measured sets (the model does not extrapolate above it)"
    )

    @model_validator(mode="after")
    def _check_consistency(self) -> PropellerConfig:
        """The pitch range holds the design pitch."""
        if not self.pitch_ratio_min < self.design_pitch_ratio <= self.pitch_ratio_max:
            raise ValueError("need pitch_ratio_min < design_pitch_ratio <= pitch_ratio_max")
        return self


class PropellerParams(NamedTuple):
    """Propeller of one ship: its scalars and its coefficient table; made by ``propeller_params``.

    ``coefficients[i, j]`` holds (CT*, CQ*) (-) at ``theta_i = theta_min + i theta_step`` and
    ``beta_j = -pi + j beta_step``, j = 0 .. N (node N repeats node 0, the period 2 pi). The
    array is read-only and shared by every ship whose blade and hub are alike.
    """

    blades: float  # Z (-)
    area_ratio: float  # AE/A0 (-)
    diameter: float  # D (m)
    disc_area: float  # A0 = pi D^2 / 4 (m2)
    design_pitch_ratio: float  # P/D at 0.7R (-)
    pitch_ratio_min: float  # full astern P/D (-)
    pitch_ratio_max: float  # full ahead P/D (-)
    coefficients: FloatArray  # (n_theta, N + 1, 2) CT*, CQ* (-)
    theta_min: float  # pitch angle of the table's first row (rad)
    theta_step: float  # between its rows (rad)
    beta_step: float  # between its columns (rad)


def propeller_params(config: PropellerConfig) -> PropellerParams:
    """The parameters of one propeller; its table built once per distinct blade and hub."""
    nodes = theta_nodes(config.pitch_ratio_min, config.pitch_ratio_max)
    return PropellerParams(
        **config.floats_for(PropellerParams),
        disc_area=math.pi * config.diameter**2 / 4.0,
        # what the table depends on: the design pitch and the hub's range
        coefficients=_table((config.design_pitch_ratio, config.pitch_ratio_min, config.pitch_ratio_max)),
        theta_min=float(nodes[0]),
        theta_step=float(nodes[1] - nodes[0]),
        beta_step=_BETA_STEP,
    )


@functools.lru_cache(maxsize=None)
def _table(key: tuple[float, float, float]) -> FloatArray:
    """The table of one blade and hub, ``coefficient_table(*key)``, once per process, read-only.

    Building it takes about a second: it is kept on disk beside numba's cache by the digest of
    its code and data, and ships alike share one array.
    """
    name = "table-" + "_".join(map(repr, key)) + ".npy"
    shape = (len(theta_nodes(key[1], key[2])), BETA_NODES + 1, 2)
    stored = stored_array("client_plant._propeller_build", name, lambda: coefficient_table(*key), shape)
    table = np.ascontiguousarray(stored, dtype=np.float64)
    table.flags.writeable = False
    return table


# ----------------------------------------------------------------------------------------------
# Run time: one ship, scalars
# ----------------------------------------------------------------------------------------------


pitch_angle = inline_kernel(pitch_angle_of)
"""Pitch angle of the 0.7R section (rad) of P/D (-) at 0.7R: the table builder's ``pitch_angle_of``, compiled."""


@inline_kernel
def pitch_ratio_from_angle(theta: float) -> float:
    """Inverse of :func:`pitch_angle`: ``P/D = 0.7 pi tan(theta)`` (-), theta in rad."""
    return _PITCH_SCALE * math.tan(theta)


@inline_kernel
def _open_water_at(beta: float, theta: float, prop: PropellerParams) -> tuple[float, float]:
    """``open_water`` at the blade pitch angle theta (rad) instead of P/D: the table, bilinear.

    beta of any period; theta held within the table's rows. NaN at a NaN or infinite beta or
    theta (and beyond 2**52 grid steps of beta): never a read outside the table.
    """
    table = prop.coefficients
    rows, nodes = table.shape[0], table.shape[1] - 1
    x = (beta + math.pi) / prop.beta_step
    y = (theta - prop.theta_min) / prop.theta_step
    if not (abs(x) < _GRID_LIMIT and abs(y) < _GRID_LIMIT):
        return math.nan, math.nan
    node = math.floor(x)
    fx = x - node
    j = node % nodes  # an integer: its modulo (floor semantics) is exact, node 0 and N agree
    y = min(max(y, 0.0), rows - 1.0)  # at least two rows (``theta_nodes``)
    i = min(int(math.floor(y)), rows - 2)
    fy = y - i
    i1 = i + 1
    ct = (1.0 - fy) * ((1.0 - fx) * table[i, j, 0] + fx * table[i, j + 1, 0]) + fy * (
        (1.0 - fx) * table[i1, j, 0] + fx * table[i1, j + 1, 0]
    )
    cq = (1.0 - fy) * ((1.0 - fx) * table[i, j, 1] + fx * table[i, j + 1, 1]) + fy * (
        (1.0 - fx) * table[i1, j, 1] + fx * table[i1, j + 1, 1]
    )
    return ct, cq


@inline_kernel
def open_water(beta: float, pitch_ratio: float, prop: PropellerParams) -> tuple[float, float]:
    """Four-quadrant open-water coefficients (CT*, CQ*) (-) at any pitch within the hub's range.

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
    ct, cq = _open_water_at(beta, theta, prop)
    dynamic = 0.5 * rho * prop.disc_area * (va * va + v_t * v_t)  # 0.5 rho Vr^2 A0
    return dynamic * ct, dynamic * cq * prop.diameter


@inline_kernel
def thrust_torque(n: float, va: float, pitch_ratio: float, prop: PropellerParams, rho: float) -> tuple[float, float]:
    """Propeller thrust T (N) and absorbed torque Q (N m), quasi-steady, all four quadrants.

    ``T = CT* 0.5 rho Vr^2 A0`` and ``Q = CQ* 0.5 rho Vr^2 A0 D``, Vr^2 = Va^2 + (0.7 pi n D)^2.
    Zero at n = Va = 0, and continuous (with zero slope) through n = 0 at Va = 0.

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


def open_water_curves(
    beta: npt.ArrayLike, pitch_ratio: npt.ArrayLike, prop: PropellerParams
) -> tuple[FloatArray, FloatArray]:
    """:func:`open_water` over arrays of beta (rad) and P/D (-), broadcast together: (CT*, CQ*) (-)."""
    b, p = np.broadcast_arrays(np.asarray(beta, dtype=np.float64), np.asarray(pitch_ratio, dtype=np.float64))
    ct, cq = np.empty(b.shape), np.empty(b.shape)
    for index in np.ndindex(b.shape):
        ct[index], cq[index] = open_water(float(b[index]), float(p[index]), prop)
    return ct, cq


def kt_kq(J: npt.ArrayLike, pitch_ratio: npt.ArrayLike, prop: PropellerParams) -> tuple[FloatArray, FloatArray]:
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
# The B-series polynomials, the checks' reference
# ----------------------------------------------------------------------------------------------


def b_series_kt_kq(
    J: npt.ArrayLike, pitch_ratio: npt.ArrayLike, area_ratio: npt.ArrayLike, blades: npt.ArrayLike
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
    j, pd, ae, z = (a[..., None] for a in args)  # along a trailing axis, that of the terms
    kt, kq = (  # C, s, t, u, v: each of shape (n_terms,)
        (c * ((j**s) * (pd**t) * (ae**u) * (z**v))).sum(axis=-1) for c, s, t, u, v in (_KT_TERMS, _KQ_TERMS)
    )
    return kt, kq


def _kt_factor(J: npt.ArrayLike) -> np.ndarray:
    """``KT / CT* = pi (J^2 + 0.49 pi^2) / 8`` (-), the same for KQ / CQ*."""
    return np.pi * (np.asarray(J, dtype=float) ** 2 + 0.49 * np.pi**2) / 8.0
