"""The offline run's first compilation: both sides at once, the controller's in a child process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from offline.first_compile import compile_first_run, compile_sides
from offline.manoeuvres import crash_stop, run_manoeuvres
from offline.shipfile import load_ship
from runtime.jit import COMPILED

# The command as a terminal's foreground job starts it: SIGINT as Python sets it up. A job that a
# script put in the background (CI's, often) inherits SIGINT ignored, and passes that on.
_AS_FROM_A_TERMINAL = [
    sys.executable, "-c",
    "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "from hil_bench.cli import main; sys.exit(main(sys.argv[1:]))",
]  # fmt: skip


def _children(pid: int) -> list[int]:
    """The processes ``pid`` has started and not yet reaped (Linux /proc)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def test_the_controllers_compilation_runs_as_a_process_of_its_own() -> None:
    result = subprocess.run([sys.executable, "-m", "offline.first_compile"], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr


def test_both_sides_compiled_at_once_leave_a_run_that_needs_no_more_of_them() -> None:
    ship = load_ship()
    assert compile_sides(ship) >= 0.0
    (result,) = run_manoeuvres([ship.plant], [ship.automation], [crash_stop(max_duration_s=2.0)])
    assert result.series.time_s[-1] == pytest.approx(2.0)


def test_a_run_on_cached_kernels_says_nothing_of_compiling(capsys: pytest.CaptureFixture[str]) -> None:
    ship = load_ship()
    run_manoeuvres([ship.plant], [ship.automation], [crash_stop(max_duration_s=1.0)])  # cached from here on
    compile_first_run(ship)
    assert "compiling" not in capsys.readouterr().err


@pytest.mark.skipif(not COMPILED, reason="nothing compiles with HIL_BENCH_PURE=1")
def test_the_first_run_says_it_compiles_and_ctrl_c_stops_it_with_its_child(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}  # a cold cache of its own
    run = subprocess.Popen(
        [*_AS_FROM_A_TERMINAL, "simulate", "crash-stop", "--out", str(tmp_path / "out")], stderr=subprocess.PIPE, text=True, env=env,
        start_new_session=True,
    )  # fmt: skip
    try:
        assert "compiling the models: first run only" in run.stderr.readline()  # type: ignore[union-attr]
        deadline = time.monotonic() + 60.0
        while not (children := _children(run.pid)) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert children, "the controller's compilation did not start in a process of its own"
        run.send_signal(signal.SIGINT)
        assert run.wait(timeout=120.0) == 130  # the deadline is for a run that compiles on, not a speed
        assert "Traceback" not in run.stderr.read()  # type: ignore[union-attr]
        # the child goes with it: killed by it, or by the kernel's parent-death signal (runtime.signals)
        deadline = time.monotonic() + 30.0
        while any(Path(f"/proc/{c}").exists() for c in children) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(Path(f"/proc/{c}").exists() for c in children)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
