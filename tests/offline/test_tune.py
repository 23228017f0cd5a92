"""`hil-bench tune`: the bracketing search, its early decisions, and the command's files and mistakes."""

from __future__ import annotations

import contextlib
import io
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from hil_bench.cli import main
from offline.kpi import engine_limit_time
from offline.manoeuvres import References
from offline.shipfile import load_ship
from offline.study import CRASH_STOP_STUDY, SLAM_START_STUDY, DesignLimits, is_feasible, objective_value, run_variants
from offline.study import kpi_row, study_variants
from offline.tune import BEATEN, OUTSIDE, WITHIN, DecidedStop, Evaluation, bracketing_search, next_candidates, tune
from server_controller.adaptive import LOGIC_SLAM_START, LOGIC_STANDARD

GRID = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0)
BOUNDS = (0.25, 20.0)


def _search(objective, feasible_below, grid=GRID, rounds=2, per_round=10):
    """The search on a synthetic problem: KPIs {"obj": objective(x)}, feasible for x <= feasible_below."""
    calls = []

    def evaluate(values, best):
        calls.append((list(values), best))
        return [{"obj": objective(x), "x": x} for x in values]

    def score(k):
        ok = k["x"] <= feasible_below
        return ok, k["obj"], max(k["x"] - feasible_below, 0.0)

    return bracketing_search(evaluate, score, grid, BOUNDS, rounds, per_round), calls


@given(limit=st.floats(0.3, 15.0), rounds=st.integers(1, 4))
@settings(max_examples=60, deadline=None)
def test_the_search_is_never_worse_than_the_best_feasible_grid_point(limit, rounds):
    result, _ = _search(lambda x: 100.0 / x, limit, rounds=rounds)
    feasible_grid = [100.0 / g for g in GRID if g <= limit]
    if feasible_grid:
        assert result.best.feasible
        assert result.best.objective <= min(feasible_grid)
    assert result.best == min(result.evaluations, key=Evaluation.rank)


@given(limit=st.floats(0.8, 9.0))
@settings(max_examples=60, deadline=None)
def test_an_objective_that_improves_towards_a_limit_is_found_within_an_eighth_of_the_grid_step(limit):
    result, _ = _search(lambda x: 100.0 / x, limit, rounds=2, per_round=10)
    below = max(g for g in GRID if g <= limit)
    above = min(g for g in GRID if g > limit)
    # Two thirds of ten candidates (7) go to the side of the limit: 8 intervals there.
    assert 0.0 <= limit - result.best.value <= (above - below) / 8 + 1e-9


@given(a=st.floats(0.6, 9.0))
@settings(max_examples=60, deadline=None)
def test_an_interior_optimum_is_bracketed_and_refined(a):
    result, _ = _search(lambda x: (x - a) ** 2, math.inf, rounds=3, per_round=6)
    below = max(g for g in GRID if g <= a)
    above = min(g for g in GRID if g > a)
    # Round 2 puts three points on each side of the nearest grid point: spacing a quarter of a step.
    assert abs(result.best.value - a) <= (above - below) / 8 + 1e-9


def test_each_round_is_one_batch_told_the_best_so_far():
    result, calls = _search(lambda x: 100.0 / x, 1.2, rounds=3, per_round=4)
    assert [len(v) for v, _ in calls] == [len(GRID), 4, 4]
    assert calls[0][1] is None
    assert calls[1][1] == min((e for e in result.evaluations if e.round == 1), key=Evaluation.rank)
    assert calls[1][1].value == 1.0
    assert all(e.round <= 3 for e in result.evaluations)


def test_with_nothing_feasible_the_least_violation_is_returned_as_infeasible():
    result, _ = _search(lambda x: 100.0 / x, 0.1)
    assert not result.best.feasible
    assert result.best.value == min(e.value for e in result.evaluations)


def _evaluation(value, feasible, objective):
    return Evaluation(value, 1, {}, feasible, objective, 0.0 if feasible else 1.0)


def test_refinements_lie_strictly_about_the_incumbent_mostly_towards_the_limit():
    done = [_evaluation(1.0, True, 5.0), _evaluation(2.0, True, 3.0), _evaluation(3.0, False, 1.0)]
    new = next_candidates(done, (0.5, 10.0), 6, 1e-3)
    assert len(new) == 6
    assert all(1.0 < x < 3.0 and x != 2.0 for x in new)
    assert sum(x > 2.0 for x in new) == 4


def test_a_beaten_neighbour_does_not_draw_the_refinements_as_a_limit_does():
    beaten = Evaluation(1.0, 1, {}, False, math.inf, 0.0)
    done = [beaten, _evaluation(2.0, True, 3.0), _evaluation(3.0, False, 1.0)]
    new = next_candidates(done, (0.5, 10.0), 6, 1e-3)
    assert sum(x > 2.0 for x in new) == 4


def test_refinements_stop_once_the_bracket_is_below_the_resolution():
    done = [_evaluation(1.0, True, 5.0), _evaluation(1.0005, True, 3.0), _evaluation(1.001, False, 1.0)]
    assert next_candidates(done, (1.0, 1.001), 6, 0.01) == []


