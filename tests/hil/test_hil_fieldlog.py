"""Every exchanged value in the log (issue 19): the plant's every field write, at its rate, in a real bench's tag log.

The server republishes each write batch of the plant as it takes it, on the plant frame
``hil/<bench>/frame/plant``, and ``hil-bench log`` writes one row per value of it. A real
controller, logger and plant; the plant is stopped first, and its exit line gives the steps
it made: the log must then hold, for every field tag, one value per step (steps x field
tags, none missing), each step's values with one source timestamp, and the steps' count
diag/plant/step_count from 1 to the last without a gap. ``hil-bench watch`` prints the
plant's every step too, and with ``--cycle`` the cycle's values alone.
"""

from __future__ import annotations

import csv
import queue
import re
import signal
import subprocess
from collections import defaultdict
from pathlib import Path

from protocol.frame import decode_write_batch
from protocol.keys import writes_key
from protocol.session import make_config, open_session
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

            # a cold kernel cache compiles the plant first (about 30 s)
            assert hil.wait_until(lambda: steps() >= RUN_STEPS, timeout=120.0), spawn.log_of(2, "plant")
        assert hil.stop_process(plant, signal.SIGINT) == 0
        made = re.search(r"stopped: (\d+) steps", spawn.log_of(2, "plant"))
        assert made is not None, spawn.log_of(2, "plant")
        n = int(made.group(1))
        last = f"hil/{bench.bench}/frame/plant/diag/plant/step_count"
        # the last steps' frames may still be on their way through the server when the plant has gone
        assert hil.wait_until(lambda: any(row[1] == last and row[2] == str(n) for row in _rows(out)))
        assert hil.stop_process(logger, signal.SIGINT) == 0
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


def _watched(hil, bench, *args: str) -> list[tuple[int, int]]:
    """(value, seq) of each line ``hil-bench watch ARGS`` prints for diag/plant/step_count."""
    done = subprocess.run(
        [*hil.CLI, "watch", *args, "--connect", bench.endpoint, "--bench", bench.bench],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    lines = [line.split() for line in done.stdout.splitlines()]
    assert all(line[0] == "diag/plant/step_count" and line[2] == "Good" for line in lines), done.stdout
    return [(int(line[1]), int(line[-1])) for line in lines]


def test_watch_prints_every_plant_step_and_with_cycle_only_the_cycle_s_values(hil, tmp_path) -> None:
    with hil.running_bench(tmp_path, with_plant=True) as bench:
        with hil.operator_session(bench.endpoint) as session:
            assert hil.wait_until(lambda: (dv := hil.read_if_answered(session, bench.bench, "diag/plant/step_count")) is not None and dv.value, timeout=120.0)
        every = _watched(hil, bench, "diag/plant/step_count", "--count", "100")[2:]  # past a cycle's sample before the first frame
        steps = [value for value, _ in every]
        assert steps == list(range(steps[0], steps[0] + len(steps)))  # every step once, no cycle repeat
        # the plant frame's seq: the values the server took of the tag, one more each step, from
        # the plant's first (its first step waits for the server's intake)
        seqs = [seq for _, seq in every]
        assert seqs == steps
        cycles = _watched(hil, bench, "--cycle", "diag/plant/step_count", "--count", "8")
        seqs = [seq for _, seq in cycles]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # one a cycle, seq counting the cycles
        gaps = [b - a for (a, _), (b, _) in zip(cycles, cycles[1:])]
        assert sum(gaps) >= 3 * len(gaps)  # five plant steps a 50 ms cycle: the cycle's values skip most steps


def _first_steps(hil, spawn, bench: str, endpoint: str, route_wait: str, ready: str) -> tuple[int, int, str]:
    """The step counts of the first two write batches a taker declared once the plant's log shows ``ready``, and that log."""
    batches: queue.Queue[bytes] = queue.Queue()
    with open_session(make_config("controller", listen=[endpoint], connect=[])) as server:
        spawn("plant", "--connect", endpoint, "--bench", bench, "--route-wait", route_wait)
        # a cold kernel cache compiles the plant first (about 30 s)
        assert hil.wait_until(lambda: ready in spawn.log_of(1, "plant"), timeout=120.0), spawn.log_of(1, "plant")
        taker = server.declare_subscriber(writes_key(bench=bench), lambda sample: batches.put(sample.payload.to_bytes()))
        try:
            first, second = (decode_write_batch(batches.get(timeout=hil.DEADLINE_S)) for _ in range(2))
        finally:
            taker.undeclare()
    steps = first["diag/plant/step_count"].value, second["diag/plant/step_count"].value
    assert all(isinstance(n, int) for n in steps), steps
    return steps[0], steps[1], spawn.log_of(1, "plant")  # type: ignore[return-value]


def test_the_plant_s_first_step_waits_until_its_writes_are_taken(hil, spawn) -> None:
    endpoint = hil.free_endpoint()
    bench = f"t{endpoint.rsplit(':', 1)[1]}"
    # the plant is in its wait once it has said where it is: nothing took its writes so far
    first, second, log = _first_steps(hil, spawn, bench, endpoint, "60", f"bench {bench!r} via")
    assert (first, second) == (1, 2), log
    assert "nothing takes the plant's writes" not in log


def test_a_plant_nobody_takes_from_steps_after_its_route_wait_and_says_so(hil, spawn) -> None:
    endpoint = hil.free_endpoint()
    bench = f"t{endpoint.rsplit(':', 1)[1]}"
    first, second, log = _first_steps(hil, spawn, bench, endpoint, "0.2", "nothing takes the plant's writes after 0.2 s")
    assert second == first + 1, log  # it steps on, one batch a step, after its wait
