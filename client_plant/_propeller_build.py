"""Design time of the propeller model: the table of CT*, CQ* over beta and pitch, built once per blade.

``client_plant.propeller`` looks the coefficients up at run time; this module makes the table
from the measured four-quadrant sets of the B4-70 blade (``client_plant._propeller_data``)
and a blade-element model that carries them to the pitches they do not cover. Ordinary numpy,
evaluated once per distinct blade (about 1 s); nothing here runs in a step.

The table, at the pitch angle theta of the 0.7R section (``theta = atan(P/D / (0.7 pi))``):

- ``theta(0.5) <= theta <= theta(1.4)``: the measured sets at P/D 0.5, 0.8, 1.0, 1.2 and 1.4
  (``TABLE_SETS``), interpolated in theta at each beta by a monotone cubic through them
  (``monotone_cubic``), exact at each. Left out and predicted from the others, an inner set's
  bollard CT* and CQ* come within 2.4 % by the cubic, where straight lines between neighbours
  miss P/D 0.8's CQ* by 11 % (the bollard torque grows faster than linearly with pitch); the
  cubic has no slope kinks at the sets either. The P/D 0.6 set, the outlier in bollard torque
  (``client_plant._propeller_data``), is left out; it is a check (``offline.propeller_checks``).
  The sets are FPP blades built to their pitch, the CPP is the design blade turned about its
  spindle, whose root then works at a higher pitch and its tip at a lower one. The
  blade-element model below puts that difference at P/D 0.5-1.2 within 0.006 of CT* and 0.0008
  of CQ* (the turned P/D 1.4 blade against one built to the pitch, beta 0-60 deg: at bollard
  +1.8 % thrust and +8 % torque at P/D 0.5, under 1 % at 0.8 and above): smaller than the sets'
  own scatter (the P/D 0.6 set departs from its neighbours by up to 0.004 of CQ*), so the sets
  are taken as they are, and that difference is the model's stated error there.
- below P/D 0.5 (reduced and astern pitch) and above 1.4: the blade-element model at theta
  plus the nearest set's departure from it at the set's own pitch, at the same beta::

      C(beta, theta) = C_be(beta, theta) + (C_set(beta) - C_be(beta, theta_set)) w(theta)

  so the measured set is kept exactly at its own pitch; below P/D 0.5 the departure goes with
  the blade's bollard thrust, gone at zero thrust (``SetExtension``), and the strips' section
  is the P/D 1.0 set's (the P/D 0.5 set's own holds attack angles up to its bollard state's
  only, a few degrees).

The blade-element model (ours, a textbook blade-element momentum model):

- 16 radial strips from 0.2R to R of the CPP's blade as built (design P/D, with the 4-bladed
  B-series' pitch reduction toward the hub, linear from 80 % at 0.2R to 100 % at 0.5R, after
  Kuiper 1992), turned rigidly about the spindle: every radius changes its pitch angle by the
  same amount. At full astern the root then pushes ahead while the tip pulls astern, which is
  why a CPP gives less astern thrust than ahead thrust for the same power.
- chord of the B4-70 (Kuiper 1992, ``c Z / (D AE/A0)`` at r/R 0.2 ... 1.0);
- per annulus, the axial induced velocity u at the disc from momentum theory,
  ``dT = 4 pi r rho u |Va + u| dr`` with Prandtl's tip loss, its windmill-brake branch for a
  thrust against a fast flow, and a bridge through the vortex-ring state between them
  (``induced_velocity``).
  The correction fades out over |beta| 70-90 deg (shaft near stop), where the coefficients pass
  to the set's blade as a single turned section for a stopped or reversed shaft
  (``SetExtension``);
- one section characteristic for every strip: the equivalent 0.7R section of the measured set,
  ``CL + i CD = (CT* + i CQ*/0.35) exp(-i beta_e) (Vr / Ve)^2`` at ``alpha_e = theta - beta_e``,
  beta_e the inflow angle with the induced velocity, from the set's states with the shaft
  turning ahead; scaled by two factors that make the strips reproduce the set's own bollard
  CT* and CQ*.

Its checks, measured (``offline.propeller_checks``, written by ``model-report``):
- the sets: the table at P/D 0.5, 0.8, 1.0, 1.2 and 1.4 within 0.9 % of each curve's range
  over the circle (its 1 deg steps); the P/D 0.6 set, not in the table, within 0.9 % (CT*) and
  2.7 % (CQ*);
- each set of the table left out, at bollard (the table without it: the cubic through the
  others, or extended from the nearest at the ends): CT* within 2.4 % for every set; CQ*
  within 2.1 % for P/D 0.8-1.4 (1.4 extended upward from 1.2, which the table never does on a
  hub that stops at 1.4), and +4.2 % for P/D 0.5, extended downward from 0.8 as the table
  extends below 0.5 (+5.02 %, outside the 5 % bound, with the departure kept by the pitch
  angle rather than the loading; 4.9 % with the straight line past stall, which missed P/D
  1.4 by -5.0 %). The torque's error there is the departure itself: the strips alone give
  P/D 0.5's bollard torque within 0.2 %, its thrust 3.9 % low;
- first quadrant against the B-series polynomials (J from 0 to 0.85 P/D, error over the
  polynomial's bollard value): KT within 3.1 % at P/D 1.0, 3.2 % at 0.8, 5.9 % at 0.6, 6.1 %
  at 0.5; KQ within 1.4, 2.8, 3.5 and 3.2 %;
- full astern (P/D -1.0) bollard thrust 0.79 of full ahead (P/D 1.4) at equal power (0.85
  with the straight line past stall, whose stalled root pushed less);
- the zero-thrust pitch at bollard, -0.0516, has a thrust falling with beta through beta = 0
  (a stable rest: sternway gives ahead thrust).

The bollard coefficients over pitch meet the extension at P/D 0.5 continuous in value, not in
slope.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from client_plant._propeller_data import B4_70_PD05, B4_70_PD08, B4_70_PD10, B4_70_PD12, B4_70_PD14, FourQuadrantSet

__all__ = [
    "BETA_NODES",
    "SECTION_SET",
    "TABLE_SETS",
    "SetExtension",
    "blade_element_coefficients",
    "coefficient_table",
    "fourier_open_water",
    "induced_velocity",
    "monotone_cubic",
    "pitch_angle_of",
    "post_stall",
    "set_pitch_angles",
    "table_rows",
    "theta_nodes",
]

FloatArray = npt.NDArray[np.float64]

_LEVER = 0.35  # 0.7R over D: the lever of the tangential force in CQ* (-)
# Circumferential speed of the 0.7R section per unit n D: Vt = 0.7 pi n D (-); also
# P/D = 0.7 pi tan(theta).
_PITCH_SCALE = 0.7 * math.pi

BETA_NODES = 360
"""Grid intervals of the table over one period of beta (1 deg)."""

_THETA_STEP_MAX = math.radians(1.0)  # the widest pitch-angle step of the table (rad)

# B4 chord c Z / (D AE/A0) at r/R (Kuiper 1992, "The Wageningen Propeller Series", table 2.1).
_CHORD_X = np.array([0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
_CHORD_K = np.array([1.662, 1.882, 2.050, 2.152, 2.187, 2.144, 1.970, 1.582, 0.0])
_STRIPS = 16
_X = 0.2 + (np.arange(_STRIPS) + 0.5) * (0.8 / _STRIPS)  # strip centres r/R
_DX = 0.8 / _STRIPS
_FADE = (math.radians(70.0), math.radians(90.0))  # |beta| over which the induced velocity fades out
_BISECTION_STEPS = 20  # of the strips' inflow angles: 90 deg / 2**20 (1.5e-6 rad), far below the table's steps
_PHI_LIMIT = math.pi / 2 - 1e-3  # the bracket of a strip's inflow angle (rad)
TABLE_SETS = (B4_70_PD05, B4_70_PD08, B4_70_PD10, B4_70_PD12, B4_70_PD14)
"""The measured sets the table holds, by pitch: the B4-70's but P/D 0.6 (``client_plant._propeller_data``)."""

