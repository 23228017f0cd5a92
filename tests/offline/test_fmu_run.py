"""simulate --fmu: the bench's controller against an FMU plant in the offline loop (offline.fmu_run)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from client_plant import plant as P
from client_plant._runner_io import KNOT
from client_plant.fmu_export import export_fmu
from client_plant.stepper import rest_state
from hil_bench.cli import main
from offline.coupling import CoupledSystem
from offline.fmu_run import HOLD_S
from offline.shipfile import load_ship
from runtime.jit import COMPILED
from server_controller.ship_controller import make_controller

DATA = Path(__file__).parents[1] / "data" / "fmu"


def test_a_slam_start_against_the_exported_ship_fmu_is_the_built_in_plants_to_rounding(tmp_path: Path) -> None:
    fmu = export_fmu(None, tmp_path / "ship.fmu")
    assert main(["simulate", "slam-start", "--fmu", str(fmu), "--map", str(fmu.with_suffix(".map.toml")), "--duration", "16", "--out", str(tmp_path / "run")]) == 0
    with (tmp_path / "run" / "timeseries.csv").open() as file:
        rows = list(csv.DictReader(file))
    ship = load_ship()
    params = P.plant_params(ship.plant)
    controller = make_controller("compiled" if COMPILED else "numpy", ship.automation)
    system = CoupledSystem(controller, P.Plant([params], [rest_state(params)]))
    want = []
    for k in range(len(rows)):
        lever = 0.0 if k * controller.cycle_time < HOLD_S else 100.0
        first = system.cycle(np.array([lever]), np.array([0]), np.zeros(1))[1][0]
        want.append((lever, first.shaft_speed[0, 0] * 60.0, first.pitch_ratio[0, 1], first.nu[0, 0] / KNOT))
    got = [(float(r["lever_pct"]), float(r["port_shaft_speed_rpm"]), float(r["stbd_pitch_ratio"]), float(r["ship_speed_kn"])) for r in rows]
    assert len(rows) == 320 and got[-1][0] == 100.0
    assert_allclose(np.array(got), np.array(want), rtol=1e-9, atol=1e-9)


def test_a_map_without_the_controllers_measurements_is_one_line_and_nothing_is_written(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(["simulate", "slam-start", "--fmu", str(DATA / "Feedthrough.fmu"), "--map", str(DATA / "feedthrough_map.toml"), "--out", str(out)])
    assert code == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and "the controller samples field/stbd/shaft_speed" in line
    assert not out.exists()


def test_fmu_without_map_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "slam-start", "--fmu", str(DATA / "Feedthrough.fmu"), "--out", str(tmp_path / "run")]) == 2
    assert "--fmu and --map go together" in capsys.readouterr().err
