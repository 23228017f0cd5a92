"""Fault injection against a real bench: the hil-bench fault command, what the field tags show, what the controller does."""

from __future__ import annotations

import json
import queue
import subprocess
from collections.abc import Iterator

import pytest
import zenoh

from offline.shipfile import load_ship
from protocol.keys import event_key
from protocol.status import StatusCode

pytestmark = pytest.mark.long(22)  # s, its tests together: scheduled first (tests/conftest.py)


@pytest.fixture(scope="module")
def bench(hil, tmp_path_factory) -> Iterator:
    with hil.running_bench(tmp_path_factory.mktemp("faults"), with_plant=True, time_scale=2.0) as running:
        yield running


@pytest.fixture
def session(hil, bench) -> Iterator[zenoh.Session]:
    with hil.operator_session(bench.endpoint) as s:
        assert hil.wait_for_server(s, bench.bench)
        assert hil.wait_until(lambda: hil.read(s, bench.bench, "diag/ctrl/plant_alive").value is True)
        yield s
        _fault(hil, bench, "clear")


def _fault(hil, bench, *words: str) -> subprocess.CompletedProcess[str]:
    command = [*hil.CLI, "fault", *words, "--bench", bench.bench, "--connect", bench.endpoint]
    return subprocess.run(command, capture_output=True, text=True, timeout=30)


def _status(hil, session, bench, path: str) -> StatusCode:
    return hil.read(session, bench.bench, path).status


def test_a_bad_sensor_shows_bad_sensor_failure_and_the_controller_holds_that_shaftline_alone_until_it_is_back(
    hil, bench, session
) -> None:
    inbox: queue.Queue[dict] = queue.Queue()
    sub = session.declare_subscriber(event_key("alarm", bench=bench.bench), lambda s: inbox.put(json.loads(s.payload.to_bytes())))
    try:
        done = _fault(hil, bench, "bad", "field/port/shaft_speed")
        assert done.returncode == 0 and done.stdout.startswith("Good") and "active: bad field/port/shaft_speed" in done.stdout
        assert hil.wait_until(lambda: _status(hil, session, bench, "field/port/shaft_speed") is StatusCode.BadSensorFailure)
        assert hil.wait_until(lambda: _status(hil, session, bench, "ctrl/port/engine_signal") is StatusCode.UncertainLastUsableValue)
        raised = inbox.get(timeout=10)
        assert raised["alarm"] == "measurement_invalid" and raised["active"] is True
        assert "field/port/shaft_speed BadSensorFailure" in raised["message"]
        assert "port shaftline degraded" in raised["message"] and "stbd keeps its control" in raised["message"]
        # only the faulty shaftline is held: starboard keeps its control
        before = hil.read(session, bench.bench, "ctrl/stbd/engine_signal")
        assert before.status is StatusCode.Good
        assert hil.wait_until(lambda: hil.read(session, bench.bench, "ctrl/stbd/engine_signal").seq > before.seq + 5)
        assert hil.read(session, bench.bench, "ctrl/stbd/engine_signal").status is StatusCode.Good
        assert _status(hil, session, bench, "ctrl/port/engine_signal") is StatusCode.UncertainLastUsableValue
        assert _fault(hil, bench, "clear", "bad").returncode == 0
        assert hil.wait_until(lambda: _status(hil, session, bench, "ctrl/port/engine_signal") is StatusCode.Good)
        assert inbox.get(timeout=10)["active"] is False
    finally:
        sub.undeclare()


def test_a_cut_shaftline_goes_uncertain_alone_and_the_other_stays_good(hil, bench, session) -> None:
    assert _fault(hil, bench, "cut", "stbd").returncode == 0
    assert hil.wait_until(lambda: _status(hil, session, bench, "field/stbd/shaft_speed") is StatusCode.UncertainLastUsableValue)
    assert _status(hil, session, bench, "field/port/shaft_speed") is StatusCode.Good
    assert hil.wait_until(lambda: _status(hil, session, bench, "ctrl/stbd/engine_signal") is StatusCode.UncertainLastUsableValue)
    assert _fault(hil, bench, "clear").returncode == 0
    assert hil.wait_until(lambda: _status(hil, session, bench, "field/stbd/shaft_speed") is StatusCode.Good)


