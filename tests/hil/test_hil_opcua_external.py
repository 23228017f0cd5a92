"""controller --external against the demo PLC (hil-bench opcua-plc): real processes, zenoh and asyncua on loopback.

- maps that do not fit the bench or the PLC are refused in one line, before anything starts,
  and a PLC not there is exit 3;
- a slam start through the PLC on the bench (the logger live) agrees with the offline run of
  its order within 3 % in time to 95 % speed and final speed (hil-bench compare's replay);
- the loop survives the PLC's restart (isochronous with the bench, ``--sync``), with the panel and the logger live: while the PLC is in
  STOP or gone the plant holds its commands (no cycle frame, its controller_lost alarm) and the
  tag server says plc_lost; the PLC back, its commands are taken again.
"""

from __future__ import annotations

import asyncio
import json
import os
import pty
import queue
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import numpy as np
import zenoh
from asyncua import Client, ua
from support import CLI, DEADLINE_S, free_port, opcua_serving, stop_process

from offline.bench_run import bench_cycles
from offline.compare import compare
from offline.compare_command import read_tag_table
from offline.shipfile import load_ship
from offline.steady_state import steady_states
from opcua_gateway.plc import DEMO_MAP, NAMESPACE_URI
from protocol.datavalue import decode
from protocol.keys import event_key, tag_key
from protocol.status import StatusCode

pytestmark = pytest.mark.long(104)  # s, its tests together: scheduled first (tests/conftest.py)

# The ship's own 50 ms cycle and scan at time scale 2, wall periods of 25 ms: the PLC's answer
# (10-20 ms through asyncua both ways on a loaded machine) is in for the next cycle or the one
# after. At time scale 5 and a 100 ms cycle (20 ms wall) it came two to three cycles late, and the
# ship's speed governor oscillated at lever 0, as it does offline with commands 0.2 s late.
SCALE, CYCLE, PLANT_STEP = 2.0, 0.05, 0.05
SETTLE_S, AFTER_S = 10.0, 100.0  # simulated s at lever 0, and after the slam start's order
RUN_NODE = f"nsu={NAMESPACE_URI};s=DemoPLC.Run"



def _write_plc(url: str, node: str, value: object, variant: ua.VariantType) -> None:
    """A client's write of one of the PLC's variables."""

    async def write() -> None:
        async with Client(url, timeout=DEADLINE_S) as client:
            uri, _, name = node.removeprefix("nsu=").partition(";s=")
            index = await client.get_namespace_index(uri)
            await client.get_node(ua.NodeId(name, index)).write_value(ua.DataValue(ua.Variant(value, variant)))

    asyncio.run(write())


def _plc(hil, spawn, url: str, scale: float, cycle: float | None = None, *more: str) -> subprocess.Popen[bytes]:
    """The demo PLC at ``url``, serving."""
    args = ["opcua-plc", "--endpoint", url, "--time-scale", repr(scale), *more] + (["--cycle", repr(cycle)] if cycle else [])
    child = spawn(*args)
    assert hil.wait_until(lambda: child.poll() is not None or opcua_serving(url), timeout=30.0)
    assert child.poll() is None, "the demo PLC ended"
    return child


def _read_map(tmp_path: Path) -> Path:
    """The demo map with the commands read every cycle instead of subscribed to."""
    path = tmp_path / "read.toml"
    text = DEMO_MAP.read_text()
    assert 'exchange = "subscription"' in text
    path.write_text(text.replace('exchange = "subscription"', 'exchange = "read"', 1))
    return path


