"""Watchdogs on both sides against real processes: a killed plant or controller is announced within a second."""

from __future__ import annotations

import json
import os
import queue
import signal
import time

import zenoh

from protocol.keys import event_key
from protocol.status import StatusCode

SCALE = "2"
ALARM_WITHIN_S = 1.0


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


def test_a_killed_plant_is_announced_within_a_second_its_data_go_bad_and_it_comes_back(hil, spawn) -> None:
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
            print(f"\nplant_lost announced {1e3 * (at - killed):.0f} ms after the SIGKILL: {event['message']}")
            assert at - killed < ALARM_WITHIN_S
            held = hil.read(session, bench, "ctrl/port/engine_signal")
            assert hil.read(session, bench, "field/ship/speed").status is StatusCode.UncertainLastUsableValue
            assert held.status is StatusCode.UncertainLastUsableValue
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


def test_a_killed_controller_is_announced_by_the_plant_within_a_second_and_its_return_clears_it(hil, spawn) -> None:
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
            assert at - killed < ALARM_WITHIN_S and "held as set" in event["message"]
            spawn("controller", "--listen", endpoint, "--bench", bench, "--time-scale", SCALE)
            _next(inbox, "controller_lost", False, timeout=30.0)
            assert plant.poll() is None  # the plant was never restarted
        finally:
            sub.undeclare()