SECTION_SET = B4_70_PD10
"""The set whose equivalent section the strips use below the lowest set (module doc)."""
_CALIBRATION_STEPS = 12  # Newton steps on the section's two scales: 4-5 reach 1e-10


def pitch_angle_of(pitch_ratio: float) -> float:
    """``theta = atan(P/D / (0.7 pi))`` (rad) of the 0.7R section."""
    return math.atan(pitch_ratio / _PITCH_SCALE)


def fourier_open_water(beta: npt.ArrayLike, data: FourQuadrantSet) -> tuple[FloatArray, FloatArray]:
    """A four-quadrant Fourier set evaluated directly, all its harmonics: (CT*, CQ*) (-) at beta (rad)."""
    b = np.asarray(beta, dtype=float)
    kb = b[..., None] * np.arange(len(data.cos_thrust))
    cos_kb, sin_kb = np.cos(kb), np.sin(kb)
    ct = data.ct_scale * (cos_kb @ np.array(data.cos_thrust) + sin_kb @ np.array(data.sin_thrust))
    cq = data.cq_scale * (cos_kb @ np.array(data.cos_torque) + sin_kb @ np.array(data.sin_torque))
    return ct, cq


def induced_velocity(ct: npt.ArrayLike, va: npt.ArrayLike) -> FloatArray:
    """Axial induced velocity u at the disc (per Vr) of a loading CT* (per 0.5 rho Vr^2 A) at advance speed Va (per Vr).

    In the helicopter's terms (Leishman 2006, ch. 2): hover induced velocity ``v_h = sqrt(|CT*|/4)``
    and ``x = V / v_h`` with V = Va sign(CT*), the flow's speed in the thrust's sense; u has the
    thrust's sign and ``|u| = v_h f(x)``:

    - x >= 0 (thrust with the flow, the propeller's normal state): momentum theory,
      ``f = (-x + sqrt(x^2 + 4)) / 2``;
    - x <= -2 (thrust against a fast flow, the windmill-brake state of a crash stop's first
      seconds): momentum theory's other branch, ``f = (-x - sqrt(x^2 - 4)) / 2``;
    - -2 < x < 0 (the vortex-ring state, where momentum theory has no solution): the normal
      branch's own continuation down to x = -1, where it gives 1.62 (the measured vortex-ring
      curves peak at about 1.5-1.8 there), then a straight line to the windmill branch's 1.0
      at x = -2 (ours). Continuous everywhere, smooth through hover (x = 0), so the thrust
      near zero pitch keeps its sign across Va = 0.
    """
    ct_, va_ = np.broadcast_arrays(np.asarray(ct, dtype=float), np.asarray(va, dtype=float))
    v_h = np.sqrt(np.abs(ct_) / 4.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(v_h > 0.0, va_ * np.sign(ct_) / v_h, 0.0)
    with np.errstate(all="ignore"):  # written so that a large |x| neither overflows nor cancels: x * x = inf is harmless here
        normal = 2.0 / (x + np.hypot(x, 2.0))
        windmill = 2.0 / (-x + np.abs(x) * np.sqrt(np.clip(1.0 - 4.0 / (x * x), 0.0, None)))
    at_minus_one = (1.0 + math.sqrt(5.0)) / 2.0
    ring = at_minus_one + (x + 1.0) * (at_minus_one - 1.0)  # 1.62 at x = -1 to 1.0 at x = -2
    f = np.where(x >= -1.0, normal, np.where(x <= -2.0, windmill, ring))
    return np.sign(ct_) * v_h * f


def _fade(beta: FloatArray) -> FloatArray:
    """1 for |beta| <= 70 deg, a raised cosine to 0 at 90 deg and beyond: the share of the induced velocity kept."""
    x = np.clip((np.abs(beta) - _FADE[0]) / (_FADE[1] - _FADE[0]), 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * x))