def _refusals(runs: dict[str, list[str]]) -> dict[str, subprocess.CompletedProcess[str]]:
    """``controller ARGS`` of each run, all at once, each to its end (each is expected to refuse)."""
    started = {
        name: subprocess.Popen(
            [*CLI, "controller", "--listen", f"tcp/127.0.0.1:{free_port()}", *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        for name, args in runs.items()
    }  # fmt: skip
    done = {}
    try:
        for name, child in started.items():
            out, err = child.communicate(timeout=90)
            done[name] = subprocess.CompletedProcess(child.args, child.returncode, out, err)
    finally:
        for child in started.values():
            stop_process(child)  # type: ignore[arg-type]
    return done


def _one_line(done: subprocess.CompletedProcess[str], code: int) -> str:
    """The only line of a refusal, after its exit code is checked."""
    lines = done.stderr.splitlines()
    assert done.returncode == code and len(lines) == 1, done.stderr
    assert lines[0].startswith("hil-bench controller: error: "), lines[0]
    return lines[0]


def _alarms(session: zenoh.Session, key: str) -> tuple[zenoh.Subscriber, queue.Queue[dict]]:
    inbox: queue.Queue[dict] = queue.Queue()
    return session.declare_subscriber(key, lambda s: inbox.put(json.loads(s.payload.to_bytes()))), inbox


def _polled(inbox: queue.Queue[dict], name: str, timeout: float) -> Iterator[dict | None]:
    """The ``name`` alarm's events as they come, None after each 0.1 s with nothing queued, for ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            event = inbox.get(timeout=0.1)
        except queue.Empty:
            yield None
            continue
        if event.get("alarm") == name:
            yield event


def _next(inbox: queue.Queue[dict], name: str, active: bool, timeout: float = 20.0) -> dict:
    """The next ``name`` alarm event with ``active``."""
    for event in _polled(inbox, name, timeout):
        if event is not None and event.get("active") is active:
            return event
    raise AssertionError(f"no {name} alarm with active={active} within {timeout:g} s")


def _active_now(inbox: queue.Queue[dict], name: str, timeout: float = 20.0) -> dict:
    """The latest ``name`` alarm event, once it is a raise with none queued after it; the inbox drained.

    A loaded host may have raised and cleared the alarm before (a late answer): the state that
    holds is the one judged, not the first event queued.
    """
    latest: dict | None = None
    for event in _polled(inbox, name, timeout):
        if event is not None:
            latest = event
        elif latest is not None and latest.get("active") is True:
            return latest
    raise AssertionError(f"no {name} alarm raised and standing within {timeout:g} s (last: {latest})")


@contextmanager
def _panel(endpoint: str, bench: str, log: Path) -> Iterator[subprocess.Popen[bytes]]:
    """The operator panel on a pseudo-terminal of its own, logging to ``log``, its screen read and dropped."""
    master, slave = pty.openpty()
    child = subprocess.Popen(
        [*CLI, "panel", "--connect", endpoint, "--bench", bench, "--log", str(log)],
        stdin=slave, stdout=slave, stderr=slave, start_new_session=True,
        env={**os.environ, "TERM": "xterm-256color", "COLUMNS": "120", "LINES": "40"},
    )  # fmt: skip
    os.close(slave)
    done = threading.Event()

    def drain() -> None:
        while not done.is_set():
            try:
                if not os.read(master, 65536):
                    return
            except OSError:
                return

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        yield child
    finally:
        stop_process(child)
        done.set()
        os.close(master)
        reader.join(2.0)


# ------------------------------------------------------------------------ refusals


def test_a_map_naming_an_unknown_tag_is_refused_before_the_plc_is_even_reached(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(DEMO_MAP.read_text().replace('tag = "field/port/pitch"', 'tag = "field/port/pitch_ratio"'))
    url = f"opc.tcp://127.0.0.1:{free_port()}"  # nothing listens there
    done = _refusals(
        {
            "tag": ["--external", url, "--map", str(bad)],
            "absent": ["--external", url, "--map", str(DEMO_MAP)],
            "alone": ["--external", url],
        }
    )
    line = _one_line(done["tag"], 2)
    assert f"map {bad}: input " in line and "no tag 'field/port/pitch_ratio' in the bench's catalogue" in line
    assert f"the PLC at {url} is not reachable: connection refused" in _one_line(done["absent"], 3)
    assert "--external URL and --map FILE go together" in _one_line(done["alone"], 2)


def test_a_map_that_does_not_fit_the_plc_is_refused_in_one_line_and_nothing_starts(hil, spawn, tmp_path: Path) -> None:
    url = f"opc.tcp://127.0.0.1:{free_port()}"
    _plc(hil, spawn, url, 1.0)
    demo = DEMO_MAP.read_text()
    cases = {
        "missing": (demo.replace("DemoPLC.Inputs.Port.Pitch", "DemoPLC.Inputs.Port.Pitchh"),
                    "the PLC has no node nsu=urn:ship-propulsion-hil-bench:demo-plc;s=DemoPLC.Inputs.Port.Pitchh (BadNodeIdUnknown)"),
        "type": (demo.replace("Inputs.Lever", "@").replace("Inputs.PlantAlive", "Inputs.Lever").replace("@", "Inputs.PlantAlive"),
                 "DemoPLC.Inputs.PlantAlive is a Boolean; op/lever is a Double (takes Double, Float or an integer type)"),
        "folder": (demo.replace("DemoPLC.Outputs.Logic", "DemoPLC.Outputs", 1), "is not a Variable (its NodeClass is Object)"),
        "read-only": (demo.replace("DemoPLC.Inputs.BenchCycle", "DemoPLC.ScanCount"),
                      "the PLC does not let the bench write node nsu=urn:ship-propulsion-hil-bench:demo-plc;s=DemoPLC.ScanCount"),
        "namespace": (demo.replace("nsu=urn:ship-propulsion-hil-bench:demo-plc;s=DemoPLC.Heartbeat", "nsu=urn:elsewhere;s=DemoPLC.Heartbeat"),
                      "plc.heartbeat: the PLC has no namespace 'urn:elsewhere'"),
    }  # fmt: skip
    for name, (text, _) in cases.items():
        (tmp_path / f"{name}.toml").write_text(text)
    done = _refusals({name: ["--external", url, "--map", str(tmp_path / f"{name}.toml")] for name in cases})
    for name, (_, said) in cases.items():
        line = _one_line(done[name], 2)
        assert line.startswith(f"hil-bench controller: error: map {tmp_path / name}.toml: ") and said in line, (name, line)


# --------------------------------------------------------------------- slam start


def _time_to(t: np.ndarray, speed: np.ndarray, level: float) -> float:
    """The first time ``speed`` reaches ``level``."""
    reached = np.flatnonzero(speed >= level)
    assert len(reached), f"the ship never reached {level:.2f} kn"
    return float(t[reached[0]])


def test_a_slam_start_through_the_plc_agrees_with_the_offline_run(hil, spawn, tmp_path: Path) -> None:
    url, endpoint, bench = f"opc.tcp://127.0.0.1:{free_port()}", hil.free_endpoint(), f"x{free_port()}"
    log = tmp_path / "run.csv"
    _plc(hil, spawn, url, SCALE, CYCLE)  # scanning on its own clock
    where = ("--bench", bench, "--time-scale", repr(SCALE))
    spawn("controller", "--listen", endpoint, *where, "--cycle", repr(CYCLE), "--external", url, "--map", str(DEMO_MAP))
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench, timeout=30.0), (tmp_path / "controller-2.log").read_text()
        logger = spawn("log", "--out", str(log), "--connect", endpoint, "--bench", bench)
        assert hil.wait_until(lambda: log.exists() and log.stat().st_size > 4000)
        plant = spawn("plant", "--connect", endpoint, *where, "--step", repr(PLANT_STEP))

        def sim_time() -> float:
            dv = hil.read(session, bench, "diag/plant/sim_time_s")
            return float(dv.value) if dv.value is not None else 0.0

        assert hil.wait_until(lambda: sim_time() >= SETTLE_S, timeout=30.0), "the plant did not run"
        assert hil.read(session, bench, "ctrl/logic").status is StatusCode.Good  # the PLC's commands are taken
        assert hil.write(session, bench, "op/lever", 100.0).status is StatusCode.Good
        ordered_at = sim_time()
        assert hil.wait_until(lambda: sim_time() >= ordered_at + AFTER_S, timeout=2 * AFTER_S / SCALE + 30.0)
        hil.stop_process(plant)
        hil.stop_process(logger)  # it writes every queued row before it exits
    ship = load_ship()
    c = compare(bench_cycles(read_tag_table(log)), ship.plant, ship.automation)
    assert [(o.path, o.value) for o in c.orders] == [("op/lever", 100.0)]
    full_ahead = float(steady_states(ship).ship_speed_kn[-1])  # lever +100 %
    hil_kn, offline_kn = c.hil["field/ship/speed"], c.offline["field/ship/speed"]
    t_hil, t_off = (_time_to(c.time_s, v, 0.95 * full_ahead) for v in (hil_kn, offline_kn))
    signal, speed = c.differences["ctrl/port/engine_signal"], c.differences["field/ship/speed"]
    print(
        f"\ntime to 95 % speed ({0.95 * full_ahead:.2f} kn): bench through the PLC {t_hil:.2f} s, offline {t_off:.2f} s; "
        f"final speed {hil_kn[-1]:.3f} kn against {offline_kn[-1]:.3f} kn; largest differences: ship speed "
        f"{speed.max_pct:.2f} %, engine signal {signal.max_pct:.1f} % of their peaks (rms {signal.rms_pct:.2f} %, "
        f"shift {signal.shift_s:+.2f} s); timing {c.timing}"
    )
    # Within 3 % where the bench kept real time (the bar, as compare judges it); a host
    # so loaded that the bench's cycle overran (compare's timing says so) parts further, and
    # within 10 % the loop still sailed the slam start the PLC was given.
    bar = 0.03 if c.timing.kept_real_time else 0.10
    assert abs(t_hil - t_off) <= bar * t_off
    assert abs(hil_kn[-1] - offline_kn[-1]) <= bar * offline_kn[-1]
    assert offline_kn[-1] > 0.95 * full_ahead  # a whole slam start: the ship at speed


# ------------------------------------------------------------------ the PLC's restart


def test_the_loop_holds_the_commands_while_the_plc_is_stopped_or_gone_and_takes_it_up_again(hil, spawn, tmp_path: Path) -> None:
    url, endpoint, bench = f"opc.tcp://127.0.0.1:{free_port()}", hil.free_endpoint(), f"r{free_port()}"
    plc = _plc(hil, spawn, url, 2.0, None, "--sync")  # isochronous: a scan each bench cycle
    where = ("--bench", bench, "--time-scale", "2")
    spawn("controller", "--listen", endpoint, *where, "--external", url, "--map", str(_read_map(tmp_path)))
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench, timeout=30.0), (tmp_path / "controller-2.log").read_text()
        spawn("plant", "--connect", endpoint, *where)
        ours, inbox = _alarms(session, event_key("alarm", bench=bench))
        theirs, plant_inbox = _alarms(session, event_key("plant/alarm", bench=bench))
        try:
            with _panel(endpoint, bench, tmp_path / "panel.csv") as panel:

                def value(path: str) -> object:
                    return hil.read(session, bench, path).value

                good = lambda path: hil.read(session, bench, path).status is StatusCode.Good  # noqa: E731
                assert hil.wait_until(lambda: good("ctrl/port/engine_signal"), timeout=30.0)
                assert hil.write(session, bench, "op/lever", 50.0).status is StatusCode.Good
                assert hil.wait_until(lambda: value("ctrl/port/lever_ramped") > 20.0, timeout=30.0)  # under way

                # STOP: the server still answers, the heartbeat stands still
                _write_plc(url, RUN_NODE, False, ua.VariantType.Boolean)
                stopped = _next(inbox, "plc_lost", True)
                assert "heartbeat" in stopped["message"] and "unchanged" in stopped["message"], stopped
                _next(plant_inbox, "controller_lost", True)  # no frame: the plant holds its commands
                _write_plc(url, RUN_NODE, True, ua.VariantType.Boolean)
                _next(inbox, "plc_lost", False)
                _next(plant_inbox, "controller_lost", False)

                # gone: killed outright
                plc.send_signal(signal.SIGKILL)
                plc.wait()
                def holds_its_commands() -> bool:  # the plant runs on 50 steps, on the commands it held
                    seq, steps = value("diag/plant/command_seq"), value("diag/plant/step_count")
                    assert hil.wait_until(lambda: value("diag/plant/step_count") > steps + 50)
                    return value("diag/plant/command_seq") == seq

                assert hil.wait_until(holds_its_commands, timeout=30.0)
                seq = value("diag/plant/command_seq")
                gone, held = _active_now(inbox, "plc_lost"), _active_now(plant_inbox, "controller_lost")
                assert "connection" in gone["message"] or "no answer" in gone["message"], gone
                assert "held as set" in held["message"], held
                signal_pct = hil.read(session, bench, "ctrl/port/engine_signal")
                assert signal_pct.status is StatusCode.UncertainLastUsableValue
                assert f"{signal_pct.value:.1f} %" in held["message"]  # those the PLC last gave

                # back on the same endpoint: a cold start, taken up again
                ramped: queue.Queue[float] = queue.Queue()  # the commands' ramped lever as published, Good ones
                ramp = session.declare_subscriber(
                    tag_key("ctrl/port/lever_ramped", bench=bench),
                    lambda s: ramped.put(dv.value) if (dv := decode(s.payload)).status is StatusCode.Good else None,
                )
                try:
                    _plc(hil, spawn, url, 2.0, None, "--sync")
                    _next(inbox, "plc_lost", False, timeout=30.0)
                    _next(plant_inbox, "controller_lost", False)
                    assert hil.wait_until(lambda: value("diag/plant/command_seq") > seq)
                    assert hil.wait_until(lambda: good("ctrl/port/engine_signal"))
                    taken = [ramped.get(timeout=DEADLINE_S)]  # the new PLC's cold start: its ramp from lever 0 up to 50 %
                    while len(taken) < 5:
                        taken.append(ramped.get(timeout=DEADLINE_S))
                    assert taken[0] < 50.0 and taken == sorted(taken) and taken[-1] > taken[0], taken
                finally:
                    ramp.undeclare()
                assert panel.poll() is None  # the panel lived through it
        finally:
            ours.undeclare()
            theirs.undeclare()
    assert (tmp_path / "panel.csv").stat().st_size > 10_000  # the panel's logger logged along

