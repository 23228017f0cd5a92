"""The offline coupling: sampling at cycle starts, commands held between cycles, batches, steady starts."""

from __future__ import annotations

import numpy as np
import pytest
import math

from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from client_plant import plant as P
from offline.coupling import BridgeProgram, CoupledSystem, CouplingError, CycleSchedule, measure, run, steps_per_interval
from offline.manoeuvres import crash_stop, prepare, run_manoeuvres, slam_start, steady_point
from offline.shipfile import load_ship
from server_controller.config import set_by_dotted_name
from server_controller.shaftline import ShaftMeasurements
from server_controller.ship_controller import ShipController


@pytest.fixture(scope="module")
def ship():
    return load_ship()


@pytest.fixture(scope="module")
def params(ship) -> P.PlantParams:
    return P.plant_params(ship.plant)


class _Spy:
    """A ship controller that remembers every measurement it was given."""

    def __init__(self, inner: ShipController) -> None:
        self.inner = inner
        self.seen: list[ShaftMeasurements] = []

    @property
    def cycle_time(self) -> float:
        return self.inner.cycle_time

    def step(self, dt, lever_pct, mode, meas):
        self.seen.append(meas)
        return self.inner.step(dt, lever_pct, mode, meas)


def _slam_start_from_rest(ship, params):
    """A fresh controller and a plant state at the lever-0 steady state (for a reference loop written out here)."""
    ctrl = ShipController.from_configs([ship.automation])
    n0, phi0 = steady_point(ctrl.params, [0.0], [0])
    ctrl.reset([0.0], [0])
    return ctrl, P.initial_state(params, float(n0[0, 0]), float(phi0[0, 0]), math.nan)


def _coupled(ctrl, params, state) -> CoupledSystem:
    return CoupledSystem(ctrl, P.Plant([params], [state]))


@settings(max_examples=25, deadline=None)
@given(
    n=st.floats(-1.0, 3.4),
    pitch=st.floats(-1.0, 1.4),
    u=st.floats(-4.0, 14.0),
    signal=st.floats(0.0, 1.0),
    valve=st.floats(-1.0, 1.0),
)
def test_measure_gives_exactly_what_the_plant_reports_at_the_start_of_a_step(params, n, pitch, u, signal, valve):
    plant = P.Plant([params], [P.initial_state(params, n, pitch, u)])
    commands = P.PlantInputs(np.full((1, 2), signal), np.full((1, 2), valve), np.zeros(1))
    for _ in range(3):  # off the steady state: governor, fuel and shaft moving
        plant.step(commands)
    meas = measure(plant)
    out = plant.step(commands)
    for got, want in [
        (meas.shaft_speed, out.shaft_speed),
        (meas.pitch, out.pitch_ratio),
        (meas.engine_torque, out.engine_torque),
        (meas.shaft_torque, out.shaft_torque),
        (meas.engine_speed, out.engine_speed),
    ]:
        assert_array_equal(got, want)


def test_controller_samples_at_its_cycle_start_and_the_plant_holds_its_commands(ship, params):
    dt, cycles = params.step, 60
    ctrl, state = _slam_start_from_rest(ship, params)
    spy = _Spy(ctrl)
    system = _coupled(spy, params, state)
    m = system.substeps
    series = run(system, BridgeProgram.lever_step([100.0]), cycles * m * dt, sample_interval_s=dt)

    # Reference written out: sample with a probe step, then m plant steps with the commands held.
    ref_ctrl, ref_state = _slam_start_from_rest(ship, params)
    idle = P.PlantInputs((0.0, 0.0), (0.0, 0.0), 0.0)
    ref_n, ref_qs, ref_signal = [], [], []
    for _ in range(cycles):
        _, probe = P.plant_step(dt, ref_state, idle, params)
        pair = lambda x: np.array([x])  # noqa: E731  # one ship's (port, stbd) as (1, 2)
        meas = ShaftMeasurements(pair(probe.shaft_speed), pair(probe.pitch_ratio), pair(probe.engine_torque), pair(probe.shaft_torque))
        c = ref_ctrl.step(ref_ctrl.cycle_time, [100.0], [0], meas)
        held = P.PlantInputs(tuple(c.engine_signal[0]), tuple(c.pitch_command[0]), 0.0)
        for _ in range(m):
            ref_n.append(pair(ref_state.n))
            ref_signal.append(c.engine_signal)
            ref_state, out = P.plant_step(dt, ref_state, held, params)
            ref_qs.append(pair(out.shaft_torque))

    steps = cycles * m
    assert series.time_s.shape == (steps + 1,)
    assert_allclose(np.diff(series.time_s), dt, rtol=1e-9)
    assert_array_equal(series.plant.shaft_speed[:steps], np.stack(ref_n))
    assert_array_equal(series.plant.shaft_torque[:steps], np.stack(ref_qs))
    assert_array_equal(series.controller.engine_signal[:steps], np.stack(ref_signal))
    seen_n = np.stack([s.shaft_speed for s in spy.seen])
    assert_array_equal(seen_n[:cycles], series.plant.shaft_speed[0:steps:m])
    # The check discriminates: within a cycle the shaft speed moves, the sample is its first value.
    moved = np.any(series.plant.shaft_speed[1:steps:m] != series.plant.shaft_speed[0:steps:m], axis=(1, 2))
    assert moved.mean() > 0.9


