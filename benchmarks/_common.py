"""What the benchmarks share: a free loopback port, the CLI, percentiles and the results file."""

from __future__ import annotations

import json
import os
import platform
import socket
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).with_name("results.json")
CLI = [sys.executable, "-m", "hil_bench.cli"]


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def percentile(values: list[float], q: float) -> float:
    """The q-quantile (0..1) of ``values``, nearest rank."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(int(q * len(ordered) + 0.5) - 1, 0))]


def ms_figures(values_ms: list[float]) -> dict[str, float]:
    """Count, p50, p90, p99 and max of a list of milliseconds."""
    if not values_ms:
        return {"n": 0}
    return {
        "n": len(values_ms),
        "p50_ms": round(percentile(values_ms, 0.5), 3),
        "p90_ms": round(percentile(values_ms, 0.9), 3),
        "p99_ms": round(percentile(values_ms, 0.99), 3),
        "max_ms": round(max(values_ms), 3),
    }


def stamp(command: str) -> dict[str, str]:
    """Date, machine and the reproducing command of a figure."""
    return {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}",
        "command": command,
    }


def record(name: str, figures: dict[str, Any]) -> None:
    """Merge ``figures`` into results.json under ``name``."""
    data = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    data[name] = figures
    RESULTS.write_text(json.dumps(data, indent=2) + "\n")


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of a running process so far (s)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_mb(pid: int) -> float:
    """Resident memory of a process (MB), 0 once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except FileNotFoundError:
        pass
    return 0.0


def read_value(session: Any, bench: str, path: str, timeout: float = 3.0) -> Any:
    """The value of one tag read from the bench's server, None without an answer."""
    from protocol.datavalue import decode
    from protocol.keys import tag_key

    for reply in session.get(tag_key(path, bench=bench), timeout=timeout):
        if reply.ok is not None:
            return decode(reply.ok.payload).value
    return None


def steal_s() -> float:
    """CPU time the hypervisor has taken from this machine's virtual CPUs since boot (s; /proc/stat "steal")."""
    fields = Path("/proc/stat").read_text().splitlines()[0].split()
    return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else 0.0
