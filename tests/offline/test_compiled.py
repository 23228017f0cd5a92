"""The compiled coupled run against the numpy reference run, and a batch against its variants alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from client_plant import plant as P
from offline.compiled import PARALLEL_FROM_BATCH, run_compiled
from offline.coupling import TimeSeries, run
from offline.manoeuvres import ManoeuvreResult, crash_stop, prepare, run_manoeuvres, slam_start
from offline.shipfile import load_ship
from runtime.jit import list_get
from server_controller import ship_controller as ctrl
from server_controller.shaftline import ShaftMeasurements

SHIPS = Path(__file__).resolve().parents[2] / "ships"


def _close(x: np.ndarray, y: np.ndarray, rtol: float, what: str) -> None:
    """One signal of two series: the same dtype; floats to ``rtol`` of ``y``'s scale, the rest equal."""
    assert x.dtype == y.dtype, what
    if x.dtype.kind == "f":
        scale = max(float(np.max(np.abs(y), initial=0.0)), 1e-300)
        np.testing.assert_allclose(x, y, rtol=rtol, atol=rtol * scale, err_msg=what)
    else:
        np.testing.assert_array_equal(x, y, err_msg=what)


def _same_series(a: ManoeuvreResult, b: ManoeuvreResult, rtol: float) -> None:
    """Two results with the same samples, end and KPIs, floats to ``rtol``."""
    assert a.ended_by == b.ended_by
    sa, sb = a.series, b.series
    np.testing.assert_array_equal(sa.time_s, sb.time_s)
    for group in ("plant", "controller"):
        ga, gb = getattr(sa, group), getattr(sb, group)
        for name in ga._fields:
            _close(getattr(ga, name), getattr(gb, name), rtol, f"{group}.{name}")
    assert a.kpis.keys() == b.kpis.keys()
    for k in a.kpis:
        np.testing.assert_allclose(a.kpis[k], b.kpis[k], rtol=max(rtol, 1e-9), err_msg=k)


@pytest.mark.parametrize("ship_file", ["frigate.toml", "frigate_gt.toml"])
@pytest.mark.parametrize("adaptive", [False, True])
@pytest.mark.parametrize("kind", ["crash-stop", "slam-start"])
def test_compiled_run_gives_the_reference_run_to_rounding(ship_file: str, adaptive: bool, kind: str) -> None:
    ship = load_ship(SHIPS / ship_file)
    automation = ship.automation.model_copy(update={"adaptive": adaptive})
    m = crash_stop(max_duration_s=30.0) if kind == "crash-stop" else slam_start(max_duration_s=30.0)
    (fast,) = run_manoeuvres([ship.plant], [automation], [m], compiled=True)
    (slow,) = run_manoeuvres([ship.plant], [automation], [m], compiled=False)
    # The kernels do the reference's arithmetic in the same order; only libm's exp, sin, cos and
    # atan may round differently from numpy's, by an ulp, and a 30 s run carries that to ~1e-9.
    _same_series(fast, slow, rtol=1e-7)


def test_a_batch_gives_each_variant_exactly_what_it_gives_alone() -> None:
    ship = load_ship()
    batch = PARALLEL_FROM_BATCH + 2  # stepped on threads
    thresholds = np.linspace(60.0, 200.0, batch)
    automations = [
        ship.automation.model_copy(
            update={"adaptive": k % 2 == 0, "crash_stop": ship.automation.crash_stop.model_copy(update={"threshold_rpm": float(t)})}
        )
        for k, t in enumerate(thresholds)
    ]
    m = crash_stop(max_duration_s=25.0)
    together = run_manoeuvres([ship.plant] * batch, automations, [m] * batch)
    for k in (0, 3, batch - 1):
        (alone,) = run_manoeuvres([ship.plant], [automations[k]], [m])
        _same_series(together[k], alone, rtol=0.0)


def test_every_plant_step_is_recorded_as_the_reference_records_it() -> None:
    ship = load_ship()
    m = crash_stop(max_duration_s=3.0)
    (fast,) = run_manoeuvres([ship.plant], [ship.automation], [m], sample_interval_s=ship.plant.step)
    (slow,) = run_manoeuvres([ship.plant], [ship.automation], [m], sample_interval_s=ship.plant.step, compiled=False)
    assert fast.series.time_s.size == slow.series.time_s.size > 250
    _same_series(fast, slow, rtol=1e-9)


