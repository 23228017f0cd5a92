"""Behaviour of the spade-rudder model (client_plant.rudder): inflow, normal force, forces on the ship."""

from __future__ import annotations

import math
import tomllib
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from pydantic import ValidationError

from client_plant.rudder import (
    PORT,
    STARBOARD,
    RudderConfig,
    RudderForces,
    RudderParams,
    fujii_lift_slope,
    normal_force_coefficient,
    rudder_forces,
    rudder_inflow,
    rudder_params,
    side_sign,
)

RHO = 1025.0  # sea water (kg/m3), reference ship
D = 4.2  # propeller diameter (m), reference ship
DEG = math.pi / 180.0
SIDES = (PORT, STARBOARD)
SHIP_FILE = Path(__file__).resolve().parents[2] / "ships" / "frigate.toml"


@cache
def reference_data() -> dict:
    """The [plant.rudder] section of the reference ship's fragment."""
    with SHIP_FILE.open("rb") as f:
        return tomllib.load(f)["plant"]["rudder"]


def params(**overrides: object) -> RudderParams:
    """The reference rudders with some fields changed."""
    return rudder_params(RudderConfig(**{**reference_data(), **overrides}))


def both(delta: float, u_r: float, v_r: float = 0.0, p: RudderParams | None = None) -> list[RudderForces]:
    """The forces of the port and the starboard rudder, both at angle delta in the inflow (u_R, v_R)."""
    p = params() if p is None else p
    return [rudder_forces(delta, u_r, v_r, side, p, RHO) for side in SIDES]


def test_sides_are_port_at_minus_y_and_starboard_at_plus_y() -> None:
    assert (PORT, STARBOARD) == (0, 1)
    assert side_sign(PORT) == -1.0 and side_sign(STARBOARD) == 1.0


def test_fujii_slope_of_the_reference_rudder() -> None:
    # aspect ratio 3.0^2 / 5.0 = 1.8: f_alpha = 6.13 x 1.8 / 4.05 = 2.7244
    assert_allclose(params().lift_slope, 6.13 * 1.8 / 4.05, rtol=1e-12)
    assert_allclose(fujii_lift_slope(1.8), 2.72444, rtol=1e-5)


def test_params_are_the_configs_fields_as_floats() -> None:
    p = params(area=6.0)
    assert p.area == 6.0 and p.span == reference_data()["span"]
    assert_allclose(p.lift_slope, float(fujii_lift_slope(p.span**2 / 6.0)), rtol=1e-15)
    assert all(isinstance(value, float) for value in p)


def test_inflow_at_bollard_is_fed_by_the_propeller_race() -> None:
    # Va = 0, T > 0: u_R = eps kappa sqrt(eta) sqrt(8 T / (rho pi D^2)), eta = 1 (D > H_R).
    got = rudder_inflow(0.0, 600e3, 0.0, 0.0, params(), RHO, D)
    expected = 1.0 * 0.5 * math.sqrt(8 * 600e3 / (RHO * math.pi * D**2))
    assert_allclose(got.u, expected, rtol=1e-12)
    assert got.u > 0


def test_inflow_ahead_matches_the_mmg_expression_with_kt_and_j() -> None:
    # MMG: u_R = eps Va sqrt(eta {1 + kappa (sqrt(1 + 8 K_T / (pi J^2)) - 1)}^2 + 1 - eta),
    # here with a rudder taller than the propeller (eta = D / H_R = 0.84) and eps 1.09.
    p = params(span=5.0, area=12.5, wake_ratio=1.09)
    n, va, kt = 3.0, 9.0, 0.35
    thrust = kt * RHO * n**2 * D**4
    J = va / (n * D)
    eta = D / 5.0
    race = 1 + 0.5 * (math.sqrt(1 + 8 * kt / (math.pi * J**2)) - 1)
    mmg = 1.09 * va * math.sqrt(eta * race**2 + 1 - eta)
    assert_allclose(rudder_inflow(va, thrust, 0.0, 0.0, p, RHO, D).u, mmg, rtol=1e-12)


@pytest.mark.parametrize("thrust", [0.0, -300e3, -900e3])
def test_inflow_without_ahead_thrust_is_the_advance_speed(thrust: float) -> None:
    for va in (6.0, -3.0):
        assert_allclose(rudder_inflow(va, thrust, 0.0, 0.0, params(), RHO, D).u, va, rtol=1e-12)


def test_lateral_inflow_is_straightened_at_the_effective_position() -> None:
    got = rudder_inflow(8.0, 0.0, -1.0, 0.02, params(), RHO, D)
    assert_allclose(got.v, 0.5 * (-1.0 + -90.9 * 0.02), rtol=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.floats(min_value=-1e-3, max_value=1e-3), st.floats(min_value=0.0, max_value=1e6))
def test_inflow_is_continuous_as_the_flow_reverses(va: float, thrust: float) -> None:
    # Near Va = 0 the axial inflow stays within reach of its bollard value (no jump at the reversal).
    p = params()
    at = rudder_inflow(va, thrust, 0.0, 0.0, p, RHO, D).u
    bollard = rudder_inflow(0.0, thrust, 0.0, 0.0, p, RHO, D).u
    assert abs(at - bollard) <= 2.0 * abs(va) + 1e-12


