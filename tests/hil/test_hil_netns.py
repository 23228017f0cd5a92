"""The bench across hosts: Linux network namespaces joined by veth pairs, made by the test itself.

Each namespace is a host with its own network stack; the only addresses used are the ones
given here to the namespaces' interfaces (10.199.0.0/16), never one of the machine's. Needs
root and iproute2 (CI runs as root); elsewhere the tests skip and say why. Processes run
through ``ip netns exec``, which execs the command, so each is stopped by its own PID.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

import pytest
from support import netns_add, netns_link, netns_unavailable, stop_process, wait_until

CLI = (sys.executable, "-m", "hil_bench.cli")
PROBE = Path(__file__).with_name("netns_probe.py")
DEADLINE_S = 40.0  # the ship must gather way at time scale 2 on a shared 2-core machine
BENCH = "netns"
_TAG = f"{os.getpid() % 10000}"  # names of this run's namespaces and interfaces (15 characters at most)


_UNAVAILABLE = netns_unavailable(f"hb{_TAG}")
pytestmark = [
    pytest.mark.skipif(_UNAVAILABLE is not None, reason=f"no network namespaces: {_UNAVAILABLE}"),
    pytest.mark.long(41),  # s, its tests together: scheduled first (tests/conftest.py)
]


class Hosts:
    """Namespaces as hosts, veth links between them, and bench processes on them, all undone on exit."""

    def __init__(self, stack: ExitStack, logs: Path) -> None:
        self._stack = stack
        self._logs = logs
        self._links = 0
        self._count = 0

    def host(self, name: str) -> str:
        """A new namespace with its loopback up; its name."""
        return netns_add(self._stack, f"hb{_TAG}{name}")

    def link(self, a: str, a_address: str, b: str, b_address: str) -> None:
        """A veth pair between namespaces ``a`` and ``b`` with these /24 addresses."""
        self._links += 1
        netns_link((f"hb{_TAG}v{self._links}a", f"hb{_TAG}v{self._links}b"), (a, a_address), (b, b_address))

    def start(self, ns: str, *args: str) -> subprocess.Popen[bytes]:
        """``hil-bench ARGS`` on host ``ns``, stopped by PID (SIGTERM, then SIGKILL) when the test ends."""
        self._count += 1
        log = self._logs / f"{ns}-{args[0]}-{self._count}.log"
        return self._stack.enter_context(_process(["ip", "netns", "exec", ns, *CLI, *args], log))

    def run(self, ns: str, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
        """``hil-bench ARGS`` on host ``ns`` to its end."""
        return subprocess.run(["ip", "netns", "exec", ns, *CLI, *args], capture_output=True, text=True, timeout=timeout)

    def probe(self, ns: str, endpoint: str, mode: str = "peer", secure: Path | None = None) -> dict[str, object]:
        """The latency from host ``ns`` to the controller at ``endpoint`` (netns_probe.py)."""
        command = ["ip", "netns", "exec", ns, sys.executable, str(PROBE), endpoint, BENCH, mode]
        result = subprocess.run([*command, *([str(secure)] if secure else [])], capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, result.stdout + result.stderr
        return json.loads(result.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]

    def log(self, name: str) -> str:
        """Everything the processes started on host ``name`` wrote to stderr."""
        return "\n".join(p.read_text() for p in sorted(self._logs.glob(f"hb{_TAG}{name}-*.log")))


@contextmanager
def _process(command: list[str], log: Path) -> Iterator[subprocess.Popen[bytes]]:
    with log.open("wb") as err:
        child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
        try:
            yield child
        finally:
            stop_process(child)


@pytest.fixture
def hosts(tmp_path: Path) -> Iterator[Hosts]:
    with ExitStack() as stack:
        yield Hosts(stack, tmp_path)


def _write_until_good(hosts: Hosts, ns: str, *args: str) -> str:
    """An acknowledged write from host ``ns``, retried while the bench is still coming up."""
    deadline = time.monotonic() + DEADLINE_S
    while True:
        result = hosts.run(ns, "write", *args)
        if result.returncode == 0 or time.monotonic() > deadline:
            return result.stdout + result.stderr
        assert result.returncode == 3, result.stdout + result.stderr  # unreachable yet: retry


def _speed_reaches(hosts: Hosts, ns: str, knots: float, *args: str) -> float:
    """Poll field/ship/speed from host ``ns`` until it exceeds ``knots``; the last value read."""
    deadline = time.monotonic() + DEADLINE_S
    speed = float("nan")
    while time.monotonic() < deadline:
        result = hosts.run(ns, "read", "field/ship/speed", *args)
        value = result.stdout.split()[1] if result.returncode == 0 else "null"
        if value != "null":  # null: no field data yet
            speed = float(value)
            if speed > knots:
                return speed
    return speed


@pytest.mark.parametrize("secure", [False, True], ids=["plain", "secure"])
def test_controller_on_one_host_commands_a_plant_and_a_logger_on_another(
    hosts: Hosts, tmp_path: Path, secure: bool
) -> None:
    control, field = hosts.host("ctl"), hosts.host("fld")
    hosts.link(control, "10.199.1.1", field, "10.199.1.2")
    certs = tmp_path / "certs"
    options: tuple[str, ...] = ()
    if secure:
        made = subprocess.run(
            [*CLI, "make-certs", str(certs), "--bench", BENCH, "--host", "10.199.1.1", "--host", "10.199.1.2"],
            capture_output=True,
            text=True,
        )
        assert made.returncode == 0, made.stderr
        options = ("--secure", str(certs))
    plain = () if secure else ("--insecure",)  # plain mode beyond loopback: said explicitly
    endpoint = f"{'tls' if secure else 'tcp'}/10.199.1.1:7447"
    net = ("--bench", BENCH, "--connect", endpoint, *options)
    retain = ("--retain", str(tmp_path / "controller.retain.json"))
    controller_args = ("controller", "--listen", endpoint, *plain, "--bench", BENCH, "--time-scale", "2", *retain, *options)
    controller = hosts.start(control, *controller_args)
    plant = hosts.start(field, "plant", *net, "--time-scale", "2")
    log = tmp_path / "field.csv"
    logger = hosts.start(field, "log", "--out", str(log), *net)

    assert _write_until_good(hosts, field, "op/lever", "40", *net).startswith("Good"), hosts.log("ctl")
    speed = _speed_reaches(hosts, field, 0.05, *net)
    assert speed > 0.05, f"the ship did not gather way: {speed} kn\n{hosts.log('ctl')}\n{hosts.log('fld')}"
    latency = hosts.probe(field, endpoint, secure=certs if secure else None)
    print(f"\n{'secure' if secure else 'plain'} across two hosts: {latency}")
    assert latency["publish_ms"][0] < 100.0 and latency["read_ms"][0] < 20.0  # type: ignore[index]  # medians: loose, a loaded machine
    if secure:
        refused = hosts.run(field, "write", "field/ship/speed", "3", *net)
        assert refused.returncode == 1 and "BadUserAccessDenied" in refused.stdout
        plain = hosts.run(field, "read", "field/ship/speed", "--bench", BENCH, "--connect", endpoint.replace("tls/", "tcp/"))
        assert plain.returncode == 3, plain.stdout + plain.stderr

    # the plant's host loses its plant and starts it again: the controller on the other host waits for it
    plant.kill()
    plant.wait()
    alive = lambda: hosts.run(field, "read", "diag/ctrl/plant_alive", *net).stdout.split()[1:2]  # noqa: E731
    assert wait_until(lambda: alive() == ["False"], DEADLINE_S), hosts.log("ctl")
    plant = hosts.start(field, "plant", *net, "--time-scale", "2")
    assert wait_until(lambda: alive() == ["True"], DEADLINE_S), hosts.log("fld")
    # a crash stop is ordered, and the controller's host loses its controller and starts it again
    assert _write_until_good(hosts, field, "op/lever", "-100", *net).startswith("Good")
    controller.kill()
    controller.wait()
    hosts.start(control, *controller_args)
    assert wait_until(lambda: alive() == ["True"], DEADLINE_S), hosts.log("ctl")
    lever = hosts.run(field, "read", "op/lever", *net).stdout.split()
    assert lever[1] == "-100.0", lever  # the retained order, not a lever at 0
    assert plant.poll() is None and logger.poll() is None  # the other host ran on throughout

    stop_process(logger)
    with log.open(newline="") as f:
        keys = {row["key"].removeprefix(f"hil/{BENCH}/tag/") for row in csv.DictReader(f) if row["key"]}
    assert {"ctrl/port/engine_signal", "field/port/shaft_speed", "op/lever"} <= keys, sorted(keys)[:10]
    assert {"hil/netns/event/alarm", "hil/netns/event/plant/alarm"} <= keys  # plant_lost, controller_lost


def test_controller_plant_and_operator_on_three_hosts_meet_through_a_router(hosts: Hosts) -> None:
    hub = hosts.host("rtr")
    control, field, operator = hosts.host("ctl"), hosts.host("fld"), hosts.host("opr")
    for n, ns in ((11, control), (12, field), (13, operator)):
        hosts.link(hub, f"10.199.{n}.1", ns, f"10.199.{n}.2")
    hosts.start(hub, "router", "--insecure", *(f for n in (11, 12, 13) for f in ("--listen", f"tcp/10.199.{n}.1:7448")))
    # clients of the router: zenoh 1.10 routers forward for their clients, not between peers
    client = ("--mode", "client", "--bench", BENCH)
    hosts.start(control, "controller", "--connect", "tcp/10.199.11.1:7448", *client, "--time-scale", "2")
    hosts.start(field, "plant", "--connect", "tcp/10.199.12.1:7448", *client, "--time-scale", "2")
    via_router = (*client, "--connect", "tcp/10.199.13.1:7448")

    assert _write_until_good(hosts, operator, "op/lever", "40", *via_router).startswith("Good"), hosts.log("ctl")
    speed = _speed_reaches(hosts, operator, 0.05, *via_router)
    assert speed > 0.05, f"the ship did not gather way: {speed} kn\n{hosts.log('ctl')}\n{hosts.log('fld')}"
    latency = hosts.probe(operator, "tcp/10.199.13.1:7448", mode="client")
    print(f"\nthrough a router, three hosts: {latency}")
    assert latency["publish_ms"][0] < 100.0 and latency["read_ms"][0] < 20.0  # type: ignore[index]  # medians: loose, a loaded machine
    # the hosts have no route to one another (the router's host does not forward IP): only the router joins them
    unrouted = hosts.run(operator, "read", "field/ship/speed", *client, "--connect", "tcp/10.199.11.1:7448")
    assert unrouted.returncode == 3, unrouted.stdout + unrouted.stderr