class _StopAt:
    """A caller's criterion: every variant decided at a given time."""

    def __init__(self, at_s: float) -> None:
        self.at_s = at_s

    def update(self, time_s: float, lever_pct: np.ndarray, plant: object, controller: object) -> np.ndarray:
        """True for every variant from ``at_s`` on."""
        return np.full(lever_pct.shape, time_s >= self.at_s)


def test_a_callers_stop_criterion_ends_the_compiled_run_where_it_ends_the_reference() -> None:
    ship = load_ship()
    m = crash_stop(max_duration_s=30.0)
    (fast,) = run_manoeuvres([ship.plant], [ship.automation], [m], stop=lambda refs: _StopAt(4.0))
    (slow,) = run_manoeuvres([ship.plant], [ship.automation], [m], stop=lambda refs: _StopAt(4.0), compiled=False)
    assert fast.ended_by == "decided"
    assert fast.series.time_s[-1] == pytest.approx(4.0)
    _same_series(fast, slow, rtol=1e-9)


class _StopWhenRamped:
    """A caller's criterion on the controller's sample: decided once the port speed lever has ramped through zero."""

    def update(self, time_s: float, lever_pct: np.ndarray, plant: object, controller: object) -> np.ndarray:
        """True where the ramped speed lever (%) of port is at or below zero."""
        return np.asarray(controller.lever_speed_ramped)[:, 0] <= 0.0  # type: ignore[attr-defined]


def test_a_callers_criterion_reads_the_controllers_sample_of_the_cycle_in_the_compiled_run_as_in_the_reference() -> None:
    ship = load_ship()
    m = crash_stop(max_duration_s=30.0)
    (fast,) = run_manoeuvres([ship.plant], [ship.automation], [m], stop=lambda refs: _StopWhenRamped())
    (slow,) = run_manoeuvres([ship.plant], [ship.automation], [m], stop=lambda refs: _StopWhenRamped(), compiled=False)
    assert fast.ended_by == slow.ended_by == "decided"
    assert fast.series.time_s[-1] == slow.series.time_s[-1] > 1.0  # the lever ramps down from full ahead over seconds
    _same_series(fast, slow, rtol=1e-9)


def _same_samples(a: TimeSeries, b: TimeSeries, rtol: float) -> None:
    """Two series with the same times, ends and dtypes, floats to ``rtol``."""
    np.testing.assert_array_equal(a.time_s, b.time_s)
    np.testing.assert_array_equal(a.end_index, b.end_index)
    names = ("lever_pct", "mode", *(f"plant.{f}" for f in a.plant._fields), *(f"controller.{f}" for f in a.controller._fields))
    for what, x, y in zip(names, (a.lever_pct, a.mode, *a.plant, *a.controller), (b.lever_pct, b.mode, *b.plant, *b.controller), strict=True):
        assert x.shape == y.shape, what
        _close(x, y, rtol, what)


def test_the_records_cut_each_variant_as_the_reference_series_does_and_hold_the_last_sample_after_its_end() -> None:
    ship = load_ship()
    ms = [crash_stop(max_duration_s=d) for d in (3.0, 6.0, 1.5)]
    fast_system, program, end, _ = prepare([ship.plant] * 3, [ship.automation] * 3, ms)
    slow_system, _, slow_end, _ = prepare([ship.plant] * 3, [ship.automation] * 3, ms)
    records = run_compiled(fast_system, program, 6.0, end=end)
    reference = run(slow_system, program, 6.0, slow_end)
    whole = records.batch()
    assert list(whole.end_index) == [60, 120, 30]
    for b in range(3):
        _same_samples(records.variant(b), reference.variant(b), rtol=1e-9)
        _same_samples(records.variant(b, copy=False), whole.variant(b), rtol=0.0)
        last = int(whole.end_index[b])
        np.testing.assert_array_equal(whole.plant.thrust[last:, b], np.broadcast_to(whole.plant.thrust[last, b], whole.plant.thrust[last:, b].shape))


