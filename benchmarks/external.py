"""External mode: the bench's control step a PLC's program over OPC UA (controller --external), at 20 Hz for a long run; overruns.

Starts the demo PLC (``hil-bench opcua-plc``) on a free loopback port, ``hil-bench controller
--external`` with its map (the commands by subscription, or ``--exchange read``), the plant and
the logger, at real time (the ship file's 50 ms cycle: 20 Hz, the PLC scanning at the same
cycle), and sails lever orders (slam start, crash stop, ...) over and over. Every ``--every``
seconds it samples the overrun counters the bench publishes (diag/ctrl/overruns,
diag/plant/overruns), the PLC's own (DemoPLC.Overruns, read over OPC UA), the controller's cycle
time and start lateness, and the CPU and memory of each process; it counts the plc_lost and
controller_lost alarms (none is expected: the PLC is never lost here). At the end it prints the
figures and merges them into benchmarks/results.json. Not a test: CI does not run it.

Run: python benchmarks/external.py --duration 600
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

from _common import CLI, cpu_seconds, free_port, percentile, read_value, record, rss_mb, stamp, steal_s
from asyncua import Client, ua

from opcua_gateway.plc import DEMO_MAP, NAMESPACE_URI
from protocol.datavalue import encode_write_request
from protocol.keys import event_key, write_key
from protocol.session import make_config, open_session

ORDERS = (100.0, -100.0, 0.0, 50.0, 0.0)  # slam start, crash stop, stop, half ahead, stop
_COUNTERS = {
    "ctrl_overruns": "diag/ctrl/overruns",
    "plant_overruns": "diag/plant/overruns",
    "ctrl_cycles": "diag/ctrl/cycle_count",
    "ctrl_jitter_p99_ms": "diag/ctrl/jitter_p99_ms",
    "ctrl_exec_ms": "diag/ctrl/exec_time_ms",
    "plant_jitter_p99_ms": "diag/plant/jitter_p99_ms",
}


def _plc_counters(url: str) -> dict[str, float]:
    """The demo PLC's scan and overrun counters, read over OPC UA (-1 each without an answer)."""

    async def read() -> dict[str, float]:
        async with Client(url, timeout=3.0) as client:
            index = await client.get_namespace_index(NAMESPACE_URI)
            nodes = [client.get_node(ua.NodeId(f"DemoPLC.{name}", index)) for name in ("ScanCount", "Overruns")]
            scans, overruns = await client.read_values(nodes)
            return {"plc_scans": float(scans), "plc_overruns": float(overruns)}

    try:
        return asyncio.run(read())
    except (OSError, asyncio.TimeoutError, ua.UaError):
        return {"plc_scans": -1.0, "plc_overruns": -1.0}


def _serving(url: str, timeout: float) -> bool:
    """True once an OPC UA client can open a session at ``url`` (within ``timeout`` s)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _plc_counters(url)["plc_scans"] >= 0:
            return True
        time.sleep(0.5)
    return False


def _sample(session: Any, bench: str, url: str, procs: dict[str, subprocess.Popen[bytes]], t_s: float, cpu: dict[str, float]) -> dict[str, float]:
    """The bench's counters, the PLC's, each process's CPU share since the last sample and memory; printed as a JSON line."""
    now = time.monotonic()
    sample: dict[str, float] = {"t_s": round(t_s, 1), "steal_s": round(steal_s(), 2)}
    for name, path in _COUNTERS.items():
        value = read_value(session, bench, path)
        sample[name] = float(value) if isinstance(value, (int, float)) else -1.0  # -1: no reading
    sample |= _plc_counters(url)
    for name, p in procs.items():
        used = cpu_seconds(p.pid) if p.poll() is None else cpu.get(name, 0.0)
        sample[f"{name}_cpu_pct"] = round(100.0 * (used - cpu.get(name, 0.0)) / max(now - cpu.get("at", now - 1.0), 1e-3), 1)
        cpu[name] = used
        sample[f"{name}_rss_mb"] = round(rss_mb(p.pid), 1)
    cpu["at"] = now
    print(json.dumps(sample), flush=True)
    return sample


