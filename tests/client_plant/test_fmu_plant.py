"""An FMU as the plant's model (client_plant.fmu_plant, fmu_map) and our ship exported as one (fmu_export)."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from client_plant._runner_io import FieldMap, idle_inputs
from client_plant.fmu_export import _write_table, export_fmu
from client_plant.fmu_plant import open_fmu
from client_plant.plant import plant_params
from client_plant.runner import load_plant_config
from client_plant.stepper import PlantStepError, make_stepper, rest_state
from protocol.tag_table import default_catalogue
from runtime.errors import UserError
from runtime.jit import COMPILED

DATA = Path(__file__).parents[1] / "data" / "fmu"
FEEDTHROUGH = DATA / "Feedthrough.fmu"
FEEDTHROUGH_3 = DATA / "Feedthrough3.fmu"
FEEDTHROUGH_MAP = DATA / "feedthrough_map.toml"
FIELDS = FieldMap.from_catalogue(default_catalogue())


@pytest.fixture(scope="module")
def ship_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The packaged frigate exported as an FMU (its map beside it)."""
    return export_fmu(None, tmp_path_factory.mktemp("export") / "ship.fmu")


def _inputs(engine_pct: tuple[float, float], pitch_pct: tuple[float, float], rudder_deg: float = 0.0):
    return idle_inputs()._replace(
        engine_signal=np.array([engine_pct]) / 100.0,
        pitch_command=np.array([pitch_pct]) / 100.0,
        rudder_order=np.array([math.radians(rudder_deg)]),
    )


@pytest.mark.parametrize("fmu", [FEEDTHROUGH, FEEDTHROUGH_3], ids=["FMI 2.0", "FMI 3.0"])
def test_feedthrough_reference_fmu_carries_commands_to_field_tags(fmu: Path) -> None:
    stepper = open_fmu(fmu, FEEDTHROUGH_MAP, None, 0.01)
    try:
        values = {}
        for _ in range(3):
            time, row = stepper.step_fields(_inputs((42.0, 0.0), (50.0, 0.0), rudder_deg=-12.5), FIELDS)
            values = dict(zip(FIELDS.paths, row))
        assert time == pytest.approx(0.02)
        assert values["field/port/shaft_speed"] == pytest.approx(42.0 * 5.0)  # scale 5 in the map
        assert values["field/port/rudder_angle"] == pytest.approx(-12.5)
        assert values["field/port/governor_limit"] is False
        assert math.isnan(values["field/stbd/shaft_speed"])  # not mapped: not written by the runner
    finally:
        stepper.close()


def test_a_mapped_output_gone_non_finite_is_named_and_the_unmapped_ones_do_not_count() -> None:
    stepper = open_fmu(FEEDTHROUGH, FEEDTHROUGH_MAP, None, 0.01)
    try:
        for _ in range(2):
            stepper.step_fields(_inputs((42.0, 0.0), (50.0, 0.0)), FIELDS)
        assert stepper.non_finite() is None  # the unmapped field tags are NaN, and are not the FMU's state
        for _ in range(2):  # the port engine signal through the FMU, back as the port shaft speed
            stepper.step_fields(_inputs((math.nan, 0.0), (50.0, 0.0)), FIELDS)
        assert "field/port/shaft_speed" in (stepper.non_finite() or "")
    finally:
        stepper.close()


@pytest.mark.parametrize("fmu", [FEEDTHROUGH, FEEDTHROUGH_3], ids=["FMI 2.0", "FMI 3.0"])
def test_an_fmu_error_stops_the_step_naming_the_call(tmp_path: Path, fmu: Path) -> None:
    short = tmp_path / "short.toml"
    short.write_text(FEEDTHROUGH_MAP.read_text().replace("step_s = 0.01", "step_s = 0.01\nstop_s = 0.05"))
    stepper = open_fmu(fmu, short, None, 0.01)
    with pytest.raises(PlantStepError, match=rf"FMU {fmu.name}: doStep at t = 0.0[56]0 s: .*error"):
        for _ in range(10):
            stepper.step_fields(idle_inputs(), FIELDS)