def test_the_system_is_left_where_the_compiled_run_stopped() -> None:
    ship = load_ship()
    m = crash_stop(max_duration_s=5.0)
    fast_system, program, _, _ = prepare([ship.plant], [ship.automation], [m])
    slow_system, _, _, _ = prepare([ship.plant], [ship.automation], [m])
    run_compiled(fast_system, program, 5.0)
    run(slow_system, program, 5.0)
    assert fast_system.plant_steps == slow_system.plant_steps
    for system in (fast_system, slow_system):  # both go on with the reference step
        system.cycle(np.array([-100.0]), np.array([0.0]), np.array([0.0]))
    np.testing.assert_allclose(_floats(fast_system.states[0]), _floats(slow_system.states[0]), rtol=1e-9, atol=1e-12)
    fast_ctrl, slow_ctrl = (_floats(list_get(s.controller.kernel_data[0], 0)) for s in (fast_system, slow_system))
    np.testing.assert_allclose(fast_ctrl, slow_ctrl, rtol=1e-9, atol=1e-12)


def _floats(state: tuple) -> list[float]:
    """Every number of a nested NamedTuple state, in order."""
    out: list[float] = []
    for x in state:
        out.extend(_floats(x) if isinstance(x, tuple) else [float(x)])
    return out


def test_the_plant_and_the_controller_agree_on_the_measurement_layout() -> None:
    ship = load_ship()
    params = P.plant_params(ship.plant)
    plant = P.Plant([params], [P.initial_state(params, 2.0, 1.0, float("nan"))])
    row = plant.measure()[0]
    out = plant.step(P.PlantInputs(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1)))
    plant_names = ("shaft_speed", "pitch_ratio", "engine_torque", "shaft_torque", "engine_speed")
    assert ShaftMeasurements._fields == ("shaft_speed", "pitch", "engine_torque", "shaft_torque", "engine_speed")
    for j, name in enumerate(plant_names):  # the controller reads field j of a row at slots 2 j, 2 j + 1
        np.testing.assert_array_equal(row[2 * j : 2 * j + 2], getattr(out, name)[0], err_msg=name)
    assert P.MEAS_SIZE == ctrl.MEAS_SIZE


def test_the_compiled_run_refuses_a_controller_it_has_no_kernel_for() -> None:
    ship = load_ship()
    system, program, _, _ = prepare([ship.plant], [ship.automation], [crash_stop(max_duration_s=1.0)])
    system.controller = object()  # type: ignore[assignment]
    with pytest.raises(TypeError, match="ShipController"):
        run_compiled(system, program, 1.0)


def test_variants_ending_at_different_times_give_in_a_batch_what_they_give_alone() -> None:
    ship = load_ship()
    gt = load_ship(SHIPS / "frigate_gt.toml")
    plants = [ship.plant] * 5 + [gt.plant] * 4
    automations = [ship.automation] * 5 + [gt.automation] * 4
    ms = [crash_stop(max_duration_s=d) for d in (4.0, 9.0, 2.0, 14.0, 7.0)]
    ms += [slam_start(max_duration_s=d) for d in (3.0, 12.0, 6.0, 1.0)]
    together = run_manoeuvres(plants, automations, ms)
    assert len({r.series.time_s[-1] for r in together}) == len(ms)  # each cut at its own end
    for k in range(len(ms)):
        (alone,) = run_manoeuvres([plants[k]], [automations[k]], [ms[k]])
        _same_series(together[k], alone, rtol=0.0)
        assert together[k].ended_by == "duration"


def test_the_manoeuvres_end_in_the_kernel_ends_each_run_where_the_python_criterion_does() -> None:
    ship = load_ship()
    batch = PARALLEL_FROM_BATCH
    automations = [ship.automation.model_copy(update={"adaptive": k % 2 == 0}) for k in range(batch)]
    ms = [crash_stop(max_duration_s=150.0)] * (batch - 2) + [slam_start(max_duration_s=400.0, from_lever_pct=60.0)] * 2
    kernel_end = run_manoeuvres([ship.plant] * batch, automations, ms)
    python_end = run_manoeuvres([ship.plant] * batch, automations, ms, stop=lambda refs: _StopAt(1e9))
    assert {"at rest", "steady"} <= {r.ended_by for r in kernel_end}
    for a, b in zip(kernel_end, python_end, strict=True):
        _same_series(a, b, rtol=0.0)


