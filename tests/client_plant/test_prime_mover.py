"""Prime movers with governors, one shaftline: load diagram, steady states, limiters, protections, the step's rules."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

import client_plant.diesel as diesel
import client_plant.gas_turbine as gas_turbine
import client_plant.governor as governor
import client_plant.prime_mover as pm
from client_plant.diesel import DieselConfig
from client_plant.gas_turbine import GasTurbineConfig
from client_plant.governor import signal_for_speed
from client_plant.prime_mover import (
    PrimeMoverConfig,
    PrimeMoverOutputs,
    PrimeMoverParams,
    PrimeMoverState,
    brake_torque,
    envelope,
    initial_state,
    max_power_line,
    prime_mover_params,
    prime_mover_step,
    reset_trip,
    stopped_state,
    zero_fuel_torque,
)
from offline.shipfile import load_ship
from runtime.jit import COMPILED

DT = 0.01  # plant step (s)
SHIPS = Path(__file__).resolve().parents[2] / "ships"
SHIP_FILE = SHIPS / "frigate.toml"
MODULES = (governor, diesel, gas_turbine, pm)

# Total inertia referred to the engine used by the stand-in shafts below (kg m2): diesel about
# 200 + 60 (engine, coupling) + 15 000 / 5.75^2 (propeller, shaft) + 40; GT 35 + 15 000 / 35^2 + 5.
J_DIESEL = 750.0
J_GT = 52.0


def params(kind: str = "diesel", **update: float) -> PrimeMoverParams:
    """Parameters of a prime mover of the given kind, its section updated."""
    cfg = PrimeMoverConfig(kind=kind)
    section = cfg.selected.model_copy(update=update)
    return prime_mover_params(PrimeMoverConfig(kind=kind, **{kind: section}))


def of(kind: str, **section: float) -> PrimeMoverParams:
    """Parameters of a prime mover of the given kind with a new config section of these fields."""
    cls = GasTurbineConfig if kind == "gas_turbine" else DieselConfig
    return prime_mover_params(PrimeMoverConfig(kind=kind, **{kind: cls(**section)}))


def rated(p: PrimeMoverParams) -> tuple[float, float]:
    """Rated speed (rev/s) and torque (N m)."""
    return p.rated_speed, p.rated_torque


def with_fuel(state: PrimeMoverState, fuel: float) -> PrimeMoverState:
    """``state`` with the fuel actuator at ``fuel`` (-)."""
    return state._replace(fuel=fuel)


def hold_speed(
    p: PrimeMoverParams, state: PrimeMoverState, signal: float, n: float, steps: int
) -> tuple[PrimeMoverState, list[PrimeMoverOutputs]]:
    """Step at a fixed engine speed (the shaft held by the test); all outputs returned."""
    outs = []
    for _ in range(steps):
        state, out = prime_mover_step(DT, state, signal, n, p)
        outs.append(out)
    return state, outs


def run_shaft(
    p: PrimeMoverParams,
    signal: Callable[[float], float],
    load: Callable[[float, float], float],
    inertia: float,
    n0: float,
    seconds: float,
    q0: float | None = None,
) -> tuple[np.ndarray, np.ndarray, list[PrimeMoverOutputs]]:
    """A stand-in shaft at engine speed: 2 pi J dn/dt = QE - Q_load(t, n), explicit Euler."""
    n = float(n0)
    state = initial_state(p, n, load(0.0, n) if q0 is None else q0)
    times, speeds, outs = [], [], []
    for i in range(round(seconds / DT)):
        t = i * DT
        state, out = prime_mover_step(DT, state, signal(t), n, p)
        times.append(t)
        speeds.append(n)
        outs.append(out)
        n = n + DT * (out.torque - load(t, n)) / (2.0 * np.pi * inertia)
    return np.array(times), np.array(speeds), outs


def propeller_law(p: PrimeMoverParams, c: float) -> Callable[[float, float], float]:
    """A CPP-like load Q = c Q_rated (n / n_rated)^2 (c = 1: design pitch absorbing the rating)."""
    n_r, q_r = rated(p)
    return lambda t, n: c * q_r * (n / n_r) ** 2


def series(outs: list[PrimeMoverOutputs], name: str) -> np.ndarray:
    """One output field over a run."""
    return np.array([getattr(o, name) for o in outs])


# --- configuration, parameters and the module's rules --------------------------------------------


def test_fragment_validates_and_holds_the_reference_ratings():
    data = tomllib.loads(SHIP_FILE.read_text())["plant"]["prime_mover"]
    cfg = PrimeMoverConfig(**data)
    assert cfg.kind == "diesel"
    d, g = prime_mover_params(cfg), prime_mover_params(cfg.model_copy(update={"kind": "gas_turbine"}))
    assert_allclose([d.rated_torque, g.rated_torque], [10e6 / (2 * np.pi * 1150 / 60), 14e6 / (2 * np.pi * 7000 / 60)])
    assert_allclose(d.rated_torque, 83.0e3, rtol=1e-3)  # the paper's QE_lim for the diesel
    # Both reduction gears give the same 200 rpm propeller: 1150 / 5.75 and 7000 / 35.
    assert_allclose(np.array([d.rated_speed, g.rated_speed]) * 60 / np.array([5.75, 35.0]), [200.0, 200.0])
    assert (d.is_gas_turbine, g.is_gas_turbine) == (0.0, 1.0)


@pytest.mark.parametrize("ship, flag", [("frigate.toml", 0.0), ("frigate_gt.toml", 1.0)])
def test_the_reference_ships_prime_movers_hold_steady_at_their_working_point(ship, flag):
    p = prime_mover_params(load_ship(SHIPS / ship).plant.prime_mover)
    assert p.is_gas_turbine == flag
    n = 0.8 * p.rated_speed
    state = initial_state(p, n, 0.5 * p.rated_torque)
    new, out = prime_mover_step(DT, state, signal_for_speed(n, p.governor), n, p)
    assert_allclose(out.torque, 0.5 * p.rated_torque, rtol=1e-12)
    assert_allclose(new, state, rtol=1e-12, atol=1e-15)


def test_params_of_one_ship_are_floats_the_top_level_of_the_selected_kind():
    for kind in ("diesel", "gas_turbine"):
        p = params(kind)
        for group in (p.governor, p.diesel, p.gas_turbine):
            assert all(type(v) is float for v in group), (kind, type(group).__name__)
        assert all(type(v) is float for v in p[:6]) and p[6:] == (p.governor, p.diesel, p.gas_turbine)
        sel = p.gas_turbine if kind == "gas_turbine" else p.diesel
        assert (p.rated_speed, p.rated_torque) == (sel.rated_speed, sel.rated_torque)
        assert p.governor.rated_speed == p.rated_speed
        assert pm.rotating_inertia(p) == PrimeMoverConfig(kind=kind).selected.inertia + PrimeMoverConfig(
            kind=kind
        ).selected.coupling_inertia


def test_the_state_fields_keep_their_order():
    """The plant's compiled state row lays these out in this order."""
    assert PrimeMoverState._fields == ("integrator", "fuel", "boost", "gas_generator_speed", "cutoff", "tripped")


