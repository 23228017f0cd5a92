"""Scale: N benches (bench ids scale0 ... scaleN-1) on one machine and one zenoh network, at real time.

One ``hil-bench router`` on loopback; every controller and plant is a zenoh client of it
(``--mode client``), so all of them share one network, as benches on several hosts would share
their site's routers. Each bench sails half ahead (lever 50) from 10 s on. After a warm-up the
benchmark measures for ``--duration`` seconds: each process's CPU time (utime + stime from
/proc) and resident memory, and at the end each bench's overruns and jitter as the bench
itself publishes them (diag/ctrl/*, diag/plant/*), read through the router. The window opens
once every bench's counters answer; a count that could not be read is reported as null, and
the totals with it, never as zero.

Prints the figures and merges them into benchmarks/results.json under ``scale_<N>``. Not a
test. Run: python benchmarks/scale.py --benches 10 --duration 120
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


from _common import CLI, cpu_seconds, free_port, read_value, record, rss_mb, stamp, steal_s
from protocol.datavalue import encode_write_request
from protocol.keys import write_key
from protocol.session import make_config, open_session

WARM_UP_S = 15.0
_START_WAIT_S = 60.0  # s past the warm-up for every bench to answer its first reading
_COUNTERS = (
    "diag/ctrl/overruns",
    "diag/ctrl/jitter_p99_ms",
    "diag/ctrl/exec_time_ms",
    "diag/plant/overruns",
    "diag/plant/jitter_p99_ms",
    "diag/plant/step_time_ms",
)


def main() -> None:
    """Start the router and N benches, measure, stop them, print and record."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--benches", type=int, default=10)
    parser.add_argument("--duration", type=float, default=120.0, help="measured wall seconds after the warm-up")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="N", help="run controllers and plants under SCHED_FIFO N")
    parser.add_argument("--controller-model", choices=("numpy", "compiled"), default="numpy",
                        help="the controllers' --model (the plants step their default, the compiled kernel)")
    parser.add_argument("--logs", type=Path, default=None, metavar="DIR", help="keep each process's log in DIR (default: none)")
    args = parser.parse_args()
    if args.logs:
        args.logs.mkdir(parents=True, exist_ok=True)

    def log(name: str) -> Any:
        """Where the process ``name`` logs: a file in --logs, or nowhere."""
        return open(args.logs / f"{name.replace('/', '-')}.log", "wb") if args.logs else subprocess.DEVNULL  # noqa: SIM115
    router = f"tcp/127.0.0.1:{free_port()}"
    client = ["--mode", "client", "--connect", router]
    if args.rt_priority:
        client += ["--rt-priority", str(args.rt_priority)]
    procs: dict[str, subprocess.Popen[bytes]] = {
        "router": subprocess.Popen([*CLI, "router", "--listen", router], stderr=log("router"))
    }
    benches = [f"scale{i}" for i in range(args.benches)]
    try:
        time.sleep(1.0)
        for bench in benches:
            controller = [*CLI, "controller", "--bench", bench, "--model", args.controller_model, *client]
            procs[f"{bench}/controller"] = subprocess.Popen(controller, stderr=log(f"{bench}/controller"))
            procs[f"{bench}/plant"] = subprocess.Popen([*CLI, "plant", "--bench", bench, *client], stderr=log(f"{bench}/plant"))
        with open_session(make_config("operator", listen=(), connect=(router,), mode="client")) as session:
            time.sleep(10.0)
            for bench in benches:
                session.put(write_key("op/lever", bench=bench), encode_write_request(50.0))
            time.sleep(WARM_UP_S - 10.0)
            counters_before = _counters_once_read(session, benches)
            before = {name: cpu_seconds(p.pid) for name, p in procs.items()}
            start, stolen = time.monotonic(), steal_s()
            time.sleep(args.duration)
            wall, stolen = time.monotonic() - start, steal_s() - stolen
            cpu = {name: cpu_seconds(p.pid) - before[name] for name, p in procs.items()}
            rss = {name: round(rss_mb(p.pid), 1) for name, p in procs.items()}
            counters = {b: {c: read_value(session, b, c) for c in _COUNTERS} for b in benches}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    per_bench = {}
    for b in benches:
        c, c0 = counters[b], counters_before[b]
        per_bench[b] = {
            "cpu_pct_controller": round(100 * cpu[f"{b}/controller"] / wall, 1),
            "cpu_pct_plant": round(100 * cpu[f"{b}/plant"] / wall, 1),
            "ctrl_overruns": _delta(c["diag/ctrl/overruns"], c0["diag/ctrl/overruns"]),
            "plant_overruns": _delta(c["diag/plant/overruns"], c0["diag/plant/overruns"]),
            "ctrl_jitter_p99_ms": c["diag/ctrl/jitter_p99_ms"],
            "plant_jitter_p99_ms": c["diag/plant/jitter_p99_ms"],
            "ctrl_exec_ms": c["diag/ctrl/exec_time_ms"],
            "rss_mb": [rss[f"{b}/controller"], rss[f"{b}/plant"]],
        }
    figures = {
        "benches": args.benches,
        "measured_s": round(wall, 1),
        "cpu_pct_router": round(100 * cpu["router"] / wall, 1),
        "cpu_pct_per_bench_mean": round(sum(v["cpu_pct_controller"] + v["cpu_pct_plant"] for v in per_bench.values()) / len(benches), 1),
        "cpu_pct_all": round(100 * sum(cpu.values()) / wall, 1),
        "steal_s": round(stolen, 2),  # what the hypervisor took from the machine's CPUs meanwhile
        "ctrl_overruns_total": _total(v["ctrl_overruns"] for v in per_bench.values()),
        "plant_overruns_total": _total(v["plant_overruns"] for v in per_bench.values()),
        "benches_unread": sum(1 for v in per_bench.values() if v["ctrl_overruns"] is None or v["plant_overruns"] is None),
        "benches_without_overrun": sum(1 for v in per_bench.values() if v["ctrl_overruns"] == 0 and v["plant_overruns"] == 0),
        "per_bench": per_bench,
    }
    print(json.dumps(figures, indent=2))
    rt = f" --rt-priority {args.rt_priority}" if args.rt_priority else ""
    model = " --controller-model compiled" if args.controller_model == "compiled" else ""
    name = f"scale_{args.benches}" + ("_rt" if args.rt_priority else "") + ("_compiled" if model else "")
    command = f"python benchmarks/scale.py --benches {args.benches} --duration {args.duration:g}{rt}{model}"
    record(name, {**stamp(command), **figures})