def main() -> None:
    """Run the bench on the demo PLC; print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="wall seconds (default 600)")
    parser.add_argument("--every", type=float, default=30.0, help="sampling period (s, default 30)")
    parser.add_argument("--order-every", type=float, default=120.0, help="a lever order every S s (default 120)")
    parser.add_argument("--exchange", choices=("subscription", "read"), default="subscription", help="how the commands come (the map's)")
    parser.add_argument("--log", type=Path, default=Path("out/external.csv"), help="the logger's tag log")
    parser.add_argument("--name", default=None, help="its key in results.json (default external, external_read)")
    args = parser.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a SIGTERM ends the run through the cleanup below
    signal.signal(signal.SIGINT, signal.default_int_handler)
    bench, endpoint = "external", f"tcp/127.0.0.1:{free_port()}"
    url = f"opc.tcp://127.0.0.1:{free_port()}"
    args.log.parent.mkdir(parents=True, exist_ok=True)
    plc_map = args.log.with_name("external-map.toml")
    plc_map.write_text(DEMO_MAP.read_text().replace('exchange = "subscription"', f'exchange = "{args.exchange}"', 1))
    err = open(args.log.with_suffix(".stderr"), "wb")  # noqa: SIM115  # closed at the end
    procs: dict[str, subprocess.Popen[bytes]] = {}
    samples: list[dict[str, float]] = []
    alarms: Counter[str] = Counter()
    start = time.monotonic()
    try:
        procs["plc"] = subprocess.Popen([*CLI, "opcua-plc", "--endpoint", url], stderr=err)
        if not _serving(url, 90.0):
            raise SystemExit("the demo PLC did not serve within 90 s; see " + str(err.name))
        external = ("--external", url, "--map", str(plc_map))
        procs["controller"] = subprocess.Popen([*CLI, "controller", "--listen", endpoint, "--bench", bench, *external], stderr=err)
        procs["plant"] = subprocess.Popen([*CLI, "plant", "--connect", endpoint, "--bench", bench], stderr=err)
        procs["logger"] = subprocess.Popen([*CLI, "log", "--out", str(args.log), "--connect", endpoint, "--bench", bench], stderr=err)
        with open_session(make_config("operator", listen=(), connect=(endpoint,))) as session:
            lock = threading.Lock()

            def count(sample: Any) -> None:
                event = json.loads(sample.payload.to_bytes())
                if event.get("active"):
                    with lock:
                        alarms[event.get("alarm", "?")] += 1

            subs = [session.declare_subscriber(event_key(k, bench=bench), count) for k in ("alarm", "plant/alarm")]
            lever = session.declare_publisher(write_key("op/lever", bench=bench))
            cpu: dict[str, float] = {}
            start = time.monotonic()
            next_order, order, next_sample = start + 10.0, 0, start + 10.0
            try:
                while (now := time.monotonic()) < start + args.duration:
                    if now >= next_order:
                        lever.put(encode_write_request(ORDERS[order % len(ORDERS)]))
                        order, next_order = order + 1, now + args.order_every
                    if now >= next_sample:
                        samples.append(_sample(session, bench, url, procs, now - start, cpu))
                        next_sample = now + args.every
                    time.sleep(0.05)
            except KeyboardInterrupt:
                print(f"external: stopped by Ctrl-C after {time.monotonic() - start:.0f} s; reporting what ran", file=sys.stderr)
            samples.append(_sample(session, bench, url, procs, time.monotonic() - start, cpu))
            for declared in (*subs, lever):
                declared.undeclare()
    finally:
        for p in reversed(list(procs.values())):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs.values():
            try:
                p.wait(10.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        err.close()
    _report(samples, dict(alarms), args)


def _report(samples: list[dict[str, float]], alarms: dict[str, int], args: argparse.Namespace) -> None:
    """Print the summary and merge it into results.json."""
    if len(samples) < 2:
        print("too few samples: run longer than --every")
        return
    last = samples[-1]
    # the first sample whose counters were read (the bench may not have answered at the first)
    first = next((x for x in samples if min(x[k] for k in ("ctrl_overruns", "plant_overruns", "plc_overruns")) >= 0), samples[0])
    command = f"python benchmarks/external.py --duration {args.duration:g}" + (
        " --exchange read" if args.exchange == "read" else ""
    )
    steady = samples[samples.index(first) + 1 :] or samples[-1:]  # after it: the start-up aside
    summary = {
        **stamp(command),
        "exchange": args.exchange,
        "cycle_ms": 50.0,
        "duration_s": last["t_s"],  # less than asked where Ctrl-C ended the run
        "ctrl_cycles": last["ctrl_cycles"],
        "ctrl_overruns": last["ctrl_overruns"],
        "plant_overruns": last["plant_overruns"],
        "plc_overruns": last["plc_overruns"],
        "plc_scans": last["plc_scans"],
        "overruns_after_start_up": {  # from the first sample read to the last
            k: last[k] - first[k] for k in ("ctrl_overruns", "plant_overruns", "plc_overruns")
        },
        "ctrl_jitter_p99_ms_max": max(s["ctrl_jitter_p99_ms"] for s in samples),
        "plant_jitter_p99_ms_max": max(s["plant_jitter_p99_ms"] for s in samples),
        "ctrl_exec_ms_p50_of_samples": percentile([s["ctrl_exec_ms"] for s in samples], 0.5),
        "cpu_pct_mean": {
            name: round(sum(s[f"{name}_cpu_pct"] for s in steady) / len(steady), 1)
            for name in ("plc", "controller", "plant", "logger")
        },
        "rss_mb_last": {k: last[k] for k in last if k.endswith("_rss_mb")},
        "alarms_raised": alarms,  # plc_lost and controller_lost: none expected
        "steal_s": round(last["steal_s"] - first["steal_s"], 2),
        "log_bytes": args.log.stat().st_size if args.log.exists() else 0,
    }
    print(json.dumps(summary, indent=2))
    record(args.name or ("external" if args.exchange == "subscription" else "external_read"), summary)


if __name__ == "__main__":
    main()