def test_the_kinds_configs_are_importable_from_the_prime_mover_too():
    assert pm.DieselConfig is DieselConfig and pm.GasTurbineConfig is GasTurbineConfig


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.__name__)
def test_every_exported_name_exists_and_is_documented(module):
    for name in module.__all__:
        assert getattr(module, name).__doc__, name


@pytest.mark.skipif(not COMPILED, reason="the kernels are plain functions uncompiled")
@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.__name__)
def test_every_kernel_is_cached_without_fastmath(module):
    dispatchers = [obj for obj in vars(module).values() if isinstance(obj, numba.core.registry.CPUDispatcher)]
    assert dispatchers
    for obj in dispatchers:
        assert not obj.targetoptions.get("fastmath"), obj.__name__
        assert obj._cache.__class__.__name__ != "NullCache", obj.__name__


# --- the load diagram ----------------------------------------------------------------------------


def test_full_fuel_at_rated_speed_gives_the_mcr_torque():
    p = params("diesel")
    n_r, q_r = rated(p)
    state = with_fuel(initial_state(p, n_r), 1.0)
    assert_allclose(brake_torque(state, n_r, p), 10e6 / (2 * np.pi * n_r), rtol=1e-12)
    # The torque limiter at rated speed allows exactly the MCR fuel, and the steady state says so.
    assert_allclose(initial_state(p, n_r, q_r).fuel, 1.0, rtol=1e-12)
    assert_allclose(envelope(n_r, p), q_r, rtol=1e-12)


