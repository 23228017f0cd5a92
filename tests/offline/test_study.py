"""`hil-bench study`: the crash-stop loads and governor saturation KPIs, the variants, the compromise, the files."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_equal

from hil_bench.cli import main
from runtime.errors import UserError
from offline.kpi import CRASH_STOP_KPIS, SLAM_START_KPIS, EngineTrip, Limits, crash_stop_kpis, engine_limit_time
from offline.findings import _adaptive, _signal_unrest, findings
from offline.report import _standard_against_compromise
from offline.manoeuvres import ManoeuvreResult
from offline.robustness import perturbed_plant
from offline.shipfile import load_ship
from offline.study import (
    CRASH_STOP_STUDY,
    SLAM_START_STUDY,
    TORQUE_SLACK_PCT,
    STANDARD_LIMIT_KEY,
    DesignLimits,
    choose_compromise,
    extra_kpis,
    is_feasible,
    limit_time,
    parse_values,
    run_variants,
    study_run,
    study_variants,
    violation,
)
from offline.study_plots import STUDY_FIGURES
from server_controller.config import parameter_count, set_by_dotted_name

LIMITS = Limits(engine_torque=1000.0, thrust_bearing=500.0, length=100.0)
PREFIX = ["variant", "logic", "param_name", "param_value"]


# ------------------------------------------------------------------ crash-stop KPIs


def _crash(thrust, torque, speed, q_prop):
    t = np.arange(len(thrust), dtype=float)
    u = np.r_[np.linspace(5.0, 0.1, len(t) - 1), -0.01]
    x = np.cumsum(u)
    col = lambda a: np.asarray(a, dtype=float)[:, None]  # noqa: E731
    return crash_stop_kpis(t, u, x, col(torque), col(thrust), col(speed), LIMITS, col(q_prop))


def test_crash_stop_peak_thrust_is_the_astern_thrust_not_the_full_ahead_thrust_it_starts_from():
    k = _crash(thrust=[450.0, 100.0, -300.0, -200.0], torque=[0.0] * 4, speed=[1.0] * 4, q_prop=[1.0, -1.0, 1.0, 1.0])
    assert_allclose(k["peak_thrust_pct"], 100.0 * 300.0 / 500.0)


def test_crash_stop_engine_torque_and_shaft_speed_count_from_the_first_windmilling_sample():
    k = _crash(
        thrust=[0.0] * 5, torque=[950.0, 400.0, -50.0, 700.0, 300.0], speed=[2.9, 2.5, 2.0, 2.2, 2.1],
        q_prop=[8e4, 1e4, -1e3, 5e3, 5e3],
    )
    assert_allclose(k["peak_engine_torque_pct"], 70.0)
    assert_allclose(k["max_shaft_speed_rpm"], 60.0 * 2.2)


def test_a_propeller_that_never_windmills_counts_its_whole_record():
    k = _crash(thrust=[0.0] * 3, torque=[950.0, 400.0, 100.0], speed=[2.9, 2.5, 2.0], q_prop=[8e4, 1e4, 1e3])
    assert_allclose(k["peak_engine_torque_pct"], 95.0)
    assert_allclose(k["max_shaft_speed_rpm"], 60.0 * 2.9)


@given(flags=st.lists(st.booleans(), min_size=1, max_size=200), dt=st.sampled_from([0.01, 0.05, 0.25]))
@settings(max_examples=100, deadline=None)
def test_governor_limit_time_is_the_flagged_time_and_its_longest_run(flags, dt):
    t = dt * np.arange(len(flags))
    on = np.array(flags)
    total, longest = engine_limit_time(t, np.stack([on, np.zeros_like(on)], axis=1))
    counted = on[:-1]  # the last sample counts for no interval
    assert_allclose(total, dt * counted.sum(), atol=1e-9)
    runs = [len(m.group()) for m in re.finditer("1+", "".join("1" if f else "0" for f in counted))]
    assert_allclose(longest, dt * max(runs, default=0), atol=1e-9)
    assert longest <= total + 1e-12


# ------------------------------------------------------------- variants and limits


@pytest.fixture(scope="module")
def ship():
    return load_ship()


def test_values_are_read_sorted_and_checked():
    assert parse_values("2, 1,1.5", SLAM_START_STUDY) == (1.0, 1.5, 2.0)
    for bad in ("", "1,,2", "1,x", "1,-2", "nan", "1,1"):
        with pytest.raises(UserError):
            parse_values(bad, SLAM_START_STUDY)


def test_the_standard_scheme_comes_first_then_the_adaptive_logic_at_each_value(ship):
    variants = study_variants(ship.automation, CRASH_STOP_STUDY, [125.0, 105.0])
    assert [v.logic for v in variants] == ["standard", "adaptive", "adaptive"]
    assert not variants[0].automation.adaptive and variants[0].param_value is None
    assert [v.automation.crash_stop.threshold_rpm for v in variants[1:]] == [105.0, 125.0]
    assert all(v.automation.adaptive for v in variants[1:])


def test_a_value_the_automation_rejects_is_a_user_error(ship):
    with pytest.raises(UserError, match="delta_rpm"):
        study_variants(ship.automation, SLAM_START_STUDY, [0.0])


def _kpis(torque=90.0, thrust=80.0, stretch=0.0):
    return {"peak_engine_torque_pct": torque, "peak_thrust_pct": thrust, "longest_engine_limit_s": stretch}


def test_the_design_limits_admit_a_capped_torque_and_a_stretch_up_to_the_tolerance():
    limits = DesignLimits()
    assert is_feasible(_kpis(torque=100.0 + TORQUE_SLACK_PCT / 2), limits)
    assert not is_feasible(_kpis(torque=100.0 + 2 * TORQUE_SLACK_PCT), limits)
    assert is_feasible(_kpis(stretch=limits.max_limit_stretch_s), limits)
    assert not is_feasible(_kpis(stretch=limits.max_limit_stretch_s + 0.05), limits)
    assert not is_feasible(_kpis(thrust=100.5), limits)


def test_a_long_saturation_is_within_the_limits_at_most_half_the_standard_schemes_time():
    limits = DesignLimits()
    long = _kpis(stretch=40.0) | {"time_on_engine_limit_s": 45.0}
    assert not is_feasible(long, limits)  # no standard scheme to compare with: the stretch alone decides
    assert is_feasible(long | {STANDARD_LIMIT_KEY: 90.0}, limits)
    assert violation(long | {STANDARD_LIMIT_KEY: 90.0}, limits) == 0.0
    assert not is_feasible(long | {STANDARD_LIMIT_KEY: 89.0}, limits)
    assert violation(long | {STANDARD_LIMIT_KEY: 89.0}, limits) == pytest.approx((45.0 - 44.5) / 44.5)
    assert not is_feasible(long | {STANDARD_LIMIT_KEY: math.nan}, limits)


def test_on_the_reference_ship_the_slam_start_compromise_keeps_pace_with_half_the_standard_schemes_saturation(ship):
    run = study_run(ship, SLAM_START_STUDY)
    std, best = run.rows[0], run.rows[run.compromise]
    assert std["logic"] == "standard" and best["logic"] == "adaptive"
    assert best["time_to_95pct_speed_s"] <= 1.15 * std["time_to_95pct_speed_s"]
    assert best["time_on_engine_limit_s"] < 0.5 * std["time_on_engine_limit_s"]
    held = {f.claim: f.holds for f in findings(run)}
    assert all(held.values()), held
    assert any("freezes" in claim for claim in held)


def test_on_the_reference_ship_the_idle_switch_toggles_a_few_times_a_minute_at_most_for_every_threshold(ship):
    # The bound on the idle switch (no event flood): at most 5 toggles a minute before
    # phi_0 at every threshold of the study, and it did act; the hysteresis is what holds it
    # (with none the switch toggles 6-72 times a minute over the same thresholds, with 10 rpm up
    # to 13).
    run = study_run(ship, CRASH_STOP_STUDY)
    unrest = [_signal_unrest(run.results[i]) for i in _adaptive(run)]
    assert len(unrest) >= 3
    for before, switches, after in unrest:
        assert 0.0 < switches <= 5.0, unrest
        assert math.isfinite(before) and math.isfinite(after)
    bare = study_run(dataclasses.replace(ship, automation=set_by_dotted_name(ship.automation, "crash_stop.idle_band_rpm", 0.0)),
                     CRASH_STOP_STUDY)
    assert max(_signal_unrest(bare.results[i])[1] for i in _adaptive(bare)) > 5.0


def _row(value, objective, feasible, logic="adaptive"):
    return {"logic": logic, "param_value": value, "time_to_95pct_speed_s": objective, "feasible": feasible}


def test_the_compromise_is_the_best_objective_within_the_limits():
    rows = [
        _row("", 90.0, False, "standard"), _row(1.0, 190.0, True), _row(1.1, 175.0, True), _row(1.5, 130.0, False),
        _row(0.5, math.nan, True),
    ]
    assert choose_compromise(rows, SLAM_START_STUDY) == 2
    assert choose_compromise([rows[0], rows[3], rows[4]], SLAM_START_STUDY) is None


# ------------------------------------------------------------------- the command


def _cli(args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(args)
    return rc, out.getvalue(), err.getvalue()


_RUNS = {
    "slam-start": ["--values", "2,1", "--duration", "4"],
    "crash-stop": ["--values", "125,110", "--duration", "4", "--monte-carlo", "2"],
}


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """Both studies from the command line, short runs (the machinery, not the findings)."""
    done = {}
    for kind, args in _RUNS.items():
        out = tmp_path_factory.mktemp(kind)
        done[kind] = (*_cli(["study", kind, *args, "--out", str(out)]), out)
    return done


def _read(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    with path.open() as f:
        header = next(csv.reader(f))
    return header, rows


@pytest.mark.parametrize("kind, kpis, values", [
    ("slam-start", SLAM_START_KPIS, ["1", "2"]), ("crash-stop", CRASH_STOP_KPIS, ["110", "125"]),
])
def test_kpis_csv_has_one_row_per_variant_with_the_documented_columns(studies, kind, kpis, values):
    rc, _, _, out = studies[kind]
    assert rc == 0
    header, rows = _read(out / "kpis.csv")
    assert header[:4] == PREFIX
    assert header[4 : 4 + len(kpis)] == list(kpis)
    assert header[-1] == "feasible"
    assert [r["variant"] for r in rows][0] == "standard"
    assert rows[0]["logic"] == "standard" and rows[0]["param_name"] == rows[0]["param_value"] == ""
    spec = SLAM_START_STUDY if kind == "slam-start" else CRASH_STOP_STUDY
    assert [r["param_value"] for r in rows[1:]] == values  # the --values override, ascending
    assert {r["param_name"] for r in rows[1:]} == {spec.param_name}
    assert {r["logic"] for r in rows[1:]} == {"adaptive"}
    assert {r["feasible"] for r in rows} <= {"true", "false"}


@pytest.mark.parametrize("kind", ["slam-start", "crash-stop"])
def test_report_md_holds_the_kpi_table_the_compromise_the_findings_and_every_figure_inline(studies, kind):
    _, _, _, out = studies[kind]
    text = (out / "report.md").read_text()
    for section in ("## KPIs", "## Engine trips", "## The compromise", "## The paper's findings on this ship",
                    "## Figures", "## Parameters to tune"):
        assert section in text, section
    assert "No engine tripped in any variant." in text  # runs of 4 s: no engine reaches its trip
    inline = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    for name, _ in STUDY_FIGURES[kind]:
        assert name in inline, name
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    for target in inline:
        assert (out / target).is_file(), target
    _, rows = _read(out / "kpis.csv")
    for r in rows:
        assert r["variant"] in text


def test_the_parameter_count_in_the_report_is_counted_from_the_configuration(studies, ship):
    text = (studies["slam-start"][3] / "report.md").read_text()
    pc = parameter_count(ship.automation)
    assert pc.standard == pc.combinator_points + pc.ramp_slopes + pc.pid_gains
    assert f"| **total to tune for emergency manoeuvres** | **{pc.standard}** | **{pc.adaptive}** |" in text
    assert f"{100 * pc.reduction:.1f} % fewer" in text


def test_a_monte_carlo_study_reports_percentiles_and_a_figure(studies):
    _, _, _, out = studies["crash-stop"]
    text = (out / "report.md").read_text()
    assert "## Robustness (Monte Carlo)" in text
    assert "default_rng(2017)" in text
    assert (out / "monte_carlo.png").read_bytes()[:4] == b"\x89PNG"
    assert "monte_carlo.png" in text


def test_the_same_seed_gives_the_same_monte_carlo_kpis(ship):
    runs = [study_run(ship, CRASH_STOP_STUDY, [120.0], monte_carlo=2, seed=7, max_duration_s=1.0) for _ in range(2)]
    a, b = (r.monte_carlo for r in runs)
    assert a.perturbations == b.perturbations
    assert_equal(a.kpis, b.kpis)  # NaN (not reached) equal to NaN
    other = study_run(ship, CRASH_STOP_STUDY, [120.0], monte_carlo=2, seed=8, max_duration_s=1.0).monte_carlo
    assert other.perturbations != a.perturbations


@pytest.mark.parametrize(
    "args, named",
    [
        (["study", "slam-start", "--values", "1,zwei"], "'zwei' is not a number"),
        (["study", "crash-stop", "--values", ""], "--values"),
        (["study", "crash-stop", "--values", "110,110"], "once"),
        (["study", "slam-start", "--values", "0"], "positive"),
        (["study", "slam-start", "--duration", "-1"], "--duration"),
    ],
)
def test_a_mistake_is_one_line_and_exit_2_before_anything_is_written(tmp_path, args, named):
    out = tmp_path / "never"
    rc, stdout, stderr = _cli([*args, "--out", str(out)])
    assert rc == 2
    assert stdout == ""
    assert len(stderr.strip().splitlines()) == 1
    assert named in stderr
    assert not out.exists()


def test_the_help_text_names_the_studies_defaults_and_the_seed():
    from hil_bench import cli_offline
    from offline.robustness import DEFAULT_SEED
    from offline.study import STUDIES

    for kind, spec in STUDIES.items():
        assert parse_values(cli_offline._STUDY_VALUES[kind].split(" ")[0], spec) == spec.defaults
    assert cli_offline._DEFAULT_SEED == DEFAULT_SEED


def test_report_says_when_the_standard_crash_stop_beats_the_compromise_without_a_trip():
    std = {"stopping_distance_m": 470.0}
    rows = ({"stopping_distance_m": 470.0}, {"stopping_distance_m": 640.0, "stopping_distance_lengths": 5.0})
    variants = (SimpleNamespace(logic="standard"), SimpleNamespace(logic="adaptive"))
    clean = SimpleNamespace(compromise=1, rows=rows, variants=variants, results=(SimpleNamespace(trips=()),) * 2)
    assert "does not show on this ship" in _standard_against_compromise(clean, std)
    trip = EngineTrip("port", 18.0, "overspeed", 116.0)
    tripped = SimpleNamespace(compromise=1, rows=rows, variants=variants,
                              results=(SimpleNamespace(trips=(trip,)), SimpleNamespace(trips=())))
    assert _standard_against_compromise(tripped, std) == ""
    assert _standard_against_compromise(clean, {"stopping_distance_m": 700.0}) == ""
    assert _standard_against_compromise(SimpleNamespace(compromise=None), std) == ""


def test_a_sweep_figures_legend_sits_beside_its_axes_where_it_hides_no_curve(tmp_path):
    import matplotlib.pyplot as plt

    from offline import study_plots

    fig, ax = plt.subplots(figsize=(9.0, 5.0))
    for k in range(6):  # curves into every corner
        ax.plot([0, 100], [100 - 20 * k, 20 * k], label=f"variant {k}")
    legend_box, axes_box = {}, {}
    real = plt.Figure.savefig

    def keep(figure, *args, **kwargs):
        legend_box["x0"] = ax.get_legend().get_window_extent().x0
        axes_box["x1"] = ax.get_window_extent().x1
        return real(figure, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(plt.Figure, "savefig", keep)
        study_plots._save(fig, ax, tmp_path / "fig.png")
    assert legend_box["x0"] > axes_box["x1"]


def test_a_monte_carlo_keeps_of_each_sampled_ship_what_its_whole_run_gives(ship):
    run = study_run(ship, CRASH_STOP_STUDY, [120.0], monte_carlo=2, seed=7, max_duration_s=20.0)
    mc = run.monte_carlo
    plants = [perturbed_plant(ship.plant, p) for p in mc.perturbations for _ in run.variants]
    autos = [v.automation for _ in mc.perturbations for v in run.variants]
    whole = run_variants(plants, autos, CRASH_STOP_STUDY, 20.0)  # the same ships, every record kept
    for i in range(len(mc.perturbations)):
        standard = whole[2 * i]
        for v in range(len(run.variants)):
            r = whole[2 * i + v]
            assert_equal(mc.kpis[v][i], dict(r.kpis) | extra_kpis(r) | {STANDARD_LIMIT_KEY: limit_time(standard)})
            assert mc.ends_on_limit[v][i] is bool(r.series.plant.governor_limit[-1].any())
    assert all(isinstance(r, ManoeuvreResult) for r in run.results)  # the ship as designed: its records, for the figures
