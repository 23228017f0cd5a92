"""Soak: the bench at real time with the panel and the logger for a long run; overruns and memory over time.

Starts ``hil-bench controller`` and ``plant`` on a free loopback port, the operator panel on a
pseudo-terminal of its own (as a user's terminal would hold it) with ``--log``, and sails a
sequence of lever orders (slam start, crash stop, ...) over and over. Every ``--every`` seconds
it samples the resident memory of each process and the overrun counters the bench publishes
(diag/ctrl/overruns, diag/plant/overruns). At the end it prints the figures and merges them
into benchmarks/results.json. Not a test: CI does not run it.

Run: python benchmarks/soak.py --duration 3600
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import pty
import struct
import termios
import signal
import subprocess
import sys
import time
from pathlib import Path

from _common import CLI, free_port, read_value, record, rss_mb, stamp, steal_s
from protocol.datavalue import encode_write_request
from protocol.keys import write_key
from protocol.session import make_config, open_session

ORDERS = (100.0, -100.0, 0.0, 50.0, 0.0)  # slam start, crash stop, stop, half ahead, stop
ORDER_EVERY_S = 120.0
_COUNTERS = {
    "ctrl_overruns": "diag/ctrl/overruns",
    "plant_overruns": "diag/plant/overruns",
    "plant_jitter_p99_ms": "diag/plant/jitter_p99_ms",
    "ctrl_jitter_p99_ms": "diag/ctrl/jitter_p99_ms",
}  # time for each manoeuvre to settle at real time


def _drain(fd: int) -> None:
    """Read whatever the panel wrote to its terminal."""
    try:
        while os.read(fd, 65536):
            pass
    except OSError:  # BlockingIOError: nothing more for now; EIO: the panel closed its side
        pass


def _sample(session, bench: str, procs: dict[str, subprocess.Popen[bytes]], t_s: float) -> dict[str, float]:
    """Memory of every process, the bench's counters and the machine's stolen time now; printed as a JSON line."""
    sample = {"t_s": round(t_s, 1), "steal_s": round(steal_s(), 2)}
    sample |= {f"{name}_rss_mb": round(rss_mb(p.pid), 1) for name, p in procs.items()}
    for name, path in _COUNTERS.items():
        value = read_value(session, bench, path)
        sample[name] = float(value) if isinstance(value, (int, float)) else -1.0  # -1: no reading
    print(json.dumps(sample), flush=True)
    return sample


def main() -> None:
    """Run the soak; print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="wall seconds (default 3600)")
    parser.add_argument("--every", type=float, default=30.0, help="sampling period (s)")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="N", help="controller and plant under SCHED_FIFO N")
    parser.add_argument("--spin-ms", type=float, default=None, metavar="MS", help="the plant's --spin-ms; default: the plant's")
    parser.add_argument("--plant-step", type=float, default=None, metavar="S", help="plant step (s); default: ship file (10 ms)")
    parser.add_argument("--log", type=Path, default=Path("out/soak.csv"), help="the panel's tag log")
    parser.add_argument("--name", default=None, help="its key in results.json (default: soak, with the options in it)")
    args = parser.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a SIGTERM ends the run through the cleanup below
    signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C too, even where started in a script's background
    port, bench = free_port(), "soak"
    endpoint = f"tcp/127.0.0.1:{port}"
    args.log.parent.mkdir(parents=True, exist_ok=True)
    step = ("--step", repr(args.plant_step)) if args.plant_step else ()
    rt = ("--rt-priority", str(args.rt_priority)) if args.rt_priority else ()
    spin = ("--spin-ms", repr(args.spin_ms)) if args.spin_ms is not None else ()
    err = open(args.log.with_suffix(".stderr"), "wb")  # noqa: SIM115  # closed at the end
    procs = {
        "controller": subprocess.Popen([*CLI, "controller", "--listen", endpoint, "--bench", bench, *rt], stderr=err),
        "plant": subprocess.Popen([*CLI, "plant", "--connect", endpoint, "--bench", bench, *step, *rt, *spin], stderr=err),
    }
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 48, 160, 0, 0))  # a 160 x 48 terminal
    os.set_blocking(master, False)
    procs["panel"] = subprocess.Popen(
        [*CLI, "panel", "--connect", endpoint, "--bench", bench, "--log", str(args.log)],
        stdin=slave, stdout=slave, stderr=slave, start_new_session=True,
        env={**os.environ, "TERM": "xterm-256color", "COLUMNS": "160", "LINES": "48"},
    )
    os.close(slave)
    samples: list[dict[str, float]] = []
    start = time.monotonic()
    try:
        with open_session(make_config("operator", listen=(), connect=(endpoint,))) as session:
            lever = session.declare_publisher(write_key("op/lever", bench=bench))
            next_order, order, next_sample = start + 10.0, 0, start + 10.0
            try:
                while (now := time.monotonic()) < start + args.duration:
                    _drain(master)  # the panel's screen: read, not shown
                    if now >= next_order:
                        lever.put(encode_write_request(ORDERS[order % len(ORDERS)]))
                        order, next_order = order + 1, now + ORDER_EVERY_S
                    if now >= next_sample:
                        samples.append(_sample(session, bench, procs, now - start))
                        next_sample = now + args.every
                    time.sleep(0.05)
            except KeyboardInterrupt:
                print(f"soak: stopped by Ctrl-C after {time.monotonic() - start:.0f} s; reporting what ran", file=sys.stderr)
            samples.append(_sample(session, bench, procs, time.monotonic() - start))  # the end of the run counts too
            lever.undeclare()
    finally:
        for p in reversed(list(procs.values())):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 10.0
        while any(p.poll() is None for p in procs.values()) and time.monotonic() < deadline:
            _drain(master)  # the panel must be able to write its last screens to stop
            time.sleep(0.05)
        for p in procs.values():
            if p.poll() is None:
                p.kill()
            p.wait()
        os.close(master)
        err.close()
    _report(samples, args)


