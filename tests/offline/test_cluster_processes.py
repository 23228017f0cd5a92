"""A Dask cluster as separate processes (``dask scheduler``, ``dask worker``): a worker killed mid-study, the study equal.

Two set-ups run the same scenario: on loopback, and, where root allows, on two hosts of their
own, Linux network namespaces joined by a veth pair with private addresses (10.200.0.0/16)
that exist only inside them, made and deleted by the test (as ``tests/hil/test_hil_netns.py``).
The scheduler and the first worker live on host A, the second worker on host B, the client
on host A (the study through ``hil-bench study --cluster``, then ``cluster_client.py``, whose
second worker kills itself as it starts a chunk). Every process is stopped by
its PID.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from collections.abc import Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from cluster_support import DURATION_S, SHIPS, SPEC, VALUES, assert_same_results
from support import free_port, netns_add, netns_link, netns_unavailable, stop_process, wait_until

from hil_bench.cli import main as cli_main
from offline.shipfile import load_ship
from offline.study import StudyRun, study_run

pytestmark = pytest.mark.long(22)  # s, its tests together: scheduled first (tests/conftest.py)

DASK = Path(sys.executable).with_name("dask")
CLIENT = Path(__file__).with_name("cluster_client.py")
DEADLINE_S = 120.0  # processes that import numba and the project on a shared 2-core machine
_TAG = f"{os.getpid() % 10000}"  # names of this run's namespaces and interfaces (15 characters at most)
_NET = f"10.200.{os.getpid() % 250}"


@dataclass
class Hosts:
    """Two hosts, A and B: loopback both, or two namespaces joined by a veth pair; undone on exit."""

    stack: ExitStack
    logs: Path
    namespaces: dict[str, str] = field(default_factory=dict)
    addresses: dict[str, str] = field(default_factory=lambda: {"a": "127.0.0.1", "b": "127.0.0.1"})

    def make_namespaces(self) -> None:
        """Hosts A and B as namespaces, each with its loopback up and one end of a veth pair."""
        for host, last in (("a", 1), ("b", 2)):
            self.namespaces[host] = netns_add(self.stack, f"hd{_TAG}{host}")
            self.addresses[host] = f"{_NET}.{last}"
        ends = f"hd{_TAG}va", f"hd{_TAG}vb"
        netns_link(ends, (self.namespaces["a"], self.addresses["a"]), (self.namespaces["b"], self.addresses["b"]))

    def command(self, host: str, *args: str | Path) -> list[str]:
        """``args`` run on ``host`` (``ip netns exec`` execs it: the PID is the command's)."""
        prefix = ["ip", "netns", "exec", self.namespaces[host]] if host in self.namespaces else []
        return [*prefix, *map(str, args)]

    def start(self, host: str, name: str, *args: str | Path) -> tuple[subprocess.Popen[bytes], Path]:
        """A process on ``host``, its stderr to a log; stopped by PID when the test ends."""
        log = self.logs / f"{name}.log"
        err = self.stack.enter_context(log.open("wb"))
        child = subprocess.Popen(
            self.command(host, *args), stdout=subprocess.DEVNULL, stderr=err, env=_env(), start_new_session=True
        )
        self.stack.callback(stop_process, child)
        return child, log


def _env() -> dict[str, str]:
    """One numba thread per worker (two workers share two cores)."""
    return os.environ | {"NUMBA_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def in_process() -> StudyRun:
    return study_run(load_ship(), SPEC, VALUES, monte_carlo=SHIPS, max_duration_s=DURATION_S)


@pytest.fixture
def hosts(tmp_path: Path) -> Iterator[Hosts]:
    with ExitStack() as stack:
        yield Hosts(stack, tmp_path)


def _cluster(hosts: Hosts, port: int) -> tuple[str, subprocess.Popen[bytes]]:
    """A scheduler and worker w1 on host A, worker w2 on host B, both registered: (the scheduler's address, w2)."""
    scheduler = f"tcp://{hosts.addresses['a']}:{port}"
    _, log = hosts.start("a", "scheduler", DASK, "scheduler", "--host", hosts.addresses["a"], "--port", str(port),
                         "--no-dashboard")  # fmt: skip
    assert wait_until(lambda: "Scheduler at" in log.read_text(), DEADLINE_S), log.read_text()
    workers = {}
    for name, host in (("w1", "a"), ("w2", "b")):
        workers[name] = hosts.start(host, name, DASK, "worker", scheduler, "--nthreads", "1", "--no-nanny",
                                    "--no-dashboard", "--host", hosts.addresses[host], "--name", name)  # fmt: skip
    for name, (_, log) in workers.items():
        assert wait_until(lambda: "Registered to" in log.read_text(), DEADLINE_S), log.read_text()
    return scheduler, workers["w2"][0]


def _study_cli(tmp_path: Path, hosts: Hosts, scheduler: str) -> tuple[str, str]:
    """``hil-bench study`` of the tests' study in this process and on the cluster: their kpis.csv."""
    options = ["study", SPEC.kind, "--values", ",".join(f"{v:g}" for v in VALUES), "--monte-carlo", str(SHIPS),
               "--duration", f"{DURATION_S:g}"]  # fmt: skip
    here, there = tmp_path / "here", tmp_path / "there"
    assert cli_main([*options, "--out", str(here)]) == 0
    cli = hosts.command("a", sys.executable, "-m", "hil_bench.cli", *options, "--cluster", scheduler, "--chunk", "2",
                        "--out", there)  # fmt: skip
    result = subprocess.run(cli, capture_output=True, text=True, env=_env(), timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return (here / "kpis.csv").read_text(), (there / "kpis.csv").read_text()


def _scenario(hosts: Hosts, port: int, tmp_path: Path, in_process: StudyRun) -> None:
    scheduler, w2 = _cluster(hosts, port)
    here, there = _study_cli(tmp_path, hosts, scheduler)
    assert there == here
    out = tmp_path / "run.pickle"
    client = hosts.command("a", sys.executable, CLIENT, scheduler, "w2", out)
    result = subprocess.run(client, capture_output=True, text=True, env=_env(), timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "killed w2 while it processed" in result.stdout
    assert w2.wait(DEADLINE_S) == -9  # the worker is gone: its chunks ran again on w1
    assert_same_results(in_process, pickle.loads(out.read_bytes()))


_UNAVAILABLE = netns_unavailable(f"hd{_TAG}")


@pytest.mark.skipif(_UNAVAILABLE is None, reason="the same scenario runs on two hosts in network namespaces (below)")
def test_a_worker_killed_mid_study_on_loopback_and_the_study_equals_the_run_in_the_process(hosts, tmp_path, in_process):
    _scenario(hosts, free_port(), tmp_path, in_process)


@pytest.mark.skipif(_UNAVAILABLE is not None, reason=f"no network namespaces: {_UNAVAILABLE}")
def test_on_two_hosts_in_network_namespaces_a_worker_killed_mid_study_and_the_study_equals(hosts, tmp_path, in_process):
    hosts.make_namespaces()
    _scenario(hosts, 8786, tmp_path, in_process)
