"""`up`'s start order: the controller first, the others once its port accepts (hil_bench.up)."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time

from hil_bench import up


def _ended_before_the_deadline(connect: str, child: subprocess.Popen[bytes], stop: threading.Event) -> bool:
    """Whether the wait returned well before it would have given up on the controller."""
    began = time.monotonic()
    up._wait_listening(connect, child, stop)
    return time.monotonic() - began < up._LISTEN_WAIT_S / 2


def _sleeper() -> subprocess.Popen[bytes]:
    """A stand-in for a controller that is running and listens on nothing."""
    return subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])


def test_the_wait_ends_as_soon_as_the_controller_port_accepts() -> None:
    child = _sleeper()
    try:
        with socket.create_server(("127.0.0.1", 0)) as server:
            port = server.getsockname()[1]
            assert _ended_before_the_deadline(f"tcp/127.0.0.1:{port}", child, threading.Event())
            assert child.poll() is None
    finally:
        child.kill()
        child.wait()


def test_the_wait_ends_when_the_controller_has_ended_without_listening() -> None:
    child = subprocess.Popen([sys.executable, "-c", "raise SystemExit(2)"])
    child.wait()
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))  # a port held but not listened on: nothing accepts there
        port = probe.getsockname()[1]
        assert _ended_before_the_deadline(f"tcp/127.0.0.1:{port}", child, threading.Event())


def test_the_wait_ends_on_a_stop_request_while_nothing_listens() -> None:
    child = _sleeper()
    stop = threading.Event()
    stop.set()
    try:
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            assert _ended_before_the_deadline(f"tcp/127.0.0.1:{probe.getsockname()[1]}", child, stop)
        assert child.poll() is None
    finally:
        child.kill()
        child.wait()


def test_the_wait_does_not_probe_links_other_than_tcp_and_tls() -> None:
    child = _sleeper()
    try:
        assert _ended_before_the_deadline("udp/127.0.0.1:7447", child, threading.Event())  # no TCP to try
        assert child.poll() is None
    finally:
        child.kill()
        child.wait()
