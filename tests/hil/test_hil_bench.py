"""The whole bench in real processes: HIL against offline, a lost controller, ``hil-bench up``.

The slam start runs at time scale 10 with a 50 ms plant step and a 100 ms control cycle,
and the offline reference at the same steps. At time scale 10 the defaults leave 1 ms of
wall clock per 10 ms plant step and 5 ms per 50 ms cycle, while one step of the plant model
alone takes about 0.9 ms of Python on the bench machine and one control cycle 3.5-4 ms
(the ShipController step 1.5-2 ms, publishing 68 tags 1.2-1.8 ms); on a shared 2-core
machine the two processes then starve and their clocks part. The speed 60 s into the slam
start differs by 0.04 % between 10 and 50 ms plant steps and by 0.07 % between 50 and 100 ms
cycles (offline, measured), so the comparison loses nothing. The comparison needs the bench to have kept real time: if
the controller's simulated clock ran more than MAX_DRIFT_S behind or ahead of the plant's
on average during the manoeuvre, the test is skipped with the numbers, since the result then measures
the machine's load rather than the bench.
"""

from __future__ import annotations

import os
import signal
import subprocess

import numpy as np
import pytest
import zenoh

from client_plant.plant import PlantParams
from client_plant.runner import load_plant_config, rest_state
from offline.coupling import BridgeProgram, CoupledSystem, run
from protocol.datavalue import decode
from protocol.frame import decode_write_batch
from protocol.keys import tag_key, writes_key
from server_controller.ship_controller import ShipController
from server_controller.tag_server import load_automation

KNOT = 1852.0 / 3600.0  # m/s per knot
SCALE, PLANT_STEP, CYCLE = 10.0, 0.05, 0.1
SETTLE_S = 10.0  # simulated s at lever 0 before the slam start: the shafts reach the lever-0 point
# Ours: controller and plant are coupled only through the wall clock; when one of them cannot
# keep its deadlines their simulated clocks part, and the slam start's 1 rpm/s shaft-speed
# ramp runs late (or early) against the ship. Measured with the 2-core machine shared by other
# heavy jobs (load average 3-7): the controller's clock 5.0 s behind gave 5 % less speed at
# 60 s and 6.5 s behind 14 % less; within 0.1 s of the plant's, 0.1 %. 1 s keeps well under 3 %.
MAX_DRIFT_S = 1.0


def _subscribe(session: zenoh.Session, bench: str, path: str):
    return session.declare_subscriber(tag_key(path, bench=bench), zenoh.handlers.FifoChannel(1 << 16))


def _drain(subscriber, into: list[tuple[float, object]]) -> None:
    """Append (source_ts, value) of every Good sample received."""
    while (sample := subscriber.try_recv()) is not None:
        dv = decode(sample.payload)
        if dv.value is not None:
            into.append((dv.source_ts, dv.value))


DELTA_RPM = 10.0  # rpm: a slam start that gathers way fast, so 60 s is well into the acceleration


def _offline_speed_kn(lever_at_s: float, after_s: float) -> float:
    """Ship speed (kn) ``after_s`` after the slam start in the in-process coupling, from the bench's start."""
    params = PlantParams.from_configs([load_plant_config(None, PLANT_STEP)])
    controller = ShipController.from_configs([load_automation(None, CYCLE)])
    controller.set_tuning(delta_rpm=DELTA_RPM)
    controller.reset(0.0, 0)
    system = CoupledSystem(controller, params, rest_state(params))
    program = BridgeProgram(
        times_s=np.array([0.0, lever_at_s]),
        lever_pct=np.array([[0.0, 100.0]]),
        mode=np.zeros(1),
        rudder_rad=np.zeros((1, 2)),
    )
    series = run(system, program, lever_at_s + after_s + 1.0)
    return float(np.interp(lever_at_s + after_s, series.time_s, series.plant.nu[:, 0, 0])) / KNOT


