"""Fixtures of the panel and logger tests: free ports, zenoh sessions that always close, bench processes by PID.

Real zenoh sessions on loopback with multicast off (protocol.session.make_config), each test
on ports of its own. Ports, waits, bench processes by PID and the running bench are
``tests/support.py``'s.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from functools import partial

import pytest
import zenoh
from support import CLI, RunningBench, free_port, running_bench, stop_process, wait_until
from support import wait_for_server as _wait_for_server

from protocol.session import make_config, open_session

DEADLINE_S = 15.0  # generous: a shared 2-core machine; the waits normally end in milliseconds
# The bench runs 5 times faster than the wall clock (at 10 the controller alone took 70 % of
# a core on the shared 2-core machine); the plant's step is 0.05 s so that its wall period is
# 10 ms (the ship file's 10 ms step at K = 5 would ask for 2 ms).
TIME_SCALE = 5.0
PLANT_STEP_S = 0.05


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


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningBench]:
    """``hil-bench controller`` and ``hil-bench plant`` at time scale 5 on a free port, for one module."""
    logs = tmp_path_factory.mktemp("bench")
    with running_bench(logs, with_plant=True, time_scale=TIME_SCALE, plant_step=PLANT_STEP_S, timeout=DEADLINE_S) as up:
        yield up


PANEL_CLI = CLI  # the panel, log, log-convert and replay commands
wait_for_server = partial(_wait_for_server, timeout=DEADLINE_S)


class Tui:
    """The helpers of these tests, handed out by the ``tui`` fixture (test modules do not import conftest)."""

    DEADLINE_S = DEADLINE_S
    PANEL_CLI = PANEL_CLI
    wait_until = staticmethod(partial(wait_until, timeout=DEADLINE_S))
    stop_process = staticmethod(stop_process)
    peer = staticmethod(peer)
    wait_for_server = staticmethod(wait_for_server)


@pytest.fixture
def tui() -> type[Tui]:
    """The test helpers."""
    return Tui
