"""What the tests of every package share: free loopback ports, waits with a deadline, bench processes by PID.

Importable from any test module (pytest puts ``tests/`` on the path: ``pythonpath`` in
pyproject.toml); the packages' conftest files hand these out through their fixtures. Every
bench process is a ``python -m hil_bench.cli`` child, stopped by PID (SIGTERM, then SIGKILL)
and waited for; waits poll a condition until a deadline, nothing sleeps for a fixed time.
"""

from __future__ import annotations

import asyncio
import os
import shutil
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
from typing import Any

import zenoh
from asyncua import Client, ua
from hypothesis import strategies as st

from protocol.keys import browse_key
from protocol.session import make_config, open_session

__all__ = [
    "CLI",
    "DEADLINE_S",
    "RunningBench",
    "Stepped",
    "alive",
    "bench_process",
    "children_of",
    "free_endpoint",
    "free_port",
    "ip",
    "netns_add",
    "netns_link",
    "netns_unavailable",
    "operator_session",
    "processes_of_bench",
    "running_bench",
    "stop_process",
    "wait_for_server",
    "wait_until",
]

ANY_SCALAR = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-2e3, max_value=2e3),  # within most tags' ranges
    st.integers(min_value=-(2**70), max_value=2**70),  # past both integer types, and past 64 bits (no write takes it)
    st.integers(min_value=-3, max_value=300),
    st.booleans(),
    st.text(max_size=3),
    st.none(),
)
"""Any value a writer may put in a write's JSON: every kind of float, integers past 32 bits, booleans, strings, null."""

DEADLINE_S = 10.0  # generous: a shared 2-core machine; the waits normally end in milliseconds
CLI = (sys.executable, "-m", "hil_bench.cli")


class Stepped:
    """A block's state carried from call to call: ``s(dt, *inputs)`` is ``step(dt, state, *inputs, params)``'s outputs."""

    def __init__(self, step: Callable[..., tuple[Any, Any]], state: Any, params: Any) -> None:
        self.step, self.state, self.params = step, state, params

    def __call__(self, dt: float, *inputs: Any) -> Any:
        self.state, out = self.step(dt, self.state, *inputs, self.params)
        return out


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bind to port 0, read, release)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def free_endpoint() -> str:
    """A loopback zenoh endpoint on a free port."""
    return f"tcp/127.0.0.1:{free_port()}"


def wait_until(predicate: Callable[[], bool], timeout: float = DEADLINE_S, poll: float = 0.01) -> bool:
    """Poll ``predicate`` until it holds (True) or ``timeout`` (s) passes (False)."""
    deadline = time.monotonic() + timeout
    pause = threading.Event()  # never set: a bounded pause between polls
    while not predicate():
        if time.monotonic() > deadline:
            return False
        pause.wait(poll)
    return True


def stop_process(child: subprocess.Popen, sig: int = signal.SIGTERM, grace: float = 10.0) -> int:
    """Signal the child by PID, SIGKILL after ``grace`` seconds; always waited for. Its exit code."""
    if child.poll() is None:
        child.send_signal(sig)
        try:
            child.wait(grace)
        except subprocess.TimeoutExpired:
            child.kill()
    return child.wait()


@contextmanager
def bench_process(args: list[str], log: Path) -> Iterator[subprocess.Popen[bytes]]:
    """A ``hil-bench ARGS`` child process (stderr to ``log``), stopped by PID and waited for on exit."""
    with log.open("wb") as err:
        child = subprocess.Popen([*CLI, *args], stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
        try:
            yield child
        finally:
            stop_process(child)


def alive(pid: int) -> bool:
    """True if a process with this PID exists and is not a zombie (Linux /proc)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def children_of(pid: int) -> list[int]:
    """The PIDs of the direct children of ``pid`` (Linux /proc)."""
    found: list[int] = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/children") as f:
            found += [int(c) for c in f.read().split()]
    return found


def processes_of_bench(bench: str) -> list[int]:
    """The live processes (this one aside) whose command line names ``--bench bench``."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            words = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        named = any(a == b"--bench" and b == bench.encode() for a, b in zip(words, words[1:]))
        if named and alive(int(entry)):
            found.append(int(entry))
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


@dataclass(frozen=True)
class RunningBench:
    """A bench started for a test module: its endpoint, bench id, processes and the directory of their logs."""

    endpoint: str
    bench: str
    controller: subprocess.Popen[bytes]
    plant: subprocess.Popen[bytes] | None
    logs: Path


@contextmanager
def running_bench(
    logs: Path,
    *,
    with_plant: bool,
    time_scale: float = 1.0,
    plant_step: float | None = None,
    cycle: float | None = None,
    model: str | None = None,
    timeout: float = DEADLINE_S,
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
            assert wait_for_server(session, bench, timeout), (logs / "controller.log").read_text()
        yield RunningBench(endpoint, bench, controller, plant, logs)


def ip(*args: str) -> None:
    """``ip ARGS`` (iproute2), raising on failure."""
    subprocess.run(["ip", *args], check=True, capture_output=True)


def netns_unavailable(prefix: str) -> str | None:
    """Why network namespaces cannot be made here (no iproute2, not root, refused), or None if they can."""
    if shutil.which("ip") is None:
        return "iproute2's `ip` is not installed"
    if os.geteuid() != 0:
        return "creating network namespaces needs root (CI runs as root)"
    name = f"{prefix}probe"
    made = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` failed: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", name], check=True)
    return None


def netns_add(stack: ExitStack, name: str) -> str:
    """A network namespace ``name`` with its loopback up, deleted when ``stack`` closes; its name."""
    ip("netns", "add", name)
    stack.callback(ip, "netns", "del", name)
    ip("-n", name, "link", "set", "lo", "up")
    return name


def netns_link(ends: tuple[str, str], a: tuple[str, str], b: tuple[str, str]) -> None:
    """A veth pair of interfaces ``ends`` between namespaces ``a`` and ``b``, each given as (namespace, /24 address).

    The pair goes with its namespaces: nothing else to undo.
    """
    ip("link", "add", ends[0], "type", "veth", "peer", "name", ends[1])
    for dev, (ns, address) in zip(ends, (a, b), strict=True):
        ip("link", "set", dev, "netns", ns)
        ip("-n", ns, "addr", "add", f"{address}/24", "dev", dev)
        ip("-n", ns, "link", "set", dev, "up")


def opcua_serving(url: str) -> bool:
    """True once the OPC UA server at ``url`` answers GetEndpoints (plain or secure: no session needed)."""
    async def probe() -> bool:
        try:
            await Client(url, timeout=1.0).connect_and_get_server_endpoints()
            return True
        except (OSError, asyncio.TimeoutError, ua.UaError):
            return False

    return asyncio.run(probe())