def test_gas_turbine_at_rated_gas_generator_and_pt_speed_gives_rated_torque():
    p = params("gas_turbine")
    n_r, _ = rated(p)
    state = initial_state(p, n_r)._replace(gas_generator_speed=1.0)
    assert_allclose(brake_torque(state, n_r, p), 14e6 / (2 * np.pi * n_r), rtol=1e-12)


@pytest.mark.parametrize("kind", ["diesel", "gas_turbine"])
def test_envelope_is_the_torque_limit_below_rated_and_the_power_line_above(kind):
    p = params(kind)
    n_r, q_r = rated(p)
    for n in n_r * np.linspace(0.8, 1.2, 41):
        if n <= n_r:
            assert_allclose(envelope(n, p), q_r, rtol=1e-12)  # QE_lim: flat at the rating torque from the knee up
        if n >= n_r:
            assert_allclose(envelope(n, p), max_power_line(n, p), rtol=1e-12)
        assert_allclose(max_power_line(n, p) * 2 * np.pi * n, p.rated_power, rtol=1e-12)
    assert max_power_line(0.0, p) == math.inf


@pytest.mark.parametrize("kind", ["diesel", "gas_turbine"])
def test_envelope_is_the_lesser_of_the_max_torque_curve_and_the_power_line(kind):
    p = params(kind)
    n_r, q_r = rated(p)
    n = n_r * np.linspace(0.0, 1.3, 27)
    curve = pm.speed_curve(pm.max_torque_curve, n, p)
    assert curve.shape == n.shape
    assert_allclose(pm.speed_curve(envelope, n, p), np.minimum(curve, pm.speed_curve(max_power_line, n, p)), rtol=1e-15)
    assert_allclose(pm.envelope_fraction(0.6 * n_r, 0.5 * envelope(0.6 * n_r, p), p), 0.5, rtol=1e-15)


def test_envelope_fraction_is_infinite_where_the_envelope_is_zero():
    p = params("gas_turbine")
    k = p.gas_turbine.stall_torque_ratio
    runaway = k / (k - 1.0) * p.rated_speed  # the PT line at max N_gg through zero
    assert envelope(runaway, p) == 0.0
    assert pm.envelope_fraction(runaway, 1.0, p) == math.inf


def test_diesel_max_torque_rises_from_idle_to_the_knee():
    p = params("diesel", torque_limit_at_idle=0.5, torque_limit_knee_speed=0.75)
    n_r, q_r = rated(p)
    idle = 450 / 60 / n_r
    got = [envelope(nu * n_r, p) / q_r for nu in (idle, 0.5 * (idle + 0.75), 0.75)]
    assert_allclose(got, [0.5, 0.75, 1.0], rtol=1e-12)


def test_gt_power_turbine_torque_falls_linearly_with_pt_speed_at_fixed_gas_generator():
    p = params("gas_turbine", stall_torque_ratio=2.0)
    n_r, _ = rated(p)
    nu = np.linspace(0.0, 1.6, 17)
    for ngg in (0.7, 0.85, 1.0):
        state = initial_state(p, 0.5 * n_r)._replace(gas_generator_speed=ngg, fuel=1.0)
        q = np.array([brake_torque(state, v * n_r, p) for v in nu])
        assert np.all(np.diff(q) < 0.0)
        assert_allclose(np.diff(q, 2), 0.0, atol=1e-9 * q[0])  # a straight line
        assert_allclose(q[0], 2.0 * q[10], rtol=1e-12)  # stall torque = twice the torque at rated speed


# --- steady states and the governor in the loop ------------------------------------------------


@pytest.mark.parametrize("kind", ["diesel", "gas_turbine"])
@pytest.mark.parametrize("speed, load", [(0.5, 0.1), (0.8, 0.5), (1.0, 1.0)])
def test_initial_state_is_steady_at_its_speed_and_load(kind, speed, load):
    p = params(kind)
    n_r, q_r = rated(p)
    n = speed * n_r
    state = initial_state(p, n, load * q_r)
    end, outs = hold_speed(p, state, signal_for_speed(n, p.governor), n, 200)
    assert_allclose(series(outs, "torque"), load * q_r, rtol=1e-9)
    assert_allclose(end.fuel, state.fuel, rtol=1e-9)


