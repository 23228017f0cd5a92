"""Watchdogs on both sides against real processes: a killed plant or controller is announced, and what follows.

How soon the alarm comes after the kill is a figure of benchmarks/upsets.py, not asserted here.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import time

import pytest
import zenoh

from protocol.keys import event_key
from protocol.status import StatusCode
from server_controller._server_retain import save_retained
from ships import ship_identity

pytestmark = pytest.mark.long(50)  # s, its tests together: scheduled first (tests/conftest.py)

SCALE = "2"


def _alarms(session: zenoh.Session, key: str) -> tuple[zenoh.Subscriber, queue.Queue[tuple[float, dict]]]:
    inbox: queue.Queue[tuple[float, dict]] = queue.Queue()
    sub = session.declare_subscriber(key, lambda s: inbox.put((time.monotonic(), json.loads(s.payload.to_bytes()))))
    return sub, inbox


def _next(inbox: queue.Queue[tuple[float, dict]], name: str, active: bool, timeout: float = 15.0) -> tuple[float, dict]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            at, event = inbox.get(timeout=0.1)
        except queue.Empty:
            continue
        if event.get("alarm") == name and event.get("active") is active:
            return at, event
    raise AssertionError(f"no {name} alarm with active={active}")


def test_a_killed_plant_is_announced_its_data_go_uncertain_then_bad_and_it_comes_back(hil, spawn) -> None:
    endpoint, bench = hil.free_endpoint(), f"w{os.getpid()}"
    spawn("controller", "--listen", endpoint, "--bench", bench, "--time-scale", SCALE)
    plant = spawn("plant", "--connect", endpoint, "--bench", bench, "--time-scale", SCALE)
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        sub, inbox = _alarms(session, event_key("alarm", bench=bench))
        try:
            assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
            cycles = hil.read(session, bench, "diag/ctrl/cycle_count").value
            plant.send_signal(signal.SIGKILL)
            killed = time.monotonic()
            plant.wait()
            at, event = _next(inbox, "plant_lost", True)
            # How soon it comes is a figure of benchmarks/upsets.py; here, what it says and what follows.
            print(f"\nplant_lost announced {1e3 * (at - killed):.0f} ms after the SIGKILL: {event['message']}")
            assert event["status"] == "UncertainLastUsableValue"  # the data first go uncertain, not bad
            held = hil.read(session, bench, "ctrl/port/engine_signal")
            assert held.status is StatusCode.UncertainLastUsableValue  # set in the cycle that raised the alarm
            speed = hil.read(session, bench, "field/ship/speed").status
            assert speed in (StatusCode.UncertainLastUsableValue, StatusCode.BadNoCommunication)
            assert hil.wait_until(
                lambda: hil.read(session, bench, "field/ship/speed").status is StatusCode.BadNoCommunication
            )
            assert hil.read(session, bench, "ctrl/port/engine_signal").value == held.value  # outputs held
            spawn("plant", "--connect", endpoint, "--bench", bench, "--time-scale", SCALE)
            _next(inbox, "plant_lost", False, timeout=30.0)
            assert hil.wait_until(lambda: hil.read(session, bench, "field/ship/speed").status is StatusCode.Good)
            assert hil.read(session, bench, "diag/ctrl/cycle_count").value > cycles  # the same controller went on
        finally:
            sub.undeclare()


def test_a_killed_controller_is_announced_by_the_plant_and_its_return_clears_it(hil, spawn) -> None:
    endpoint, bench = hil.free_endpoint(), f"c{os.getpid()}"
    controller = spawn("controller", "--listen", endpoint, "--bench", bench, "--time-scale", SCALE)
    plant = spawn("plant", "--connect", endpoint, "--bench", bench, "--time-scale", SCALE)
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        sub, inbox = _alarms(session, event_key("plant/alarm", bench=bench))
        try:
            assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
            controller.send_signal(signal.SIGKILL)
            killed = time.monotonic()
            controller.wait()
            at, event = _next(inbox, "controller_lost", True)
            print(f"\ncontroller_lost announced {1e3 * (at - killed):.0f} ms after the SIGKILL: {event['message']}")
            assert "held as set" in event["message"]
            spawn("controller", "--listen", endpoint, "--bench", bench, "--time-scale", SCALE)
            _next(inbox, "controller_lost", False, timeout=30.0)
            assert plant.poll() is None  # the plant was never restarted
        finally:
            sub.undeclare()


def test_killing_and_restarting_either_process_during_a_crash_stop_leaves_the_other_running_and_the_log_whole(
    hil, spawn, tmp_path
) -> None:
    from dashboard_tui.replay import iter_log_lines

    endpoint, bench = hil.free_endpoint(), f"r{os.getpid()}"
    fast = ("--bench", bench, "--time-scale", "4")
    retain = ("--retain", str(tmp_path / "controller.retain.json"))
    controller = spawn("controller", "--listen", endpoint, *fast, *retain)
    plant = spawn("plant", "--connect", endpoint, *fast, "--step", "0.05")
    log = tmp_path / "crash.csv"
    logger = spawn("log", "--out", str(log), "--bench", bench, "--connect", endpoint)
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
        assert hil.write(session, bench, "op/lever", 100.0).status is StatusCode.Good
        assert hil.wait_until(lambda: hil.read(session, bench, "field/ship/speed").value > 4.0, timeout=60.0)
        assert hil.write(session, bench, "op/lever", -100.0).status is StatusCode.Good  # the crash stop
        assert hil.wait_until(lambda: hil.read(session, bench, "ctrl/logic").value == 2)
        plant.send_signal(signal.SIGKILL)
        plant.wait()
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is False)
        plant = spawn("plant", "--connect", endpoint, *fast, "--step", "0.05")
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
        held = hil.read(session, bench, "ctrl/port/engine_signal").value
        signals: queue.Queue[float] = queue.Queue()
        sub = session.declare_subscriber(
            f"hil/{bench}/tag/ctrl/port/engine_signal",
            lambda s: signals.put(v) if (v := json.loads(s.payload.to_bytes())["value"]) is not None else None,
        )
        logics: queue.Queue[int] = queue.Queue()
        logic_sub = session.declare_subscriber(
            f"hil/{bench}/tag/ctrl/port/logic",
            lambda s: logics.put(v) if (v := json.loads(s.payload.to_bytes())["value"]) is not None else None,
        )
        try:
            assert hil.wait_until(lambda: logics.qsize() >= 2)
            controller.send_signal(signal.SIGKILL)
            controller.wait()
            assert hil.wait_until(lambda: not hil.wait_for_server(session, bench, timeout=0.05))  # it is gone
            while not signals.empty():
                held = signals.get()  # the last command the killed controller sent: what the plant holds
            while not logics.empty():
                logic_before = logics.get()
            controller = spawn("controller", "--listen", endpoint, *fast, *retain)
            assert hil.wait_for_server(session, bench)
            # Its browse queryable seen is not yet a route to its tags for every query: in a suite
            # run one read right after it went unanswered for 10 s. Read once a read is answered.
            assert hil.wait_until(lambda: hil.read_if_answered(session, bench, "op/lever") is not None, timeout=30.0)
            assert hil.read(session, bench, "op/lever").value == -100.0  # kept across the restart
            assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
            first = signals.get(timeout=15.0)
            logic_after = logics.get(timeout=15.0)
        finally:
            sub.undeclare()
            logic_sub.undeclare()
        # a crash stop under way is taken up again: its logic acts on from the retained pitch setpoint
        print(f"\nport engine signal held {held:.1f} %, first after the restart {first:.1f} %; logic {logic_before} -> {logic_after}")
        assert logic_before == 2 and logic_after == 2
        speed = hil.read(session, bench, "field/ship/speed").value
        assert hil.wait_until(lambda: hil.read(session, bench, "field/ship/speed").value < speed - 0.2, timeout=60.0)
    assert logger.poll() is None and plant.poll() is None and controller.poll() is None
    hil.stop_process(logger)
    rows = list(iter_log_lines(log))
    events = "\n".join(row[2] for row in rows if "/event/" in row[1])
    assert "plant_lost" in events and "controller_lost" in events
    times = sorted(float(row[4]) for row in rows[1:] if "/tag/field/ship/speed" in row[1] and row[4])
    gaps = [b - a for a, b in zip(times, times[1:])]
    print(f"log: {len(rows)} rows; longest gap in field/ship/speed source times {max(gaps):.2f} s")
    assert len(times) > 100


def _retaining_bench(hil, spawn, tmp_path, tag: str):
    """A controller with a retain file and its plant, at x4: (endpoint, bench, the controller's command line, the controller)."""
    endpoint, bench = hil.free_endpoint(), f"{tag}{os.getpid()}"
    fast = ("--bench", bench, "--time-scale", "4")
    command = ("controller", "--listen", endpoint, *fast, "--retain", str(tmp_path / "controller.retain.json"))
    controller = spawn(*command)
    spawn("plant", "--connect", endpoint, *fast, "--step", "0.05")
    return endpoint, bench, command, controller


def test_a_restarted_controller_takes_over_the_held_commands_without_a_jump(hil, spawn, tmp_path) -> None:
    endpoint, bench, command, controller = _retaining_bench(hil, spawn, tmp_path, "b")
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
        assert hil.write(session, bench, "op/lever", 50.0).status is StatusCode.Good
        assert hil.wait_until(lambda: hil.read(session, bench, "ctrl/port/lever_ramped").value >= 49.9, timeout=60.0)
        signals: queue.Queue[float] = queue.Queue()
        sub = session.declare_subscriber(
            f"hil/{bench}/tag/ctrl/port/engine_signal",
            lambda s: signals.put(v) if (v := json.loads(s.payload.to_bytes())["value"]) is not None else None,
        )
        try:
            assert hil.wait_until(lambda: signals.qsize() >= 3)  # the subscription runs
            controller.send_signal(signal.SIGKILL)
            controller.wait()
            assert hil.wait_until(lambda: not hil.wait_for_server(session, bench, timeout=0.05))
            held = None
            while not signals.empty():
                held = signals.get()
            spawn(*command)
            assert hil.wait_for_server(session, bench)
            first = signals.get(timeout=15.0)
            later = [signals.get(timeout=15.0) for _ in range(20)]
        finally:
            sub.undeclare()
        assert hil.read(session, bench, "op/lever").value == 50.0
    print(f"\nheld {held:.2f} %, first after the restart {first:.2f} %, then {min(later):.2f}..{max(later):.2f} %")
    # Bumpless: the first cycle goes on from the held signal, give or take the one cycle of PID
    # action on the errors the outage left (the ship gathered way on the held commands, seconds
    # longer on a loaded machine: 0.4-1.2 % measured), where a restart without the takeover
    # starts its PIDs from a zero integral, some 40 % away at half ahead; and no later cycle jumps.
    assert held is not None and abs(first - held) < 10.0
    assert max(abs(b - a) for a, b in zip([first, *later], later)) < 2.0


def test_a_controller_killed_in_a_slam_start_takes_it_up_again_on_its_speed_ramp(hil, spawn, tmp_path) -> None:
    endpoint, bench, command, controller = _retaining_bench(hil, spawn, tmp_path, "s")
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
        assert hil.write(session, bench, "op/lever", 100.0).status is StatusCode.Good  # the slam start, from rest
        assert hil.wait_until(lambda: hil.read(session, bench, "ctrl/port/logic").value == 1, timeout=30.0)
        setpoints: queue.Queue[tuple[int, float]] = queue.Queue()

        def on_setpoint(sample: zenoh.Sample) -> None:
            dv = json.loads(sample.payload.to_bytes())
            if dv["value"] is not None:
                setpoints.put((dv["seq"], dv["value"]))

        sub = session.declare_subscriber(f"hil/{bench}/tag/ctrl/port/shaft_speed_setpoint", on_setpoint)
        try:
            assert hil.wait_until(lambda: setpoints.qsize() >= 3)
            assert hil.read(session, bench, "ctrl/port/logic").value == 1
            controller.send_signal(signal.SIGKILL)
            controller.wait()
            assert hil.wait_until(lambda: not hil.wait_for_server(session, bench, timeout=0.05))
            while not setpoints.empty():
                _, held = setpoints.get()
            spawn(*command)
            assert hil.wait_for_server(session, bench)
            after = [setpoints.get(timeout=15.0)[1] for _ in range(20)]
            logic = hil.read(session, bench, "ctrl/port/logic").value
        finally:
            sub.undeclare()
    print(f"\nport shaft speed setpoint held {held:.1f} rpm, then after the restart {after[0]:.1f} ... {after[-1]:.1f} rpm; logic {logic}")
    assert logic == 1  # still the slam start ...
    assert after == sorted(after) and after[-1] > after[0]  # ... its n_bar ramp going on ...
    assert 0.0 <= after[0] - held < 5.0  # ... from where it was (the standard scheme: the full speed setpoint at once)


def test_retained_signals_the_plant_does_not_hold_are_not_taken_over(hil, spawn, tmp_path) -> None:
    """A fresh retain file of a full engine signal, a plant that idles at lever 0: a cold start, not 70 % at once."""
    endpoint, bench = hil.free_endpoint(), f"r{os.getpid()}"
    retain = tmp_path / "controller.retain.json"
    held = {"op/lever": 0.0, "op/mode": 0, "ctrl/port/engine_signal": 100.0, "ctrl/stbd/engine_signal": 100.0}
    save_retained(retain, held, time.time(), owner=f"{bench} {ship_identity(None)}")
    spawn("controller", "--listen", endpoint, "--bench", bench, "--retain", str(retain))
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        signals: queue.Queue[dict] = queue.Queue()
        sub = session.declare_subscriber(
            f"hil/{bench}/tag/ctrl/port/engine_signal", lambda s: signals.put(json.loads(s.payload.to_bytes()))
        )
        try:
            assert signals.get(timeout=15.0)["value"] is None  # routed while the controller waits for the plant
            spawn("plant", "--connect", endpoint, "--bench", bench)
            first = signals.get(timeout=60.0)
            while first["value"] is None:
                first = signals.get(timeout=60.0)
        finally:
            sub.undeclare()
    print(f"\nfirst engine signal after a start on a retained 100 %: {first['value']:.1f} %")
    # a cold start: the first cycle of a bench started without a retain file (38.5 % measured: the PID
    # on the idle shaft's speed error at lever 0), where the retained 100 % gave 70.5 %
    assert first["value"] < 50.0
    log = next(tmp_path.glob("controller-*.log")).read_text()
    assert "retained commands not taken over: the plant holds no controller's command" in log, log