@pytest.mark.parametrize("model", ["compiled", "numpy"])
def test_a_slam_start_on_the_bench_matches_the_offline_run(hil, tmp_path, model) -> None:
    with hil.running_bench(
        tmp_path, with_plant=True, time_scale=SCALE, plant_step=PLANT_STEP, cycle=CYCLE, model=model
    ) as bench:
        with hil.operator_session(bench.endpoint) as session:
            paths = ("field/ship/speed", "diag/plant/sim_time_s", "ctrl/logic", "diag/ctrl/cycle_count")
            subs = {p: _subscribe(session, bench.bench, p) for p in paths}
            got: dict[str, list[tuple[float, object]]] = {p: [] for p in subs}

            def pump() -> None:
                for path, sub in subs.items():
                    _drain(sub, got[path])

            def sim_time() -> float:
                pump()
                return float(got["diag/plant/sim_time_s"][-1][1]) if got["diag/plant/sim_time_s"] else 0.0

            try:
                assert hil.wait_until(lambda: sim_time() >= SETTLE_S, timeout=30.0), "the plant did not run"
                # tuned live, as an operator would, to the brisk slam start the offline run uses
                assert hil.write(session, bench.bench, "op/tuning/delta_rpm", DELTA_RPM).status.name == "Good"
                assert hil.write(session, bench.bench, "op/lever", 100.0).status.name == "Good"
                # The slam start begins in the first cycle whose ctrl/logic is slam_start (1).
                assert hil.wait_until(lambda: sim_time() > 0 and any(v == 1 for _, v in got["ctrl/logic"]))
                started = min(ts for ts, v in got["ctrl/logic"] if v == 1)
                times = np.asarray(got["diag/plant/sim_time_s"])
                lever_at = float(times[times[:, 0] <= started][-1, 1])
                assert hil.wait_until(lambda: sim_time() >= lever_at + 61.0, timeout=60.0)
            finally:
                for sub in subs.values():
                    sub.undeclare()
    # A field sample and the plant's sim time written in the same step share the step's timestamp.
    clock = dict(got["diag/plant/sim_time_s"])
    pairs = np.asarray([(clock[ts], v) for ts, v in got["field/ship/speed"] if ts in clock])
    hil_kn = float(np.interp(lever_at + 60.0, pairs[:, 0], pairs[:, 1]))
    offline_kn = _offline_speed_kn(lever_at, 60.0)
    assert offline_kn > 15.0  # a real slam start: the reference ship makes 19-20 kn after 60 s
    assert all(f"{model} model" in (tmp_path / f"{role}.log").read_text() for role in ("controller", "plant"))
    summaries = [(tmp_path / f"{role}.log").read_text().strip().splitlines()[-1] for role in ("controller", "plant")]
    report = f"HIL {hil_kn:.3f} kn, offline {offline_kn:.3f} kn at +60 s; " + "; ".join(summaries)
    drift = _clock_drift_s(got, lever_at, lever_at + 60.0)
    report += f"; the controller's clock ran {drift:+.2f} s behind the plant's on average"
    print(report)
    if abs(drift) > MAX_DRIFT_S:
        pytest.skip(f"the machine did not give the bench real time: {report}")
    assert abs(hil_kn - offline_kn) <= 0.03 * offline_kn, report


def _clock_drift_s(got: dict[str, list[tuple[float, object]]], start_s: float, end_s: float) -> float:
    """Mean offset of the controller's simulated clock against the plant's over [start_s, end_s] (s).

    Each process's lateness is the wall time of its cycle k (its DataValue's source time)
    after the ideal t_0 + k T, t_0 taken at its most punctual cycle; their difference times
    the time scale is how far the controller's clock ran behind the plant's (ahead if < 0).
    """
    plant = np.asarray(got["diag/plant/sim_time_s"], dtype=float)
    ctrl = np.asarray(got["diag/ctrl/cycle_count"], dtype=float)
    plant_late = plant[:, 0] - plant[:, 1] / SCALE
    ctrl_late = ctrl[:, 0] - ctrl[:, 1] * CYCLE / SCALE
    plant_late -= plant_late.min()
    ctrl_late -= ctrl_late.min()
    plant_then = np.interp(ctrl[:, 0], plant[:, 0], plant[:, 1])
    window = (plant_then >= start_s) & (plant_then <= end_s)
    plant_late_then = np.interp(ctrl[window, 0], plant[:, 0], plant_late)
    return float(np.mean(ctrl_late[window] - plant_late_then) * SCALE)


def test_the_plant_keeps_running_when_the_controller_is_killed(hil, spawn) -> None:
    endpoint, bench = hil.free_endpoint(), f"k{os.getpid()}"
    scale = ["--time-scale", repr(SCALE)]
    controller = spawn("controller", "--listen", endpoint, "--bench", bench, *scale)
    plant = spawn("plant", "--connect", endpoint, "--bench", bench, *scale, "--step", repr(PLANT_STEP))
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        # The plant's own writes, seen directly: they go on whether a server takes them or not.
        counts = session.declare_subscriber(writes_key(bench=bench), zenoh.handlers.RingChannel(1))
        try:
            assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
            controller.send_signal(signal.SIGKILL)
            controller.wait()
            first = _step_count(hil, counts)
            waits_before = _voluntary_switches(plant.pid)
            assert hil.wait_until(lambda: _step_count(hil, counts) >= first + 100, timeout=20.0)
            waits = _voluntary_switches(plant.pid) - waits_before
            assert plant.poll() is None
            # A paced loop gives up the CPU before each step that is not late; one that spins never does.
            assert waits >= 10, f"the plant spins: its stepping thread waited {waits} times in 100 steps"
            # A controller back on the same endpoint finds the plant again.
            spawn("controller", "--listen", endpoint, "--bench", bench, *scale)
            assert hil.wait_for_server(session, bench)
            assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
        finally:
            counts.undeclare()
    assert plant.poll() is None