def test_commands_change_only_at_cycle_starts(ship, params):
    ctrl, state = _slam_start_from_rest(ship, params)
    system = _coupled(ctrl, params, state)
    m = system.substeps
    series = run(system, BridgeProgram.lever_step([100.0]), 3.0, sample_interval_s=params.step)
    s = series.controller.engine_signal[:, 0, 0]
    changes = np.flatnonzero(np.diff(s) != 0.0) + 1
    assert changes.size > 10
    assert np.all(changes % m == 0)


def test_recording_interval_is_a_multiple_of_the_plant_step(ship, params):
    ctrl, state = _slam_start_from_rest(ship, params)
    series = run(_coupled(ctrl, params, state), BridgeProgram.lever_step([100.0]), 4.0, sample_interval_s=0.5)
    assert_allclose(series.time_s, np.arange(0.0, 4.0 + 1e-9, 0.5), atol=1e-9)
    with pytest.raises(CouplingError, match="sample interval"):
        run(_coupled(ctrl, params, state), BridgeProgram.lever_step([100.0]), 1.0, sample_interval_s=0.015)


@pytest.mark.parametrize("cycle, substeps", [(0.05, 5), (0.1, 10), (0.01, 1)])
def test_controller_cycle_runs_an_integer_number_of_plant_steps(ship, params, cycle, substeps):
    ctrl = ShipController.from_configs([set_by_dotted_name(ship.automation, "cycle_time_s", cycle)])
    system = _coupled(ctrl, params, P.initial_state(params, 1.6, -0.07, math.nan))
    assert system.substeps == substeps
    system.cycle([0.0], [0], [0.0])
    assert_allclose(system.time, cycle, rtol=1e-12)


@pytest.mark.parametrize("cycle", [0.045, 0.005, 0.0333])
def test_controller_cycle_that_is_not_a_multiple_of_the_plant_step_is_refused(ship, params, cycle):
    ctrl = ShipController.from_configs([set_by_dotted_name(ship.automation, "cycle_time_s", cycle)])
    with pytest.raises(CouplingError, match="not an integer multiple of the plant step"):
        _coupled(ctrl, params, P.initial_state(params, 1.6, -0.07, math.nan))
    with pytest.raises(CouplingError):
        steps_per_interval(cycle, 0.01)


def test_a_batch_row_equals_the_single_run(ship):
    low = set_by_dotted_name(ship.automation, "slam_start.delta_rpm", 4.0)
    batch = run_manoeuvres(
        [ship.plant] * 3,
        [low, ship.automation, ship.automation],
        [slam_start(max_duration_s=12.0), slam_start(max_duration_s=12.0), crash_stop(max_duration_s=12.0)],
    )
    for b, m in [(1, slam_start(max_duration_s=12.0)), (2, crash_stop(max_duration_s=12.0))]:
        (single,) = run_manoeuvres([ship.plant], [ship.automation], [m])
        got, want = batch[b].series, single.series
        assert_array_equal(got.time_s, want.time_s)
        for name in ("nu", "eta", "shaft_speed", "pitch_ratio", "engine_torque", "thrust"):
            assert_allclose(getattr(got.plant, name), getattr(want.plant, name), rtol=1e-9, atol=1e-9, err_msg=name)
        for name in ("engine_signal", "pitch_setpoint", "shaft_speed_setpoint"):
            assert_allclose(getattr(got.controller, name), getattr(want.controller, name), rtol=1e-9, atol=1e-9)
    # and the variants are not all alike: delta_rpm changes the slam start
    assert not np.allclose(batch[0].series.controller.pitch_setpoint, batch[1].series.controller.pitch_setpoint)