def _counters_once_read(session: Any, benches: list[str]) -> dict[str, dict[str, Any]]:
    """Every bench's counters, read again until each answers (at most ``_START_WAIT_S`` more).

    Twenty processes loading their compiled code on two cores start at different times: a plant
    not yet stepping has no diag/plant/* to read, and a window measured from a missing reading
    would count nothing of that bench.
    """
    deadline = time.monotonic() + _START_WAIT_S
    while True:
        counters = {b: {c: read_value(session, b, c) for c in _COUNTERS} for b in benches}
        unread = [f"{b} {c}" for b, v in counters.items() for c, x in v.items() if x is None]
        if not unread or time.monotonic() > deadline:
            if unread:
                print(f"unread after {_START_WAIT_S:.0f} s more: {', '.join(unread)}", file=sys.stderr)
            return counters
        time.sleep(1.0)


def _total(counts: Any) -> int | None:
    """The sum of the benches' overruns, None if any bench's were not read (unknown, not zero)."""
    values = list(counts)
    return None if any(v is None for v in values) else sum(values)


def _delta(after: Any, before: Any) -> int | None:
    """Overruns during the measurement, None if a reading is missing."""
    if not isinstance(after, int) or not isinstance(before, int):
        return None
    return after - before


if __name__ == "__main__":
    main()
