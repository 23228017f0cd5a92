"""Fixtures of the panel and logger tests: free ports, zenoh sessions that always close, bench processes by PID.

Real zenoh sessions on loopback with multicast off (protocol.session.make_config), each test
on ports of its own. Bench processes are ``python -m hil_bench.cli`` children, stopped by
PID (SIGTERM, then SIGKILL) and waited for when the fixture ends. Waits poll a condition
until a deadline; nothing sleeps for a fixed time.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from protocol.keys import browse_key
from protocol.session import make_config, open_session

DEADLINE_S = 15.0  # generous: a shared 2-core machine; the waits normally end in milliseconds
CLI = (sys.executable, "-m", "hil_bench.cli")
# The bench runs 5 times faster than the wall clock (at 10 the controller alone took 70 % of
# a core on the shared 2-core machine); the plant's step is 0.05 s so that its wall period is
# 10 ms (the ship file's 10 ms step at K = 5 would ask for 2 ms).
TIME_SCALE = 5.0
PLANT_STEP_S = 0.05


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def wait_until(predicate: Callable[[], bool], timeout: float = DEADLINE_S, poll: float = 0.01) -> bool:
    """Poll ``predicate`` until it holds (True) or ``timeout`` (s) passes (False)."""
    deadline = time.monotonic() + timeout
    pause = threading.Event()  # never set: a bounded pause between polls
    while not predicate():
        if time.monotonic() > deadline:
            return False
        pause.wait(poll)
    return True


def stop_process(child: subprocess.Popen[bytes], sig: int = signal.SIGTERM, grace: float = 10.0) -> int:
    """Signal the child by PID, SIGKILL after ``grace`` seconds; always waited for. Its exit code."""
    if child.poll() is None:
        child.send_signal(sig)
        try:
            child.wait(grace)
        except subprocess.TimeoutExpired:
            child.kill()
    return child.wait()


@contextmanager
def child_process(args: list[str], log: Path) -> Iterator[subprocess.Popen[bytes]]:
    """A ``hil-bench ARGS`` child (stderr to ``log``), stopped by PID on exit."""
    with log.open("wb") as err:
        child = subprocess.Popen([*CLI, *args], stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
        try:
            yield child
        finally:
            stop_process(child)


@contextmanager
def peer(role: str, **kwargs: object) -> Iterator[zenoh.Session]:
    """A zenoh session from make_config(role, ...), closed on exit."""
    with open_session(make_config(role, **kwargs)) as session:  # type: ignore[arg-type]
        yield session


@pytest.fixture
def endpoint() -> str:
    """A loopback endpoint on a free port, for this test's listening peer."""
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def open_peer() -> Iterator[Callable[..., zenoh.Session]]:
    """Open sessions with make_config(...) arguments; every one is closed when the test ends."""
    with ExitStack() as stack:

        def _open(role: str, **kwargs: object) -> zenoh.Session:
            return stack.enter_context(peer(role, **kwargs))

        yield _open


@dataclass(frozen=True)
class RunningBench:
    """A controller and a plant started for a test module."""

    endpoint: str
    bench: str
    logs: Path


def wait_for_server(session: zenoh.Session, bench: str, timeout: float = DEADLINE_S) -> bool:
    """True once the tag server's browse queryable is visible from ``session``."""
    querier = session.declare_querier(browse_key(bench=bench))
    try:
        return wait_until(lambda: bool(querier.matching_status.matching), timeout)  # type: ignore[attr-defined]
    finally:
        querier.undeclare()


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningBench]:
    """``hil-bench controller`` and ``hil-bench plant`` at time scale 5 on a free port, for one module."""
    logs = tmp_path_factory.mktemp("bench")
    port = free_port()
    endpoint, bench_id = f"tcp/127.0.0.1:{port}", f"p{port}"
    scale = ["--time-scale", repr(TIME_SCALE)]
    with ExitStack() as stack:
        stack.enter_context(
            child_process(["controller", "--listen", endpoint, "--bench", bench_id, *scale], logs / "controller.log")
        )
        plant = ["plant", "--connect", endpoint, "--bench", bench_id, *scale, "--step", repr(PLANT_STEP_S)]
        stack.enter_context(child_process(plant, logs / "plant.log"))
        with peer("operator", listen=(), connect=(endpoint,)) as session:
            assert wait_for_server(session, bench_id), (logs / "controller.log").read_text()
        yield RunningBench(endpoint, bench_id, logs)


PANEL_CLI = (sys.executable, "-m", "hil_bench.cli")  # the panel, log, log-convert and replay commands


class Tui:
    """The helpers of these tests, handed out by the ``tui`` fixture (test modules do not import conftest)."""

    DEADLINE_S = DEADLINE_S
    PANEL_CLI = PANEL_CLI
    wait_until = staticmethod(wait_until)
    stop_process = staticmethod(stop_process)
    peer = staticmethod(peer)
    wait_for_server = staticmethod(wait_for_server)


@pytest.fixture
def tui() -> type[Tui]:
    """The test helpers."""
    return Tui