# -------------------------------------------------------------- early decisions

_DT = 0.05


def _refs(b=1):
    ones = np.ones(b)
    return References(
        full_ahead_speed=14.0 * ones, full_ahead_shaft_speed=2.9 * ones, design_pitch=1.4 * ones,
        engine_torque_limit=83037.0 * ones, thrust_bearing_limit=700e3 * ones, length=128.0 * ones,
        engine_rated_speed=19.17 * ones,
    )


def _plant(on=False, u=1.0, thrust=1e5, torque=4e4, q_prop=1e5, x=0.0):
    """The plant outputs DecidedStop reads, one variant, both sides alike."""
    two = lambda v: np.full((1, 2), v, dtype=float)  # noqa: E731
    return SimpleNamespace(
        governor_limit=np.full((1, 2), on), thrust=two(thrust), engine_torque=two(torque), propeller_torque=two(q_prop),
        nu=np.array([[u, 0.0, 0.0]]), eta=np.array([[x, 0.0, 0.0]]),
    )


def _ctrl(logic):
    return SimpleNamespace(logic=np.full((1, 2), logic))


@given(flags=st.lists(st.booleans(), min_size=1, max_size=120), tol=st.sampled_from([0.0, 0.05, 0.5, 1.0]))
@settings(max_examples=100, deadline=None)
def test_a_run_decided_outside_for_saturation_is_outside_by_the_kpi_of_its_cut_record(flags, tol):
    stop = DecidedStop(_refs(), "slam-start", DesignLimits(max_limit_stretch_s=tol), math.inf, _DT)
    t = _DT * np.arange(len(flags))
    decided_at = None
    for k, on in enumerate(flags):
        if stop.update(t[k], np.array([100.0]), _plant(on=on), _ctrl(LOGIC_SLAM_START))[0]:
            decided_at = k
            break
    on = np.array(flags)[:, None]
    if decided_at is None:
        assert engine_limit_time(t, on)[1] <= tol + 1e-9
    else:
        assert stop.decision(0) == OUTSIDE
        assert engine_limit_time(t[: decided_at + 1], on[: decided_at + 1])[1] > tol
        assert engine_limit_time(t[:decided_at], on[:decided_at])[1] <= tol + 1e-9


def test_a_long_saturation_is_decided_outside_only_beyond_half_the_standard_schemes_time():
    stop = DecidedStop(_refs(), "slam-start", DesignLimits(), math.inf, _DT, standard_limit_s=20.0)
    go, k = np.array([100.0]), 0
    while not stop.update(k * _DT, go, _plant(on=True), _ctrl(LOGIC_SLAM_START))[0]:
        k += 1
    # On the limit from the first sample: past the 5 s stretch, outside only past half the standard's 20 s.
    assert stop.decision(0) == OUTSIDE
    assert (k - 1) * _DT == pytest.approx(DesignLimits().max_limit_share * 20.0, abs=_DT)
    alone = DecidedStop(_refs(), "slam-start", DesignLimits(max_limit_stretch_s=1.0), math.inf, _DT)
    k = 0
    while not alone.update(k * _DT, go, _plant(on=True), _ctrl(LOGIC_SLAM_START))[0]:
        k += 1
    assert (k - 1) * _DT == pytest.approx(1.0, abs=_DT)  # no standard time known: the stretch alone


def test_a_slam_start_is_decided_within_the_limits_once_at_speed_and_handed_back():
    stop = DecidedStop(_refs(), "slam-start", DesignLimits(), math.inf, _DT)
    go = np.array([100.0])
    assert not stop.update(99.9, go, _plant(u=13.2), _ctrl(LOGIC_STANDARD))[0]  # handed back, below 95 % (13.3 m/s)
    assert not stop.update(100.0, go, _plant(u=13.4), _ctrl(LOGIC_SLAM_START))[0]  # at speed, logic still on
    assert not stop.update(100.05, go, _plant(u=13.4, on=True), _ctrl(LOGIC_STANDARD))[0]  # governor on its limit
    assert stop.update(100.1, go, _plant(u=13.4), _ctrl(LOGIC_STANDARD))[0]
    assert stop.decision(0) == WITHIN


def test_a_candidate_that_cannot_beat_the_best_time_is_decided_beaten():
    stop = DecidedStop(_refs(), "slam-start", DesignLimits(), 100.0, _DT)
    assert not stop.update(100.0, np.array([100.0]), _plant(u=5.0), _ctrl(LOGIC_SLAM_START))[0]
    assert stop.update(100.05, np.array([100.0]), _plant(u=5.0), _ctrl(LOGIC_SLAM_START))[0]
    assert stop.decision(0) == BEATEN


def test_a_crash_stop_counts_astern_thrust_and_only_the_engine_torque_after_windmilling():
    limits = DesignLimits()
    stop = DecidedStop(_refs(), "crash-stop", limits, math.inf, _DT)
    # Full ahead: the ahead thrust and the engine torque above the limit are the state left, not loads.
    assert not stop.update(0.0, np.array([-100.0]), _plant(thrust=9e5, torque=9e4, q_prop=1e5), _ctrl(2))[0]
    assert not stop.update(0.05, np.array([-100.0]), _plant(thrust=-6e5, torque=0.0, q_prop=-1e3), _ctrl(2))[0]
    assert stop.update(0.1, np.array([-100.0]), _plant(thrust=-7.1e5, torque=0.0, q_prop=-1e3), _ctrl(2))[0]
    assert stop.decision(0) == OUTSIDE


