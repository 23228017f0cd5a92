"""Field exchange latency: the plant puts a step's field values, the tag server holds them (the other direction of exchange.py).

The real ``hil-bench controller`` (50 ms cycle) and ``hil-bench plant`` (10 ms step, or
``--plant-step``) on loopback. The server takes each write batch of the plant as it arrives
(``server_controller._server_intake``), judges it and republishes its values at once as the
plant frame ``hil/<bench>/frame/plant``, every DataValue of it carrying the plant's source
timestamp (the zenoh timestamp the plant stamps its batch with, taken before it encodes and
puts it) and the server's timestamp (taken when the server has judged the batch: it holds
the values from then on). A probe in this process subscribes, on zenoh's own thread
(``Callback(..., indirect=False)``), to:

- the plant frame: **plant put -> server holding** is a frame's ``server_ts - source_ts``
  (one machine clock), the figure of the target (p99 <= 1 ms on loopback); **plant put ->
  subscriber** is the frame's arrival here minus its ``source_ts``, what a logger, a panel or
  the gateway sees; and each tag's ``seq`` gives the values lost on the way (none expected);
- the plant's own batches on ``hil/<bench>/writes``, as an outside subscriber of the plant:
  their arrival minus their timestamp, and how far their spacing is off the step.

The plant's own step-start lateness is read from its exit line. The load on the machine is
recorded beside the figures (the load average and the CPU time stolen by the host during the
run): on a shared host the tails are the scheduler's. Prints the figures and merges them into
benchmarks/results.json under ``field_exchange`` (or ``--name``). Not a test.
Run: python benchmarks/field_exchange.py [--seconds 60] [--rt-priority 50]
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import zenoh

from _common import CLI, free_port, ms_figures, record, stamp, steal_s
from protocol.frame import PLANT_FRAME, decode_frame
from protocol.keys import frame_key, writes_key
from protocol.session import make_config, open_session
from runtime.pacing import enter_real_time

WARM_UP_S = 3.0  # after the plant's first frame: its session and the server's routes settled
_LATENESS = re.compile(r"start lateness p50 ([0-9.]+) ms, p99 ([0-9.]+) ms, max ([0-9.]+) ms")


def _wait_for_first(items: list[Any], timeout: float) -> bool:
    """True once ``items`` holds something, within ``timeout`` (s)."""
    deadline = time.monotonic() + timeout
    while not items and time.monotonic() < deadline:
        time.sleep(0.05)
    return bool(items)


def run(seconds: float, rt: tuple[str, ...], plant_step: float | None) -> dict[str, Any]:
    """Start the controller and plant, probe ``seconds`` s of their exchange, stop them; the figures."""
    endpoint, bench = f"tcp/127.0.0.1:{free_port()}", "fieldx"
    step = ("--step", repr(plant_step)) if plant_step is not None else ()
    frames: list[tuple[float, bytes]] = []
    batches: list[tuple[float, float]] = []
    measuring = False

    def on_frame(sample: zenoh.Sample) -> None:
        arrived = time.time()
        if measuring or not frames:
            frames.append((arrived, sample.payload.to_bytes()))

    def on_batch(sample: zenoh.Sample) -> None:
        arrived = time.time()
        if measuring and sample.timestamp is not None:
            batches.append((arrived, sample.timestamp.get_time_as_ntp64().as_secs_f64()))

    with tempfile.TemporaryDirectory() as tmp:
        plant_log = Path(tmp) / "plant.log"
        controller = subprocess.Popen([*CLI, "controller", "--listen", endpoint, "--bench", bench, *rt], stderr=subprocess.DEVNULL)
        plant = None
        try:
            with open_session(make_config("operator", listen=(), connect=(endpoint,))) as session:
                subs = [
                    session.declare_subscriber(frame_key(PLANT_FRAME, bench=bench), zenoh.handlers.Callback(on_frame, indirect=False)),
                    session.declare_subscriber(writes_key(bench=bench), zenoh.handlers.Callback(on_batch, indirect=False)),
                ]
                time.sleep(1.0)
                with plant_log.open("wb") as log:
                    plant = subprocess.Popen([*CLI, "plant", "--connect", endpoint, "--bench", bench, *rt, *step], stderr=log)
                if not _wait_for_first(frames, 60.0):  # a cold kernel cache compiles first
                    raise RuntimeError("no plant frame within 60 s: " + plant_log.read_text()[-400:])
                time.sleep(WARM_UP_S)
                frames.clear()
                load_before, steal_before = os.getloadavg()[0], steal_s()
                measuring = True
                time.sleep(seconds)
                measuring = False
                steal = steal_s() - steal_before
                for sub in subs:
                    sub.undeclare()
        finally:
            for process in (plant, controller):
                if process is not None:
                    process.send_signal(signal.SIGINT)
                    process.wait(timeout=20)
        plant_text = plant_log.read_text()
    held, seen = [], []
    seqs: dict[str, list[int]] = defaultdict(list)
    for arrived, payload in frames:
        frame = decode_frame(payload)
        first = next(iter(frame.values()))
        held.append((first.server_ts - first.source_ts) * 1e3)
        seen.append((arrived - first.source_ts) * 1e3)
        for path, dv in frame.items():
            seqs[path].append(dv.seq)
    lost = sum((s[-1] - s[0] + 1) - len(set(s)) for s in seqs.values() if s)
    period_ms = (plant_step or 0.01) * 1e3
    spacing = [abs((b[0] - a[0]) * 1e3 - period_ms) for a, b in zip(batches, batches[1:])]
    lateness = _LATENESS.findall(plant_text)
    return {
        "seconds": seconds,
        "plant_step_ms": period_ms,
        "frames": len(frames),
        "plant_put_to_server_holding": ms_figures(held),
        "plant_put_to_subscriber_via_server": ms_figures(seen),
        "plant_batch_at_outside_subscriber": ms_figures([(a - t) * 1e3 for a, t in batches]),
        "plant_batch_spacing_off_step": ms_figures(spacing),
        "values_lost_in_frames": lost,
        "plant_step_start_lateness_ms": dict(zip(("p50", "p99", "max"), map(float, lateness[-1]))) if lateness else None,
        "load_average_1min_at_start": round(load_before, 2),
        "steal_s": round(steal, 2),
    }


def main() -> None:
    """Measure, print and record."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds measured after the warm-up")
    parser.add_argument("--plant-step", type=float, default=None, metavar="S", help="the plant's step (s); its ship file's by default")
    parser.add_argument(
        "--rt-priority", type=int, default=None, metavar="N", help="controller, plant and probe under SCHED_FIFO N"
    )
    parser.add_argument("--name", default=None, help="the key in results.json (default field_exchange)")
    args = parser.parse_args()
    rt: tuple[str, ...] = ()
    if args.rt_priority:
        enter_real_time(args.rt_priority)  # the probe too, before its session
        rt = ("--rt-priority", str(args.rt_priority))
    figures = run(args.seconds, rt, args.plant_step)
    for what in ("plant_put_to_server_holding", "plant_put_to_subscriber_via_server", "plant_batch_at_outside_subscriber", "plant_batch_spacing_off_step"):
        f = figures[what]
        if f["n"]:
            print(f"{what:36s} n={f['n']:6d}  p50 {f['p50_ms']:7.3f}  p90 {f['p90_ms']:7.3f}  p99 {f['p99_ms']:7.3f}  max {f['max_ms']:7.3f} ms")
    print(
        f"frames {figures['frames']}, values lost {figures['values_lost_in_frames']}, plant step-start lateness "
        f"{figures['plant_step_start_lateness_ms']} ms, load average {figures['load_average_1min_at_start']}, steal {figures['steal_s']} s"
    )
    command = "python benchmarks/field_exchange.py --seconds %g%s%s" % (
        args.seconds,
        f" --plant-step {args.plant_step}" if args.plant_step else "",
        f" --rt-priority {args.rt_priority}" if args.rt_priority else "",
    )
    record(args.name or "field_exchange", {**stamp(command), **figures})


if __name__ == "__main__":
    main()