@pytest.mark.parametrize("c", [0.15, 1.0])  # zero-thrust and design pitch
def test_diesel_governor_holds_idle_at_zero_signal_against_a_propeller_load(c):
    p = params("diesel")
    n_r, _ = rated(p)
    _, speeds, outs = run_shaft(p, lambda t: 0.0, propeller_law(p, c), J_DIESEL, 0.8 * n_r, 12.0)
    assert_allclose(speeds[-200:] * 60, 450.0, rtol=2e-3)
    assert outs[-1].fuel > 0.0  # it keeps firing: only a trip stops the engine


def test_gas_turbine_governor_holds_idle_at_zero_signal_against_design_pitch_load():
    p = params("gas_turbine")
    n_r, _ = rated(p)
    _, speeds, _ = run_shaft(p, lambda t: 0.0, propeller_law(p, 1.0), J_GT, 0.6 * n_r, 22.0)
    assert_allclose(speeds[-200:] * 60, 2800.0, rtol=2e-3)


def linear_load_step_response(p, nu0, dq, inertia, seconds, dt=1e-3):
    """Linearised diesel + PI + fuel lag, pure inertia, torque step dq (fraction): speed deviation.

    tau_m dnu/dt = a_f df + a_nu dnu - dq,  df/dt = (du - df) / tau_a,  du = -Kp dnu + dI,
    dI/dt = -Ki dnu,  tau_m = 2 pi J n_r / Q_r,  tau_a = tau_rack + 1 / (2 n) + 1 / (z n).
    """
    cfg = DieselConfig()
    n_r, q_r = rated(p)
    n0 = nu0 * n_r
    base = initial_state(p, n0, 0.5 * q_r)
    eps = 1e-6
    a_f = (brake_torque(with_fuel(base, base.fuel + eps), n0, p) - brake_torque(base, n0, p)) / (eps * q_r)
    a_nu = (brake_torque(base, n0 * (1 + eps), p) - brake_torque(base, n0, p)) / (eps * q_r)
    tau_m = 2 * np.pi * inertia * n_r / q_r
    tau_a = cfg.rack_time_constant + 1 / (2 * n0) + 1 / (cfg.cylinders * n0)
    kp, ki = p.governor.kp, p.governor.ki
    dnu = df = di = 0.0
    out = []
    for _ in range(round(seconds / dt)):
        du = -kp * dnu + di
        dnu, df, di = (
            dnu + dt * (a_f * df + a_nu * dnu - dq) / tau_m,
            df + dt * (du - df) / tau_a,
            di - dt * ki * dnu,
        )
        out.append(dnu)
    return np.array(out), a_f, a_nu


def test_load_step_speed_dip_matches_the_linearised_pi_and_recovers_isochronously():
    p = params("diesel")
    n_r, q_r = rated(p)
    nu0, dq = 0.8, 0.1
    s0 = signal_for_speed(nu0 * n_r, p.governor)
    _, speeds, outs = run_shaft(
        p, lambda t: s0, lambda t, n: q_r * (0.5 + (dq if t >= 1.0 else 0.0)), J_DIESEL, nu0 * n_r, 11.0, q0=0.5 * q_r
    )
    ref, _, _ = linear_load_step_response(p, nu0, dq, J_DIESEL, 10.0)
    dip = nu0 - speeds.min() / n_r
    assert dip > 0.005  # a real dip, not a rounding
    assert_allclose(dip, -ref.min(), rtol=0.05)
    assert_allclose(speeds[-100:] / n_r, nu0, atol=2e-4)  # integral action: no steady droop
    assert series(outs, "at_torque_limit").max() == 0.0  # the step stays inside every limiter


def test_proportional_only_governor_droops_by_load_over_gain():
    p = params("diesel", governor_ki=0.0)
    n_r, q_r = rated(p)
    nu0, dq = 0.8, 0.1
    s0 = signal_for_speed(nu0 * n_r, p.governor)
    _, speeds, _ = run_shaft(p, lambda t: s0, lambda t, n: q_r * (0.5 + dq), J_DIESEL, nu0 * n_r, 15.0, q0=0.5 * q_r)
    _, a_f, a_nu = linear_load_step_response(p, nu0, dq, J_DIESEL, 0.01)
    # Steady state of the linear model with Ki = 0: 0 = a_f (-Kp dnu) + a_nu dnu - dq.
    expected = -dq / (a_f * p.governor.kp - a_nu)
    assert_allclose(speeds[-1] / n_r - nu0, expected, rtol=0.02)


