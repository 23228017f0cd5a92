"""Latency across hosts, run inside a test's network namespace: ``python netns_probe.py ENDPOINT BENCH MODE [SECURE_DIR]``.

Measures, from the host it runs on to the controller at ENDPOINT:

- publish latency: a ctrl/* DataValue's arrival here minus its server timestamp (the
  namespaces share one machine clock, so the difference is the one-way latency);
- read round trip: a get of one tag answered by the tag server.

Prints one JSON line ``{"publish_ms": [p50, p99], "read_ms": [p50, p99], "samples": n}``.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import zenoh

from protocol.datavalue import decode
from protocol.keys import tag_key, tag_pattern
from protocol.session import make_config, open_session

SAMPLES = 200  # 10 s of one ctrl tag at the 20 Hz cycle would be too slow: all ctrl/* tags count
READS = 200


def _p(values: list[float], q: float) -> float:
    """The q-quantile (0..1) of ``values`` in ms."""
    ordered = sorted(values)
    return round(ordered[min(len(ordered) - 1, int(q * len(ordered)))], 3)


def main(endpoint: str, bench: str, mode: str, secure: str | None) -> None:
    """Measure and print; exit 1 if nothing arrives within 20 s."""
    secure_dir = Path(secure) if secure else None
    config = make_config("operator", listen=(), connect=(endpoint,), mode=mode, secure=secure_dir, bench=bench)  # type: ignore[arg-type]
    with open_session(config) as session:
        sub = session.declare_subscriber(tag_pattern("ctrl/**", bench=bench), zenoh.handlers.FifoChannel(4096))
        publish: list[float] = []
        deadline = time.monotonic() + 20.0
        while len(publish) < SAMPLES and time.monotonic() < deadline:
            sample = sub.try_recv()
            if sample is None:
                time.sleep(0.001)
                continue
            publish.append((time.time() - decode(sample.payload).server_ts) * 1e3)
        sub.undeclare()
        reads: list[float] = []
        key = tag_key("field/ship/speed", bench=bench)
        for _ in range(READS):
            start = time.perf_counter()
            if any(r.ok is not None for r in session.get(key, timeout=2.0)):
                reads.append((time.perf_counter() - start) * 1e3)
    if not publish or not reads:
        print(json.dumps({"error": f"{len(publish)} publications and {len(reads)} reads arrived"}))
        sys.exit(1)
    print(
        json.dumps(
            {
                "publish_ms": [_p(publish, 0.5), _p(publish, 0.99)],
                "read_ms": [round(statistics.median(reads), 3), _p(reads, 0.99)],
                "samples": len(publish),
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4] if len(sys.argv) > 4 else None)
