"""Behaviour of the hull model (client_plant.hull): resistance, propulsion factors, masses, forces."""

from __future__ import annotations

import math
import tomllib
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal
from pydantic import ValidationError

from client_plant.hull import (
    HullConfig,
    HullParams,
    clarke_derivatives,
    holtrop_form,
    holtrop_range_violations,
    holtrop_resistance,
    hull_forces,
    hull_params,
    propeller_wake_fraction,
    resistance,
    surge_added_mass,
    twin_screw_propulsion_factors,
)

KNOT = 1852.0 / 3600.0  # m/s
SHIP_FILE = Path(__file__).resolve().parents[2] / "ships" / "frigate.toml"


@cache
def reference_data() -> dict:
    """The [plant.hull] section of the reference ship's fragment."""
    with SHIP_FILE.open("rb") as f:
        return tomllib.load(f)["plant"]["hull"]


def config(**overrides: object) -> HullConfig:
    """The reference hull with some fields changed."""
    return HullConfig(**{**reference_data(), **overrides})


@cache
def params() -> HullParams:
    """The parameters of the reference hull."""
    return hull_params(config())


def test_holtrop_resistance_at_20_knots_matches_a_hand_calculation() -> None:
    # Hand calculation, Holtrop & Mennen 1982 / Holtrop 1984, reference frigate at 20 kn:
    #   V = 20 x 1852/3600 = 10.2889 m/s, Fn = V / sqrt(9.80665 x 128) = 0.2904
    #   Rn = V L / 1.1883e-6 = 1.1083e9, C_F = 0.075 / (log10 Rn - 2)^2 = 1.5113e-3
    #   volume = 0.482 x 128 x 15.8 x 4.6 = 4484.07 m3, C_P = 0.482 / 0.80 = 0.6025
    #   L_R = 128 (1 - 0.6025 + 0.06 x 0.6025 x (-1.5) / 1.41) = 45.957 m
    #   1 + k1 = 1.1397, S = 2011.0 m2, i_E = 9.554 deg, C_A = 4.697e-4
    #   c7 = B/L = 0.12344, c1 = 0.5096, c5 = 1 - 0.8 x 5 / 58.144 = 0.9312
    #   c16 = 1.3617, m1 = -1.7885, c15 = -1.69385 (L^3/V = 467.7 < 512), lambda = 0.6282
    #   m4 = 0.4 c15 exp(-0.034 Fn^-3.29) = -0.3834
    #   R_W = c1 c5 V rho g exp(m1 Fn^-0.9 + m4 cos(lambda Fn^-2)) = 89.3 kN
    #   R_F (1 + k1) = 0.5 rho V^2 S C_F x 1.1397 = 187.9 kN
    #   R_APP = 0.5 rho V^2 x 223.5 x 2.33 x C_F = 42.7 kN
    #   R_TR = 0 (Fn_T = V / sqrt(2 g A_T / (B (1 + C_WP))) = 5.46 > 5: the transom runs dry)
    #   R_A = 0.5 rho V^2 S C_A = 51.2 kN
    #   R = 371.1 kN, P_E = R V = 3.82 MW
    rho, g, L, B, T = 1025.0, 9.80665, 128.0, 15.8, 4.6
    V = 20.0 * KNOT
    Fn = V / math.sqrt(g * L)
    CF = 0.075 / (math.log10(V * L / 1.1883e-6) - 2.0) ** 2
    vol, CP = 0.482 * L * B * T, 0.482 / 0.80
    LR = L * (1.0 - CP + 0.06 * CP * -1.5 / (4.0 * CP - 1.0))
    k1 = 0.93 + 0.487118 * (B / L) ** 1.06806 * (T / L) ** 0.46106 * (L / LR) ** 0.121563 * (
        L**3 / vol
    ) ** 0.36486 * (1.0 - CP) ** -0.604247
    S = L * (2 * T + B) * math.sqrt(0.80) * (
        0.453 + 0.4425 * 0.482 - 0.2862 * 0.80 - 0.003467 * B / T + 0.3696 * 0.75
    )
    iE = 1 + 89 * math.exp(
        -((L / B) ** 0.80856) * 0.25**0.30484 * (1 - CP + 0.0225 * 1.5) ** 0.6367 * (LR / B) ** 0.34574
        * (100 * vol / L**3) ** 0.16302
    )
    CA = 0.006 * 228.0**-0.16 - 0.00205 + 0.003 * math.sqrt(L / 7.5) * 0.482**4 * (0.04 - T / L)
    c1 = 2223105 * (B / L) ** 3.78613 * (T / B) ** 1.07961 * (90 - iE) ** -1.37565
    c5 = 1 - 0.8 * 5.0 / (B * T * 0.80)
    c16 = 8.07981 * CP - 13.8673 * CP**2 + 6.984388 * CP**3
    m1 = 0.0140407 * L / T - 1.75254 * vol ** (1 / 3) / L - 4.79323 * B / L - c16
    m4 = 0.4 * -1.69385 * math.exp(-0.034 * Fn**-3.29)
    lam = 1.446 * CP - 0.03 * L / B
    RW = c1 * c5 * vol * rho * g * math.exp(m1 * Fn**-0.9 + m4 * math.cos(lam * Fn**-2))
    q = 0.5 * rho * V**2
    hand = q * S * CF * k1 + q * 223.5 * 2.33 * CF + RW + q * S * CA

    result = holtrop_resistance(V, config())
    form = holtrop_form(config())
    got = [form.form_factor, form.wetted_surface, form.entrance_half_angle]
    assert_allclose(got, [k1, S, iE], rtol=1e-12)
    assert_allclose(float(result.wave), RW, rtol=1e-12)
    assert float(result.transom) == 0.0
    assert_allclose(float(result.total), hand, rtol=1e-12)
    assert_allclose(float(result.total), 371.1e3, rtol=5e-4)  # the rounded figure above
    assert_allclose(float(result.total) * V, 3.82e6, rtol=5e-3)