def test_plant_and_controller_start_in_steady_state_at_the_starting_lever(ship):
    levers = [0.0, 30.0, 70.0, 100.0, -60.0]
    held = [slam_start(from_lever_pct=L) if L < 100 else crash_stop(from_lever_pct=L) for L in levers]
    system, _, _, _ = prepare([ship.plant] * len(levers), [ship.automation] * len(levers), held)
    n0, phi0 = steady_point(system.controller.params, levers, [0] * len(levers))
    series = run(system, BridgeProgram.lever_step(levers), 20.0)
    p, c = series.plant, series.controller
    assert_allclose(p.shaft_speed[0], np.broadcast_to(n0, (len(levers), 2)), rtol=1e-12)
    assert_allclose(p.pitch_ratio[0], np.broadcast_to(phi0, (len(levers), 2)), rtol=1e-12)
    # Nothing jumps: one second after the start, nothing has moved measurably.
    one_s = 20
    assert_allclose(p.nu[one_s, :, 0], p.nu[0, :, 0], atol=1e-4)
    # The shaft to 2e-4 rev/s (0.012 rpm): at full pitch the hub creeps by 2e-4 P/D in that
    # second (below), and the unloaded shaft gains 1.1e-4 rev/s before its governor takes it back.
    assert_allclose(p.shaft_speed[one_s], p.shaft_speed[0], atol=2e-4)
    assert_allclose(c.engine_signal[one_s], c.engine_signal[0], atol=1e-4)
    # Later only the hub creeps (spindle torque and leakage), held within the servo's 0.01 P/D dead band.
    assert_allclose(p.pitch_ratio, np.broadcast_to(phi0, p.pitch_ratio.shape), atol=0.0105)
    assert_allclose(p.shaft_speed, np.broadcast_to(n0, p.shaft_speed.shape), rtol=2e-4)
    assert np.all(c.logic == 0)


def test_a_replay_on_the_regular_schedule_gives_the_coupled_run_exactly(ship, params) -> None:
    ctrl, state = _slam_start_from_rest(ship, params)
    coupled = _coupled(ctrl, params, state)
    expected = [out for _ in range(40) for out in coupled.cycle([100.0], [0], [0.0])[1]]  # 2 s of a slam start
    ctrl, state = _slam_start_from_rest(ship, params)
    system = _coupled(ctrl, params, state)
    schedule = CycleSchedule.regular(40, system.substeps, 100.0)
    got = system.replay(schedule, 40 * system.substeps, P.PlantInputs(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1)))
    assert len(got) == len(expected)
    for a, b in zip(got, expected):
        assert_array_equal(a.nu, b.nu)
        assert_array_equal(a.shaft_speed, b.shaft_speed)
    assert system.plant_steps == coupled.plant_steps
    assert system.states == coupled.states


def test_commands_that_act_a_step_late_in_a_replay_change_the_run_from_that_step_on(ship, params) -> None:
    def run(late: int) -> list[P.PlantOutputs]:
        ctrl, state = _slam_start_from_rest(ship, params)
        system = _coupled(ctrl, params, state)
        regular = CycleSchedule.regular(20, system.substeps, 100.0)
        schedule = CycleSchedule(regular.sample_step, regular.apply_step + late, regular.lever_pct)
        idle = P.PlantInputs(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1))
        return system.replay(schedule, 20 * system.substeps, idle)

    on_time, late = run(0), run(1)
    assert_array_equal(on_time[0].shaft_speed, late[0].shaft_speed)  # the sample itself is the same state
    assert not np.array_equal(on_time[-1].shaft_speed, late[-1].shaft_speed)


def test_a_replay_takes_the_mode_helm_and_tuning_of_its_schedule_as_the_coupled_run_takes_them_between_cycles(ship, params) -> None:
    mode, helm = np.where(np.arange(30) >= 10, 1.0, 0.0), np.where(np.arange(30) >= 20, 0.1, 0.0)
    ctrl, state = _slam_start_from_rest(ship, params)
    coupled = _coupled(ctrl, params, state)
    expected: list[P.PlantOutputs] = []
    for k in range(30):
        if k == 5:
            ctrl.set_tuning(delta_rpm=10.0)
        expected += coupled.cycle([100.0], [mode[k]], [helm[k]])[1]
    ctrl, state = _slam_start_from_rest(ship, params)
    system = _coupled(ctrl, params, state)
    regular = CycleSchedule.regular(30, system.substeps, 100.0)
    schedule = CycleSchedule(
        regular.sample_step, regular.apply_step, regular.lever_pct, mode=mode, rudder_rad=helm, tuning=((5, {"delta_rpm": 10.0}),)
    )
    idle = P.PlantInputs(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1))
    got, cycles = system.replay_recorded(schedule, 30 * system.substeps, idle)
    assert len(cycles) == 30
    for a, b in zip(got, expected, strict=True):
        assert_array_equal(a.nu, b.nu)
        assert_array_equal(a.rudder_angle, b.rudder_angle)
    assert system.controller.params[0].slam_start == coupled.controller.params[0].slam_start  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("sample", "apply", "why"),
    [
        ([0, 2], [1], "one sample step, apply step and lever per cycle"),
        ([2, 0], [2, 2], "in order"),
        ([0, 2], [0, 1], "cannot act before its sample"),
        ([-1, 2], [0, 2], "in order"),
    ],
)
def test_a_schedule_that_is_not_causal_and_in_order_is_refused(sample, apply, why) -> None:
    with pytest.raises(CouplingError, match=why):
        CycleSchedule(np.asarray(sample), np.asarray(apply), np.zeros(len(sample)))