def post_stall(alpha: FloatArray, alpha_s: float, coef_s: complex, alpha_e: float, coef_e: complex) -> npt.NDArray[np.complex128]:
    """CL + i CD past stall (Viterna & Corrigan 1982) at alpha (rad) between two states (alpha_s, coef_s), (alpha_e, coef_e).

    ``CL = CD_max/2 sin 2a + A2 cos^2 a / sin a``, ``CD = CD_max sin^2 a + B2 cos a``, with A2
    and B2 such that both meet ``coef_s`` at alpha_s, the last state before stall. CD_max (the
    drag normal to the flow) is not the wind-turbine correlation 1.11 + 0.018 AR but the one
    for which CD meets ``coef_e`` at alpha_e, a measured stalled state (ours: the equivalent
    section's coefficients are scaled, not a real section's); the lift's miss there, which
    nothing fits, is spread linearly over the range, so that both ends are met. Viterna &
    Corrigan, "Fixed pitch rotor performance of large horizontal axis wind turbines",
    DOE/NASA workshop on large horizontal axis wind turbines, NASA CP-2230 (1982).
    """
    s, c = math.sin(alpha_s), math.cos(alpha_s)
    k = math.cos(alpha_e) / c
    cd_max = (coef_e.imag - coef_s.imag * k) / (math.sin(alpha_e) ** 2 - s * s * k)
    a2 = (coef_s.real - cd_max * s * c) * s / (c * c)
    b2 = (coef_s.imag - cd_max * s * s) / c

    def lift(a: FloatArray) -> FloatArray:
        return 0.5 * cd_max * np.sin(2.0 * a) + a2 * np.cos(a) ** 2 / np.sin(a)

    miss = coef_e.real - float(lift(np.array(alpha_e)))
    cl = lift(alpha) + miss * (alpha - alpha_s) / (alpha_e - alpha_s)
    return cl + 1j * (cd_max * np.sin(alpha) ** 2 + b2 * np.cos(alpha))