def _report(samples: list[dict[str, float]], args: argparse.Namespace) -> None:
    """Print the summary and merge it into results.json."""
    if not samples:
        print("no samples")
        return
    first, last = samples[0], samples[-1]
    command = (
        f"python benchmarks/soak.py --duration {args.duration:g}"
        + (f" --plant-step {args.plant_step:g}" if args.plant_step else "")
        + (f" --rt-priority {args.rt_priority}" if args.rt_priority else "")
        + (f" --spin-ms {args.spin_ms:g}" if args.spin_ms is not None else "")
    )
    summary = {
        **stamp(command),
        "plant_step_s": args.plant_step or 0.01,
        "plant_spin_ms": args.spin_ms,
        "duration_s": last["t_s"],  # less than asked where Ctrl-C ended the run
        "ctrl_overruns": last["ctrl_overruns"],
        "plant_overruns": last["plant_overruns"],
        "plant_jitter_p99_ms_max": max(s["plant_jitter_p99_ms"] for s in samples),
        # time the hypervisor took from the machine's CPUs during the run, and its worst sampling interval
        "steal_s": round(last["steal_s"] - first["steal_s"], 2),
        "steal_s_max_interval": round(max((b["steal_s"] - a["steal_s"] for a, b in zip(samples, samples[1:])), default=0.0), 2),
        "rss_mb_first": {k: first[k] for k in first if k.endswith("_rss_mb")},
        "rss_mb_last": {k: last[k] for k in last if k.endswith("_rss_mb")},
        "rss_mb_max": {k: max(s[k] for s in samples) for k in first if k.endswith("_rss_mb")},
        "log_bytes": args.log.stat().st_size if args.log.exists() else 0,
    }
    print(json.dumps(summary, indent=2))
    name = "soak" if not args.plant_step else f"soak_step_{args.plant_step * 1e3:g}ms"
    record(args.name or name + ("_rt" if args.rt_priority else "") + ("_spin" if args.spin_ms else ""), summary)


if __name__ == "__main__":
    main()