def test_transom_resistance_below_its_dry_speed_follows_holtrop() -> None:
    V = 10.0 * KNOT
    fn_t = V / math.sqrt(2 * 9.80665 * 5.0 / (15.8 * 1.75))  # 2.73
    expected = 0.5 * 1025.0 * V**2 * 5.0 * 0.2 * (1 - 0.2 * fn_t)
    assert_allclose(float(holtrop_resistance(V, config()).transom), expected, rtol=1e-12)


def test_resistance_is_zero_at_rest_positive_ahead_and_negative_astern() -> None:
    p = params()
    assert resistance(0.0, p) == 0.0
    assert resistance(0.5, p) > 0.0 and resistance(7.0, p) > 0.0
    assert resistance(-0.5, p) < 0.0 and resistance(-5.0, p) < 0.0


def test_resistance_rises_monotonically_with_speed_ahead_and_astern() -> None:
    speeds = np.linspace(0.0, 16.0, 1601)
    ahead = np.array([resistance(u, params()) for u in speeds])
    astern = np.array([resistance(-u, params()) for u in speeds])
    assert np.all(np.diff(ahead) > 0.0)
    assert np.all(np.diff(astern) < 0.0)


def test_resistance_is_flat_through_rest() -> None:
    # C1 through u = 0: R(u)/u tends to 0 from both sides (R ~ k u|u|).
    for eps in (1e-2, 1e-4):
        for u in (eps, -eps):
            assert abs(resistance(u, params()) / eps) < 2e4 * eps


def test_astern_resistance_is_the_factor_times_ahead() -> None:
    for u in (1.0, 3.0, 6.0):
        assert_allclose(resistance(-u, params()), -1.5 * resistance(u, params()), rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.floats(min_value=0.05, max_value=16.0))
def test_tabulated_resistance_follows_the_full_holtrop_evaluation(speed: float) -> None:
    # within 0.2 % or 100 N (0.01 % of the 27 kn resistance; below 1 kn R is under 3 kN and
    # k = R/u^2 varies fastest there, through C_F)
    full = config().resistance_factor * float(holtrop_resistance(speed, config()).total)
    assert_allclose(resistance(speed, params()), full, rtol=2e-3, atol=100.0)


@settings(max_examples=30, deadline=None)
@given(st.floats(min_value=0.5, max_value=16.0), st.floats(min_value=0.5, max_value=2.0))
def test_the_resistance_factor_scales_the_run_time_resistance_at_every_speed(speed: float, factor: float) -> None:
    holtrop = hull_params(config().model_copy(update={"resistance_factor": 1.0}))
    scaled = hull_params(config().model_copy(update={"resistance_factor": factor}))
    assert_allclose(resistance(speed, scaled), factor * resistance(speed, holtrop), rtol=1e-12)
    assert_allclose(resistance(-speed, scaled), factor * resistance(-speed, holtrop), rtol=1e-12)


