"""The speed governor alone: setpoint, PI with back-calculation, limiters, fuel-control lead, cut-off and trip."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from pydantic import ValidationError

from client_plant.diesel import DieselConfig
from client_plant.gas_turbine import GasTurbineConfig
from client_plant.governor import (
    FuelPath,
    GovernorParams,
    GovernorState,
    check_protection_speeds,
    governor_step,
    lag_step,
    power_line,
    signal_for_speed,
    speed_setpoint,
)
from client_plant.prime_mover import governor_params
from support import Stepped

DT = 0.01  # (s)
DIESEL = governor_params(DieselConfig())
GT = governor_params(GasTurbineConfig())
# A diesel's fuel path at one instant: the torque (or smoke) limit u_hi, saturation 1.1.
OPEN = FuelPath(u_lo=0.0, u_hi=0.8, lead=0.0, steady=0.0, c_lo=0.0, c_hi=1.1)
AT_REST = GovernorState(0.5, 0.0, 0.0)


def governor(state: GovernorState = AT_REST, params: GovernorParams = DIESEL) -> Stepped:
    """A governor carried from step to step: ``gov(dt, signal, n_engine, path)``."""
    return Stepped(governor_step, state, params)


def test_params_are_the_selected_sections_governor_data():
    c = DieselConfig()
    assert DIESEL == GovernorParams(
        c.rated_speed, c.idle_speed, c.governor_kp, c.governor_ki, c.overspeed_cutoff_speed,
        c.overspeed_release_speed, c.overspeed_trip_speed, c.fuel_max,
    )  # fmt: skip
    assert all(type(v) is float for v in GT)


@pytest.mark.parametrize("section", [DieselConfig, GasTurbineConfig])
@pytest.mark.parametrize(
    "update",
    [
        {"overspeed_release_speed": 1.12, "overspeed_cutoff_speed": 1.10},  # release above cut-off
        {"overspeed_trip_speed": 1.08, "overspeed_cutoff_speed": 1.10},  # trip below cut-off
        {"overspeed_release_speed": 0.99},  # release below rated
    ],
)
def test_protection_speeds_out_of_order_are_rejected(section, update):
    data = {**section().model_dump(), **update}
    with pytest.raises(ValidationError):
        section(**data)
    with pytest.raises(ValueError):
        c = section.model_construct(**data)
        check_protection_speeds(c.overspeed_release_speed, c.overspeed_cutoff_speed, c.overspeed_trip_speed)


def test_signal_maps_linearly_from_idle_to_rated_speed():
    got = [speed_setpoint(s, DIESEL) * 60 for s in (0.0, 0.25, 1.0, -0.5, 1.5)]
    assert_allclose(got, [450.0, 450 + 0.25 * 700, 1150.0, 450.0, 1150.0])
    for n in (7.5, 10.0, 19.0):
        assert_allclose(speed_setpoint(signal_for_speed(n, DIESEL), DIESEL), n)
    assert signal_for_speed(0.0, DIESEL) == 0.0 and signal_for_speed(30.0, DIESEL) == 1.0


def test_at_zero_error_inside_its_limits_the_governor_commands_its_integral_and_holds_it():
    n = speed_setpoint(0.6, DIESEL)
    state, out = governor_step(DT, AT_REST, 0.6, n, OPEN, DIESEL)
    assert out.fuel_command == out.fuel_demand == 0.5
    assert state == AT_REST
    assert (out.at_torque_limit, out.overspeed_cutoff, out.tripped) == (0.0, 0.0, 0.0)


def test_the_pi_integrates_the_speed_error_and_adds_the_proportional_part():
    n = speed_setpoint(0.6, DIESEL) - 0.01 * DIESEL.rated_speed  # 1 % below its setpoint
    state, out = governor_step(DT, AT_REST, 0.6, n, OPEN, DIESEL)
    assert_allclose(out.fuel_demand, 0.5 + DIESEL.kp * 0.01, rtol=1e-12)
    assert_allclose(state.integrator, 0.5 + DT * DIESEL.ki * 0.01, rtol=1e-12)


def test_back_calculation_holds_the_integrator_at_the_limit_instead_of_winding_up():
    n = speed_setpoint(1.0, DIESEL) - 0.1 * DIESEL.rated_speed  # 10 % short of the setpoint, for 20 s
    gov = governor()
    outs = [gov(DT, 1.0, n, OPEN) for _ in range(2000)]
    assert all(o.at_torque_limit == 1.0 and o.fuel_command == OPEN.u_hi for o in outs)
    # I' = Ki (e + (u_hi - u) / Kp) = (Ki / Kp) (u_hi - I): I settles at the limit.
    assert_allclose(gov.state.integrator, OPEN.u_hi, rtol=1e-6)
    assert_allclose(outs[-1].fuel_demand - OPEN.u_hi, DIESEL.kp * 0.1, rtol=1e-5)
    out = gov(DT, 1.0, speed_setpoint(1.0, DIESEL), OPEN)  # setpoint met: off the limit at once
    assert out.at_torque_limit == 0.0 and out.fuel_command < OPEN.u_hi


def test_the_least_fuel_holds_idle_never_below_the_lower_bound():
    path = OPEN._replace(u_lo=0.18, c_lo=0.18)  # a gas turbine's GG idle fuel
    _, out = governor_step(DT, GovernorState(0.0, 0.0, 0.0), 0.0, 0.9 * DIESEL.rated_speed, path, DIESEL)
    assert out.fuel_demand < 0.0 and out.fuel_command == 0.18
    assert out.at_torque_limit == 0.0  # a floor, not a limiter


def test_gt_fuel_control_leads_on_the_steady_fuel_within_its_schedules():
    k_f, steady = 2.0, 0.4
    path = FuelPath(u_lo=0.18, u_hi=1.0, lead=k_f, steady=steady, c_lo=0.25, c_hi=0.5)
    n = speed_setpoint(0.5, GT)
    for u in (0.38, 0.42):  # phi = u + K_f (u - phi_ss) inside [c_lo, c_hi]
        state, out = governor_step(DT, GovernorState(u, 0.0, 0.0), 0.5, n, path, GT)
        assert_allclose(out.fuel_command, u + k_f * (u - steady), rtol=1e-12)
        assert_allclose(state.integrator, u, rtol=1e-12)  # nothing clipped: nothing to track
        assert out.at_torque_limit == 0.0
    state, out = governor_step(DT, GovernorState(0.6, 0.0, 0.0), 0.5, n, path, GT)
    assert out.fuel_command == 0.5 and out.at_torque_limit == 1.0  # the acceleration schedule binds
    # Back-calculation through the fuel control: the u that would give phi = c_hi.
    tracked = (0.5 + k_f * steady) / (1.0 + k_f)
    assert_allclose(state.integrator, 0.6 + DT * GT.ki * (tracked - 0.6) / GT.kp, rtol=1e-12)


def test_the_overspeed_cutoff_latches_with_hysteresis_and_commands_the_lower_bound():
    p = DIESEL
    path = OPEN._replace(c_lo=0.05)
    gov = governor()
    seq = [(1.0, 0.0), (p.cutoff_speed + 0.01, 1.0), (0.5 * (p.release_speed + p.cutoff_speed), 1.0),
           (p.release_speed - 0.01, 0.0), (0.5 * (p.release_speed + p.cutoff_speed), 0.0)]  # fmt: skip
    for nu, cut in seq:
        out = gov(DT, 1.0, nu * p.rated_speed, path)
        assert out.overspeed_cutoff == gov.state.cutoff == cut, nu
        if cut:
            assert out.fuel_command == 0.05 and out.at_torque_limit == 0.0
    assert gov.state.tripped == 0.0


def test_the_trip_latches_at_any_speed_after_and_shuts_the_fuel_off():
    p = GT
    path = FuelPath(0.18, 1.0, 2.0, 0.3, 0.2, 0.4)
    gov = governor(GovernorState(0.3, 0.0, 0.0), p)
    out = gov(DT, 1.0, (p.trip_speed + 0.01) * p.rated_speed, path)
    assert out.tripped == 1.0 and out.fuel_command == 0.0
    for nu in (0.9, 0.2, 0.0):
        out = gov(DT, 1.0, nu * p.rated_speed, path)
        assert out.tripped == gov.state.tripped == 1.0 and out.fuel_command == 0.0 and out.at_torque_limit == 0.0
    gov.state = gov.state._replace(tripped=0.0)  # the operator's reset
    assert gov(DT, 1.0, 0.9 * p.rated_speed, path).fuel_command > 0.0


def test_a_nan_signal_or_speed_reaches_the_fuel_command():
    n = speed_setpoint(0.5, DIESEL)
    assert math.isnan(governor_step(DT, AT_REST, math.nan, n, OPEN, DIESEL)[1].fuel_command)
    state, out = governor_step(DT, AT_REST, 0.5, math.nan, OPEN, DIESEL)
    assert math.isnan(out.fuel_command) and math.isnan(state.integrator)


def test_power_line_is_one_over_speed_and_infinite_at_standstill():
    assert_allclose([power_line(nu) for nu in (0.5, 1.0, 2.0)], [2.0, 1.0, 0.5], rtol=1e-15)
    assert power_line(0.0) == power_line(1e-9) == power_line(-0.3) == math.inf


@settings(max_examples=100, deadline=None)
@given(
    x=st.floats(-2.0, 2.0), target=st.floats(-2.0, 2.0), tau=st.floats(1e-3, 30.0), dt=st.floats(1e-4, 100.0)
)
def test_the_lag_is_exact_for_any_step(x, target, tau, dt):
    one = lag_step(x, target, tau, dt)
    two = lag_step(lag_step(x, target, tau, 0.5 * dt), target, tau, 0.5 * dt)
    assert_allclose(two, one, atol=1e-12)
    assert min(x, target) - 1e-12 <= one <= max(x, target) + 1e-12  # never overshoots, any dt
    assert_allclose(one, target + (x - target) * np.exp(-dt / tau), atol=1e-15)
