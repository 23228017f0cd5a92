"""Upsets: how soon a killed plant or controller is announced, and what a write storm costs the cycle.

One bench on loopback at real time (controller and plant as ``hil-bench`` processes). Each
round SIGKILLs the plant and times the controller's ``plant_lost`` alarm from the kill, starts
a plant again and waits for the alarm to clear; then the same for the controller and the
plant's ``controller_lost`` alarm. Last, 2,000 writes of op/lever as fast as one publisher
puts them, as the write-storm test sends: the controller's cycles and overruns while the storm
and one second after it last, against the nominal 20 cycles a second.

These are the speeds that tests/hil state no figure of (a test states behaviour); the targets
are the module docstring's of server_controller.tag_server: an alarm within a second of the
plant's last data, a cycle that keeps its period through a storm.

Prints the figures and merges them into benchmarks/results.json under ``upsets``. Not a test.
Run: python benchmarks/upsets.py --rounds 5
"""

from __future__ import annotations

import argparse
import json
import queue
import signal
import subprocess
import time
from collections.abc import Callable
from typing import Any

import zenoh

from _common import CLI, free_port, percentile, read_value, record, stamp, steal_s
from protocol.datavalue import encode_write_request
from protocol.keys import event_key, write_key
from protocol.session import make_config, open_session

DEADLINE_S = 30.0
CYCLE_S = 0.05  # the controller's default cycle
STORM_WRITES = 2000


