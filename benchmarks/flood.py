"""Flood: what a flood of bad writes costs the controller's cycle, the operator's write and the tag log.

One bench on loopback at real time (controller and plant as ``hil-bench`` processes) and a
flooding process of its own (tests/hil/flood_writer.py): ``--puts`` bad puts a second on
op/lever and ``--batches`` write batches a second of 3,000 bogus entries each (the issue's
rates: 50,000 and 200). Before and during the flood it counts, from what the bench reports
(diag/ctrl/*): cycles, overruns, writes rejected and dropped; the events a subscriber got
and their bytes (what a tag log would take); and for ``--writes`` acknowledged operator writes
of op/lever during the flood, the cycles between the last read before the write and the
first read after its reply.

Prints the figures and merges them into benchmarks/results.json under ``flood``. Not a test;
figures are for a quiet host (the flooder takes a core of its own).
Run: python benchmarks/flood.py --seconds 10
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from _common import CLI, free_port, read_value, record, stamp, steal_s
from protocol.datavalue import decode_write_reply, encode_write_request
from protocol.keys import event_key, write_key
from protocol.session import make_config, open_session

DEADLINE_S = 30.0
WRITER = Path(__file__).resolve().parents[1] / "tests" / "hil" / "flood_writer.py"
_COUNTS = ("diag/ctrl/cycle_count", "diag/ctrl/overruns", "diag/ctrl/write_rejects", "diag/ctrl/writes_dropped")


def _counts(session: zenoh.Session, bench: str) -> dict[str, int]:
    """The bench's own counters now."""
    return {path.rsplit("/", 1)[1]: int(read_value(session, bench, path)) for path in _COUNTS}


def _wait(predicate: Any, what: str) -> None:
    """Poll until ``predicate`` holds; SystemExit naming ``what`` after DEADLINE_S."""
    deadline = time.monotonic() + DEADLINE_S
    while not predicate():
        if time.monotonic() > deadline:
            raise SystemExit(f"gave up waiting for {what}")
        time.sleep(0.05)


def _operator_writes(session: zenoh.Session, bench: str, n: int) -> list[int]:
    """Cycles from the last read before each acknowledged write to the first read after its Good reply."""
    spans = []
    for i in range(n):
        before = int(read_value(session, bench, "diag/ctrl/cycle_count"))
        replies = list(session.get(write_key("op/lever", bench=bench), payload=encode_write_request(10.0 + i), timeout=5.0))
        reply = replies[0] if replies else None
        payload = reply.ok.payload if reply is not None and reply.ok is not None else reply.err.payload if reply else None
        status = decode_write_reply(payload).status.name if payload is not None else "no reply"
        if status != "Good":
            raise SystemExit(f"the operator's write {i} was {status}")
        spans.append(int(read_value(session, bench, "diag/ctrl/cycle_count")) - before)
    return spans


def main() -> None:
    """Start a bench, measure a quiet stretch and a flood of the same length, stop, print and record."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each stretch (default 10 s)")
    parser.add_argument("--puts", type=int, default=50_000, help="bad puts a second (default 50,000)")
    parser.add_argument("--batches", type=int, default=200, help="bad write batches a second (default 200)")
    parser.add_argument("--writes", type=int, default=10, help="operator writes during the flood (default 10)")
    args = parser.parse_args()
    endpoint, bench = f"tcp/127.0.0.1:{free_port()}", f"flood{free_port()}"
    procs = [
        subprocess.Popen([*CLI, "controller", "--listen", endpoint, "--bench", bench], stderr=subprocess.DEVNULL),
        subprocess.Popen([*CLI, "plant", "--connect", endpoint, "--bench", bench], stderr=subprocess.DEVNULL),
    ]
    stolen = steal_s()
    events = {"count": 0, "bytes": 0}

    def count(sample: zenoh.Sample) -> None:
        events["count"] += 1
        events["bytes"] += len(sample.payload.to_bytes())

    try:
        with open_session(make_config("operator", listen=(), connect=(endpoint,))) as session:
            _wait(lambda: read_value(session, bench, "diag/ctrl/plant_alive") is True, "the plant")
            subscriber = session.declare_subscriber(event_key("write_rejected", bench=bench), count)
            quiet0 = _counts(session, bench)
            time.sleep(args.seconds)
            quiet1 = _counts(session, bench)
            rounds = max(1, args.batches)
            flooder = subprocess.Popen(
                [sys.executable, str(WRITER), endpoint, bench, str(args.puts // rounds), str(rounds)], stdout=subprocess.PIPE
            )
            try:
                assert flooder.stdout is not None and flooder.stdout.readline() == b"flooding\n"
                flood0, events0 = _counts(session, bench), dict(events)
                stop_at = time.monotonic() + args.seconds
                spans = _operator_writes(session, bench, args.writes)
                threading.Event().wait(max(0.0, stop_at - time.monotonic()))
                flood1, events1 = _counts(session, bench), dict(events)
                alive = read_value(session, bench, "diag/ctrl/plant_alive") is True
            finally:
                flooder.kill()
                flooder.wait()
            subscriber.undeclare()
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.wait(10.0)
    quiet = {k: quiet1[k] - quiet0[k] for k in quiet0}
    flood = {k: flood1[k] - flood0[k] for k in flood0}
    figures: dict[str, Any] = {
        **stamp(f"python benchmarks/flood.py --seconds {args.seconds:g} --puts {args.puts} --batches {args.batches}"),
        "quiet": quiet,
        "flood": flood,
        "events": events1["count"] - events0["count"],
        "event_bytes": events1["bytes"] - events0["bytes"],
        "operator_write_cycles": spans,
        "plant_alive_after": alive,
        "steal_s": round(steal_s() - stolen, 2),
    }
    print(f"quiet {args.seconds:g} s: {quiet['cycle_count']} cycles, {quiet['overruns']} overruns")
    print(f"flood {args.puts} puts/s + {args.batches} batches/s for {args.seconds:g} s: {flood['cycle_count']} cycles, "
          f"{flood['overruns']} overruns, {flood['write_rejects']} rejected, {flood['writes_dropped']} dropped")
    print(f"events {figures['events']} ({figures['event_bytes']} bytes); operator writes applied within "
          f"{max(spans)} cycles (read to read, all: {spans}); plant alive after: {alive}; steal {figures['steal_s']} s")
    record("flood", figures)


if __name__ == "__main__":
    main()
