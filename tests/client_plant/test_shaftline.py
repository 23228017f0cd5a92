"""Shaftline: paper eq. 10 with gearbox, friction and the measured shaft torque."""

import math

from hypothesis import given, strategies as st
from numpy.testing import assert_allclose

from client_plant.shaftline import ShaftlineConfig, friction_torque, gear_torque, shaft_torques, shaftline_params

CFG = ShaftlineConfig(
    gear_efficiency=0.98,
    propeller_inertia=12000.0,
    shaft_inertia=3000.0,
    engine_side_inertia=40.0,
    friction_static=2000.0,
    friction_viscous=500.0,
    thrust_bearing_limit=900e3,
    shaft_torque_limit=520e3,
)
P = shaftline_params(CFG, 5.75)
I_TOTAL = 20000.0


def test_params_take_the_gear_ratio_of_the_prime_mover_and_the_rest_from_the_config():
    p = shaftline_params(CFG.model_copy(update={"friction_static": 1.0}), 6.0)
    assert p.gear_ratio == 6.0 and p.friction_static == 1.0 and p.gear_efficiency == 0.98


def test_shaft_with_no_engine_torque_spins_down_to_rest():
    n, dt = 3.0, 0.01
    for _ in range(200_000):
        q_prop = 30000.0 * n * abs(n)  # a propeller-like load
        n = n + dt * shaft_torques(0.0, q_prop, n, I_TOTAL, P).n_dot
        if abs(n) < 1e-3:
            break
    assert abs(n) < 1e-3
    assert n > -1e-3, "friction must not drive the shaft backwards"


def test_steady_state_when_delivered_torque_balances_load_and_friction():
    n, q_prop = 3.0, 400e3
    qe = (q_prop - friction_torque(n, P)) / (5.75 * CFG.gear_efficiency)
    t = shaft_torques(qe, q_prop, n, I_TOTAL, P)
    assert_allclose(t.n_dot, 0.0, atol=1e-12)
    assert_allclose(t.shaft, q_prop)


def test_acceleration_follows_2pi_ip_ndot_equation():
    n, qe, q_prop = 2.0, 60e3, 200e3
    t = shaft_torques(qe, q_prop, n, I_TOTAL, P)
    expected = (5.75 * 0.98 * 60e3 - 200e3 + friction_torque(n, P)) / (2 * math.pi * 20000.0)
    assert_allclose(t.n_dot, expected)
    # The torsionmeter aft of the gear reads the propeller torque plus the inertia torque aft of it.
    assert_allclose(t.shaft, 200e3 + 2 * math.pi * 12000.0 * expected)


def test_gear_losses_oppose_the_power_flow_both_ways():
    assert_allclose(gear_torque(10e3, 2.0, P), 5.75 * 0.98 * 10e3)
    assert_allclose(gear_torque(-10e3, 2.0, P), -5.75 * 10e3 / 0.98)


@given(st.floats(-5.0, 5.0))
def test_friction_opposes_rotation_and_is_odd(n: float):
    f = friction_torque(n, P)
    assert f * n <= 0.0
    assert_allclose(friction_torque(-n, P), -f, atol=1e-9)
