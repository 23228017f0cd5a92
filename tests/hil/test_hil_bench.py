"""The whole bench in real processes: HIL against offline, a lost controller, ``hil-bench up``.

The slam start runs at time scale 10 with a 50 ms plant step and a 100 ms control cycle. On a
shared 2-core machine the two processes may not keep their deadlines, and then their
simulated clocks part: the controller's cycles fall late (or early) against the plant's
steps, which changes the run (the controller's clock 5 s behind gave 5 % less speed at 60 s).
So the offline reference is not the coupling's regular schedule but the bench's own: from
the tags, the plant step each controller cycle read (the server's diag/plant/sim_time_s of
that cycle) and the first plant step that held its commands (the plant's
diag/plant/command_seq), replayed offline with the same models
(``offline.coupling.CoupledSystem.replay``). Whatever the machine did, the bench and its
replay must then agree to rounding; a bench that computes, converts or exchanges something
wrongly does not. How far the real-time bench strays from the regular schedule under load is
the benchmarks' to say.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess

import numpy as np
import pytest
import zenoh

from client_plant._runner_io import idle_inputs
from client_plant.plant import Plant, plant_params
from client_plant.runner import load_plant_config, rest_state
from offline.bench_run import apply_steps
from offline.coupling import CoupledSystem, CycleSchedule
from protocol.datavalue import decode
from protocol.frame import decode_write_batch
from protocol.keys import tag_key, writes_key
from protocol.status import StatusCode
from server_controller.ship_controller import ShipController
from server_controller.tag_server import load_automation

pytestmark = pytest.mark.long(44)  # s, its tests together: scheduled first (tests/conftest.py)

KNOT = 1852.0 / 3600.0  # m/s per knot
SCALE, PLANT_STEP, CYCLE = 10.0, 0.05, 0.1
SETTLE_S = 10.0  # simulated s at lever 0 before the slam start: the shafts reach the lever-0 point
DELTA_RPM = 10.0  # rpm: a slam start that gathers way fast, so 60 s is well into the acceleration
# The replay is the bench's run to rounding: the same models, the same cycles on the same plant
# steps. What may part them is last-bit arithmetic (the compiled kernels against the numpy
# models, 1e-12 a step; the tags' engineering units converted back). Measured: equal to the bit
# at 60 s, with 100-400 overruns on a loaded machine. A wrong unit, a lost or reordered
# command or a cycle on the wrong data shows in percent.
AGREEMENT = 1e-9


def _subscribe(session: zenoh.Session, bench: str, path: str):
    return session.declare_subscriber(tag_key(path, bench=bench), zenoh.handlers.FifoChannel(1 << 16))


Samples = dict[int, tuple[float, object, StatusCode]]  # by publication number seq: (source_ts, value, status)


def _drain(subscriber, into: Samples) -> None:
    """Keep every sample received by its publication number."""
    while (sample := subscriber.try_recv()) is not None:
        dv = decode(sample.payload)
        into[dv.seq] = (dv.source_ts, dv.value, dv.status)


def _schedule(steps: list[tuple[int, float, int]], cycles: Samples, used: Samples) -> tuple[CycleSchedule, int]:
    """The bench's cycles in plant steps, and the step the slam start read.

    ``steps`` are the plant's write batches (step, ship speed, the cycle whose commands the
    step held: diag/plant/command_seq); ``cycles`` the ctrl/logic samples by their cycle's
    seq, ``used`` the server's diag/plant/sim_time_s by the same seq: the plant step whose
    values the cycle read. A cycle is one whose ctrl/logic came Good (a cycle on stale data
    steps nothing); its commands acted from the first step that held them or a later cycle's.
    """
    index = np.asarray([j for j, _, _ in steps], dtype=np.int64)
    held = np.asarray([k for _, _, k in steps], dtype=np.int64)
    good = sorted(
        (seq, v) for seq, (_, v, status) in cycles.items() if status is StatusCode.Good and used.get(seq, (0, None))[1] is not None
    )
    seqs = [seq for seq, _ in good]
    sampled = [round(float(used[seq][1]) / PLANT_STEP) for seq in seqs]  # type: ignore[arg-type]
    # every plant step is seen here, so the first that held a cycle's commands is the one they acted from
    applied = apply_steps(seqs, sampled, index, held)
    logged = [(s, int(a), v) for s, a, (_, v) in zip(sampled, applied, good) if a >= 0]
    sample = np.asarray([s for s, _, _ in logged], dtype=np.int64)
    apply = np.asarray([a for _, a, _ in logged], dtype=np.int64)
    slam = int(np.flatnonzero(np.asarray([v for _, _, v in logged]) == 1)[0])
    return CycleSchedule(sample, apply, np.where(np.arange(len(logged)) >= slam, 100.0, 0.0)), int(sample[slam])


def _replayed_speed_kn(schedule: CycleSchedule, at_step: int) -> float:
    """Ship speed (kn) at the start of plant step ``at_step`` in the offline replay of ``schedule``."""
    params = plant_params(load_plant_config(None, PLANT_STEP))
    controller = ShipController.from_configs([load_automation(None, CYCLE)])
    controller.set_tuning(delta_rpm=DELTA_RPM)  # written before the lever, it acts only in the slam start
    controller.reset(0.0, 0)
    system = CoupledSystem(controller, Plant([params], [rest_state(params)]))
    outs = system.replay(schedule, at_step + 1, idle_inputs())
    return float(outs[at_step].nu[0, 0]) / KNOT


@pytest.mark.parametrize("model", ["compiled", "numpy"])
def test_a_slam_start_on_the_bench_matches_its_offline_replay(hil, spawn, tmp_path, model) -> None:
    with hil.running_bench(tmp_path, with_plant=False, time_scale=SCALE, cycle=CYCLE, model=model) as bench:
        with hil.operator_session(bench.endpoint) as session:
            # Every plant step as written, every cycle's logic and the plant step it read, from
            # before the plant starts: the log holds the whole run.
            writes = session.declare_subscriber(writes_key(bench=bench.bench), zenoh.handlers.FifoChannel(1 << 16))
            logic = _subscribe(session, bench.bench, "ctrl/logic")
            held = _subscribe(session, bench.bench, "diag/plant/sim_time_s")
            scale, step = ("--time-scale", repr(SCALE)), ("--step", repr(PLANT_STEP))
            plant = spawn("plant", "--connect", bench.endpoint, "--bench", bench.bench, *scale, *step, "--model", model)
            steps: list[tuple[int, float, int]] = []
            cycles: Samples = {}
            used: Samples = {}

            def sim_time() -> float:
                while (sample := writes.try_recv()) is not None:
                    batch = {path: w.value for path, w in decode_write_batch(sample.payload).items()}
                    step = round(float(batch["diag/plant/sim_time_s"]) / PLANT_STEP)  # type: ignore[arg-type]
                    steps.append((step, float(batch["field/ship/speed"]), int(batch["diag/plant/command_seq"])))  # type: ignore[arg-type]
                _drain(logic, cycles)
                _drain(held, used)
                return steps[-1][0] * PLANT_STEP if steps else 0.0

            try:
                assert hil.wait_until(lambda: sim_time() >= SETTLE_S, timeout=30.0), "the plant did not run"
                # tuned live, as an operator would, to the brisk slam start the replay uses
                assert hil.write(session, bench.bench, "op/tuning/delta_rpm", DELTA_RPM).status.name == "Good"
                assert hil.write(session, bench.bench, "op/lever", 100.0).status.name == "Good"
                # The slam start begins in the first cycle whose ctrl/logic is slam_start (1).
                assert hil.wait_until(lambda: sim_time() > 0 and any(v == 1 for _, v, _ in cycles.values()))
                first = min(seq for seq, (_, v, _) in cycles.items() if v == 1)
                assert hil.wait_until(lambda: sim_time() > 0 and first in used)
                lever_at = float(used[first][1])  # type: ignore[arg-type]  # the plant's time the slam start read
                assert hil.wait_until(lambda: sim_time() >= lever_at + 61.0, timeout=60.0)
            finally:
                writes.undeclare()
                logic.undeclare()
                held.undeclare()
                hil.stop_process(plant)  # its summary is its log's last line
    schedule, slam_step = _schedule(steps, cycles, used)
    # 60 s into the slam start, or the first step after it that reached us (the plant's writes may drop one)
    at_step, hil_kn = next((j, kn) for j, kn, _ in steps if j >= slam_step + round(60.0 / PLANT_STEP))
    replay_kn = _replayed_speed_kn(schedule, at_step)
    assert replay_kn > 15.0  # a real slam start: the reference ship makes 19-20 kn after 60 s
    logs = [(tmp_path / "controller.log").read_text(), spawn.log_of(1, "plant")]
    assert all(f"{model} model" in log for log in logs)
    summaries = [log.strip().splitlines()[-1] for log in logs]
    lag = schedule.apply_step - schedule.sample_step
    report = (
        f"HIL {hil_kn:.6f} kn, replay {replay_kn:.6f} kn at +60 s (relative difference {abs(hil_kn - replay_kn) / replay_kn:.1e}); "
        f"{len(lag)} cycles, commands acting "
        f"{lag.mean():.2f} plant steps after their sample (max {lag.max()}); " + "; ".join(summaries)
    )
    print(report)
    assert abs(hil_kn - replay_kn) <= AGREEMENT * replay_kn, report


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


def test_up_stops_the_bench_and_fails_when_a_role_cannot_start(hil, tmp_path) -> None:
    # What up checks first (arguments, ship file, a busy port) never gets this far
    # (tests/hil/test_hil_cli.py); a site's zenoh file whose router is not there does: the
    # controller dials it (the plant is told where to connect) and, told to, gives up at its start.
    site = tmp_path / "site.json5"
    site.write_text('{ connect: { endpoints: ["tcp/127.0.0.1:1"], exit_on_failure: true, timeout_ms: 100 } }\n')
    result = subprocess.run(
        [*hil.CLI, "up", "--no-panel", "--no-log", "--listen", hil.free_endpoint(), "--bench", "other", "--config", str(site)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1
    # Both roles dial it: the one whose session gives up first is the one up names.
    assert re.search(r"the (controller|plant) ended with code 2; stopped the bench", result.stderr), result.stderr
