"""Fixtures and helpers of the HIL tests: reads and writes of tags, bench processes that never outlive a test.

Everything runs for real: ``python -m hil_bench.cli`` child processes and zenoh sessions on
loopback, each test (module) on ports of its own so that tests can run in parallel. Ports,
waits, processes and the running bench are ``tests/support.py``'s.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest
import zenoh
from support import (
    CLI,
    DEADLINE_S,
    alive,
    bench_process,
    children_of,
    free_endpoint,
    operator_session,
    processes_of_bench,
    running_bench,
    stop_process,
    wait_for_server,
    wait_until,
)

from protocol.datavalue import DataValue, WriteReply, decode, decode_write_reply, encode_write_request
from protocol.keys import tag_key, write_key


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

    @property
    def count(self) -> int:
        """How many processes were started so far: the last one's number in its stderr file's name."""
        return self._count

    def log_of(self, index: int, role: str) -> str:
        """The stderr of the ``index``-th process started (1-based), whose command was ``role``."""
        return (self._logs / f"{role}-{index}.log").read_text()


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator[Spawner]:
    """Start bench processes that never outlive the test."""
    with ExitStack() as stack:
        yield Spawner(stack, tmp_path)


class Hil:
    """The helpers above, for test modules (with importlib import mode, conftest is not importable)."""

    DEADLINE_S = DEADLINE_S
    CLI = CLI
    free_endpoint = staticmethod(free_endpoint)
    wait_until = staticmethod(wait_until)
    stop_process = staticmethod(stop_process)
    alive = staticmethod(alive)
    children_of = staticmethod(children_of)
    processes_of_bench = staticmethod(processes_of_bench)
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
