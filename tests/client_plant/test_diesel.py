"""The diesel alone: its config, torque map, friction, limiters, fuel lag and its share of a step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from pydantic import ValidationError

from client_plant.diesel import (
    DieselConfig,
    boost_step,
    diesel_brake_torque,
    diesel_burnt,
    diesel_envelope,
    diesel_friction,
    diesel_lag,
    diesel_map,
    diesel_max_torque,
    diesel_params,
    diesel_share,
    diesel_steady_fuel,
    diesel_torque,
    diesel_torque_gain,
    smoke_limit,
)
from client_plant.governor import lag_step

CFG = DieselConfig()
D = diesel_params(CFG)
N_R, Q_R = D.rated_speed, D.rated_torque
FUEL_MAX = CFG.fuel_max


@pytest.mark.parametrize(
    "update",
    [
        {"overspeed_release_speed": 1.12},  # release above cut-off
        {"overspeed_trip_speed": 1.08},  # trip below cut-off
        {"idle_speed": 3.0},  # idle below minimum firing speed
        {"idle_speed": 20.0},  # idle above rated
        {"torque_limit_knee_speed": 0.3},  # knee below idle
        {"smoke_fuel_at_full_boost": 0.9},  # MCR unreachable
        {"unknown_field": 1.0},
    ],
)
def test_config_rejects_inconsistent_data(update):
    with pytest.raises(ValidationError):
        DieselConfig(**{**CFG.model_dump(), **update})


def test_params_are_floats_with_the_derived_ratings():
    assert all(type(v) is float for v in D)
    assert_allclose(Q_R, 10e6 / (2 * np.pi * 1150 / 60), rtol=1e-15)  # Q_MCR
    assert_allclose(D.fuel_flow_rated, 0.195 / 3.6e6 * 10e6, rtol=1e-15)  # bsfc P_MCR (kg/s)
    assert_allclose(D.idle_fraction, 450 / 1150, rtol=1e-15)
    assert D.cylinders == 20.0


def test_full_fuel_at_rated_speed_gives_the_mcr_torque_and_its_fuel_flow():
    assert_allclose(diesel_torque_gain(1.0, D), 1.0 + D.friction_at_rated_speed, rtol=1e-15)  # eta(1) = 1
    assert_allclose(diesel_friction(1.0, D), D.friction_at_rated_speed, rtol=1e-15)
    assert_allclose(diesel_brake_torque(1.0, N_R, D), Q_R, rtol=1e-12)
    assert_allclose(diesel_steady_fuel(Q_R, N_R, D), 1.0, rtol=1e-12)
    share = diesel_share(1.0, 1.0, N_R, D, FUEL_MAX)
    assert_allclose(share.flow, D.fuel_flow_rated, rtol=1e-12)
    assert_allclose(share.torque, Q_R, rtol=1e-12)


def test_indicated_efficiency_peaks_at_its_speed():
    nu = np.linspace(0.3, 1.2, 91)
    gain = np.array([diesel_torque_gain(v, D) for v in nu])
    assert_allclose(nu[np.argmax(gain)], D.efficiency_peak_speed, atol=1e-9)
    assert np.all(gain > 1.0)  # (1 + f1) eta with eta > 0.98 over the running range


def test_max_torque_curve_rises_from_idle_to_the_knee_and_is_flat_above():
    idle = D.idle_fraction
    got = [diesel_max_torque(v, D) for v in (0.0, idle, 0.5 * (idle + 0.75), 0.75, 1.0, 1.2)]
    assert_allclose(got, [0.5, 0.5, 0.75, 1.0, 1.0, 1.0], rtol=1e-12)
    assert_allclose(diesel_envelope(1.2, D), 1.0 / 1.2, rtol=1e-15)  # the max power line above rated


@settings(max_examples=100, deadline=None)
@given(nu=st.floats(0.0, 2.0))
def test_friction_opposes_rotation_and_goes_smoothly_through_zero(nu):
    assert diesel_friction(-nu, D) == -diesel_friction(nu, D)
    assert diesel_friction(nu, D) >= 0.0
    if nu >= 0.01:  # outside the 1 % smoothing: Coulomb f0 plus (f1 - f0) nu^2
        expected = D.friction_at_zero_speed + (D.friction_at_rated_speed - D.friction_at_zero_speed) * nu * nu
        assert_allclose(diesel_friction(nu, D), expected, rtol=1e-12)
    assert abs(diesel_friction(1e-6, D)) < 1e-3 * D.friction_at_zero_speed


@settings(max_examples=100, deadline=None)
@given(nu=st.floats(0.25, 1.3), fuel=st.floats(-0.5, 2.0))
def test_injection_is_limited_to_the_envelope_torque(nu, fuel):
    m = diesel_map(nu, D)
    assert_allclose(diesel_torque(m.fuel_limit, m, D), Q_R * diesel_envelope(nu, D), rtol=1e-12)
    burnt = diesel_burnt(fuel, m)
    if m.firing:
        assert burnt == min(max(fuel, 0.0), m.fuel_limit)
        assert diesel_brake_torque(fuel, nu * N_R, D) <= Q_R * diesel_envelope(nu, D) * (1 + 1e-12)
    else:
        assert burnt == 0.0


def test_the_engine_fires_from_its_minimum_firing_speed():
    below, above = diesel_map(0.99 * 250 / 60 / N_R, D), diesel_map(1.01 * 250 / 60 / N_R, D)
    assert not below.firing and above.firing
    assert diesel_burnt(0.5, below) == 0.0
    assert_allclose(diesel_brake_torque(0.5, 0.99 * 250 / 60, D), -Q_R * diesel_friction(0.99 * 250 / 60 / N_R, D))


def test_steady_fuel_inverts_the_map_within_its_limits():
    for nu, q in ((0.5, 0.2), (0.8, 0.6), (1.0, 0.9)):
        f = diesel_steady_fuel(q * Q_R, nu * N_R, D)
        assert_allclose(diesel_brake_torque(f, nu * N_R, D), q * Q_R, rtol=1e-12)
    assert diesel_steady_fuel(2.0 * Q_R, 0.9 * N_R, D) == diesel_map(0.9, D).fuel_limit  # above the envelope
    assert diesel_steady_fuel(-Q_R, 0.9 * N_R, D) == 0.0


def test_fuel_lag_folds_the_combustion_delay_into_the_rack_lag():
    # Half a revolution plus half a firing interval: 1 / (2 n) + 1 / (z n) = 29 ms at 1150 rpm, z = 20.
    assert_allclose(diesel_lag(1.0, D) - D.rack_time_constant, 1 / (2 * N_R) + 1 / (20 * N_R), rtol=1e-12)
    assert_allclose(diesel_lag(1.0, D) - D.rack_time_constant, 0.0287, atol=5e-4)
    # Below the minimum firing speed (and at standstill) the delay is taken at that speed: finite.
    assert diesel_lag(0.0, D) == diesel_lag(D.min_firing_speed / N_R, D) < math.inf


def test_smoke_limit_is_linear_in_the_boost():
    assert smoke_limit(0.0, D) == CFG.smoke_fuel_at_zero_boost
    assert_allclose(smoke_limit(1.0, D), CFG.smoke_fuel_at_full_boost, rtol=1e-15)
    assert_allclose(smoke_limit(0.5, D), 0.5 * (CFG.smoke_fuel_at_zero_boost + CFG.smoke_fuel_at_full_boost), rtol=1e-15)


@pytest.mark.parametrize("boost", [0.0, 0.3, 1.0])
def test_share_bounds_the_fuel_path_by_the_torque_smoke_and_rack_limits(boost):
    n = 0.8 * N_R
    nu = n / N_R
    share = diesel_share(0.6, boost, n, D, FUEL_MAX)
    path = share.fuel_path
    assert path.u_hi == min(diesel_map(nu, D).fuel_limit, smoke_limit(boost, D), FUEL_MAX)
    assert (path.u_lo, path.lead, path.steady, path.c_lo, path.c_hi) == (0.0, 0.0, 0.0, 0.0, FUEL_MAX)
    assert share.burnt == 0.6 and share.tau == diesel_lag(nu, D)
    assert share.torque == diesel_brake_torque(0.6, n, D)
    assert_allclose(share.flow, D.fuel_flow_rated * 0.6 * nu, rtol=1e-15)  # fuel per cycle times speed


def test_no_fuel_flow_turning_backwards():
    assert diesel_share(0.5, 0.5, -0.3 * N_R, D, FUEL_MAX).flow == 0.0


def test_boost_lags_the_fuel_burnt_by_its_time_constant():
    assert boost_step(0.01, 0.2, 0.9, D) == lag_step(0.2, 0.9, D.boost_time_constant, 0.01)
    b = 0.2
    for _ in range(300):  # 3 s = tau_b
        b = boost_step(0.01, b, 0.9, D)
    assert_allclose(b, 0.9 - 0.7 * math.exp(-1.0), rtol=1e-12)