# --- limiters ------------------------------------------------------------------------------------


def test_torque_limiter_flags_and_holds_the_envelope_when_the_load_is_too_high():
    p = params("diesel")
    n_r, q_r = rated(p)
    n = 0.9 * n_r
    state = initial_state(p, n, 0.9 * q_r)  # boost built up: smoke limit aside
    _, outs = hold_speed(p, state, 1.0, n, 500)  # the shaft refuses to speed up
    assert outs[-1].at_torque_limit == 1.0
    assert_allclose(outs[-1].torque, envelope(n, p), rtol=1e-9)
    _, outs = hold_speed(p, state, signal_for_speed(n, p.governor), n, 100)
    assert series(outs, "at_torque_limit").max() == 0.0


@pytest.mark.parametrize("kind", ["diesel", "gas_turbine"])
def test_governor_does_not_wind_up_while_held_at_its_torque_limit(kind):
    p = params(kind)
    n = 0.7 * p.rated_speed
    state = initial_state(p, n, 0.9 * envelope(n, p))
    state, outs = hold_speed(p, state, 1.0, n, 1000)  # 10 s saturated
    assert outs[-1].at_torque_limit == 1.0
    _, outs = hold_speed(p, state, signal_for_speed(n, p.governor), n, 50)  # setpoint now met
    assert outs[-1].at_torque_limit == 0.0  # off the limit within 0.5 s
    assert outs[-1].fuel_demand < outs[-1].fuel_limit


def test_gas_turbine_torque_limiter_brings_the_torque_up_to_the_envelope_and_flags():
    p = params("gas_turbine")
    n_r, q_r = rated(p)
    n = 0.7 * n_r
    state = initial_state(p, n, 0.4 * q_r)
    _, outs = hold_speed(p, state, 1.0, n, 1000)
    q = series(outs, "torque")
    assert np.all(q <= envelope(n, p) * (1 + 1e-12))
    assert_allclose(q[-1], envelope(n, p), rtol=1e-3)
    assert outs[-1].at_torque_limit == 1.0