def _edited_map(tmp_path: Path, old: str, new: str) -> Path:
    text = FEEDTHROUGH_MAP.read_text()
    assert old in text
    path = tmp_path / "map.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('tag = "ctrl/port/engine_signal"', 'tag = "ctrl/port/engine_sígnal"', "is not a command tag"),
        ('tag = "op/rudder"', 'tag = "field/ship/speed"', "is not a command tag"),
        ('tag = "field/port/shaft_speed"', 'tag = "field/port/no_such"', "is not a field tag"),
        ('variable = "Float64_continuous_input"', 'variable = "no_such"', "the FMU has no variable 'no_such'"),
        ('variable = "Float64_continuous_input"', 'variable = "Float64_continuous_output"', "has causality 'output', expected input"),
        ('variable = "Float64_continuous_output"', 'variable = "Float64_tunable_parameter"', "has causality 'parameter', expected output"),
        ('variable = "Float64_discrete_output"', 'variable = "Int32_output"', "is of type Integer, expected"),
        ('variable = "Boolean_output"', 'variable = "Float64_discrete_output"', "is of type Real, expected Boolean"),
        ('unit = "rpm"', 'unit = "rev/s"', "unit 'rev/s' given, but field/port/shaft_speed is in 'rpm'"),
        ("Float64_fixed_parameter = 1.0", "nope = 1.0", "parameter 'nope': the FMU has no variable"),
        ("scale = 5.0", "scale = 'five'", "output.1.scale"),
        ("step_s = 0.01", "step_s = [", "not TOML"),
    ],
)
def test_a_bad_map_is_one_line(tmp_path: Path, old: str, new: str, message: str) -> None:
    with pytest.raises(UserError, match=".*") as caught:
        open_fmu(FEEDTHROUGH, _edited_map(tmp_path, old, new), None, 0.01)
    assert message in str(caught.value)
    assert "\n" not in str(caught.value)


def _rezipped(tmp_path: Path, drop: str = "", edit: tuple[str, str] | None = None) -> Path:
    path = tmp_path / "edited.fmu"
    with zipfile.ZipFile(FEEDTHROUGH) as source, zipfile.ZipFile(path, "w") as target:
        for info in source.infolist():
            if drop and info.filename.startswith(drop):
                continue
            content = source.read(info)
            if edit is not None and info.filename == "modelDescription.xml":
                text = content.decode()
                start, end = text.index(edit[0]), text.index(edit[1]) + len(edit[1])
                content = (text[:start] + text[end:]).encode()
            target.writestr(info, content)
    return path


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: _rezipped(d, edit=("<CoSimulation", "</CoSimulation>")), "no co-simulation interface"),
        (lambda d: _rezipped(d, drop="binaries/"), f"no binary for this platform ({fmpy.platform})"),
        (lambda d: (d / "x.fmu").write_text("not a zip") and d / "x.fmu", "not an FMU"),
        (lambda d: d / "missing.fmu", "no such file"),
    ],
)
def test_a_bad_fmu_is_one_line(tmp_path: Path, make, message: str) -> None:
    with pytest.raises(UserError) as caught:
        open_fmu(make(tmp_path), FEEDTHROUGH_MAP, None, 0.01)
    assert message in str(caught.value)
    assert "\n" not in str(caught.value)


