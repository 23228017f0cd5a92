"""Fixtures of the protocol tests: free loopback ports and zenoh sessions that always close."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import ExitStack

import pytest
import support
import zenoh

from protocol.session import make_config, open_session


@pytest.fixture
def free_port() -> int:
    """A free loopback port for this test, so that tests can run in parallel."""
    return support.free_port()


@pytest.fixture
def controller_endpoint(free_port: int) -> str:
    """The endpoint of this test's controller: loopback, on a port of its own."""
    return f"tcp/127.0.0.1:{free_port}"


@pytest.fixture
def open_peer() -> Iterator[Callable[..., zenoh.Session]]:
    """Open sessions with make_config(...) arguments; every one is closed when the test ends."""
    with ExitStack() as stack:

        def _open(role: str, **kwargs: object) -> zenoh.Session:
            return stack.enter_context(open_session(make_config(role, **kwargs)))  # type: ignore[arg-type]

        yield _open
