"""Offline manoeuvres and `hil-bench simulate`: end criteria, KPIs, the files, and the user's mistakes."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hil_bench.cli import main
from offline.compiled import run_compiled
from offline.kpi import crash_stop_load_window
from offline.manoeuvres import EndCriteria, crash_stop, prepare, run_manoeuvres, slam_start
from offline.steady_state import steady_states
from offline.shipfile import load_ship
from server_controller.config import set_by_dotted_name

KN = 1852.0 / 3600.0
SLAM_KPIS = {"time_to_95pct_speed_s", "final_speed_kn", "peak_engine_torque_pct", "peak_thrust_pct", "time_on_engine_limit_s"}
CRASH_KPIS = {
    "stopping_time_s", "stopping_distance_m", "stopping_distance_lengths", "peak_thrust_pct", "peak_engine_torque_pct",
    "max_shaft_speed_rpm",
}
REQUIRED_COLUMNS = ["time_s", "lever_pct", "logic", "ship_speed_kn", "distance_m"] + [
    f"{side}_{name}"
    for side in ("port", "stbd")
    for name in (
        "shaft_speed_rpm", "shaft_speed_setpoint_rpm", "pitch_ratio", "pitch_setpoint_ratio", "thrust_kN",
        "engine_torque_pct", "engine_signal_pct",
    )
]


@pytest.fixture(scope="module")
def ship():
    return load_ship()


@pytest.fixture(scope="module")
def model_report_full_ahead_kn(ship) -> float:
    ss = steady_states(ship)
    return float(ss.ship_speed_kn[ss.lever_pct == 100.0][0])


@pytest.fixture(scope="module")
def runs(ship):
    """Both slam starts and the adaptive crash stop, to their ends, as one batch of three variants."""
    standard = ship.automation.model_copy(update={"adaptive": False})
    adaptive = ship.automation.model_copy(update={"adaptive": True})
    results = run_manoeuvres(
        [ship.plant] * 3, [standard, adaptive, adaptive], [slam_start(), slam_start(), crash_stop()]
    )
    return {"slam-standard": results[0], "slam-adaptive": results[1], "crash-adaptive": results[2]}


@pytest.mark.parametrize("name", ["slam-standard", "slam-adaptive"])
def test_slam_start_ends_steady_within_5_percent_of_model_reports_full_ahead_speed(runs, model_report_full_ahead_kn, name):
    r = runs[name]
    assert r.ended_by == "steady"
    assert abs(r.kpis["final_speed_kn"] / model_report_full_ahead_kn - 1.0) < 0.05
    assert_allclose(r.references.full_ahead_speed[0] / KN, model_report_full_ahead_kn, rtol=1e-3)
    assert 0.0 < r.kpis["time_to_95pct_speed_s"] < r.series.time_s[-1]


@pytest.mark.parametrize("name", ["slam-standard", "slam-adaptive"])
def test_slam_start_ends_the_first_cycle_the_settled_controller_sees_a_steady_speed(runs, name):
    s, crit = runs[name].series, EndCriteria()
    c, u = s.controller, s.plant.nu[:, 0, 0]
    w = round(crit.window_s / 0.05)
    settled = np.all(
        (c.lever_speed_ramped[:, 0] == 100.0) & (c.lever_pitch_ramped[:, 0] == 100.0) & (c.logic[:, 0] == 0), axis=1
    )
    run_length = np.zeros(len(u), dtype=int)
    for k in range(len(u)):
        run_length[k] = run_length[k - 1] + 1 if settled[k] and k else int(settled[k])
    steady = np.zeros(len(u), dtype=bool)
    steady[w:] = (run_length[w:] > w) & (np.abs(u[w:] - u[:-w]) < crit.speed_tolerance_m_s)
    assert np.flatnonzero(steady)[0] == len(u) - 1


def test_crash_stop_brings_the_ship_to_rest_within_15_ship_lengths(runs, ship):
    r = runs["crash-adaptive"]
    u, x = r.series.plant.nu[:, 0, 0], r.series.plant.eta[:, 0, 0]
    assert r.ended_by == "at rest"
    assert u[-1] <= 0.0 < u[-2]
    assert_allclose(r.kpis["stopping_distance_m"], x[-1] - x[0])
    assert_allclose(r.kpis["stopping_distance_lengths"], (x[-1] - x[0]) / ship.plant.hull.length_pp)
    assert r.kpis["stopping_distance_lengths"] < 15.0
    assert_allclose(r.kpis["stopping_time_s"], r.series.time_s[-1])


def test_crash_stop_loads_peak_before_rest_and_fall_in_the_sternway_after_it(ship):
    # The KPIs' window ends at rest: it must hold the peaks, not cut loads still rising there.
    system, program, _, refs = prepare([ship.plant], [ship.automation], [crash_stop(max_duration_s=150.0)])
    s = run_compiled(system, program, 150.0, None, None, None, 1.0, end=None).batch()  # on past rest
    t, u, thrust = s.time_s, s.plant.nu[:, 0, 0], s.plant.thrust[:, 0]
    window = crash_stop_load_window(t, u, s.plant.engine_torque[:, 0], thrust, s.plant.propeller_torque[:, 0])
    assert window["peak_thrust_at_s"] < window["load_window_s"] - 1.0
    assert window["peak_engine_torque_at_s"] < window["load_window_s"] - 1.0
    rest = int(np.argmax(u <= 0.0))
    after = (t > t[rest]) & (t <= t[rest] + 30.0)
    assert np.max(-thrust[after]) < np.max(-thrust[: rest + 1])  # 30 s of sternway add no larger astern thrust


def test_pitch_reduction_acts_where_the_shaft_limit_lies_within_the_engines_reach(ship, runs):
    # The reference shafting's QS_lim (110 % of the full-power torque) lies above what the
    # engine can deliver: the reduction never acts. A lighter shafting (QS_lim 90 % of it) calls
    # for it, and the reduction then holds the shaft torque at its limit.
    for name in ("slam-standard", "slam-adaptive"):
        assert np.all(runs[name].series.controller.pitch_reduction == 0.0)
        assert np.max(runs[name].series.plant.shaft_torque) < ship.automation.limits.shaft_torque_limit_nm
    full_power = ship.automation.limits.engine_torque_limit_nm * ship.automation.speed_regulation.gear_ratio
    limit = 0.9 * full_power * ship.plant.shaftline.gear_efficiency
    light = set_by_dotted_name(ship.automation, "limits.shaft_torque_limit_nm", limit)
    r = run_manoeuvres([ship.plant], [light], [slam_start(max_duration_s=200.0)])[0]
    reduction, torque = r.series.controller.pitch_reduction[:, 0], r.series.plant.shaft_torque[:, 0]
    assert np.max(reduction) > 0.0 and np.all(reduction <= light.pitch_reduction.delta_phi + 1e-12)
    assert np.max(torque) < 1.03 * limit  # held within 3 % of the limit, where the engine would give 109 %


def test_adaptive_crash_stop_keeps_the_windmilling_shaft_below_its_full_ahead_speed(runs):
    r = runs["crash-adaptive"]
    assert r.kpis["max_shaft_speed_rpm"] <= 60.0 * r.references.full_ahead_shaft_speed[0] + 1e-6
    assert not np.any(r.series.plant.overspeed_cutoff)


SHIP_FILES = sorted((Path(__file__).resolve().parents[2] / "ships").glob("*.toml"))


@pytest.mark.parametrize("path", SHIP_FILES, ids=[p.stem for p in SHIP_FILES])
def test_every_ship_file_completes_both_manoeuvres_with_the_adaptive_logic(path):
    ship = load_ship(path)
    ss = steady_states(ship)
    full_ahead_kn = float(ss.ship_speed_kn[ss.lever_pct == 100.0][0])
    slam, crash = run_manoeuvres([ship.plant] * 2, [ship.automation] * 2, [slam_start(), crash_stop()])
    assert slam.ended_by == "steady" and abs(slam.kpis["final_speed_kn"] / full_ahead_kn - 1.0) < 0.05
    assert crash.ended_by == "at rest" and crash.kpis["stopping_distance_lengths"] < 15.0
    assert not crash.trips and not slam.trips


def test_manoeuvres_start_from_the_steady_state_of_their_starting_lever(runs, ship, model_report_full_ahead_kn):
    table = ship.automation.combinator.cruising
    slam, crash = runs["slam-adaptive"].series, runs["crash-adaptive"].series
    assert_allclose(slam.plant.shaft_speed[0], table.shaft_speed_rpm[10] / 60.0)
    assert_allclose(slam.plant.pitch_ratio[0], table.pitch_ratio[10])
    assert abs(slam.plant.nu[0, 0, 0]) < 0.1 * KN  # at rest, to within phi_0's offset from zero thrust
    assert_allclose(crash.plant.shaft_speed[0], table.shaft_speed_rpm[20] / 60.0)
    assert_allclose(crash.plant.nu[0, 0, 0] / KN, model_report_full_ahead_kn, rtol=1e-3)


# -------------------------------------------------------------------------- the CLI

_DURATION_S = 3.0
_SETS = ["--set", "slam_start.delta_rpm=6", "--set", "automation.crash_stop.threshold_rpm=115"]


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    """Both logics, both manoeuvres, short runs from the command line: (rc, stdout, directory) each."""
    done = {}
    for kind in ("slam-start", "crash-stop"):
        for logic in ("standard", "adaptive"):
            out = tmp_path_factory.mktemp(f"{kind}-{logic}")
            stdout = io.StringIO()
            with contextlib.redirect_stdout(stdout):
                rc = main(["simulate", kind, "--logic", logic, "--duration", str(_DURATION_S), *_SETS, "--out", str(out)])
            done[kind, logic] = (rc, stdout.getvalue(), out)
    return done


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open() as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


@pytest.mark.parametrize("kind", ["slam-start", "crash-stop"])
@pytest.mark.parametrize("logic", ["standard", "adaptive"])
def test_simulate_writes_the_time_series_with_the_documented_columns(cli_runs, kind, logic):
    rc, _, out = cli_runs[kind, logic]
    assert rc == 0
    header, rows = _read_csv(out / "timeseries.csv")
    assert header[: len(REQUIRED_COLUMNS)] == REQUIRED_COLUMNS
    assert len(set(header)) == len(header)
    assert all(len(r) == len(header) for r in rows)
    col = {name: i for i, name in enumerate(header)}
    t = np.array([float(r[col["time_s"]]) for r in rows])
    assert_allclose(t, np.arange(0.0, _DURATION_S + 1e-9, 0.05), atol=1e-9)
    lever = {float(r[col["lever_pct"]]) for r in rows}
    assert lever == {100.0 if kind == "slam-start" else -100.0}
    expected_logic = "standard" if logic == "standard" else kind.replace("-", "_")
    assert {r[col["logic"]] for r in rows} == {expected_logic}
    numbers = np.array([[float(r[i]) for i in range(len(header)) if i != col["logic"]] for r in rows])
    assert np.all(np.isfinite(numbers))


@pytest.mark.parametrize("kind, names", [("slam-start", SLAM_KPIS), ("crash-stop", CRASH_KPIS)])
@pytest.mark.parametrize("logic", ["standard", "adaptive"])
def test_simulate_writes_the_kpis_every_parameter_in_force_and_the_wall_time(cli_runs, kind, names, logic):
    _, stdout, out = cli_runs[kind, logic]

    def no_nan(token: str) -> None:
        raise AssertionError(f"kpi.json holds {token}, which is not JSON")

    record = json.loads((out / "kpi.json").read_text(), parse_constant=no_nan)
    assert names <= set(record)
    assert record["manoeuvre"] == kind and record["logic"] == logic
    assert record["ended_by"] == "duration" and record["end_time_s"] == pytest.approx(_DURATION_S)
    params = record["params"]
    assert params["adaptive"] is (logic == "adaptive")
    assert params["slam_start.delta_rpm"] == 6.0
    assert params["crash_stop.threshold_rpm"] == 115.0
    assert params["combinator.cruising.shaft_speed_rpm.20"] == pytest.approx(170.1)
    assert record["wall_time_s"] > 0.0
    for name in names:
        assert name in stdout


def test_simulate_names_an_engine_trip_in_kpi_json_and_the_summary(tmp_path, cli_runs):
    out = tmp_path / "standard"
    stdout = io.StringIO()
    # The gas-turbine ship with its power turbines' protection set tighter (trip at 105 %): the
    # windmilling propeller of a standard crash stop (about 108 %) then trips both idling PTs.
    gt = tmp_path / "tight_gt.toml"
    gt.write_text(
        f'[ship]\nname = "tight trip"\nbase = "{Path(__file__).resolve().parents[2] / "ships" / "frigate_gt.toml"}"\n'
        "[plant.prime_mover.gas_turbine]\n"
        "overspeed_cutoff_speed = 1.03\noverspeed_release_speed = 1.01\noverspeed_trip_speed = 1.05\n"
    )
    with contextlib.redirect_stdout(stdout):
        rc = main(["simulate", "crash-stop", "--logic", "standard", "--ship", str(gt), "--duration", "30", "--out", str(out)])
    assert rc == 0
    trips = json.loads((out / "kpi.json").read_text())["engine_trips"]
    assert sorted(trip["side"] for trip in trips) == ["port", "starboard"]
    for trip in trips:
        assert trip["cause"] == "overspeed" and 0.0 < trip["time_s"] < 30.0
        assert trip["engine_speed_pct"] >= 105.0  # the power turbine's trip setting here, 1.05 of rated
        assert f"{trip['side']} engine tripped at {trip['time_s']:.1f} s: overspeed" in stdout.getvalue()
    _, adaptive_stdout, adaptive = cli_runs["crash-stop", "adaptive"]
    assert json.loads((adaptive / "kpi.json").read_text())["engine_trips"] == []
    assert "tripped" not in adaptive_stdout


@pytest.mark.parametrize("kind, figures", [
    ("slam-start", ["ship_speed", "shaft_speed", "pitch", "thrust", "engine_signal", "engine_torque", "engine_load_diagram"]),
    ("crash-stop", ["ship_speed", "head_reach", "shaft_speed", "pitch", "thrust", "engine_signal", "engine_torque"]),
])
def test_simulate_draws_the_papers_figures(cli_runs, kind, figures):
    _, _, out = cli_runs[kind, "adaptive"]
    for name in figures:
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_simulate_from_a_lever_starts_at_that_levers_steady_speed(tmp_path, ship):
    out = tmp_path / "from50"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["simulate", "crash-stop", "--from", "50", "--duration", "0.1", "--out", str(out)]) == 0
    record = json.loads((out / "kpi.json").read_text())
    ss = steady_states(ship)
    assert record["from_lever_pct"] == 50.0
    assert_allclose(record["initial_speed_kn"], ss.ship_speed_kn[ss.lever_pct == 50.0][0], rtol=2e-3)


@pytest.mark.parametrize(
    "args, named",
    [
        (["--set", "slam_start.delta_rpx=5"], "slam_start.delta_rpx"),
        (["--set", "automation.slam_start.delta_rpx=5"], "slam_start.delta_rpx"),
        (["--set", "slam_start.delta_rpm=-5"], "slam_start.delta_rpm"),
        (["--set", "slam_start.delta_rpm=fast"], "slam_start.delta_rpm"),
        (["--set", "ramps.pitch_pct_per_s.3=0"], "ramps.pitch_pct_per_s.3"),
        (["--set", "slam_start.delta_rpm"], "slam_start.delta_rpm"),
        (["--set", "cycle_time_s=0.045"], "cycle time"),
        (["--logic", "standard", "--set", "adaptive=true"], "adaptive"),
        (["--duration", "-1"], "--duration"),
        (["--from", "150"], "--from 150"),
        (["--from", "100"], "+100 %"),
    ],
)
def test_a_mistake_exits_2_with_one_line_naming_it_and_writes_nothing(tmp_path, capsys, args, named):
    out = tmp_path / "never"
    rc = main(["simulate", "slam-start", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("hil-bench simulate: error:"), err
    assert named in err
    assert "Traceback" not in err
    assert not out.exists()