def test_resistance_beyond_the_table_grows_as_the_square_of_speed() -> None:
    ratio = resistance(20.0, params()) / resistance(16.0, params())
    assert_allclose(ratio, (20.0 / 16.0) ** 2, rtol=1e-12)


def test_resistance_at_a_nan_speed_is_nan() -> None:
    # a failed speed shows up as NaN, never as a value read from outside the table
    assert math.isnan(resistance(math.nan, params()))
    assert all(math.isnan(f) for f in hull_forces(math.nan, 0.0, 0.0, params()))


def test_reference_ship_needs_about_12_5_MW_effective_power_at_27_knots() -> None:
    # Brief: about 27 kn at 2 x 10 MW; with eta_D about 0.65 and transmission 0.97 that is
    # about 12.6 MW effective. A Holtrop bare-hull-plus-appendages estimate within 10 % of it
    # shows the form coefficients chosen for the fragment are plausible.
    V = 27.0 * KNOT
    effective_power = float(holtrop_resistance(V, config()).total) * V
    assert 11.3e6 < effective_power < 13.9e6


def test_reference_ship_lies_in_holtrops_range_for_destroyer_types() -> None:
    assert holtrop_range_violations(config(), 27.0 * KNOT) == ()
    flagged = holtrop_range_violations(config(), 32.0 * KNOT)
    assert len(flagged) == 1 and flagged[0].startswith("Fn")


def test_twin_screw_wake_and_thrust_deduction_follow_holtrop() -> None:
    c = config()
    form = holtrop_form(c)
    cf = float(holtrop_resistance(c.wake_reference_speed, c).friction_coefficient)
    d_ratio = 4.2 / math.sqrt(15.8 * 4.6)
    w = 0.3095 * 0.482 + 10 * (form.form_factor * cf + form.correlation_allowance) * 0.482 - 0.23 * d_ratio
    t = 0.325 * 0.482 - 0.1885 * d_ratio
    factors = twin_screw_propulsion_factors(c)
    assert_allclose([factors.wake_fraction, factors.thrust_deduction], [w, t], rtol=1e-12)
    assert 0.0 < factors.wake_fraction < 0.1 and 0.0 < factors.thrust_deduction < 0.1


def test_wake_fraction_is_largest_straight_ahead_and_falls_with_drift_and_yaw() -> None:
    p = params()
    u = 10.0
    w = [propeller_wake_fraction(u, v, r, p) for v, r in [(0.0, 0.0), (-1.0, 0.0), (-2.0, 0.0), (0.0, 0.02), (1.0, -0.02)]]
    assert_allclose(w[0], p.wake_fraction, rtol=1e-12)
    assert w[0] > w[1] > w[2]
    assert w[3] < w[0] and w[4] < w[0]
    # beta_P = beta - x'_P r' by hand for the drift case
    beta_p = math.atan2(1.0, u)
    assert_allclose(w[1], p.wake_fraction * math.exp(-4 * beta_p**2), rtol=1e-12)


def test_wake_correction_is_mirror_symmetric() -> None:
    p = params()
    assert_allclose(propeller_wake_fraction(8.0, -0.7, 0.015, p), propeller_wake_fraction(8.0, 0.7, -0.015, p), rtol=1e-14)


def test_added_masses_follow_soding_and_clarke() -> None:
    c = config()
    p = params()
    vol = 0.482 * 128 * 15.8 * 4.6
    assert_allclose(surge_added_mass(c), 2.7 * 1025 * vol ** (5 / 3) / 128**2, rtol=1e-12)
    assert_allclose(-p.x_udot, surge_added_mass(c), rtol=1e-12)
    s = math.pi * (4.6 / 128) ** 2
    y_vdot = -s * (1 + 0.16 * 0.482 * 15.8 / 4.6 - 5.1 * (15.8 / 128) ** 2) * 0.5 * 1025 * 128**3
    assert_allclose(p.y_vdot, y_vdot, rtol=1e-12)
    d = clarke_derivatives(c)
    assert_allclose(p.y_rdot, 0.5 * (d["Yrdot"] + d["Nvdot"]) * 0.5 * 1025 * 128**4, rtol=1e-12)
    # surge added mass of a slender hull is a few per cent of its mass
    assert 0.02 < -p.x_udot / p.mass < 0.10


