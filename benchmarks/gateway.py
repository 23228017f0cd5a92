"""The OPC UA gateway: a bench tag change to an OPC UA notification, and the gateway's CPU, at the full catalogue.

The real ``hil-bench controller`` (50 ms cycle), ``hil-bench plant`` (10 ms step) and
``hil-bench opcua-server`` on loopback. An asyncua client in this process subscribes to every
tag of the catalogue, each monitored item sampled at ``--sampling`` ms (default 10, the plant's
step) with a queue, one subscription publishing every ``--publishing`` ms (default 10). For
each notification it takes its arrival time and the DataValue the gateway passed on, which
keeps the bench's timestamps (not re-stamped):

- **tag change -> notification**: arrival minus the ServerTimestamp, the instant the tag server
  held the value (one machine clock). It holds the gateway's part (zenoh to the gateway, the
  gateway's sampling, its publishing, OPC UA to the client) and asyncua's client; half a
  publishing interval is its wait for the next publish, on average;
- **plant -> notification**, for field tags: arrival minus the SourceTimestamp, the plant's
  stamp of its write batch;
- the gateway's CPU (user and system) over the run, as a share of one core, its memory, and the
  notifications a second.

The load average and the host's steal are recorded beside them. Prints the figures and merges
them into benchmarks/results.json under ``gateway`` (or ``--name``). Not a test.
Run: python benchmarks/gateway.py [--seconds 60] [--sampling 10] [--publishing 10]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from asyncua import Client, ua

from _common import CLI, cpu_seconds, free_port, ms_figures, record, rss_mb, stamp, steal_s
from protocol.tag_table import default_catalogue

WARM_UP_S = 3.0  # after the client's first notification: the items found their first values
_START_S = 90.0  # a cold kernel cache compiles the controller and the plant first


class _Changes:
    """A subscription handler that keeps, while measuring, each notification's arrival and DataValue."""

    def __init__(self) -> None:
        self.measuring = False
        self.first = asyncio.Event()
        self.kept: list[tuple[float, str, Any]] = []

    def datachange_notification(self, node: Any, value: Any, data: Any) -> None:
        arrived = time.time()
        self.first.set()
        if self.measuring:
            self.kept.append((arrived, str(node.nodeid.Identifier), data.monitored_item.Value))


async def _serving(url: str) -> bool:
    try:
        await Client(url, timeout=1.0).connect_and_get_server_endpoints()
        return True
    except (OSError, asyncio.TimeoutError, ua.UaError):
        return False


async def _measure(url: str, gateway: subprocess.Popen[bytes], seconds: float, sampling_ms: float, publishing_ms: float) -> dict[str, Any]:
    """Subscribe to the whole catalogue, measure ``seconds``, and the gateway's CPU meanwhile."""
    deadline = time.monotonic() + _START_S
    while not await _serving(url):
        if gateway.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError("the gateway did not serve")
        await asyncio.sleep(0.2)
    paths = list(default_catalogue())
    changes = _Changes()
    async with Client(url, timeout=10.0) as client:
        subscription = await client.create_subscription(publishing_ms, changes)
        nodes = [client.get_node(ua.NodeId(path, 2)) for path in paths]
        await subscription.subscribe_data_change(nodes, sampling_interval=sampling_ms, queuesize=100)
        await asyncio.wait_for(changes.first.wait(), _START_S)
        await asyncio.sleep(WARM_UP_S)
        load, steal, cpu = os.getloadavg()[0], steal_s(), cpu_seconds(gateway.pid)
        began = time.monotonic()
        changes.measuring = True
        await asyncio.sleep(seconds)
        changes.measuring = False
        wall = time.monotonic() - began
        cpu, steal = cpu_seconds(gateway.pid) - cpu, steal_s() - steal
        rss = rss_mb(gateway.pid)
        await subscription.delete()
    held = [(at - dv.ServerTimestamp.timestamp()) * 1e3 for at, _, dv in changes.kept if dv.ServerTimestamp is not None]
    plant = [
        (at - dv.SourceTimestamp.timestamp()) * 1e3 for at, path, dv in changes.kept if path.startswith("field/") and dv.SourceTimestamp is not None
    ]
    return {
        "seconds": round(wall, 1),
        "tags": len(paths),
        "sampling_ms": sampling_ms,
        "publishing_ms": publishing_ms,
        "notifications_per_s": round(len(changes.kept) / wall, 1),
        "tag_change_to_notification": ms_figures(held),
        "plant_to_notification_field_tags": ms_figures(plant),
        "gateway_cpu_pct_of_a_core": round(100.0 * cpu / wall, 1),
        "gateway_rss_mb": round(rss, 1),
        "load_average_1min_at_start": round(load, 2),
        "steal_s": round(steal, 2),
    }


def run(seconds: float, sampling_ms: float, publishing_ms: float) -> dict[str, Any]:
    """A bench and its gateway, measured, stopped."""
    endpoint, bench = f"tcp/127.0.0.1:{free_port()}", f"g{os.getpid()}"
    url = f"opc.tcp://127.0.0.1:{free_port()}"
    with tempfile.TemporaryDirectory() as tmp:
        logs = {role: Path(tmp) / f"{role}.log" for role in ("controller", "plant", "gateway")}
        commands = {
            "controller": ["controller", "--listen", endpoint, "--bench", bench],
            "plant": ["plant", "--connect", endpoint, "--bench", bench],
            "gateway": ["opcua-server", "--endpoint", url, "--connect", endpoint, "--bench", bench],
        }
        started: dict[str, subprocess.Popen[bytes]] = {}
        try:
            for role, args in commands.items():
                with logs[role].open("wb") as log:
                    started[role] = subprocess.Popen([*CLI, *args], stderr=log)
            return asyncio.run(_measure(url, started["gateway"], seconds, sampling_ms, publishing_ms))
        except RuntimeError as error:
            raise SystemExit(f"{error}: {logs['gateway'].read_text()[-400:]}") from None
        finally:
            for process in reversed(list(started.values())):
                process.send_signal(signal.SIGINT)
                process.wait(timeout=20)


def main() -> None:
    """Measure, print and record."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds measured after the warm-up (default 60)")
    parser.add_argument("--sampling", type=float, default=10.0, help="each monitored item's sampling interval (ms, default 10)")
    parser.add_argument("--publishing", type=float, default=10.0, help="the subscription's publishing interval (ms, default 10)")
    parser.add_argument("--name", default=None, help="the key in results.json (default gateway)")
    args = parser.parse_args()
    figures = run(args.seconds, args.sampling, args.publishing)
    for what in ("tag_change_to_notification", "plant_to_notification_field_tags"):
        f = figures[what]
        if f["n"]:
            print(f"{what:34s} n={f['n']:7d}  p50 {f['p50_ms']:7.3f}  p90 {f['p90_ms']:7.3f}  p99 {f['p99_ms']:7.3f}  max {f['max_ms']:7.3f} ms")
    print(
        f"{figures['notifications_per_s']} notifications/s of {figures['tags']} tags; gateway CPU {figures['gateway_cpu_pct_of_a_core']} % "
        f"of a core, {figures['gateway_rss_mb']} MB; load average {figures['load_average_1min_at_start']}, steal {figures['steal_s']} s"
    )
    command = f"python benchmarks/gateway.py --seconds {args.seconds:g} --sampling {args.sampling:g} --publishing {args.publishing:g}"
    record(args.name or "gateway", {**stamp(command), **figures})


if __name__ == "__main__":
    main()
