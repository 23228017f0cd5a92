"""An FMU no one here wrote as the bench's plant: the Modelica Association's Feedthrough Reference FMU through a map.

The values go controller -> plant (FMU input) -> FMU output -> field tag on the server and in the
log; an FMU call returning Error stops the plant with the plant_stopped alarm naming it.
"""

from __future__ import annotations

import json
import os
import queue
import time
from pathlib import Path

from protocol.keys import event_key
from protocol.status import StatusCode

DATA = Path(__file__).parents[1] / "data" / "fmu"
FMU = DATA / "Feedthrough.fmu"
MAP = DATA / "feedthrough_map.toml"


def _near(value: object, want: float) -> bool:
    """A good number within rounding of ``want`` (the helm order goes deg -> rad -> deg)."""
    return isinstance(value, float) and abs(value - want) < 1e-9


def test_the_feedthrough_fmu_carries_the_helm_order_to_a_field_tag_and_the_log(hil, spawn, tmp_path) -> None:
    endpoint, bench = hil.free_endpoint(), f"f{os.getpid()}"
    spawn("controller", "--listen", endpoint, "--bench", bench)
    spawn("plant", "--connect", endpoint, "--bench", bench, "--fmu", str(FMU), "--map", str(MAP))
    log = tmp_path / "fmu.csv"
    spawn("log", "--out", str(log), "--bench", bench, "--connect", endpoint)
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
        for order in (10.0, -20.0):  # the helm order, through the FMU, back as the port rudder angle
            assert hil.write(session, bench, "op/rudder", order).status is StatusCode.Good
            assert hil.wait_until(lambda: _near(hil.read(session, bench, "field/port/rudder_angle").value, order), timeout=30.0)
        assert hil.read(session, bench, "field/stbd/shaft_speed").status is StatusCode.BadWaitingForInitialData  # not mapped
    assert hil.wait_until(lambda: log.exists() and "field/port/rudder_angle" in log.read_text())


def test_an_fmu_error_stops_the_plant_with_an_alarm_naming_it(hil, spawn, tmp_path) -> None:
    short = tmp_path / "short.toml"
    short.write_text(MAP.read_text().replace("step_s = 0.01", "step_s = 0.01\nstop_s = 1.0"))
    endpoint, bench = hil.free_endpoint(), f"e{os.getpid()}"
    spawn("controller", "--listen", endpoint, "--bench", bench)
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        inbox: queue.Queue[dict] = queue.Queue()
        sub = session.declare_subscriber(event_key("plant/alarm", bench=bench), lambda s: inbox.put(json.loads(s.payload.to_bytes())))
        try:
            plant = spawn("plant", "--connect", endpoint, "--bench", bench, "--fmu", str(FMU), "--map", str(short))
            assert plant.wait(timeout=60.0) == 2
            deadline = time.monotonic() + 10.0
            event = None
            while time.monotonic() < deadline and event is None:
                try:
                    got = inbox.get(timeout=0.1)
                except queue.Empty:
                    continue
                event = got if got.get("alarm") == "plant_stopped" else None
            assert event is not None and event["active"] is True
            assert "FMU Feedthrough.fmu: doStep at t = 1.0" in event["message"]
            assert hil.read(session, bench, "field/port/rudder_angle").status is not StatusCode.BadWaitingForInitialData
        finally:
            sub.undeclare()
    stderr = spawn.log_of(2, "plant")
    assert "hil-bench plant: error: stopped: FMU Feedthrough.fmu: doStep" in stderr


def test_up_runs_an_fmu_plant_and_logs_its_outputs(hil, spawn, tmp_path) -> None:
    endpoint, bench = hil.free_endpoint(), f"u{os.getpid()}"
    log = tmp_path / "up.csv"
    up = spawn("up", "--no-panel", "--bench", bench, "--listen", endpoint, "--log", str(log), "--fmu", str(FMU), "--map", str(MAP))
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench, timeout=60.0)
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/plant/step_count").value is not None, timeout=60.0)
        # the logger is a peer of its own: the order goes once it is seen to take the plant's frames
        assert hil.wait_until(lambda: log.exists() and "/frame/plant/" in log.read_text(), timeout=30.0)
        assert hil.write(session, bench, "op/rudder", 15.0).status is StatusCode.Good
        assert hil.wait_until(lambda: _near(hil.read(session, bench, "field/port/rudder_angle").value, 15.0), timeout=30.0)
    assert hil.stop_process(up) == 0
    rows = [line.split(",") for line in log.read_text().splitlines() if "/tag/field/port/rudder_angle," in line]
    assert any(abs(float(row[2]) - 15.0) < 1e-9 for row in rows if row[3] == "Good")  # deg to rad and back: rounding
