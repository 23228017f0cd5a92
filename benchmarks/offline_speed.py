"""Offline speed: simulated seconds per wall second of a crash stop, one ship and a batch.

Prints its figures and merges them into benchmarks/results.json. Not a test: the numbers
depend on the machine and its load. Run: python benchmarks/offline_speed.py [--batch 200]
"""

from __future__ import annotations

import argparse
import time

from _common import record, stamp
from offline.manoeuvres import crash_stop, run_manoeuvres
from offline.shipfile import load_ship



def _speed(batch: int, duration_s: float) -> dict[str, float]:
    ship = load_ship()
    start = time.perf_counter()
    results = run_manoeuvres([ship.plant] * batch, [ship.automation] * batch, [crash_stop(max_duration_s=duration_s)] * batch)
    wall = time.perf_counter() - start
    simulated = sum(float(r.series.time_s[-1] - r.series.time_s[0]) for r in results)
    return {"batch": batch, "wall_s": wall, "simulated_s": simulated, "sim_s_per_wall_s": simulated / wall}


def main() -> None:
    """Measure one crash stop and a batch, print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=200)
    parser.add_argument("--duration", type=float, default=120.0, help="simulated seconds per run")
    args = parser.parse_args()
    figures = {"single": _speed(1, args.duration), "batch": _speed(args.batch, args.duration)}
    for name, f in figures.items():
        print(f"{name:6s} B={f['batch']:4d}: {f['simulated_s']:9.0f} simulated s in {f['wall_s']:6.1f} s wall"
              f" = {f['sim_s_per_wall_s']:8.0f} simulated s per wall s")
    record("offline_speed", {**stamp(f"python benchmarks/offline_speed.py --batch {args.batch} --duration {args.duration:g}"), **figures})


if __name__ == "__main__":
    main()
