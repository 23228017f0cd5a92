"""Logger throughput: DataValues per second that ``hil-bench log`` writes to CSV with nothing lost.

This process listens on a free loopback port and publishes valid DataValues on the 68 tag
keys of a bench, paced at ``--rate`` per second for ``--duration`` seconds (congestion
control BLOCK, so zenoh itself loses nothing); ``hil-bench log`` runs as its own process,
connected to it. When the publishing ends the logger is given up to 30 s to write what it
holds, then stopped with SIGINT; the rows of the CSV are counted, checked against what was
sent (every key and seq present once), and the logger's own drop count read from its side
file. The figure is the rate sustained with zero loss and the logger's rows per second of
wall time from the first publication to its last row.

Prints the figures and merges them into benchmarks/results.json. Not a test.
Run: python benchmarks/logger_throughput.py [--rate 120000] [--duration 10]
"""

from __future__ import annotations

import argparse
import csv
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from _common import CLI, cpu_seconds, free_port, record, stamp
from protocol.tag_table import default_catalogue
from protocol.datavalue import DataValue, encode
from protocol.keys import tag_key
from protocol.session import make_config, open_session
from protocol.status import StatusCode

BURST = 500  # publications between two looks at the clock


def _payloads(count: int, paths: list[str]) -> list[bytes]:
    """``count`` encoded DataValues cycling over the tags, each with its own seq."""
    now = time.time()
    return [
        encode(DataValue(value=float(i) * 0.25, status=StatusCode.Good, source_ts=now, server_ts=now, seq=i // len(paths) + 1))
        for i in range(count)
    ]


def main() -> None:
    """Publish, let the logger write, count and record."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=120_000.0, help="DataValues per second to publish")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds of publishing")
    args = parser.parse_args()
    endpoint, bench = f"tcp/127.0.0.1:{free_port()}", "logbench"
    paths = list(default_catalogue())
    total = int(args.rate * args.duration)
    payloads = [zenoh.ZBytes(p) for p in _payloads(total, paths)]  # converted before, not in the timed loop
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "log.csv"
        with open_session(make_config("controller", listen=(endpoint,), connect=())) as session:
            pubs = [
                session.declare_publisher(tag_key(p, bench=bench), congestion_control=zenoh.CongestionControl.BLOCK)
                for p in paths
            ]
            logger = subprocess.Popen(
                [*CLI, "log", "--out", str(out), "--connect", endpoint, "--bench", bench, "--no-events"],
                stderr=subprocess.PIPE,
            )
            deadline = time.monotonic() + 20.0
            while not all(p.matching_status.matching for p in pubs) and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.5)
            start = time.monotonic()
            sent = 0
            for first in range(0, total, BURST):
                for i in range(first, min(first + BURST, total)):
                    pubs[i % len(paths)].put(payloads[i])
                sent = min(first + BURST, total)
                ahead = start + sent / args.rate - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
            published_s = time.monotonic() - start
            rows = _wait_for_rows(out, total, timeout=30.0)
            written_s = time.monotonic() - start
            cpu_s = cpu_seconds(logger.pid)
            logger.send_signal(signal.SIGINT)
            _, err = logger.communicate(timeout=30)
        rows = _rows(out)
        meta = json.loads(out.with_name(out.name + ".meta.json").read_text())
    keys = {(r[1], r[6]) for r in rows}
    expected = {(tag_key(paths[i % len(paths)], bench=bench), str(i // len(paths) + 1)) for i in range(total)}
    figures = {
        "rate_asked": args.rate,
        "published": total,
        "publish_rate": round(total / published_s),
        "rows": len(rows),
        "missing": len(expected - keys),
        "logger_dropped": meta.get("dropped"),
        "rows_per_s": round(len(rows) / written_s),
        "logger_cpu_s": round(cpu_s, 2),
        "rows_per_logger_cpu_s": round(len(rows) / cpu_s) if cpu_s > 0 else None,
        "logger_stderr": err.decode(errors="replace").strip()[-300:],
    }
    print(json.dumps(figures, indent=2))
    record("logger", {**stamp(f"python benchmarks/logger_throughput.py --rate {args.rate:g} --duration {args.duration:g}"), **figures})
    if figures["missing"] or len(rows) != total:
        sys.exit(1)


def _rows(out: Path) -> list[list[str]]:
    """The tag rows of the log (header and liveliness rows left out)."""
    with out.open(newline="") as f:
        return [r for r in csv.reader(f) if r and "/tag/" in r[1]]


def _wait_for_rows(out: Path, total: int, timeout: float) -> int:
    """Wait until the log holds ``total`` lines past its header (or the timeout); the count."""
    deadline, count = time.monotonic() + timeout, 0
    while time.monotonic() < deadline:
        with out.open("rb") as f:
            count = sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b"")) - 1
        if count >= total:
            break
        time.sleep(0.1)
    return count


if __name__ == "__main__":
    main()