def test_roles_that_spin_before_their_deadlines_run_the_bench_and_stop_cleanly(hil, spawn) -> None:
    endpoint, bench = hil.free_endpoint(), f"s{os.getpid()}"
    controller = spawn("controller", "--listen", endpoint, "--bench", bench, "--spin-ms", "1")
    plant = spawn("plant", "--connect", endpoint, "--bench", bench, "--spin-ms", "0.5")
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        counts = session.declare_subscriber(writes_key(bench=bench), zenoh.handlers.RingChannel(1))
        try:
            assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
            first = _step_count(hil, counts)
            assert hil.wait_until(lambda: _step_count(hil, counts) >= first + 50, timeout=20.0)
        finally:
            counts.undeclare()
    for child in (plant, controller):
        child.send_signal(signal.SIGINT)
        assert child.wait(timeout=10) == 0
    assert "spin 1 ms" in spawn.log_of(1, "controller")
    plant_log = spawn.log_of(2, "plant")
    assert "spin 0.5 ms" in plant_log and "stopped: " in plant_log


def _step_count(hil, subscriber) -> int:
    """The newest step count the plant wrote in its write batch (waits for one)."""
    box: list[int] = []

    def got() -> bool:
        sample = subscriber.try_recv()
        if sample is not None:
            box.append(int(decode_write_batch(sample.payload)["diag/plant/step_count"].value))  # type: ignore[arg-type]
        return bool(box)

    assert hil.wait_until(got)
    return box[-1]


def _voluntary_switches(pid: int) -> int:
    """How often the main thread of a process gave up the CPU of its own accord (it waited), from /proc."""
    with open(f"/proc/{pid}/task/{pid}/status") as status:
        for line in status:
            if line.startswith("voluntary_ctxt_switches:"):
                return int(line.split()[1])
    raise AssertionError(f"no voluntary_ctxt_switches in /proc/{pid}/task/{pid}/status")


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_up_runs_both_roles_and_its_logger_and_leaves_no_child_behind(hil, tmp_path, stop_signal) -> None:
    endpoint, bench = hil.free_endpoint(), f"u{os.getpid()}{int(stop_signal)}"
    log = tmp_path / "up.log"
    tag_log = tmp_path / "tags" / "run.csv"
    with log.open("wb") as err:
        up = subprocess.Popen(
            [*hil.CLI, "up", "--no-panel", "--log", str(tag_log), "--listen", endpoint, "--bench", bench],
            stderr=err,
            start_new_session=True,
        )
        children: list[int] = []
        try:
            with hil.operator_session(endpoint) as session:
                assert hil.wait_for_server(session, bench), log.read_text()
                assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True)
            children = hil.children_of(up.pid)
            assert len(children) == 3  # controller, plant, tag logger
            assert hil.wait_until(lambda: tag_log.exists() and tag_log.stat().st_size > 1000)
            up.send_signal(stop_signal)
            assert up.wait(15.0) == 0
        finally:
            hil.stop_process(up)
            for pid in children:  # never leave one behind, even when the test fails
                if hil.alive(pid):
                    os.kill(pid, signal.SIGKILL)
    assert not any(hil.alive(pid) for pid in children)
    assert f"tag log written to {tag_log}" in log.read_text()
    header, *rows = tag_log.read_text().splitlines()
    assert header == "recv_time,key,value,status,source_ts,server_ts,seq"
    assert any(f"hil/{bench}/tag/field/ship/speed" in row for row in rows)


def test_up_stops_the_bench_and_fails_when_a_role_cannot_start(hil, spawn, tmp_path) -> None:
    endpoint = hil.free_endpoint()
    spawn("controller", "--listen", endpoint, "--bench", "taken")  # holds the port
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, "taken")
    result = subprocess.run(
        [*hil.CLI, "up", "--no-panel", "--no-log", "--listen", endpoint, "--bench", "other"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1
    assert "the controller ended with code 2" in result.stderr