def test_rigid_body_mass_and_inertia_come_from_the_displacement_and_gyradius() -> None:
    p = params()
    mass = 1025 * 0.482 * 128 * 15.8 * 4.6
    x_g = -1.5 * 128 / 100
    assert_allclose(p.mass, mass, rtol=1e-12)
    assert_allclose(p.inertia_z, mass * (32.0**2 + x_g**2), rtol=1e-12)


def test_damping_and_added_mass_coriolis_give_back_clarkes_linear_derivatives() -> None:
    # The hull force plus the added-mass Coriolis force -C_A nu is Clarke's linear model ahead.
    p = params()
    d = clarke_derivatives(config())
    u, h = 10.0, 1e-7  # the cross-flow drag's h|h| adds 2e-8 relative to these slopes
    half_rho = 0.5 * 1025.0
    L = 128.0

    def total(v: float, r: float) -> np.ndarray:
        _, y_h, n_h = hull_forces(u, v, r, p)
        y_ca = p.x_udot * u * r  # -(C_A nu)_Y
        n_ca = (p.y_vdot - p.x_udot) * u * v + p.y_rdot * u * r  # -(C_A nu)_N
        return np.array([y_h + y_ca, n_h + n_ca])

    d_dv = (total(h, 0.0) - total(-h, 0.0)) / (2 * h)
    d_dr = (total(0.0, h) - total(0.0, -h)) / (2 * h)
    assert_allclose(d_dv, [half_rho * L**2 * u * d["Yv"], half_rho * L**3 * u * d["Nv"]], rtol=1e-6)
    assert_allclose(d_dr, [half_rho * L**3 * u * d["Yr"], half_rho * L**4 * u * d["Nr"]], rtol=1e-6)


def test_crossflow_drag_of_pure_sway_matches_the_strip_integral() -> None:
    # At u = 0, r = 0 Clarke's terms scale with U = |v| and the strips all see v: the cross-flow
    # force is 0.5 rho T C_D L |v| v and its moment vanishes (fore-aft symmetric strips).
    p = params()
    v = 1.5
    d = clarke_derivatives(config())
    half_rho = 0.5 * 1025.0
    y = half_rho * 128**2 * d["Yv"] * v * v - half_rho * 4.6 * 0.68 * 128 * v * v
    n = half_rho * 128**3 * d["Nv"] * v * v
    _, y_h, n_h = hull_forces(0.0, v, 0.0, p)
    assert_allclose([y_h, n_h], [y, n], rtol=1e-12)


@settings(max_examples=100, deadline=None)
@given(
    st.floats(min_value=-8.0, max_value=16.0),
    st.floats(min_value=-4.0, max_value=4.0),
    st.floats(min_value=-0.1, max_value=0.1),
)
def test_hull_forces_never_add_energy(u: float, v: float, r: float) -> None:
    # The hull is passive: the power of its forces on the ship, nu . tau_H, is never positive.
    x_h, y_h, n_h = hull_forces(u, v, r, params())
    power = x_h * u + y_h * v + n_h * r
    scale = 1e-12 * (abs(x_h) + abs(y_h) + abs(n_h)) * (abs(u) + abs(v) + 128 * abs(r))
    assert power <= scale


def test_each_hull_keeps_its_own_resistance_and_tables() -> None:
    small = hull_params(config(length_pp=110.0, beam=14.0, draught=4.2))
    assert small.resistance_k.shape == (401,) and small.resistance_k.dtype == np.float64
    assert (small.strip_start, small.strip_width) == (-55.0, 5.5)  # 20 strips of L/20 from the stern, L = 110 m
    assert resistance(9.0, small) < resistance(9.0, params())
    assert small.mass < params().mass
    assert all(isinstance(getattr(small, name), float) for name in HullParams._fields if name != "resistance_k")


def test_config_rejects_unknown_fields_and_an_impossible_form() -> None:
    with pytest.raises(ValidationError):
        HullConfig(**{**reference_data(), "colour": "grey"})
    with pytest.raises(ValidationError):
        config(block_coefficient=0.85, midship_coefficient=0.80)  # C_P > 1
    with pytest.raises(ValidationError):
        config(length_pp=-1.0)


def test_hull_functions_do_not_change_the_parameters() -> None:
    p = hull_params(config())
    table = p.resistance_k.copy()
    assert not p.resistance_k.flags.writeable
    hull_forces(9.0, -0.5, 0.01, p)
    resistance(9.0, p)
    propeller_wake_fraction(9.0, -0.5, 0.01, p)
    assert_array_equal(p.resistance_k, table)
    assert all(np.array_equal(a, b) for a, b in zip(p, hull_params(config())))
