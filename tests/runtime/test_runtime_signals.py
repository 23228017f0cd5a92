"""runtime.signals: a start-up that a signal ends at once, even where the signal's exception is swallowed."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from runtime.signals import PARENT_ENV, parent_of

ROOT = Path(__file__).resolve().parents[2]

# A start-up whose Python code runs inside a C caller, as numba's compile runs inside llvmlite's
# ctypes callbacks: an exception raised there is printed by ctypes and dropped, and the loop goes on.
_SWALLOWING_STARTUP = textwrap.dedent(
    """
    import ctypes, signal, sys, time
    from runtime.signals import interruptible

    callback = ctypes.CFUNCTYPE(None)(lambda: time.sleep(0.01))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a job a script started in the background inherits it
    try:
        with interruptible():
            print("compiling", flush=True)
            while True:
                callback()
    except KeyboardInterrupt:
        sys.exit(130)
    """
)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_in_a_start_up_ends_it_with_its_code_even_where_a_c_callback_swallows_its_exception(sig, code) -> None:
    child = subprocess.Popen(
        [sys.executable, "-c", _SWALLOWING_STARTUP], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline() == "compiling\n"  # type: ignore[union-attr]
        child.send_signal(sig)
        assert child.wait(timeout=60.0) == code  # the grace is 2 s; the deadline is for a start-up that went on
        assert "Traceback" not in child.stderr.read()  # type: ignore[union-attr]
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


def test_a_process_knows_the_up_that_started_it_by_the_pid_in_its_environment() -> None:
    assert parent_of({PARENT_ENV: "4321"}) == 4321
    assert parent_of({}) is None  # run on its own
    assert parent_of({PARENT_ENV: ""}) is None and parent_of({PARENT_ENV: "up"}) is None  # nothing a PID
