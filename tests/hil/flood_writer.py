"""A flood of bad writes from a zenoh session of its own, until killed: bad puts and oversized write batches.

Run as ``python flood_writer.py ENDPOINT BENCH PUTS_PER_BATCH ROUNDS_PER_S``: each round puts
PUTS_PER_BATCH out-of-range writes on op/lever and one write batch of 3,000 bogus entries,
ROUNDS_PER_S rounds a second (paced to the monotonic clock; as fast as it goes if it cannot
keep up). Prints "flooding" once its session is open.
"""

from __future__ import annotations

import sys
import time

from protocol.keys import write_key, writes_key
from protocol.session import make_config, open_session

BAD_PUT = b'{"value": 1000}'  # op/lever is -100..100 %
BAD_BATCH = ("{" + ",".join(f'"k{i}":{{"value":0}}' for i in range(3000)) + "}").encode()  # about 57 KB


def main(endpoint: str, bench: str, puts: int, rounds_per_s: float) -> None:
    """Flood the bench at ``endpoint`` until killed."""
    with open_session(make_config("operator", listen=(), connect=(endpoint,))) as session:
        lever = session.declare_publisher(write_key("op/lever", bench=bench))
        batch = session.declare_publisher(writes_key(bench=bench))
        print("flooding", flush=True)
        start, rounds = time.monotonic(), 0
        while True:
            for _ in range(puts):
                lever.put(BAD_PUT)
            batch.put(BAD_BATCH)
            rounds += 1
            time.sleep(max(0.0, start + rounds / rounds_per_s - time.monotonic()))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
