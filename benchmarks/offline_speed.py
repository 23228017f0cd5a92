"""Offline speed: simulated seconds per wall second of crash stops, one ship and a batch of variants.

Three figures, all through ``offline.manoeuvres.run_manoeuvres``:

- one crash stop: the marginal cost of a simulated second (start-up excluded), from two runs of
  different length, ``(T_long - T_short) / (wall_long - wall_short)``, each the fastest of
  ``--repeat`` calls, through the compiled driver and through the Python loop (``compiled=False``,
  recorded as "numpy": the numpy models it drove before the one source);
- a batch: a sweep of ``--batch`` crash-stop variants (the crash-stop threshold n_th over a
  range, standard and adaptive logic alternating), its simulated seconds (each variant's own
  record, to where it ended) per wall second, the whole call included (set-up, run, KPIs);
  the median and the range of ``--repeat`` calls, as the machine's load varies between them;
  and each call's system CPU: paging in the call's new records, which a process's first calls
  on this VM pay most of (the range's slow end);
- agreement: variants of the batch run alone must give the batch's KPIs exactly, and the
  compiled driver the Python loop's KPIs to within rounding.

The kernels are compiled (or loaded from numba's cache) by warm-up runs first, the compiled
driver's and the Python loop's. Prints its
figures and merges them into benchmarks/results.json. Not a test: the numbers depend on the
machine and its load. Run: python benchmarks/offline_speed.py [--batch 200] [--duration 120]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from _common import record, stamp
from offline.compiled import PARALLEL_FROM_BATCH
from offline.manoeuvres import ManoeuvreResult, crash_stop, run_manoeuvres
from offline.shipfile import ShipFile, load_ship
from server_controller.config import AutomationConfig, set_by_dotted_name

_SHORT_S, _LONG_S = 10.0, 70.0  # the two single runs of the marginal cost (s), both short of rest (the frigate stops in about 77 s)
_CHECKED = 5  # batch variants also run alone


def _timed(ship: ShipFile, automations: list[AutomationConfig], duration_s: float, compiled: bool) -> tuple[float, list[ManoeuvreResult]]:
    plants = [ship.plant] * len(automations)
    m = crash_stop(max_duration_s=duration_s)
    start = time.perf_counter()
    results = run_manoeuvres(plants, automations, [m] * len(automations), compiled=compiled)
    return time.perf_counter() - start, results


def _simulated(results: list[ManoeuvreResult]) -> float:
    return sum(float(r.series.time_s[-1] - r.series.time_s[0]) for r in results)


def _fastest(ship: ShipFile, duration_s: float, compiled: bool, repeat: int) -> tuple[float, list[ManoeuvreResult]]:
    runs = [_timed(ship, [ship.automation], duration_s, compiled) for _ in range(repeat)]
    return min(runs, key=lambda r: r[0])


def _marginal(ship: ShipFile, compiled: bool, repeat: int) -> dict[str, float]:
    """Simulated s per wall s of one crash stop beyond its start-up."""
    w_short, r_short = _fastest(ship, _SHORT_S, compiled, repeat)
    w_long, r_long = _fastest(ship, _LONG_S, compiled, repeat)
    extra = _simulated(r_long) - _simulated(r_short)
    return {"wall_short_s": w_short, "wall_long_s": w_long, "marginal_sim_s_per_wall_s": extra / (w_long - w_short),
            "whole_run_sim_s_per_wall_s": _simulated(r_long) / w_long}


def _sweep(ship: ShipFile, batch: int) -> list[AutomationConfig]:
    """``batch`` variants: n_th from 40 % to 160 % of the ship's, standard and adaptive alternating."""
    base = float(ship.automation.crash_stop.threshold_rpm)
    out = []
    for k in range(batch):
        a = set_by_dotted_name(ship.automation, "crash_stop.threshold_rpm", base * (0.4 + 1.2 * k / max(batch - 1, 1)))
        out.append(a.model_copy(update={"adaptive": k % 2 == 1}))
    return out