def _section_of(ct: FloatArray, cq: FloatArray, beta_e: FloatArray, speed2: FloatArray | float = 1.0) -> npt.NDArray[np.complex128]:
    """``CL + i CD = (CT* + i CQ*/0.35) exp(-i beta_e) / (Ve/Vr)^2``: the 0.7R section's force coefficients in its own flow.

    The blade force at 0.7R resolved normal to (lift) and along (drag) the flow it meets, at the
    inflow angle beta_e and speed Ve; ``speed2 = (Ve/Vr)^2`` (1: the undisturbed flow).
    """
    return (ct + 1j * cq / _LEVER) * np.exp(-1j * beta_e) / speed2


class _Section:
    """The equivalent section of a measured set over the whole circle of attack angles, and the strips' two scales.

    Three pieces, joined where they meet (ours):
    - the set's states with the shaft ahead and the flow ahead (0 <= beta < 90 deg): the
      propeller states at their effective attack angles alpha_e = theta - beta_e, the braking
      states beyond zero thrust at alpha = theta - beta (no induced velocity, continuous at zero
      thrust where it vanishes);
    - its states with the shaft astern (90 <= beta <= 270 deg) at alpha = theta - beta, where
      no induced velocity is taken (module doc);
    - between the bollard state's alpha_e and theta + 90 deg (flow from astern on a shaft
      turning ahead, whose momentum balance has no solution of one sign: the fourth quadrant's
      states), the stalled section of ``post_stall`` from the bollard state, its drag normal to
      the flow such that it meets the locked-shaft state at theta + 90 deg. Its lift there,
      which nothing fits, comes within 0.05 of the set's (P/D 1.0: -0.32 against -0.28; 1.2:
      -0.35 against -0.33); that miss is spread over the stalled range. A straight line
      between the two ends, taken before, left the stalled blade almost no lift (CL 0.07 at
      45 deg, where a stalled section keeps about CD_max / 2, here 0.44) and predicted P/D 1.4
      from 1.2 with 5 % too little bollard torque.
    """

    def __init__(self, data: FourQuadrantSet, pitch_ratio: float) -> None:
        """The table of CL + i CD on a 0.1 deg grid of alpha, from ``data`` measured at ``pitch_ratio``."""
        theta = pitch_angle_of(pitch_ratio)
        ahead = np.linspace(0.0, _FADE[1], 901)[:-1]
        ct, cq = fourier_open_water(ahead, data)
        va, vt = np.sin(ahead), np.cos(ahead)
        # Induced velocity only where the set's thrust goes with the flow: in the braking states
        # it nearly stops the flow through the disc, and dividing their coefficients by the small
        # (Ve/Vr)^2 that leaves would inflate the section there.
        u = np.where(ct * va >= 0.0, _fade(ahead) * induced_velocity(ct, va), 0.0)
        beta_e = np.arctan2(va + u, vt)
        coef_ahead = _section_of(ct, cq, beta_e, (va + u) ** 2 + vt**2)
        astern = np.linspace(_FADE[1], 1.5 * math.pi, 1801)
        ct, cq = fourier_open_water(astern, data)
        coef_astern = _section_of(ct, cq, astern)
        # alpha rising: the astern states (theta - 270 ... theta - 90 deg), the ahead states
        # (theta - 90 deg ... the bollard alpha_e), then the stalled section to theta + 90 deg,
        # which is theta - 270 deg a period on.
        alpha_s, alpha_e = float(theta - beta_e[0]), theta + 0.5 * math.pi
        stalled = np.linspace(alpha_s, alpha_e, 1001)[1:-1]
        alpha = np.concatenate([theta - astern[::-1], (theta - beta_e)[::-1], stalled, [alpha_e]])
        coef = np.concatenate([
            coef_astern[::-1], coef_ahead[::-1],
            post_stall(stalled, alpha_s, complex(coef_ahead[0]), alpha_e, complex(coef_astern[-1])), [coef_astern[-1]],
        ])  # fmt: skip
        if not np.all(np.diff(alpha) > 0.0):
            raise ValueError(f"set {data.name}: the effective attack angle is not monotonic in beta")
        self._start = float(alpha[0])
        grid = self._start + np.arange(3601) * (2.0 * math.pi / 3600)
        self._table = np.interp(grid, alpha, coef.real) + 1j * np.interp(grid, alpha, coef.imag)
        self._table[-1] = self._table[0]
        self.lift_scale, self.drag_scale = 1.0, 1.0

    def lift_drag(self, alpha: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(CL, CD) of a strip at attack angle alpha (rad, any period), scaled."""
        x = np.mod(alpha - self._start, 2.0 * math.pi) / (2.0 * math.pi / 3600)
        j = np.minimum(np.floor(x).astype(np.int64), 3599)
        frac = x - j
        c = self._table[j] + frac * (self._table[j + 1] - self._table[j])
        return self.lift_scale * c.real, self.drag_scale * c.imag


def blade_element_coefficients(
    beta: npt.ArrayLike, theta: npt.ArrayLike, design_pitch_ratio: float, section: _Section
) -> tuple[FloatArray, FloatArray]:
    """(CT*, CQ*) (-) of the strips at beta (rad) and 0.7R pitch angle theta (rad), broadcast together."""
    beta, theta = np.broadcast_arrays(np.asarray(beta, dtype=float), np.asarray(theta, dtype=float))
    b = beta[..., None]
    va = np.sin(b) * np.ones_like(_X)  # per Vr at 0.7R
    vt = np.cos(b) * _X / 0.7
    chord = np.interp(_X, _CHORD_X, _CHORD_K) * 0.70 / 4.0  # c / D of the B4-70
    # each strip's pitch angle (rad): the blade as built (pitch reduced toward the hub), turned to put 0.7R at theta
    local = design_pitch_ratio * np.interp(_X, [0.2, 0.5, 1.0], [0.8, 1.0, 1.0])
    geometry = np.arctan(local / (math.pi * _X)) + (theta[..., None] - pitch_angle_of(design_pitch_ratio))
    solidity = chord * 4.0 / (math.pi * _X)  # c Z / (2 pi r), r = x D / 2
    tip = 4.0 * (1.0 - _X) / (2.0 * _X)  # Prandtl's Z (R - r) / (2 r), over sin(phi)

    phi0 = np.arctan2(va, vt)
    ahead = np.abs(phi0) < _PHI_LIMIT

    def loads(phi: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        u = np.where(ahead, vt * np.tan(np.where(ahead, phi, 0.0)) - va, 0.0)
        w2 = (va + u) ** 2 + vt**2
        cl, cd = section.lift_drag(geometry - phi)
        c, s = np.cos(phi), np.sin(phi)
        return u, solidity * w2 * (cl * c - cd * s), solidity * w2 * (cl * s + cd * c)

    keep = np.where(ahead, _fade(b), 0.0) * np.ones_like(_X)

    def residual(phi: FloatArray) -> FloatArray:
        u, ct, _ = loads(phi)
        f = 2.0 / np.pi * np.arccos(np.exp(-tip / np.maximum(np.abs(np.sin(phi)), 1e-3)))
        return keep * induced_velocity(ct / np.maximum(f, 0.05), va) - u

    lo = np.where(residual(phi0) > 0.0, phi0, -_PHI_LIMIT)
    hi = np.where(lo == phi0, _PHI_LIMIT, phi0)
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        up = residual(mid) > 0.0
        lo, hi = np.where(up, mid, lo), np.where(up, hi, mid)
    phi = np.where(ahead, 0.5 * (lo + hi), phi0)
    _, ct_ann, cq_ann = loads(phi)
    weight = 8.0 * (_X / 2.0) * (_DX / 2.0)  # 2 pi r dr / A0, D = 1
    return np.sum(ct_ann * weight, axis=-1), np.sum(cq_ann * weight * _X / 2.0, axis=-1)


def _scaled_section(data: FourQuadrantSet, design_pitch_ratio: float) -> _Section:
    """The set's section, scaled so that the strips give the set's own bollard CT* and CQ* at its pitch.

    Newton's method on the two scales, its Jacobian by differences: both coefficients depend on
    both scales (the lift carries torque too) and, through the induced velocity, not linearly.
    """
    section = _Section(data, data.pitch_ratio)
    theta = pitch_angle_of(data.pitch_ratio)
    target = np.array([float(v[0]) for v in fourier_open_water(np.zeros(1), data)])

    def error(scales: FloatArray) -> FloatArray:
        section.lift_scale, section.drag_scale = float(scales[0]), float(scales[1])
        return np.array([float(v[0]) for v in blade_element_coefficients(np.zeros(1), theta, design_pitch_ratio, section)]) / target - 1.0

    scales = np.ones(2)
    for _ in range(_CALIBRATION_STEPS):
        e = error(scales)
        if np.max(np.abs(e)) < 1e-10:
            break
        jacobian = np.column_stack([(error(scales * (1.0 + 1e-4 * np.eye(2)[k])) - e) / (1e-4 * scales[k]) for k in range(2)])
        scales = scales - np.linalg.solve(jacobian, e)
    error(scales)  # leaves the section at the scales found
    return section


def theta_nodes(pitch_ratio_min: float, pitch_ratio_max: float) -> FloatArray:
    """The table's pitch-angle nodes (rad): evenly spaced over the hub's range, at most 1 deg apart."""
    lo, hi = pitch_angle_of(pitch_ratio_min), pitch_angle_of(pitch_ratio_max)
    count = max(int(math.ceil((hi - lo) / _THETA_STEP_MAX)), 1) + 1
    return np.linspace(lo, hi, count)


def _rotated_set(data: FourQuadrantSet, beta: FloatArray, theta: FloatArray) -> FloatArray:
    """The set's blade as one 0.7R section turned to theta, no induced velocity: (CT*, CQ*), shape of the broadcast + (2,).

    ``CL + i CD`` is read off the set at ``beta_s = theta_set - alpha`` for ``alpha = theta - beta``
    and rotated back with the actual beta; at the set's own pitch it is the set.
    """
    th_set = pitch_angle_of(data.pitch_ratio)
    beta_s = th_set - (theta - beta)
    coef = _section_of(*fourier_open_water(beta_s, data), beta_s) * np.exp(1j * beta)  # rotated to the actual flow
    return np.stack([coef.real, _LEVER * coef.imag], axis=-1)


class SetExtension:
    """The nearest set at its own pitch, carried to theta by the blade-element model (module doc).

    ``C = C_be(theta) + (C_set - C_be(theta_set)) w(theta)``: the strips' own coefficients plus
    the set's departure from them, kept in full at the set's pitch. Below the set that
    departure goes with the blade's loading, ``w = CT*_be(0, theta) / CT*_be(0, theta_set)``
    (the strips' bollard thrust, 0 where it is gone): it belongs to that blade's loading (its
    bollard hump and fourth-quadrant dip), which a blade turned to zero thrust no longer has,
    and carried further it would give the zero-thrust pitch a thrust that rises with sternway.
    Above the set it is kept whole (w = 1). The pitch angle itself as the measure
    (``w = theta / theta_set``) kept more of it at part pitch, since the bollard thrust falls
    faster than the pitch angle: P/D 0.5 predicted from 0.8 then came +5.02 % in torque, +4.22 %
    by the loading (``offline.propeller_checks``).

    With the shaft stopped or turning astern (|beta| >= 90 deg: a tripped engine's shaft, held
    by the flow or driven backwards) the coefficients are those of the set's blade as a single
    0.7R section turned about the spindle, without induced velocity: the strips' momentum
    balance has no description there, and their section would be read far outside the states it
    came from (at 90 deg they give a locked propeller at zero pitch 1.6 times the drag of a flat
    plate of the blade's area; the turned section 1.0 times). Between 70 and 90 deg the two are
    blended, as the induced velocity fades out.
    """

    def __init__(self, data: FourQuadrantSet, beta: FloatArray, design_pitch_ratio: float,
                 section_data: FourQuadrantSet | None = None) -> None:
        """Everything that does not depend on the pitch asked for: the set, the section (of ``section_data``, else the set's) and the strips at its pitch."""
        self.data, self.beta, self.design = data, beta, design_pitch_ratio
        self.section = _scaled_section(section_data or data, design_pitch_ratio)
        self.theta_set = pitch_angle_of(data.pitch_ratio)
        # the single turned section's share: 0 for |beta| <= 70 deg, a raised cosine to 1 at 90 deg and beyond
        self.share = (1.0 - _fade(np.angle(np.exp(1j * beta))))[:, None]
        self.ahead = self.share[:, 0] < 1.0  # where the strips count at all (the strips are the cost)
        strips_here = np.zeros((len(beta), 2))
        strips_here[self.ahead] = np.stack(
            blade_element_coefficients(beta[self.ahead], self.theta_set, design_pitch_ratio, self.section), axis=-1
        )
        self.departure = np.stack(fourier_open_water(beta, data), axis=-1) - strips_here
        self.bollard_thrust = float(self._bollard_thrust(np.array([self.theta_set]))[0])
        if self.bollard_thrust <= 0.0:
            raise ValueError(
                f"P/D {data.pitch_ratio:g} set: the strips give no bollard thrust at its pitch to scale its departure by"
            )

    def _bollard_thrust(self, theta: FloatArray) -> FloatArray:
        """CT*_be at beta = 0 (-) at each pitch angle of theta (rad, (n,)): the blade's loading."""
        return blade_element_coefficients(np.zeros(1), theta, self.design, self.section)[0]

    def at(self, theta: FloatArray) -> FloatArray:
        """(CT*, CQ*) at every beta at each pitch angle of theta (rad, (n,)), shape (n, len(beta), 2)."""
        strips = np.zeros((len(theta), len(self.beta), 2))
        strips[:, self.ahead] = np.stack(
            blade_element_coefficients(self.beta[None, self.ahead], theta[:, None], self.design, self.section), axis=-1
        )
        kept = np.ones(len(theta))  # w(theta), the share of the departure kept: whole above the set, with the loading below
        below = theta < self.theta_set  # the strips' bollard thrust only where it counts
        if np.any(below):
            kept[below] = np.clip(self._bollard_thrust(theta[below]) / self.bollard_thrust, 0.0, 1.0)
        by_strips = strips + self.departure * kept[:, None, None]
        by_section = _rotated_set(self.data, self.beta[None, :], theta[:, None])
        return (1.0 - self.share) * by_strips + self.share * by_section


def _end_slope(h0: float, h1: float, d0: FloatArray, d1: FloatArray) -> FloatArray:
    """The end slope of a monotone cubic: the three-point estimate, kept to the data's shape (Fritsch & Carlson 1980)."""
    e = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    e = np.where(np.sign(e) != np.sign(d0), 0.0, e)
    return np.where((np.sign(d0) != np.sign(d1)) & (np.abs(e) > 3.0 * np.abs(d0)), 3.0 * d0, e)


def monotone_cubic(x: FloatArray, y: FloatArray, xi: FloatArray) -> FloatArray:
    """y (n, ...) given at x (n, rising) interpolated at xi (m,) in [x0, x_n-1]: shape (m, ...), C1 and shape-preserving.

    The piecewise cubic Hermite interpolant of Fritsch & Carlson (1980), "Monotone piecewise
    cubic interpolation", SIAM J. Numer. Anal. 17: at each inner node the weighted harmonic mean
    of the two secant slopes (zero where they differ in sign), so it neither overshoots the data
    nor has the slope kinks of straight lines between them.
    """
    h = np.diff(x)
    shape = (-1,) + (1,) * (y.ndim - 1)
    d = np.diff(y, axis=0) / h.reshape(shape)
    m = np.zeros_like(y)
    w1, w2 = (2.0 * h[1:] + h[:-1]).reshape(shape), (h[1:] + 2.0 * h[:-1]).reshape(shape)
    d0, d1 = d[:-1], d[1:]
    with np.errstate(all="ignore"):  # the masked-out entries only (slopes of opposite signs, or underflowing)
        m[1:-1] = np.where(d0 * d1 > 0.0, (w1 + w2) * d0 * d1 / (w1 * d1 + w2 * d0), 0.0)
    m[0], m[-1] = _end_slope(h[0], h[1], d[0], d[1]), _end_slope(h[-1], h[-2], d[-1], d[-2])
    k = np.clip(np.searchsorted(x, xi) - 1, 0, len(x) - 2)
    s, hk = ((xi - x[k]) / h[k]).reshape(shape), h[k].reshape(shape)
    return ((2.0 * s - 3.0) * s * s + 1.0) * y[k] + ((s - 2.0) * s + 1.0) * s * hk * m[k] \
        + (3.0 - 2.0 * s) * s * s * y[k + 1] + (s - 1.0) * s * s * hk * m[k + 1]


def set_pitch_angles(sets: tuple[FourQuadrantSet, ...] = TABLE_SETS) -> FloatArray:
    """The 0.7R pitch angles (rad) of ``sets``, rising."""
    return np.array([pitch_angle_of(s.pitch_ratio) for s in sets])


def table_rows(
    beta: FloatArray, thetas: FloatArray, design_pitch_ratio: float, sets: tuple[FourQuadrantSet, ...] = TABLE_SETS
) -> FloatArray:
    """(CT*, CQ*) at every beta and pitch angle, shape (len(thetas), len(beta), 2), from ``sets`` (the table's own, or fewer)."""
    nodes = set_pitch_angles(sets)
    values = np.stack([np.stack(fourier_open_water(beta, s), axis=-1) for s in sets])
    out = monotone_cubic(nodes, values, np.clip(thetas, nodes[0], nodes[-1]))  # the sets, interpolated in pitch
    for data, where, section in ((sets[0], thetas < nodes[0], SECTION_SET), (sets[-1], thetas > nodes[-1], None)):
        if np.any(where):
            out[where] = SetExtension(data, beta, design_pitch_ratio, section).at(thetas[where])
    return out


def coefficient_table(design_pitch_ratio: float, pitch_ratio_min: float, pitch_ratio_max: float) -> FloatArray:
    """CT*, CQ* (-) at every node: shape (n_theta, BETA_NODES + 1, 2), beta_j = -pi + j 2 pi / BETA_NODES (node N repeats node 0)."""
    beta = -math.pi + np.arange(BETA_NODES + 1) * (2.0 * math.pi / BETA_NODES)
    table = table_rows(beta, theta_nodes(pitch_ratio_min, pitch_ratio_max), design_pitch_ratio)
    table[:, -1] = table[:, 0]  # exact periodicity
    return table