def _wait(predicate: Callable[[], bool], timeout: float = DEADLINE_S) -> None:
    """Poll ``predicate`` until it holds; SystemExit naming the wait when it does not in ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise SystemExit(f"gave up waiting ({timeout:.0f} s): {predicate.__doc__ or predicate}")
        time.sleep(0.01)


def _alarm(inbox: queue.Queue[tuple[float, dict]], name: str, active: bool) -> float:
    """The arrival time (monotonic) of the next ``name`` alarm with ``active``."""
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        try:
            at, event = inbox.get(timeout=0.1)
        except queue.Empty:
            continue
        if event.get("alarm") == name and event.get("active") is active:
            return at
    raise SystemExit(f"no {name} alarm with active={active} within {DEADLINE_S:.0f} s")


class Bench:
    """The bench's two processes, restarted by role."""

    def __init__(self, endpoint: str, bench: str) -> None:
        """Nothing runs until ``start``."""
        self.endpoint, self.bench = endpoint, bench
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, role: str) -> None:
        """Start ``role`` (controller or plant) on the bench's endpoint."""
        where = ["--listen", self.endpoint] if role == "controller" else ["--connect", self.endpoint]
        self.procs[role] = subprocess.Popen([*CLI, role, "--bench", self.bench, *where], stderr=subprocess.DEVNULL)

    def kill(self, role: str) -> float:
        """SIGKILL ``role`` and reap it; the monotonic time of the kill."""
        proc = self.procs[role]
        proc.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        proc.wait()
        return killed

    def stop(self) -> None:
        """SIGTERM every process still running, SIGKILL after 10 s."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.procs.values():
            try:
                proc.wait(10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _subscribe(session: zenoh.Session, key: str) -> tuple[zenoh.Subscriber, queue.Queue[tuple[float, dict]]]:
    inbox: queue.Queue[tuple[float, dict]] = queue.Queue()
    sub = session.declare_subscriber(key, lambda s: inbox.put((time.monotonic(), json.loads(s.payload.to_bytes()))))
    return sub, inbox


def _plant_alive(session: zenoh.Session, bench: str) -> Callable[[], bool]:
    def alive() -> bool:
        """the controller sees the plant (diag/ctrl/plant_alive)"""
        return read_value(session, bench, "diag/ctrl/plant_alive") is True

    return alive


def _kill_rounds(bench: Bench, session: zenoh.Session, rounds: int) -> dict[str, list[float]]:
    """Per round, the ms from each SIGKILL to the alarm that announces it."""
    plant_sub, plant_lost = _subscribe(session, event_key("alarm", bench=bench.bench))
    ctrl_sub, ctrl_lost = _subscribe(session, event_key("plant/alarm", bench=bench.bench))
    found: dict[str, list[float]] = {"plant_lost_ms": [], "controller_lost_ms": []}
    try:
        for _ in range(rounds):
            killed = bench.kill("plant")
            found["plant_lost_ms"].append(1e3 * (_alarm(plant_lost, "plant_lost", True) - killed))
            bench.start("plant")
            _alarm(plant_lost, "plant_lost", False)
            killed = bench.kill("controller")
            found["controller_lost_ms"].append(1e3 * (_alarm(ctrl_lost, "controller_lost", True) - killed))
            bench.start("controller")
            _alarm(ctrl_lost, "controller_lost", False)
            _wait(_plant_alive(session, bench.bench))
    finally:
        plant_sub.undeclare()
        ctrl_sub.undeclare()
    return found


def _storm(session: zenoh.Session, bench: str) -> dict[str, float]:
    """2,000 lever writes as fast as they go: the cycles and overruns over the storm and the second after it."""
    publisher = session.declare_publisher(write_key("op/lever", bench=bench))
    try:
        _wait(lambda: bool(publisher.matching_status.matching))
        cycles, overruns = (read_value(session, bench, p) for p in ("diag/ctrl/cycle_count", "diag/ctrl/overruns"))
        started = time.monotonic()
        for i in range(STORM_WRITES):
            publisher.put(encode_write_request(round(i * 0.04 - 40.0, 2)))
        put_s = time.monotonic() - started
        time.sleep(1.0)
        wall = time.monotonic() - started
        ran = read_value(session, bench, "diag/ctrl/cycle_count") - cycles
        late = read_value(session, bench, "diag/ctrl/overruns") - overruns
    finally:
        publisher.undeclare()
    return {
        "writes": STORM_WRITES,
        "puts_s": round(put_s, 4),
        "cycles": ran,
        "cycles_nominal": round(wall / CYCLE_S, 1),
        "cycle_rate_pct": round(100.0 * ran * CYCLE_S / wall, 1),
        "overruns": late,
    }


def _spread(ms: list[float]) -> dict[str, float]:
    return {"p50": round(percentile(ms, 0.5), 1), "max": round(max(ms), 1), "all": [round(m, 1) for m in ms]}


def main() -> None:
    """Start a bench, time the kills' alarms and the storm, stop it, print and record."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="kills of each role (default 5)")
    args = parser.parse_args()
    endpoint, bench = f"tcp/127.0.0.1:{free_port()}", f"upsets{free_port()}"
    running = Bench(endpoint, bench)
    stolen = steal_s()
    try:
        running.start("controller")
        running.start("plant")
        config = make_config("operator", listen=(), connect=(endpoint,))
        with open_session(config) as session:
            _wait(_plant_alive(session, bench))
            kills = _kill_rounds(running, session, args.rounds)
            storm = _storm(session, bench)
    finally:
        running.stop()
    figures: dict[str, Any] = {
        **stamp(f"python benchmarks/upsets.py --rounds {args.rounds}"),
        "plant_lost_ms": _spread(kills["plant_lost_ms"]),
        "controller_lost_ms": _spread(kills["controller_lost_ms"]),
        "storm": storm,
        "steal_s": round(steal_s() - stolen, 2),
    }
    print(f"plant_lost after a plant SIGKILL: p50 {figures['plant_lost_ms']['p50']} ms, max {figures['plant_lost_ms']['max']} ms")
    print(f"controller_lost after a controller SIGKILL: p50 {figures['controller_lost_ms']['p50']} ms, "
          f"max {figures['controller_lost_ms']['max']} ms")
    print(f"write storm of {STORM_WRITES} puts in {storm['puts_s']} s: {storm['cycles']} cycles of "
          f"{storm['cycles_nominal']} nominal ({storm['cycle_rate_pct']} %), {storm['overruns']} overruns")
    print(f"steal {figures['steal_s']} s")
    record("upsets", figures)


if __name__ == "__main__":
    main()