def test_the_cli_refuses_a_bad_map_before_starting_anything(tmp_path: Path) -> None:
    bad = _edited_map(tmp_path, 'tag = "field/port/shaft_speed"', 'tag = "field/port/nope"')
    done = subprocess.run(
        [sys.executable, "-m", "hil_bench.cli", "up", "--no-panel", "--no-log", "--fmu", str(FEEDTHROUGH), "--map", str(bad)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "is not a field tag" in lines[0], done.stderr


def test_fmpy_validates_and_simulates_the_exported_ship(ship_fmu: Path) -> None:
    assert validate_fmu(str(ship_fmu)) == []
    description = fmpy.read_model_description(str(ship_fmu))
    assert description.coSimulation is not None
    causality = {v.name: v.causality for v in description.modelVariables}
    assert causality["port_engine_signal"] == "input" and causality["ship_speed"] == "output"
    assert causality["shaftline.propeller_inertia"] == "parameter"
    signal = np.array(
        [(0.0, 80.0, 80.0, 60.0, 60.0, 0.0)],
        dtype=[(n, float) for n in ("time", "port_engine_signal", "stbd_engine_signal", "port_pitch_command", "stbd_pitch_command", "rudder_order")],
    )  # fmt: skip
    result = fmpy.simulate_fmu(str(ship_fmu), stop_time=3.0, step_size=0.01, input=signal, output=["port_shaft_speed", "ship_speed"])
    assert result["port_shaft_speed"][-1] > result["port_shaft_speed"][0] + 30.0  # the shaft runs up
    assert result["ship_speed"][-1] > 0.0


def test_the_exported_ship_steps_as_the_built_in_plant(ship_fmu: Path) -> None:
    """A crash stop's commands (ahead, then full astern pitch with the engines eased) through both, step by step."""
    params = plant_params(load_plant_config(None))
    built_in = make_stepper("compiled" if COMPILED else "numpy", params, rest_state(params))
    exported = open_fmu(ship_fmu, ship_fmu.with_suffix(".map.toml"), None, params.step)
    program = [((90.0, 90.0), (80.0, 80.0), 0.0)] * 300 + [((20.0, 20.0), (-100.0, -100.0), 10.0)] * 300
    try:
        for commands in program:
            t_a, a = built_in.step_fields(_inputs(*commands), FIELDS)
            t_b, b = exported.step_fields(_inputs(*commands), FIELDS)
            assert t_a == pytest.approx(t_b, abs=1e-12)
            assert_allclose(np.asarray(b, dtype=float), np.asarray(a, dtype=float), rtol=1e-12, atol=1e-9)
    finally:
        exported.close()


def test_export_refuses_a_bad_destination(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="an FMU's name ends in .fmu"):
        export_fmu(None, tmp_path / "ship.zip")
    with pytest.raises(UserError, match="no directory"):
        export_fmu(None, tmp_path / "none" / "ship.fmu")


def test_the_ship_file_written_into_the_fmu_reads_back_as_its_plant_section_whatever_its_strings_hold() -> None:
    table = {
        "kind": "diesel",
        "note": 'a "quoted" C:\\path\nline two\r\n\ttabbed\b\f\x00\x1b\x1f\x7f é \u2028',
        "names": ["one\ntwo", "three"],
        "sub": {"key": "\x01", "x": 1.5, "on": True, "n": [1, 2]},
    }
    lines: list[str] = []
    _write_table(lines, ("plant",), table)
    assert tomllib.loads("\n".join(lines) + "\n") == {"plant": table}
    assert not any(ord(c) < 0x20 or ord(c) == 0x7F for c in "".join(lines))  # escaped: no control character left raw


def test_a_crash_stop_through_fmpy_with_the_controllers_recorded_commands_agrees_with_the_offline_run(ship_fmu: Path) -> None:
    """Offline: controller and plant coupled from the bench's rest state, full ahead, then the crash stop; the
    controller's commands of each cycle recorded, then played into the exported FMU by fmpy, step by step."""
    from client_plant import plant as P
    from client_plant._runner_io import KNOT
    from offline.coupling import CoupledSystem
    from offline.shipfile import load_ship
    from server_controller.ship_controller import make_controller

    ship = load_ship()
    params = plant_params(ship.plant)
    system = CoupledSystem(make_controller("compiled" if COMPILED else "numpy", ship.automation), P.Plant([params], [rest_state(params)]))
    recorded, expected = [], []
    for k in range(600):  # 30 s: 20 s full ahead, then 10 s of crash stop
        ctrl, outs = system.cycle(np.array([100.0 if k < 400 else -100.0]), np.array([0]), np.zeros(1))
        recorded.append((100.0 * np.asarray(ctrl.engine_signal)[0], 100.0 * np.asarray(ctrl.pitch_command)[0]))
        expected += [(o.shaft_speed[0] * 60.0, o.pitch_ratio[0], o.thrust[0] / 1e3, o.nu[0, 0] / KNOT) for o in outs]
    assert recorded[-1][1][0] < 0.0  # the crash stop's astern pitch was commanded

    description = fmpy.read_model_description(str(ship_fmu))
    ref = {v.name: v.valueReference for v in description.modelVariables}
    unzipped = fmpy.extract(str(ship_fmu))
    fmu = fmpy.fmi2.FMU2Slave(
        guid=description.guid, unzipDirectory=unzipped, modelIdentifier=description.coSimulation.modelIdentifier
    )
    inputs = [ref[n] for n in ("port_engine_signal", "stbd_engine_signal", "port_pitch_command", "stbd_pitch_command")]
    outputs = [ref[n] for n in ("port_shaft_speed", "stbd_shaft_speed", "port_pitch", "stbd_pitch", "port_thrust", "stbd_thrust", "ship_speed")]
    got = []
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t = 0.0
        for signal, pitch in recorded:
            fmu.setReal(inputs, [*signal, *pitch])
            for _ in range(system.substeps):
                got.append(fmu.getReal(outputs))
                fmu.doStep(currentCommunicationPoint=t, communicationStepSize=params.step)
                t += params.step
        fmu.terminate()
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    want = np.array([[s[0], s[1], p[0], p[1], th[0], th[1], u] for s, p, th, u in expected])
    assert_allclose(np.array(got), want, rtol=1e-9, atol=1e-9)


def test_a_ship_parameter_set_in_fmpy_changes_the_exported_plant(ship_fmu: Path) -> None:
    signal = np.array([(0.0, 90.0, 90.0, 0.0, 0.0, 0.0)], dtype=[(n, float) for n in ("time", *_COMMAND_NAMES)])

    def run_up(**start: float) -> float:
        result = fmpy.simulate_fmu(str(ship_fmu), stop_time=2.0, step_size=0.01, input=signal, output=["port_shaft_speed"], start_values=start)
        return float(result["port_shaft_speed"][-1])

    assert run_up(**{"shaftline.propeller_inertia": 70000.0}) < run_up() - 5.0  # ten times the propeller's inertia: a slower run-up


_COMMAND_NAMES = ("port_engine_signal", "stbd_engine_signal", "port_pitch_command", "stbd_pitch_command", "rudder_order")