# ------------------------------------------------------------- a real search


@pytest.fixture(scope="module")
def ship():
    return load_ship()


def test_early_decisions_pick_the_same_best_as_full_runs_on_the_same_grid(ship):
    grid, spec, limits = (120.0, 125.0, 130.0), CRASH_STOP_STUDY, DesignLimits()
    variants = study_variants(ship.automation, spec, grid, standard=False)
    full = run_variants([ship.plant] * 3, [v.automation for v in variants], spec)
    rows = [kpi_row(spec, v, r, limits) for v, r in zip(variants, full, strict=True)]
    feasible = [r for r in rows if is_feasible(r, limits)]
    assert feasible, "the grid must hold a point within the limits for this test to mean anything"
    best_full = min(feasible, key=lambda r: objective_value(r, spec))
    run = tune(ship, spec, rounds=1, first_round=grid)
    assert run.search.best.feasible
    assert run.search.best.value == best_full["param_value"]
    assert_allclose(run.search.best.objective, objective_value(best_full, spec))
    assert {e.kpis["decision"] for e in run.search.evaluations} <= {WITHIN, OUTSIDE, BEATEN}


# ------------------------------------------------------------------ the CLI


def _cli(args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(args)
    return rc, out.getvalue(), err.getvalue()


def test_tune_writes_tune_json_with_the_result_its_feasibility_and_its_kpis(tmp_path):
    rc, stdout, _ = _cli(["tune", "slam-start", "--values", "1,2", "--rounds", "1", "--duration", "2", "--out", str(tmp_path)])
    assert rc == 0
    record = json.loads((tmp_path / "tune.json").read_text())
    assert record["param_name"] == SLAM_START_STUDY.param_name
    assert record["param_value"] in (1.0, 2.0)
    assert isinstance(record["feasible"], bool)
    for name in ("time_to_95pct_speed_s", "final_speed_kn", "peak_engine_torque_pct", "peak_thrust_pct",
                 "time_on_engine_limit_s", "longest_engine_limit_s"):
        assert name in record
    assert [e["param_value"] for e in record["evaluations"]] == [1.0, 2.0]
    assert (tmp_path / "tune.png").read_bytes()[:4] == b"\x89PNG"
    assert "round 1: 2 candidates" in stdout


@pytest.mark.parametrize(
    "args, named",
    [
        (["tune", "crash-stop", "--values", "110,abc"], "'abc' is not a number"),
        (["tune", "crash-stop", "--values", "110,-5"], "positive"),
        (["tune", "slam-start", "--rounds", "0"], "--rounds"),
        (["tune", "slam-start", "--monte-carlo", "-1"], "--monte-carlo"),
    ],
)
def test_a_mistake_is_one_line_and_exit_2(args, named):
    rc, stdout, stderr = _cli(args)
    assert rc == 2
    assert stdout == ""
    assert len(stderr.strip().splitlines()) == 1
    assert named in stderr


def test_a_beaten_candidate_is_told_from_one_outside_the_limits_in_the_round_line_and_tune_json():
    from offline.tune import _evaluation_record, _round_line

    within = Evaluation(1.0, 1, {"decision": WITHIN}, True, 93.5, 0.0)
    beaten = Evaluation(0.5, 1, {"decision": BEATEN}, False, math.inf, 0.0)
    outside = Evaluation(2.0, 1, {"decision": OUTSIDE}, False, math.inf, 0.002)
    line = _round_line(SLAM_START_STUDY, 1, [within, beaten, outside], within)
    counts = "1 within the limits, 1 beaten (no better than the best, within the limits while run), 1 outside the limits"
    assert f"3 candidates (0.5, 1, 2): {counts}" in line
    assert [_evaluation_record(e)["feasible"] for e in (within, beaten, outside)] == [True, None, False]


def test_the_tune_figure_marks_a_candidate_that_never_reached_the_target_apart(tmp_path):
    import matplotlib.pyplot as plt

    from offline import study_plots

    drawn = {}
    real = plt.Figure.savefig

    def keep(fig, *args, **kwargs):
        drawn["axes"] = fig.axes
        return real(fig, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(plt.Figure, "savefig", keep)
        study_plots.tune_figure([0.5, 1.0, 2.0], [math.inf, 93.5, math.inf], [BEATEN, WITHIN, OUTSIDE], [1, 1, 1], 1.0,
                                SLAM_START_STUDY, tmp_path / "tune.png")
    strip, axes = drawn["axes"]
    assert [t.get_text() for t in strip.get_yticklabels()] == ["not\nreached"]
    plotted = [off for collection in axes.collections for off in collection.get_offsets().tolist()]
    assert plotted == [[1.0, 93.5]]  # on the objective's axis only what reached it: no invented value
