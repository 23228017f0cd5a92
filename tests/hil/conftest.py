"""Fixtures and helpers of the HIL tests: free loopback ports, bench processes that never outlive a test, zenoh clients.

Everything runs for real: ``python -m hil_bench.cli`` child processes and zenoh sessions on
loopback, each test (module) on ports of its own so that tests can run in parallel. Waits
poll a condition until a deadline; nothing sleeps for a fixed time.
"""

from __future__ import annotations

import os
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

from protocol.datavalue import DataValue, WriteReply, decode, decode_write_reply, encode_write_request
from protocol.keys import browse_key, tag_key, write_key
from protocol.session import make_config, open_session

DEADLINE_S = 10.0  # generous: a shared 2-core machine; the waits normally end in milliseconds
CLI = (sys.executable, "-m", "hil_bench.cli")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def free_endpoint() -> str:
    """A loopback zenoh endpoint on a free port."""
    return f"tcp/127.0.0.1:{free_port()}"


def wait_until(predicate: Callable[[], bool], timeout: float = DEADLINE_S, poll: float = 0.01) -> bool:
    """Poll ``predicate`` until it holds (True) or ``timeout`` (s) passes (False)."""
    deadline = time.monotonic() + timeout
    pause = threading.Event()
    while not predicate():
        if time.monotonic() > deadline:
            return False
        pause.wait(poll)
    return True


