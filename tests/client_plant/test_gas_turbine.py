"""The gas turbine alone: its config, gas power and Willans line, PT line, envelope, schedules, GG dynamics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from pydantic import ValidationError

from client_plant.gas_turbine import (
    GasTurbineConfig,
    fuel_steady_ngg,
    gas_generator_step,
    gas_power,
    gas_turbine_params,
    gas_turbine_share,
    gt_envelope,
    gt_max_torque,
    gt_steady_fuel,
    gt_steady_ngg,
    gt_torque,
    limit_ngg,
    ngg_for_power,
    power_for_torque,
    pt_line,
    willans_fuel,
)
from client_plant.governor import lag_step

CFG = GasTurbineConfig()
G = gas_turbine_params(CFG)
N_R, Q_R = G.rated_speed, G.rated_torque
FUEL_MAX = CFG.fuel_max
RUNAWAY = G.stall_torque_ratio / (G.stall_torque_ratio - 1.0)  # nu where the PT line passes zero


@pytest.mark.parametrize(
    "update",
    [
        {"ngg_self_sustaining": 0.7},  # above GG idle
        {"idle_speed": 120.0},  # idle above rated
        {"overspeed_release_speed": 1.08},  # release above cut-off
        {"unknown_field": 1.0},
    ],
)
def test_config_rejects_inconsistent_data(update):
    with pytest.raises(ValidationError):
        GasTurbineConfig(**{**CFG.model_dump(), **update})


def test_params_are_floats_with_the_derived_fields():
    assert all(type(v) is float for v in G)
    assert_allclose(Q_R, 14e6 / (2 * np.pi * 7000 / 60), rtol=1e-15)
    assert_allclose(G.fuel_flow_rated, 0.235 / 3.6e6 * 14e6, rtol=1e-15)  # sfc P_rated (kg/s)
    assert G.gas_power_at_max == gas_power(G.ngg_max, G) > 1.0
    assert G.idle_fuel == gt_steady_fuel(G.ngg_idle, G)
    assert_allclose(G.idle_fuel, CFG.fuel_at_zero_power + (1 - CFG.fuel_at_zero_power) * CFG.gas_power_at_idle)


def test_gas_power_passes_its_points_and_is_continuous_at_idle():
    assert gas_power(1.0, G) == 1.0
    assert_allclose(gas_power(G.ngg_idle, G), G.gas_power_at_idle, rtol=1e-15)
    assert_allclose(gas_power(np.nextafter(G.ngg_idle, 0.0), G), G.gas_power_at_idle, rtol=1e-12)
    assert gas_power(G.ngg_self_sustaining, G) == gas_power(0.3, G) == gas_power(-0.1, G) == 0.0


@settings(max_examples=100, deadline=None)
@given(x=st.floats(0.5, 1.1))
def test_ngg_for_power_and_the_steady_ngg_invert_the_gas_power_and_the_willans_line(x):
    assert_allclose(ngg_for_power(gas_power(x, G), G), x, rtol=1e-12)
    assert_allclose(fuel_steady_ngg(gt_steady_fuel(x, G), G), x, rtol=1e-12)


def test_no_gas_power_maps_to_the_self_sustaining_speed():
    assert ngg_for_power(0.0, G) == ngg_for_power(-0.2, G) == G.ngg_self_sustaining


def test_willans_line_gives_the_rated_fuel_at_rated_power():
    assert willans_fuel(0.0, G) == G.fuel_at_zero_power
    assert_allclose(willans_fuel(1.0, G), 1.0, rtol=1e-15)
    assert gt_steady_fuel(1.0, G) == willans_fuel(1.0, G)


def test_pt_line_gives_the_stall_ratio_at_standstill_and_one_at_rated():
    assert pt_line(0.0, G) == G.stall_torque_ratio
    assert pt_line(1.0, G) == 1.0
    assert pt_line(RUNAWAY, G) == 0.0
    assert power_for_torque(0.5, RUNAWAY, G) == power_for_torque(0.5, 1.2 * RUNAWAY, G) == 0.0


def test_torque_at_rated_gas_generator_and_pt_speed_is_the_rated_torque_and_none_flamed_out():
    lit = G.flameout_fuel * G.idle_fuel
    assert_allclose(gt_torque(gas_power(1.0, G), 1.0, 1.0, G), Q_R, rtol=1e-15)
    assert gt_torque(gas_power(1.0, G), lit, 1.0, G) > 0.0
    assert gt_torque(gas_power(1.0, G), np.nextafter(lit, 0.0), 1.0, G) == 0.0


def test_envelope_is_the_least_of_the_torque_limit_the_power_line_and_the_pt_line_at_max_ngg():
    for nu in np.linspace(0.0, 1.6, 33):
        at_max = G.gas_power_at_max * pt_line(nu, G)
        power = 1.0 / nu if nu > 1e-9 else math.inf
        assert_allclose(gt_envelope(nu, G), max(min(G.max_torque, power, at_max), 0.0), rtol=1e-15)
        assert gt_max_torque(nu, G) == max(min(G.max_torque, at_max), 0.0)
    assert gt_envelope(RUNAWAY, G) == 0.0


@settings(max_examples=100, deadline=None)
@given(nu=st.floats(0.0, 1.8))
def test_the_limit_ngg_gives_the_envelope_torque(nu):
    x = limit_ngg(nu, G)
    assert x <= G.ngg_max
    q = gt_torque(gas_power(x, G), 1.0, nu, G)
    assert q <= Q_R * gt_envelope(nu, G) * (1 + 1e-12) + 1e-9 * Q_R
    if x < G.ngg_max and gt_envelope(nu, G) > 0.0:
        assert_allclose(q, Q_R * gt_envelope(nu, G), rtol=1e-12)


def test_steady_ngg_holds_the_load_between_idle_and_the_envelope():
    for nu, q in ((0.5, 0.3), (0.8, 0.6), (1.0, 1.0)):
        x = gt_steady_ngg(q * Q_R, nu * N_R, G)
        assert_allclose(gt_torque(gas_power(x, G), 1.0, nu, G), q * Q_R, rtol=1e-12)
    assert gt_steady_ngg(0.0, 0.5 * N_R, G) == G.ngg_idle  # never below GG idle
    assert gt_steady_ngg(5.0 * Q_R, 0.5 * N_R, G) == limit_ngg(0.5, G)  # the load above the envelope


@pytest.mark.parametrize("x", [0.0, 0.65, 0.8, 1.03])
def test_share_sets_the_idle_floor_the_torque_limit_and_the_schedules_on_the_fuel_path(x):
    n, fuel = 0.7 * N_R, 0.4
    nu = n / N_R
    share = gas_turbine_share(fuel, x, n, G, FUEL_MAX)
    path, steady = share.fuel_path, gt_steady_fuel(x, G)
    assert path.u_lo == G.idle_fuel and path.lead == G.fuel_control_gain
    assert path.steady == steady
    assert path.u_hi == min(gt_steady_fuel(limit_ngg(nu, G), G), FUEL_MAX)
    assert path.c_lo == max(steady - G.decel_fuel_margin, G.idle_fuel) >= G.idle_fuel
    assert path.c_hi == min(steady + G.accel_fuel_margin, FUEL_MAX)
    assert share.burnt == fuel and share.tau == G.fuel_valve_time_constant
    assert share.torque == gt_torque(gas_power(x, G), fuel, nu, G)
    assert_allclose(share.flow, G.fuel_flow_rated * fuel, rtol=1e-15)


def test_the_gas_generator_settles_at_the_fuels_steady_speed_and_coasts_down_tripped():
    fuel = gt_steady_fuel(0.85, G)
    assert_allclose(gas_generator_step(0.01, 0.85, fuel, False, G), 0.85, rtol=1e-12)
    assert gas_generator_step(0.01, 0.7, fuel, False, G) == lag_step(0.7, fuel_steady_ngg(fuel, G), G.gg_time_constant, 0.01)
    x = 0.9
    for _ in range(2000):  # 20 s = tau_rundown, the fuel shut off
        x = gas_generator_step(0.01, x, 0.0, True, G)
    assert_allclose(x, 0.9 * math.exp(-1.0), rtol=1e-12)