def test_smoke_limiter_delays_torque_build_up_after_a_step():
    a, b1, tau_b = 0.3, 1.3, 3.0  # limit u_b = a + (b1 - a) boost = a + boost
    limited = DieselConfig(smoke_fuel_at_zero_boost=a, smoke_fuel_at_full_boost=b1, boost_time_constant=tau_b)
    p = prime_mover_params(PrimeMoverConfig(diesel=limited))
    free = of("diesel", smoke_fuel_at_zero_boost=50.0, smoke_fuel_at_full_boost=50.0)
    n_r, q_r = rated(p)
    n = 0.7 * n_r  # far enough below the setpoint for the PI to saturate at once
    target = 0.95 * envelope(n, p)
    state = initial_state(p, n, 0.2 * q_r)
    runs = [hold_speed(x, initial_state(x, n, 0.2 * q_r), 1.0, n, 500)[1] for x in (p, free)]
    t_smoke, t_free = (float(np.argmax(series(outs, "torque") >= target)) * DT for outs in runs)
    assert t_free < 0.6
    # Under the limiter L = a + b the fuel follows L through the actuator lag tau_a and the boost
    # follows the fuel, b' = (f - b) / tau_b. From rest at b0 the Laplace asymptote of that loop
    # is the ramp f = b0 + a (tau_b / (tau_a + tau_b))^2 + a t / (tau_a + tau_b).
    b0 = state.fuel  # steady boost equals the fuel burnt
    tau_a = limited.rack_time_constant + 1 / (2 * n) + 1 / (limited.cylinders * n)
    gain = (brake_torque(with_fuel(state, state.fuel + 1e-6), n, p) - brake_torque(state, n, p)) / 1e-6
    f_target = b0 + (target - 0.2 * q_r) / gain
    predicted = (f_target - b0 - a * (tau_b / (tau_a + tau_b)) ** 2) * (tau_a + tau_b) / a
    assert_allclose(t_smoke, predicted, atol=0.05)
    assert t_smoke > 3 * t_free
    assert runs[0][int(t_smoke / DT) // 2].at_torque_limit == 1.0


def test_gas_generator_acceleration_is_paced_by_the_acceleration_schedule():
    ends, rises = [], []
    for margin in (0.1, 0.3):
        p = of("gas_turbine", accel_fuel_margin=margin)
        n = 0.6 * p.rated_speed
        _, outs = hold_speed(p, initial_state(p, n, 0.0), 1.0, n, 2500)
        x = series(outs, "gas_generator_speed")
        ends.append(x[-1])
        rises.append(float(np.argmax(x >= x[0] + 0.9 * (x[-1] - x[0]))) * DT)
    assert_allclose(ends[0], ends[1], rtol=1e-3)  # same end point, the envelope's N_gg
    # The schedule caps the fuel at steady + margin: the rise time scales about as 1 / margin.
    assert 2.0 < rises[0] / rises[1] < 3.5


# --- protections ----------------------------------------------------------------------------------


def test_overspeed_cutoff_removes_fuel_with_hysteresis():
    p = params("diesel", overspeed_cutoff_speed=1.10, overspeed_release_speed=1.05)
    n_r, q_r = rated(p)
    state = initial_state(p, n_r, q_r)
    state, outs = hold_speed(p, state, 1.0, 1.12 * n_r, 100)
    assert outs[-1].overspeed_cutoff == 1.0
    assert outs[-1].fuel < 1e-3
    assert_allclose(outs[-1].torque, zero_fuel_torque(1.12 * n_r, p), atol=1e-3 * q_r)
    state, outs = hold_speed(p, state, 1.0, 1.07 * n_r, 10)  # inside the hysteresis band
    assert outs[-1].overspeed_cutoff == 1.0
    state, outs = hold_speed(p, state, 1.0, 0.95 * n_r, 300)
    assert outs[-1].overspeed_cutoff == 0.0
    assert outs[-1].fuel > 0.5  # the governor refuels to regain its setpoint
    assert outs[-1].tripped == 0.0


@pytest.mark.parametrize("kind", ["diesel", "gas_turbine"])
def test_overspeed_trip_latches_until_reset(kind):
    p = params(kind)
    n_r, q_r = rated(p)
    trip = p.governor.trip_speed
    state = initial_state(p, n_r, q_r)
    state, outs = hold_speed(p, state, 1.0, (trip + 0.01) * n_r, 1)
    assert outs[-1].tripped == 1.0
    state, outs = hold_speed(p, state, 1.0, 0.9 * n_r, 300)  # back to normal speed
    assert outs[-1].tripped == 1.0
    assert outs[-1].fuel < 1e-6
    assert outs[-1].torque <= 0.0  # diesel: friction only; GT: flamed out
    reset = reset_trip(state)
    assert reset.tripped == 0.0 and reset._replace(tripped=state.tripped) == state  # the rest kept
    state, outs = hold_speed(p, reset, 1.0, 0.9 * n_r, 500)
    assert outs[-1].tripped == 0.0
    assert outs[-1].torque > 0.3 * q_r


def test_a_tripped_diesel_coasts_to_a_standstill_and_stays_there():
    p = params("diesel")
    n_r, q_r = rated(p)
    load = propeller_law(p, 1.0)

    def over(t: float, n: float) -> float:  # the propeller drives the engine over its trip
        return load(t, n) - (2.0 * q_r if t < 0.3 else 0.0)

    _, speeds, outs = run_shaft(p, lambda t: 1.0, over, J_DIESEL, n_r, 15.0)
    assert outs[-1].tripped == 1.0
    assert speeds.max() > 1.15 * n_r
    assert abs(speeds[-1]) < 0.01 * n_r
    assert speeds.min() > -1e-3 * n_r  # friction does not turn it backwards


# Without a starter a diesel at rest cannot fire; a gas turbine relights and drives its PT.
@pytest.mark.parametrize("kind, restarts", [("diesel", False), ("gas_turbine", True)])
def test_a_stopped_engine_gives_no_torque_until_its_latch_is_reset(kind, restarts):
    p = params(kind)
    state, outs = hold_speed(p, stopped_state(p), 1.0, 0.0, 100)
    assert outs[-1].torque == 0.0
    assert outs[-1].tripped == 1.0
    _, outs = hold_speed(p, reset_trip(state), 1.0, 0.0, 400)
    assert (outs[-1].torque > 0.0) == restarts


def test_diesel_does_not_fire_below_its_minimum_firing_speed():
    p = params("diesel")
    _, q_r = rated(p)
    slow, fast = 0.5 * 250 / 60, 1.1 * 250 / 60
    assert_allclose(brake_torque(with_fuel(initial_state(p, slow), 0.5), slow, p), zero_fuel_torque(slow, p))
    assert brake_torque(with_fuel(initial_state(p, fast), 0.5), fast, p) > 0.2 * q_r


# --- the step's rules --------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["diesel", "gas_turbine"])
def test_the_step_leaves_the_other_kinds_slow_state_untouched(kind):
    p = params(kind)
    n = 0.7 * p.rated_speed
    state = initial_state(p, n, 0.4 * p.rated_torque)._replace(boost=0.37, gas_generator_speed=0.81)
    new, out = prime_mover_step(DT, state, 0.9, n, p)
    if kind == "diesel":
        assert new.gas_generator_speed == 0.81 and out.gas_generator_speed == 0.0
        assert new.boost != 0.37 and out.boost == 0.37
    else:
        assert new.boost == 0.37 and out.boost == 0.0
        assert new.gas_generator_speed != 0.81 and out.gas_generator_speed == 0.81


@pytest.mark.parametrize("kind", ["diesel", "gas_turbine"])
def test_a_nan_signal_or_speed_propagates_rather_than_hiding(kind):
    """A bad input shows up as NaN (numpy's semantics on scalars), compiled and uncompiled alike."""
    p = params(kind)
    n = 0.8 * p.rated_speed
    state = initial_state(p, n, 0.5 * p.rated_torque)
    new, out = prime_mover_step(DT, state, math.nan, n, p)
    assert math.isnan(new.fuel) and math.isfinite(out.torque)
    new, out = prime_mover_step(DT, state, 0.5, math.nan, p)
    assert math.isnan(out.torque) and math.isnan(new.fuel)


@pytest.mark.parametrize("kind", ["diesel", "gas_turbine"])
def test_the_outputs_belong_to_the_start_of_the_step(kind):
    p = params(kind)
    n = 0.8 * p.rated_speed
    state = initial_state(p, n, 0.5 * p.rated_torque)._replace(fuel=0.3)
    _, out = prime_mover_step(DT, state, 1.0, n, p)
    assert out.torque == brake_torque(state, n, p)
    assert_allclose(out.power, out.torque * 2 * np.pi * n, rtol=1e-15)
    assert_allclose(out.speed_setpoint, p.governor.rated_speed, rtol=1e-15)  # S = 1


def _breakpoints(p: PrimeMoverParams) -> tuple[list[float], list[float], list[float]]:
    """The speeds (rev/s), fuels (-) and N_gg (-) at the model's breakpoints."""
    gov, d, g = p.governor, p.diesel, p.gas_turbine
    r, k = p.rated_speed, g.stall_torque_ratio
    speeds = [0.0, 1e-9 * r, d.min_firing_speed, gov.idle_speed, d.torque_limit_knee_speed * d.rated_speed, r,
              gov.release_speed * r, gov.cutoff_speed * r, gov.trip_speed * r, 1.3 * r, k / (k - 1.0) * g.rated_speed,
              -0.3 * r]  # fmt: skip
    fuels = [0.0, g.flameout_fuel * g.idle_fuel, g.idle_fuel, gov.fuel_max]
    return speeds, fuels, [0.0, g.ngg_self_sustaining, g.ngg_idle, g.ngg_max]


def _mixed(lo: float, hi: float, points: int) -> st.SearchStrategy:
    """A float in [lo, hi] or the index of a breakpoint (an int below ``points``)."""
    return st.one_of(st.floats(lo, hi, allow_nan=False), st.integers(0, points - 1))


@settings(max_examples=200, deadline=None)
@given(
    kind=st.sampled_from(["diesel", "gas_turbine"]),
    dt=st.sampled_from([1e-3, 0.01, 0.05, 0.2]),
    integrator=st.floats(-1.0, 2.0),
    fuel=_mixed(-0.2, 1.4, 4),
    boost=_mixed(-0.1, 1.4, 4),
    ngg=_mixed(-0.1, 1.1, 4),
    cutoff=st.sampled_from([0.0, 1.0]),
    tripped=st.sampled_from([0.0, 1.0]),
    signal=st.one_of(st.floats(-0.5, 1.5), st.sampled_from([0.0, 1.0])),
    speed=_mixed(-0.6, 2.5, 12),
)
def test_one_step_from_any_state_is_finite_and_keeps_the_protections_rules(
    kind, dt, integrator, fuel, boost, ngg, cutoff, tripped, signal, speed
):
    p = params(kind)
    speeds, fuels, xs = _breakpoints(p)
    pick = lambda v, table, scale=1.0: table[v] if isinstance(v, int) else v * scale  # noqa: E731
    n = pick(speed, speeds, p.rated_speed)
    state = PrimeMoverState(integrator, pick(fuel, fuels), pick(boost, fuels), pick(ngg, xs), cutoff, tripped)
    new, out = prime_mover_step(dt, state, signal, n, p)
    assert all(math.isfinite(v) for v in (*new, *out)), (new, out)
    gov, nu = p.governor, n / p.rated_speed
    assert out.tripped == new.tripped == (1.0 if tripped or nu > gov.trip_speed else 0.0)
    assert out.overspeed_cutoff == new.cutoff == (1.0 if nu > gov.cutoff_speed or (cutoff and nu > gov.release_speed) else 0.0)
    assert out.at_torque_limit in (0.0, 1.0)
    if out.tripped or out.overspeed_cutoff:
        assert out.at_torque_limit == 0.0
    assert out.torque == brake_torque(state, n, p)


@settings(max_examples=60, deadline=None)
@given(
    kind=st.sampled_from(["diesel", "gas_turbine"]),
    signal=st.floats(0.0, 1.0),
    nu=st.floats(0.0, 1.25),
    load=st.floats(0.0, 1.2),
)
def test_torque_is_finite_and_inside_the_envelope_for_any_signal_and_speed(kind, signal, nu, load):
    p = PARAMS[kind]
    n_r, q_r = rated(p)
    n = nu * n_r
    _, outs = hold_speed(p, initial_state(p, n, load * q_r), signal, n, 100)
    q = series(outs, "torque")
    assert np.all(np.isfinite(q))
    assert np.all(q <= envelope(n, p) + 1e-9 * q_r)
    assert np.all(q >= zero_fuel_torque(n, p) - 1e-9 * q_r)


PARAMS = {kind: params(kind) for kind in ("diesel", "gas_turbine")}


def test_diesel_torque_stays_inside_the_envelope_while_the_speed_sweeps_the_power_line():
    p = params("diesel")
    n_r, q_r = rated(p)
    state = initial_state(p, 0.95 * n_r, q_r)
    for n in n_r * np.concatenate([np.linspace(0.95, 1.09, 300), np.linspace(1.09, 0.6, 300)]):
        state, out = prime_mover_step(DT, state, 1.0, n, p)
        assert out.torque <= envelope(n, p) * (1 + 1e-12)


def test_runs_are_deterministic_to_the_bit_and_each_ship_its_own():
    """One ship's run does not depend on what else was stepped (no state outside the tuples)."""
    rng = np.random.default_rng(7)
    signals = rng.uniform(0.0, 1.0, size=200)
    ships = [params("diesel"), params("gas_turbine"), of("diesel", governor_kp=5.0, boost_time_constant=2.0)]

    def run(p: PrimeMoverParams, nu: float) -> list[tuple[PrimeMoverState, PrimeMoverOutputs]]:
        n = nu * p.rated_speed
        state = initial_state(p, n, 0.3 * p.rated_torque)
        trace = []
        for s in signals:
            state, out = prime_mover_step(DT, state, s, n, p)
            trace.append((state, out))
        return trace

    cases = list(zip(ships, (0.7, 0.5, 1.0), strict=True))
    first = [run(p, nu) for p, nu in cases]
    again_in_reverse = [run(p, nu) for p, nu in reversed(cases)][::-1]
    assert first == again_in_reverse
    assert len({first[0][-1][1].torque, first[2][-1][1].torque}) == 2  # the variant does differ
