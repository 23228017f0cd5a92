"""The composed plant: equilibrium, coasting, determinism, batches, turning, crash stop, measurement."""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from client_plant import plant as P
from client_plant.governor import signal_for_speed
from client_plant import ship_motion
from client_plant.config import PlantConfig
from client_plant.hull import resistance
from client_plant.propeller import thrust_torque
from offline.shipfile import load_ship

KN = 1852 / 3600
NAN = math.nan
SHIPS = Path(__file__).resolve().parents[2] / "ships"


@cache
def plant_config(kind: str = "diesel", variant: str = "") -> PlantConfig:
    """The plant section of ships/frigate.toml (diesel) or ships/frigate_gt.toml (gas turbine); "pd1.0": a blade built at P/D 1.0."""
    cfg = load_ship(SHIPS / ("frigate.toml" if kind == "diesel" else "frigate_gt.toml")).plant
    if variant == "pd1.0":
        blade = cfg.propeller.model_copy(update={"design_pitch_ratio": 1.0})
        cfg = cfg.model_copy(update={"propeller": blade})
    return cfg


@pytest.fixture(scope="module")
def params() -> P.PlantParams:
    return P.plant_params(plant_config())


def _hold(p: P.PlantParams, n: float, batch: int = 1, rudder: float = 0.0) -> P.PlantInputs:
    """The governor signal that holds shaft speed n (rev/s), the pitch held, the helm at ``rudder`` (rad)."""
    s = signal_for_speed(p.shaftline.gear_ratio * n, p.prime_mover.governor)
    return P.PlantInputs(np.full((batch, 2), s), np.zeros((batch, 2)), np.full(batch, rudder))


def _run(plant: P.Plant, inputs: P.PlantInputs, seconds: float) -> P.PlantOutputs:
    out = None
    for _ in range(int(round(seconds / plant.step_size))):
        out = plant.step(inputs)
    assert out is not None
    return out


def test_balance_speed_is_where_net_thrust_equals_resistance(params):
    u = P.straight_running_balance((2.5, 2.5), (1.4, 1.4), params)
    va_port, va_stbd = ship_motion.advance_speeds(u, 0.0, 0.0, params.hull)
    t_port, _ = thrust_torque(2.5, va_port, 1.4, params.propeller, params.hull.water_density)
    t_stbd, _ = thrust_torque(2.5, va_stbd, 1.4, params.propeller, params.hull.water_density)
    assert_allclose((1 - params.hull.thrust_deduction) * (t_port + t_stbd), resistance(u, params.hull), rtol=1e-6)


def test_integrator_settles_on_the_analytic_thrust_resistance_balance(params):
    n = 2.5
    plant = P.Plant([params], [P.initial_state(params, n * 0.9, 1.4, NAN)])  # start off the equilibrium
    _run(plant, _hold(params, n), 150.0)
    (end,) = plant.states
    assert_allclose(end.n, n, rtol=5e-3)
    assert_allclose(end.nu[0], P.straight_running_balance(end.n, end.pitch_ratio, params), rtol=2e-3)
    assert_allclose(end.nu[1:], 0.0, atol=1e-9)


def test_full_pitch_at_rated_speed_reaches_design_speed_within_the_engine_rating(params):
    rated = params.prime_mover.rated_speed / params.shaftline.gear_ratio
    state = P.initial_state(params, rated, 1.4, NAN)
    out = _run(P.Plant([params], [state]), _hold(params, rated), 1.0)
    assert 25.0 < state.nu[0] / KN < 27.0  # about 26 kn, the calibrated powering (ships/frigate.toml)
    assert np.all(out.engine_power <= params.prime_mover.rated_power * 1.001)


def test_ship_with_no_thrust_coasts_to_rest(params):
    state = P.initial_state(params, 0.0, 0.0, 5.0)
    zero = P.PlantInputs((0.0, 0.0), (0.0, 0.0), 0.0)
    dt = 0.1  # the hull's time scale is minutes; a coarse step keeps the test fast
    speeds = []
    for _ in range(24):
        for _ in range(100):
            state, _ = P.plant_step(dt, state._replace(n=(0.0, 0.0)), zero, params)
        speeds.append(state.nu[0])
    assert all(a > b for a, b in zip(speeds, speeds[1:])), "coasting speed falls all the time"
    # quadratic resistance: u = u0 / (1 + k u0 t / m), about a fifth of u0 after 40 min
    assert 0.0 < speeds[-1] < 0.25 * 5.0, "slowing towards rest, never astern"


def test_same_inputs_give_the_same_outputs_to_the_bit(params):
    state = P.initial_state(params, 2.0, 0.8, NAN)
    inputs = P.PlantInputs(np.array([[0.9, 0.7]]), np.array([[0.5, -0.3]]), np.array([0.1]))
    a, b = P.Plant([params], [state]), P.Plant([params], [state])
    oa, ob = _run(a, inputs, 5.0), _run(b, inputs, 5.0)
    assert a.states == b.states and np.array_equal(oa.thrust, ob.thrust)


def test_a_batch_row_equals_the_single_run(params):
    alone = P.Plant([params], [P.initial_state(params, 2.0, 1.0, NAN)])
    batch = P.Plant([params] * 3, [P.initial_state(params, n, 1.0, NAN) for n in (2.0, 1.5, 2.5)])
    one = _run(alone, P.PlantInputs(np.ones((1, 2)), np.ones((1, 2)), np.zeros(1)), 3.0)
    three = _run(batch, P.PlantInputs(np.ones((3, 2)), np.ones((3, 2)), np.zeros(3)), 3.0)
    assert alone.states[0] == batch.states[0]
    assert_allclose(three.nu[0], one.nu[0], rtol=0, atol=0)


