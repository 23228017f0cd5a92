"""Every exchanged value in the log (issue 19): the plant's every field write, at its rate, in a real bench's tag log.

The server republishes each write batch of the plant as it takes it, on the plant frame
``hil/<bench>/frame/plant``, and ``hil-bench log`` writes one row per value of it. A real
controller, logger and plant; the plant is stopped first, and its exit line gives the steps
it made: the log must then hold, for every field tag, one value per step (steps x field
tags, none missing), each step's values with one source timestamp, and the steps' count
diag/plant/step_count from 1 to the last without a gap.
"""

from __future__ import annotations

import csv
import re
import signal
from collections import defaultdict
from pathlib import Path

from protocol.tag_table import default_catalogue

FIELD_TAGS = tuple(path for path in default_catalogue() if path.startswith("field/"))
RUN_STEPS = 600  # 6 s of the default 10 ms step


def _rows(log: Path) -> list[list[str]]:
    with log.open(newline="") as file:
        return list(csv.reader(file))[1:]


def test_the_log_holds_every_field_write_of_the_plant(hil, spawn, tmp_path) -> None:
    out = tmp_path / "run.csv"
    with hil.running_bench(tmp_path, with_plant=False) as bench:
        logger = spawn("log", "--connect", bench.endpoint, "--bench", bench.bench, "--out", str(out))
        # the logger takes the cycle's tags once the server routes to it; its frame subscriber was declared with them
        assert hil.wait_until(lambda: out.exists() and any("/tag/" in row[1] for row in _rows(out))), spawn.log_of(1, "log")
        plant = spawn("plant", "--connect", bench.endpoint, "--bench", bench.bench)
        with hil.operator_session(bench.endpoint) as session:

            def steps() -> int:
                dv = hil.read_if_answered(session, bench.bench, "diag/plant/step_count")
                return int(dv.value) if dv is not None and dv.value is not None else 0

            # a cold kernel cache compiles the plant first (about 20 s)
            assert hil.wait_until(lambda: steps() >= RUN_STEPS, timeout=120.0), spawn.log_of(2, "plant")
        assert hil.stop_process(plant, signal.SIGINT) == 0
        made = re.search(r"stopped: (\d+) steps", spawn.log_of(2, "plant"))
        assert made is not None, spawn.log_of(2, "plant")
        assert hil.stop_process(logger, signal.SIGINT) == 0
    n = int(made.group(1))
    assert n >= RUN_STEPS
    prefix = f"hil/{bench.bench}/frame/plant/"
    stamps: dict[str, list[float]] = defaultdict(list)
    counted: list[int] = []
    for row in _rows(out):
        key = row[1]
        if not key.startswith(prefix):
            continue
        path = key[len(prefix):]
        assert row[3] == "Good", row
        stamps[path].append(float(row[4]))
        if path == "diag/plant/step_count":
            counted.append(int(row[2]))
    assert sorted(counted) == list(range(1, n + 1))  # every step of the plant, none twice
    for path in FIELD_TAGS:
        assert len(stamps[path]) == n, f"{path}: {len(stamps[path])} values logged of {n} steps"
    # a step's values share the step's source timestamp: the same n distinct times for every tag
    times = set(stamps[FIELD_TAGS[0]])
    assert len(times) == n
    assert all(set(stamps[path]) == times for path in FIELD_TAGS)
    assert sum(len(stamps[path]) for path in FIELD_TAGS) == n * len(FIELD_TAGS)