def _kpi_difference(a: ManoeuvreResult, b: ManoeuvreResult) -> float:
    """Largest relative difference of two runs' KPIs (0 when equal; not-reached on both counts as equal)."""
    worst = 0.0
    for k, x in a.kpis.items():
        y = b.kpis[k]
        if not (math.isfinite(x) or math.isfinite(y)):
            continue
        worst = max(worst, abs(x - y) / max(abs(x), abs(y), 1e-12))
    return worst


def main() -> None:
    """Measure one crash stop and a batch, check their agreement, print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=200)
    parser.add_argument("--duration", type=float, default=120.0, help="longest simulated seconds per batch variant")
    parser.add_argument("--repeat", type=int, default=5, help="calls of each measurement")
    args = parser.parse_args()
    ship = load_ship()
    for warm_up in (1, PARALLEL_FROM_BATCH):  # compile or load the kernels, serial and threaded
        _timed(ship, [ship.automation] * warm_up, 1.0, True)
    # And the Python loop's, which it calls one by one: its one timed pair would otherwise hold
    # their compilation on a cold cache (-32x at 09:14 on 2026-12-25, where a warm one gave 313x).
    _timed(ship, [ship.automation], 1.0, False)
    single = {"compiled": _marginal(ship, True, args.repeat), "numpy": _marginal(ship, False, 1)}
    variants = _sweep(ship, args.batch)
    walls, system = [], []
    for _ in range(args.repeat):
        before = os.times()
        wall, results = _timed(ship, variants, args.duration, True)
        walls.append(wall)
        system.append(os.times().system - before.system)  # the kernel's time paging in fresh memory, mostly
    simulated = _simulated(results)
    rates = sorted(simulated / w for w in walls)
    picks = np.linspace(0, args.batch - 1, _CHECKED).round().astype(int)
    alone = [_timed(ship, [variants[i]], args.duration, True)[1][0] for i in picks]
    batch_vs_alone = max(_kpi_difference(results[i], r) for i, r in zip(picks, alone, strict=True))
    reference = _timed(ship, [variants[picks[-1]]], args.duration, False)[1][0]
    compiled_vs_numpy = _kpi_difference(alone[-1], reference)
    figures = {
        "single": single,
        "batch": {"batch": args.batch, "simulated_s": simulated, "walls_s": walls,
                  "sim_s_per_wall_s": float(np.median(rates)), "range_sim_s_per_wall_s": [rates[0], rates[-1]], "system_cpu_s": system},
        "agreement": {"batch_vs_alone_kpi_rel": batch_vs_alone, "compiled_vs_numpy_kpi_rel": compiled_vs_numpy},
    }
    for name, f in single.items():
        label = "compiled" if name == "compiled" else "Python loop"
        print(f"one crash stop, {label:11s}: {f['marginal_sim_s_per_wall_s']:8.0f}x real time beyond start-up"
              f" ({f['whole_run_sim_s_per_wall_s']:.0f}x for the whole {_LONG_S:.0f} s call)")
    print(f"batch of {args.batch}: {simulated:9.0f} simulated s in {min(walls):.2f}-{max(walls):.2f} s wall:"
          f" {np.median(rates):8.0f} simulated s per wall s (median of {args.repeat}; {rates[0]:.0f}-{rates[-1]:.0f})")
    print(f"  system CPU a call, in order (the first touch of each call's new records): {', '.join(f'{x:.2f}' for x in system)} s")
    print(f"KPIs: batch against alone, largest relative difference {batch_vs_alone:.2e};"
          f" the compiled driver against the Python loop {compiled_vs_numpy:.2e}")
    command = f"python benchmarks/offline_speed.py --batch {args.batch} --duration {args.duration:g} --repeat {args.repeat}"
    record("offline_speed", {**stamp(command), **figures})


if __name__ == "__main__":
    main()
