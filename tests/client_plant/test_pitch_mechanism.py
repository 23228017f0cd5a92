"""Pitch mechanism: the reduced eqs. 11-12, rate limited by the pump and slowed by the load."""

import math

from hypothesis import given, strategies as st
from numpy.testing import assert_allclose

from client_plant.pitch_mechanism import (
    PitchMechanismConfig,
    hydraulic_natural_frequency,
    pitch_mechanism_params,
    pitch_rate,
    pressure_time_constant,
    step_pitch,
)

CFG = PitchMechanismConfig(
    yoke_area=0.28,
    crank_radius=0.15,
    max_valve_flow=2.1e-3,
    pump_flow=2.1e-3,
    supply_pressure=8e6,
    leakage=2e-12,
    spindle_load_coefficient=0.02,
    centrifugal_twist_coefficient=11.0,
    bearing_friction=0.028,
    blade_mass=1200.0,
    blade_cg_radius=1.0,
    blade_inertia=300.0,
    oil_bulk_modulus=1.4e9,
    chamber_volume=0.06,
)
P = pitch_mechanism_params(CFG, 4, 4.2, -1.0, 1.4)
PUMP_RATE = 2.1e-3 / (0.28 * 0.15)  # the pump-limited blade rate (rad/s)


def test_full_valve_without_load_moves_at_the_pump_limited_rate():
    assert_allclose(pitch_rate(1.0, 0.0, 0.0, 0.0, P).theta_dot, PUMP_RATE)


def test_valve_command_beyond_unity_is_clipped():
    assert_allclose(pitch_rate(5.0, 0.0, 0.0, 0.0, P).theta_dot, pitch_rate(1.0, 0.0, 0.0, 0.0, P).theta_dot)


def test_ahead_thrust_slows_pitch_increase_and_speeds_pitch_decrease():
    theta, n, thrust = 0.3, 3.3, 650e3
    up_free = pitch_rate(1.0, theta, 0.0, 0.0, P).theta_dot
    up_loaded = pitch_rate(1.0, theta, n, thrust, P)
    down = pitch_rate(-1.0, theta, n, thrust, P)
    assert 0 < up_loaded.theta_dot < up_free
    assert up_loaded.load_pressure > 0
    # Pump capacity caps the speed even when the load helps; only leakage adds to it.
    cap = (2.1e-3 + 2e-12 * down.load_pressure) / (0.28 * 0.15)
    assert down.theta_dot < 0 and abs(down.theta_dot) <= cap * (1 + 1e-12)


def test_load_above_supply_pressure_stalls_the_blade_and_it_creeps_back():
    weak = pitch_mechanism_params(CFG.model_copy(update={"supply_pressure": 0.5e6}), 4, 4.2, -1.0, 1.4)
    r = pitch_rate(1.0, 0.3, 3.3, 650e3, weak)
    assert r.stalled
    assert r.theta_dot < 0


def test_mechanical_stops_bound_the_pitch():
    ahead, astern = 1.39, -0.99
    for _ in range(1000):
        ahead = step_pitch(0.01, ahead, 1.0, 0.0, 0.0, P)
        astern = step_pitch(0.01, astern, -1.0, 0.0, 0.0, P)
    assert_allclose([ahead, astern], [1.4, -1.0])


def test_full_stroke_takes_about_twenty_seconds_without_load():
    pr, t = 1.4, 0.0
    while pr > -1.0 + 1e-9 and t < 100:
        pr = step_pitch(0.01, pr, -1.0, 0.0, 0.0, P)
        t += 0.01
    # Class practice asks full ahead to full astern in about 15-25 s for a CPP of this size.
    assert 15.0 < t < 30.0


def test_hydraulic_mode_is_far_faster_than_the_plant_step_which_justifies_the_reduction():
    w_h = hydraulic_natural_frequency(P)
    assert w_h > 100.0  # rad/s: a period below 63 ms, settled within a few 10 ms steps
    # and far faster than the pitch's own time scale (full stroke in ~20 s)
    assert 2 * math.pi / w_h < 0.01 * 20.0


def test_pressure_time_constant_is_infinite_without_leakage():
    assert math.isinf(pressure_time_constant(pitch_mechanism_params(CFG.model_copy(update={"leakage": 0.0}), 4, 4.2, -1.0, 1.4)))
    assert_allclose(pressure_time_constant(P), 0.06 / (1.4e9 * 2e-12))


@given(st.floats(-1.0, 1.0), st.floats(-0.4, 0.55), st.floats(-4.0, 4.0), st.floats(-1e6, 1e6))
def test_rate_is_finite_and_bounded_by_the_pump_everywhere(u, theta, n, thrust):
    r = pitch_rate(u, theta, n, thrust, P)
    bound = (2.1e-3 + 2e-12 * abs(r.load_pressure)) / (0.28 * 0.15)
    assert math.isfinite(r.theta_dot)
    assert abs(r.theta_dot) <= bound * (1 + 1e-9)