def test_progress_is_reported_in_simulated_time_as_the_reference_reports_it() -> None:
    ship = load_ship()
    m = crash_stop(max_duration_s=12.0)
    seen: dict[bool, list[float]] = {True: [], False: []}
    for compiled in (True, False):
        run_manoeuvres([ship.plant], [ship.automation], [m], progress=seen[compiled].append, compiled=compiled)
    assert seen[True] == seen[False]
    assert seen[True][:3] == [0.0, 1.0, 2.0]


def test_a_stop_criterion_in_python_and_one_in_the_kernel_cannot_both_be_given() -> None:
    ship = load_ship()
    system, program, end, _ = prepare([ship.plant], [ship.automation], [crash_stop(max_duration_s=1.0)])
    with pytest.raises(ValueError, match="not both"):
        run_compiled(system, program, 1.0, stop=end, end=end)


def test_a_batch_larger_than_the_record_budget_runs_in_parts_and_gives_what_it_gives_whole(monkeypatch) -> None:
    from offline import manoeuvres as M

    ship = load_ship()
    automations = [
        ship.automation.model_copy(
            update={"adaptive": k % 2 == 0, "crash_stop": ship.automation.crash_stop.model_copy(update={"threshold_rpm": t})}
        )
        for k, t in enumerate((90.0, 110.0, 125.0, 140.0, 160.0))
    ]
    m = crash_stop(max_duration_s=20.0)
    whole = run_manoeuvres([ship.plant] * 5, automations, [m] * 5)
    per_ship = M._ships_per_part(automations, [m], None)
    monkeypatch.setattr(M, "RECORD_BUDGET_BYTES", M.RECORD_BUDGET_BYTES * 2 // per_ship)  # two ships a part
    assert M._ships_per_part(automations, [m], None) == 2
    prepared: list[int] = []
    real_prepare = M.prepare
    monkeypatch.setattr(M, "prepare", lambda plants, *rest: prepared.append(len(plants)) or real_prepare(plants, *rest))
    reached: list[float] = []
    parts = run_manoeuvres([ship.plant] * 5, automations, [m] * 5, progress=reached.append)
    assert prepared == [2, 2, 1]  # three batches, one after the other
    for a, b in zip(whole, parts, strict=True):
        _same_series(a, b, rtol=0.0)  # the KPIs too
    assert reached == sorted(reached) and reached[-1] <= 20.0  # one run's progress over the three parts
    # each result holds arrays of its own, not views of its batch's record, which can then go
    speeds = [r.series.plant.shaft_speed for r in parts]
    assert not any(np.shares_memory(a, b) for i, a in enumerate(speeds) for b in speeds[i + 1 :])
    # what a caller keeps of each result is made in each part, with the ship's index in the whole batch
    summary = lambda b, r: (b, r.logic, r.series.plant.shaft_speed[-1].tolist())  # noqa: E731
    kept = run_manoeuvres([ship.plant] * 5, automations, [m] * 5, keep=summary)
    assert prepared == [2, 2, 1] * 2
    assert kept == [summary(b, r) for b, r in enumerate(whole)]
    # a result kept whole is copied out of its part's record; the others were looked at in place
    mixed = run_manoeuvres([ship.plant] * 5, automations, [m] * 5, keep=lambda b, r: r if b % 2 == 0 else summary(b, r))
    kept_whole = mixed[::2]
    assert mixed[1::2] == [summary(b, r) for b, r in enumerate(whole) if b % 2 == 1]
    for a, b in zip(whole[::2], kept_whole, strict=True):
        _same_series(a, b, rtol=0.0)
    speeds = [r.series.plant.shaft_speed for r in kept_whole]
    # arrays of their own, or views of the variant's own rows (a row a sample), not of the batch's record
    assert all(s.base is None or s.base.size == s.shape[0] * P.OUT_SIZE for s in speeds)
    assert not any(np.shares_memory(a, b) for i, a in enumerate(speeds) for b in speeds[i + 1 :])