@contextmanager
def bench_process(args: list[str], log: Path) -> Iterator[subprocess.Popen[bytes]]:
    """A ``hil-bench`` child process (stderr to ``log``), stopped by PID and waited for on exit."""
    with log.open("wb") as err:
        child = subprocess.Popen([*CLI, *args], stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
        try:
            yield child
        finally:
            stop_process(child)


def stop_process(child: subprocess.Popen[bytes], grace: float = 5.0) -> None:
    """SIGTERM, then SIGKILL after ``grace`` seconds; always waited for."""
    if child.poll() is None:
        child.send_signal(signal.SIGTERM)
        try:
            child.wait(grace)
        except subprocess.TimeoutExpired:
            child.kill()
    child.wait()


def alive(pid: int) -> bool:
    """True if a process with this PID exists (and is not a zombie)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def children_of(pid: int) -> list[int]:
    """The PIDs of the direct children of ``pid`` (Linux /proc)."""
    found: list[int] = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/children") as f:
            found += [int(c) for c in f.read().split()]
    return found


@contextmanager
def operator_session(endpoint: str) -> Iterator[zenoh.Session]:
    """A client session connected to ``endpoint``, closed on exit."""
    with open_session(make_config("operator", listen=(), connect=(endpoint,))) as session:
        yield session


def wait_for_server(session: zenoh.Session, bench: str, timeout: float = DEADLINE_S) -> bool:
    """True once the tag server's browse queryable is visible from ``session``."""
    querier = session.declare_querier(browse_key(bench=bench))
    try:
        return wait_until(lambda: bool(querier.matching_status.matching), timeout)
    finally:
        querier.undeclare()


def read(session: zenoh.Session, bench: str, path: str) -> DataValue:
    """The DataValue of one tag, read through the Read service."""
    replies = [r.ok for r in session.get(tag_key(path, bench=bench), timeout=DEADLINE_S) if r.ok is not None]
    assert len(replies) == 1, f"expected one reply for {path}, got {len(replies)}"
    return decode(replies[0].payload)


def read_if_answered(session: zenoh.Session, bench: str, path: str, timeout: float = 1.0) -> DataValue | None:
    """The DataValue of one tag, or None when no server answered within ``timeout`` (s), as while routes form."""
    replies = [r.ok for r in session.get(tag_key(path, bench=bench), timeout=timeout) if r.ok is not None]
    return decode(replies[0].payload) if replies else None


def write(
    session: zenoh.Session, bench: str, path: str, value: object, attachment: bytes | None = None
) -> WriteReply:
    """An acknowledged write; the server's reply, ok or error."""
    replies = list(
        session.get(
            write_key(path, bench=bench),
            payload=encode_write_request(value),  # type: ignore[arg-type]
            attachment=attachment,
            timeout=DEADLINE_S,
        )
    )
    assert len(replies) == 1, f"expected one reply to the write of {path}, got {len(replies)}"
    reply = replies[0]
    payload = reply.ok.payload if reply.ok is not None else reply.err.payload  # type: ignore[union-attr]
    return decode_write_reply(payload)


def matched_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A publisher on ``key`` once a subscriber matches it (so the first put is not lost)."""
    publisher = session.declare_publisher(key)
    assert wait_until(lambda: bool(publisher.matching_status.matching)), f"nobody subscribes to {key}"
    return publisher


class Spawner:
    """Starts bench processes for one test and stops every one of them when it ends."""

    def __init__(self, stack: ExitStack, logs: Path) -> None:
        """Processes go on ``stack``; their stderr into files under ``logs``."""
        self._stack = stack
        self._logs = logs
        self._count = 0

    def __call__(self, *args: str) -> subprocess.Popen[bytes]:
        """Start ``hil-bench ARGS...``; it is stopped (SIGTERM, then SIGKILL) when the test ends."""
        self._count += 1
        log = self._logs / f"{args[0]}-{self._count}.log"
        return self._stack.enter_context(bench_process(list(args), log))

    def log_of(self, index: int, role: str) -> str:
        """The stderr of the ``index``-th process started (1-based), whose command was ``role``."""
        return (self._logs / f"{role}-{index}.log").read_text()


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator[Spawner]:
    """Start bench processes that never outlive the test."""
    with ExitStack() as stack:
        yield Spawner(stack, tmp_path)


@dataclass(frozen=True)
class RunningBench:
    """A bench started for a test module: its endpoint, bench id and processes."""

    endpoint: str
    bench: str
    controller: subprocess.Popen[bytes]
    plant: subprocess.Popen[bytes] | None


@contextmanager
def running_bench(
    logs: Path,
    *,
    with_plant: bool,
    time_scale: float = 1.0,
    plant_step: float | None = None,
    cycle: float | None = None,
    model: str | None = None,
) -> Iterator[RunningBench]:
    """A controller (and a plant), both of model ``model`` if given, on a free port, reachable when entered, stopped on exit."""
    endpoint, bench = free_endpoint(), f"t{free_port()}"
    scale = ("--time-scale", repr(time_scale))
    with ExitStack() as stack:
        cycle_args = ("--cycle", repr(cycle)) if cycle is not None else ()
        model_args = ("--model", model) if model is not None else ()
        args = ["controller", "--listen", endpoint, "--bench", bench, *scale, *cycle_args, *model_args]
        controller = stack.enter_context(bench_process(args, logs / "controller.log"))
        plant = None
        if with_plant:
            step = ("--step", repr(plant_step)) if plant_step is not None else ()
            args = ["plant", "--connect", endpoint, "--bench", bench, *scale, *step, *model_args]
            plant = stack.enter_context(bench_process(args, logs / "plant.log"))
        with operator_session(endpoint) as session:
            assert wait_for_server(session, bench), (logs / "controller.log").read_text()
        yield RunningBench(endpoint, bench, controller, plant)


class Hil:
    """The helpers above, for test modules (with importlib import mode, conftest is not importable)."""

    DEADLINE_S = DEADLINE_S
    CLI = CLI
    free_endpoint = staticmethod(free_endpoint)
    wait_until = staticmethod(wait_until)
    stop_process = staticmethod(stop_process)
    alive = staticmethod(alive)
    children_of = staticmethod(children_of)
    operator_session = staticmethod(operator_session)
    wait_for_server = staticmethod(wait_for_server)
    read = staticmethod(read)
    read_if_answered = staticmethod(read_if_answered)
    write = staticmethod(write)
    matched_publisher = staticmethod(matched_publisher)
    running_bench = staticmethod(running_bench)


@pytest.fixture(scope="session")
def hil() -> type[Hil]:
    """The HIL test helpers."""
    return Hil