def test_a_bias_shifts_the_measured_value_by_its_amount(hil, bench, session) -> None:
    # The controller closes its speed loop on the biased measurement and drives it back, so the
    # measured value alone shows the bias only until the loop has compensated. The engine speed
    # is the same shaft speed through the gear, unbiased: in every write batch the measured
    # shaft speed and engine speed / gear differ by the bias, whatever the loop is doing.
    gear = load_ship().plant.prime_mover.diesel.gear_ratio

    def offset() -> float | None:
        """Measured shaft speed minus engine speed / gear (rpm) of one write batch; None if the reads straddle two."""
        shaft = hil.read(session, bench.bench, "field/port/shaft_speed")
        engine = hil.read(session, bench.bench, "field/port/engine_speed")
        if shaft.source_ts != engine.source_ts:
            return None
        return float(shaft.value) - float(engine.value) / gear  # type: ignore[arg-type]

    offsets: list[float] = []

    def sampled() -> bool:
        value = offset()
        if value is not None:
            offsets.append(value)
        return value is not None

    assert hil.wait_until(sampled)
    assert abs(offsets[-1]) < 1e-6  # no fault: the two measure the same shaft
    assert _fault(hil, bench, "bias", "field/port/shaft_speed", "-30").returncode == 0
    assert hil.wait_until(lambda: sampled() and abs(offsets[-1]) > 1.0), f"offsets {offsets[-5:]}"
    assert offsets[-1] == pytest.approx(-30.0, abs=1e-6)
    assert _fault(hil, bench, "clear").returncode == 0
    assert hil.wait_until(lambda: sampled() and abs(offsets[-1]) < 1.0)
    assert abs(offsets[-1]) < 1e-6


def test_the_plant_refuses_a_fault_it_cannot_set_and_a_malformed_one_never_leaves(hil, bench) -> None:
    refused = _fault(hil, bench, "bias", "field/port/governor_limit", "1")
    assert refused.returncode == 1 and refused.stdout.startswith("BadTypeMismatch")
    malformed = _fault(hil, bench, "cut", "centre")
    assert malformed.returncode == 2 and "port or stbd" in malformed.stderr and malformed.stderr.count("\n") == 1
    listed = _fault(hil, bench, "list")
    assert listed.returncode == 0 and "active" not in listed.stdout.replace("0 active", "")


def test_a_delay_longer_than_the_staleness_limit_makes_the_field_data_stale(hil, bench, session) -> None:
    assert _fault(hil, bench, "delay", "50").returncode == 0
    # a 50 ms delay is within the 0.5 s staleness limit: over 20 cycles (0.5 s at scale 2) the data stay Good
    start = hil.read(session, bench.bench, "diag/ctrl/cycle_count").value
    statuses = set()

    def twenty_cycles() -> bool:
        statuses.add(_status(hil, session, bench, "field/ship/speed"))
        return hil.read(session, bench.bench, "diag/ctrl/cycle_count").value >= start + 20  # type: ignore[operator]

    assert hil.wait_until(twenty_cycles) and statuses == {StatusCode.Good}
    assert _fault(hil, bench, "delay", "2000").returncode == 0
    assert hil.wait_until(lambda: _status(hil, session, bench, "field/ship/speed") is not StatusCode.Good)


def test_a_frozen_measurement_is_found_implausible_once_its_commands_and_the_other_shaftline_move(
    hil, bench, session
) -> None:
    b = bench.bench
    inbox: queue.Queue[dict] = queue.Queue()
    sub = session.declare_subscriber(event_key("alarm", bench=b), lambda s: inbox.put(json.loads(s.payload.to_bytes())))
    try:
        assert hil.write(session, b, "op/lever", 20.0).status is StatusCode.Good
        assert hil.wait_until(lambda: hil.read(session, b, "ctrl/port/lever_ramped").value >= 19.9, 60.0)
        assert _fault(hil, bench, "freeze", "field/port/shaft_speed").returncode == 0
        assert hil.wait_until(lambda: _status(hil, session, bench, "field/port/shaft_speed") is StatusCode.Good)
        ordered = hil.read(session, b, "diag/ctrl/cycle_count").value
        assert hil.write(session, b, "op/lever", 60.0).status is StatusCode.Good  # commands and the other side move
        raised = inbox.get(timeout=60)
        while raised["alarm"] != "measurement_invalid":
            raised = inbox.get(timeout=60)
        found = hil.read(session, b, "diag/ctrl/cycle_count").value
        assert raised["active"] is True and "field/port/shaft_speed frozen" in raised["message"], raised
        assert "port shaftline degraded" in raised["message"]
        assert hil.read(session, b, "ctrl/stbd/engine_signal").status is StatusCode.Good
        cycle_s = hil.read(session, b, "diag/ctrl/cycle_time_ms").value / 1e3
        print(f"\nfrozen port shaft speed found {found - ordered} cycles ({(found - ordered) * cycle_s:.2f} s) after the lever order")
        assert found - ordered <= 4 * 20  # the 1 s window (20 cycles) once the movements are seen, with margin
        assert _fault(hil, bench, "clear").returncode == 0
        cleared = inbox.get(timeout=60)
        while cleared["alarm"] != "measurement_invalid":
            cleared = inbox.get(timeout=60)
        assert cleared["active"] is False
    finally:
        sub.undeclare()
        hil.write(session, b, "op/lever", 0.0)