def test_positive_angle_pushes_the_stern_to_port_and_turns_the_ship_to_starboard() -> None:
    for f in both(20 * DEG, 10.0):
        assert f.normal_force > 0
        assert f.y < 0 and f.n > 0 and f.x < 0


def test_forces_follow_fujii_and_the_mmg_interaction_below_stall() -> None:
    delta, u = 20 * DEG, 10.0
    port, stbd = both(delta, u)
    f_n = 0.5 * RHO * 5.0 * u**2 * (6.13 * 1.8 / 4.05) * math.sin(delta)
    x = -(1 - 0.315) * f_n * math.sin(delta)
    y = -(1 + 0.149) * f_n * math.cos(delta)
    n_port = -(-61.0 + 0.149 * -57.6) * f_n * math.cos(delta) - (-4.5) * x
    n_stbd = -(-61.0 + 0.149 * -57.6) * f_n * math.cos(delta) - 4.5 * x
    for f in (port, stbd):
        assert_allclose(f.normal_force, f_n, rtol=1e-12)
        assert_allclose(f.x, x, rtol=1e-12)
        assert_allclose(f.y, y, rtol=1e-12)
        assert_allclose(f.attack_angle, delta, rtol=1e-12)
    assert_allclose([port.n, stbd.n], [n_port, n_stbd], rtol=1e-12)


def test_normal_force_coefficient_drops_past_the_stall_angle_and_stays_continuous() -> None:
    p = params()
    stall, width = 0.6109, 0.0873
    f_alpha = 6.13 * 1.8 / 4.05
    c = [normal_force_coefficient(a, p) for a in (stall - 1e-9, stall + 1e-9, stall + width, 60 * DEG)]
    assert_allclose(c[0], f_alpha * math.sin(stall), rtol=1e-6)
    assert_allclose(c[0], c[1], rtol=1e-6)
    assert_allclose(c[2:], 1.2, rtol=1e-12)
    assert c[2] < c[0]
    grid = [normal_force_coefficient(a, p) for a in np.linspace(-1.5, 1.5, 3001)]
    assert np.max(np.abs(np.diff(grid))) < 0.01


@settings(max_examples=100, deadline=None)
@given(st.floats(min_value=-1.5, max_value=1.5))
def test_normal_force_coefficient_is_odd(alpha: float) -> None:
    p = params()
    assert normal_force_coefficient(-alpha, p) == -normal_force_coefficient(alpha, p)


def test_normal_force_coefficient_of_a_nan_angle_is_nan() -> None:
    assert math.isnan(normal_force_coefficient(math.nan, params()))


def test_drift_at_the_stern_in_a_starboard_turn_lowers_the_attack_angle() -> None:
    # In a starboard turn the stern slides to port (v_R < 0): alpha_R = delta - atan(|v_R| / u_R).
    straight = both(35 * DEG, 10.0)
    turning = both(35 * DEG, 10.0, -2.0)
    for s, t in zip(straight, turning):
        assert_allclose(t.attack_angle, 35 * DEG - math.atan(2.0 / 10.0), rtol=1e-12)
        assert t.normal_force < s.normal_force


def test_flow_from_astern_reverses_the_rudder_force() -> None:
    for ahead, astern in zip(both(15 * DEG, 4.0), both(15 * DEG, -4.0)):
        assert_allclose(astern.normal_force, -ahead.normal_force, rtol=1e-12)
        assert astern.n < 0


def test_rudder_amidships_in_straight_flow_gives_no_force() -> None:
    for f in both(0.0, 12.0):
        assert f.x == 0 and f.y == 0 and f.n == 0


def test_rudder_at_rest_in_still_water_gives_no_force() -> None:
    for f in both(35 * DEG, 0.0):
        assert math.isfinite(f.attack_angle)
        assert f.normal_force == 0


@settings(max_examples=100, deadline=None)
@given(
    st.floats(min_value=-0.7, max_value=0.7),
    st.floats(min_value=-8.0, max_value=16.0),
    st.floats(min_value=-4.0, max_value=4.0),
)
def test_forces_are_mirror_symmetric_in_angle_and_lateral_inflow(delta: float, u: float, v: float) -> None:
    # Mirroring the ship about its centreline swaps the sides and flips delta, v_R, Y and N.
    f = both(delta, u, v)
    m = both(-delta, u, -v)
    for side in SIDES:
        mirrored = m[1 - side]
        assert_allclose(mirrored.x, f[side].x, rtol=1e-12, atol=1e-9)
        assert_allclose(mirrored.y, -f[side].y, rtol=1e-12, atol=1e-9)
        assert_allclose(mirrored.n, -f[side].n, rtol=1e-12, atol=1e-6)


def test_a_larger_rudder_gives_a_larger_side_force() -> None:
    reference = both(10 * DEG, 8.0)
    larger = both(10 * DEG, 8.0, p=params(area=6.0))
    for r, big in zip(reference, larger):
        assert abs(big.y) > abs(r.y)


def test_config_rejects_unknown_fields() -> None:
    with pytest.raises(ValidationError):
        RudderConfig(**{**reference_data(), "colour": "red"})