def test_a_batch_of_ships_of_different_steps_is_refused(params):
    with pytest.raises(ValueError, match="one plant step"):
        P.Plant([params, params._replace(step=0.02)], [P.initial_state(params, 1.0, 1.0, NAN)] * 2)


def test_in_a_turn_the_two_shaftlines_load_differently(params):
    n = 2.6
    plant = P.Plant([params], [P.initial_state(params, n, 1.4, NAN)])
    out = _run(plant, _hold(params, n, rudder=math.radians(35)), 120.0)
    assert plant.states[0].nu[2] > 0.0, "starboard helm turns the ship to starboard"
    va_port, va_stbd = out.advance_speed[0]
    assert va_port > va_stbd, "the inner (starboard) propeller sees the lower advance speed"
    assert out.propeller_torque[0, 1] > out.propeller_torque[0, 0]


def test_astern_pitch_gives_astern_speed(params):
    assert P.initial_state(params, 2.0, -0.9, NAN).nu[0] < -1.0


def test_the_measurement_is_what_the_next_step_reports_and_moves_nothing(params):
    state = P.initial_state(params, 2.2, 0.9, NAN)._replace(nu=(7.0, 0.4, 0.01), rudder=(0.1, 0.1))
    plant = P.Plant([params], [state])
    meas = plant.measure()[0]
    assert plant.states == (state,)  # measuring does not move the state
    out = plant.step(P.PlantInputs(np.full((1, 2), 0.5), np.zeros((1, 2)), np.zeros(1)))
    for j, field in enumerate(("shaft_speed", "pitch_ratio", "engine_torque", "shaft_torque", "engine_speed")):
        assert np.array_equal(meas[2 * j : 2 * j + 2], getattr(out, field)[0]), field


def test_outputs_of_rows_have_one_field_per_output_with_its_shape():
    rows = np.zeros((4, 3, P.OUT_SIZE))
    out = P.outputs_of(rows)
    assert out.nu.shape == out.eta.shape == (4, 3, 3)
    assert out.time.shape == (4, 3) and out.thrust.shape == (4, 3, 2)
    assert out.tripped.dtype == bool and out.thrust.dtype == np.float64
    with pytest.raises(KeyError):
        P.output_field(rows, "speed")


@pytest.fixture(scope="module")
def crash_stop() -> P.PlantOutputs:
    """60 s of a crash stop from full ahead of three ships in one batch, the commands held, no automation."""
    params = [P.plant_params(plant_config("diesel")), P.plant_params(plant_config("gas_turbine")),
              P.plant_params(plant_config("diesel", "pd1.0"))]  # fmt: skip
    states = [P.initial_state(p, p.prime_mover.rated_speed / p.shaftline.gear_ratio, 1.4, NAN) for p in params]
    plant = P.Plant(params, states)
    # Full astern pitch at once; the diesel keeps its rated setpoint (the propeller passes through
    # reduced pitch, windmills and overspeeds it), the GT drops to idle, the third ship goes
    # to 60 % with the helm over: every state moves, both latches' thresholds are neared.
    commands = np.array([[1.0, 1.0, -1.0, -1.0, 0.0], [0.0, 0.0, -1.0, -1.0, 0.0], [0.6, 0.6, -1.0, -0.8, 0.35]])
    inputs = P.PlantInputs(commands[:, :2], commands[:, 2:4], commands[:, 4])
    rows = [plant.step(inputs) for _ in range(6000)]
    return P.PlantOutputs(*(np.stack([getattr(r, f) for r in rows]) for f in P.PlantOutputs._fields))


def test_crash_stop_with_commands_held_overspeeds_and_trips_both_engines_where_a_slower_ship_only_cuts_off(crash_stop):
    out = crash_stop
    assert out.nu[0, :, 0].min() > 13.0  # full ahead at the start
    assert np.all(out.thrust[-1] < 0.0)  # astern thrust at the end
    # Full astern pitch at once and no automation: the windmilling propeller overspeeds the
    # engines through reduced pitch (the paper's argument for a crash-stop logic). The diesel,
    # fuelled at its rated setpoint, passes its 110 % cut-off and its 115 % trip (about 117 % on
    # the measured sets' windmilling torque); the idling gas turbine's power turbine its cut-off
    # and its 110 % trip; the astern pitch then windmills both ships' shafts into reverse. The
    # third ship (engine signal 60 %, pitch to -1.0 and -0.8, a P/D 1.0 blade) runs past its
    # cut-off on one shaft and stops short of its trip.
    diesel = plant_config("diesel").prime_mover.diesel
    peak = out.engine_speed[:, 0].max() / diesel.rated_speed
    assert peak > diesel.overspeed_trip_speed and np.all(out.overspeed_cutoff[:, 0].any(axis=0))
    assert np.all(out.overspeed_cutoff[:, 1].any(axis=0))
    for ship in (0, 1):
        assert np.all(out.tripped[-1][ship]) and np.all(out.shaft_speed[:, ship].min(axis=0) < 0.0)
    third = out.engine_speed[:, 2].max() / diesel.rated_speed
    assert diesel.overspeed_cutoff_speed < third < diesel.overspeed_trip_speed and not out.tripped[-1][2].any()
    assert out.nu[-1, 2, 2] > 0.0 and np.all(out.nu[-1, :2, 2] == 0.0)  # only the third ship turns
