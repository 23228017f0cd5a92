"""The offline batch on a Dask cluster: a Monte Carlo in the process against ``local:N``, and the overhead per chunk.

Figures, all of the crash-stop study (``offline.study.study_run``) on the reference frigate:

- the Monte Carlo of ``--ships`` sampled ships on ``--variants`` variants (the standard scheme
  and the adaptive logic at the first values of the study's defaults), in the process and on
  ``--cluster`` (default local:2), wall time of each and their ratio; the cluster's start-up
  (worker processes, kernels loaded) apart. The two must agree exactly (checked);
- the cost of a variant: wall time per variant of the run in the process;
- the overhead per chunk, from ``--probes`` chunks of one variant whose run is a single
  controller cycle (0.05 s simulated): their wall time on the cluster, one after the other,
  less the same runs in the process, is what a chunk costs beyond its work (the round trip
  client-scheduler-worker, the scheduling, pickling the chunk and its results). A full
  variant's result, pickled and unpickled, is timed apart (its size too): it grows with the
  simulated time, the probes' results do not;
- the chunk size that keeps that overhead under 5 % of a chunk's work, from those figures
  (none where moving a variant's result alone costs more than 5 % of its run): for a Monte
  Carlo, whose sampled ships send back their summaries (``offline.study.ship_summary``), and
  for whole records, as a tune's rounds and the nominal variants send.

Prints the figures and merges them into benchmarks/results.json ("cluster"). Not a test: the
numbers depend on the machine and its load. Run: python benchmarks/cluster.py [--ships 2000]
"""

from __future__ import annotations

import argparse
import math
import pickle
import statistics
import time

import numpy as np
from _common import record, stamp
from offline.cluster import Chunk, code_identity, connect, run_chunk
from offline.manoeuvres import EndCriteria, crash_stop, run_manoeuvres
from offline.shipfile import load_ship
from offline.study import CRASH_STOP_STUDY, StudyRun, ship_summary, study_run

_OVERHEAD_SHARE = 0.05  # the overhead a chunk may cost, as a share of its work


def _study(ships: int, variants: int, runner: object = run_manoeuvres) -> tuple[float, StudyRun]:
    values = CRASH_STOP_STUDY.defaults[: variants - 1]  # the standard scheme is the first variant
    start = time.perf_counter()
    run = study_run(load_ship(), CRASH_STOP_STUDY, values, monte_carlo=ships, runner=runner)  # type: ignore[arg-type]
    return time.perf_counter() - start, run


def _probe_chunk(k: int) -> Chunk:
    ship = load_ship()
    one_cycle = crash_stop(max_duration_s=ship.automation.cycle_time_s)
    return Chunk(k, (ship.plant,), (ship.automation,), (one_cycle,), EndCriteria(), None, None, code_identity())


def _overhead(client: object, probes: int) -> tuple[float, float]:
    """(per chunk on the cluster, per chunk in the process) (s), medians over ``probes`` chunks run one at a time."""
    chunks = [_probe_chunk(k) for k in range(probes)]
    here, there = [], []
    for c in chunks:
        start = time.perf_counter()
        run_chunk(c)
        here.append(time.perf_counter() - start)
        start = time.perf_counter()
        client.submit(run_chunk, c, pure=False).result()  # type: ignore[attr-defined]
        there.append(time.perf_counter() - start)
    return statistics.median(there), statistics.median(here)


def _pickling(run: StudyRun, summary: bool = False) -> tuple[float, float]:
    """(MB, s) of one variant's result pickled and unpickled, the median over the nominal variants: whole, or the summary a sampled ship sends back."""
    sizes, times = [], []
    for r in run.results:
        sent = ship_summary(r) if summary else r  # made on the worker, in the chunk's work, either way
        start = time.perf_counter()
        data = pickle.dumps(sent, protocol=pickle.HIGHEST_PROTOCOL)
        pickle.loads(data)
        times.append(time.perf_counter() - start)
        sizes.append(len(data) / 1e6)
    return statistics.median(sizes), statistics.median(times)


def _fingerprint(run: StudyRun) -> tuple[str, list[np.ndarray]]:
    """Every sampled ship's KPIs (repr: exact) and the nominal variants' speed records: what must agree exactly."""
    assert run.monte_carlo is not None
    return repr(run.monte_carlo.kpis), [r.series.plant.nu.copy() for r in run.results]


def _equal(a: tuple[str, list[np.ndarray]], b: tuple[str, list[np.ndarray]]) -> bool:
    return a[0] == b[0] and all(np.array_equal(x, y) for x, y in zip(a[1], b[1], strict=True))


def _smallest_chunk(overhead: float, per_variant: float, back: float) -> int | None:
    """The fewest variants a chunk needs for ``overhead`` (s) to cost at most the share of its work; None if moving a result back alone costs more."""
    room = _OVERHEAD_SHARE * per_variant - back
    return math.ceil(overhead / room) if room > 0.0 else None


def main() -> None:
    """Measure, print, record."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ships", type=int, default=2000, help="sampled ships of the Monte Carlo (default 2000)")
    ap.add_argument("--variants", type=int, default=5, help="variants, the standard scheme included (default 5)")
    ap.add_argument("--cluster", default="local:2", help="the cluster (default local:2)")
    ap.add_argument("--chunk", type=int, default=None, help="most variants per chunk (default offline.cluster's)")
    ap.add_argument("--probes", type=int, default=50, help="one-cycle chunks timed for the overhead (default 50)")
    args = ap.parse_args()
    _study(1, 2)  # the kernels compiled, or loaded from numba's cache, in this process
    wall_here, here = _study(args.ships, args.variants)
    result_mb, result_s = _pickling(here)
    summary_mb, summary_s = _pickling(here, summary=True)
    reference = _fingerprint(here)
    del here  # about 0.8 MB a run: the two studies' records need not be held at once
    variants = args.variants * (args.ships + 1)
    start = time.perf_counter()
    kwargs = {} if args.chunk is None else {"chunk_variants": args.chunk}
    with connect(args.cluster, **kwargs) as runner:
        startup = time.perf_counter() - start
        workers = runner.workers()
        wall_there, there = _study(args.ships, args.variants, runner)
        equal = _equal(reference, _fingerprint(there))
        del there
        chunk_there, chunk_here = _overhead(runner.client, args.probes)
        chunk_size = runner.chunk_variants
    per_variant = wall_here / variants
    overhead = max(chunk_there - chunk_here, 0.0)
    # A chunk of k variants costs overhead + k (per_variant + what comes back) against k per_variant
    # in the process: a Monte Carlo's sampled ships send their summaries, a tune's rounds whole records.
    smallest = {k: _smallest_chunk(overhead, per_variant, back) for k, back in (("summaries", summary_s), ("records", result_s))}
    figures = {
        "ships": args.ships,
        "variants": args.variants,
        "runs": variants,
        "cluster": args.cluster,
        "workers": workers,
        "chunk_variants": chunk_size,
        "in_process_s": round(wall_here, 2),
        "cluster_s": round(wall_there, 2),
        "speed_up": round(wall_here / wall_there, 2),
        "cluster_startup_s": round(startup, 2),
        "equal": equal,
        "per_variant_ms": round(1e3 * per_variant, 3),
        "chunk_round_trip_ms": round(1e3 * chunk_there, 2),
        "chunk_in_process_ms": round(1e3 * chunk_here, 2),
        "result_mb": round(result_mb, 3),
        "result_pickle_ms": round(1e3 * result_s, 2),
        "overhead_per_chunk_ms": round(1e3 * overhead, 2),
        "result_transfer_share": round(result_s / per_variant, 3),
        "summary_bytes": round(summary_mb * 1e6),
        "summary_pickle_ms": round(1e3 * summary_s, 3),
        f"smallest_chunk_for_{_OVERHEAD_SHARE:.0%}_overhead": smallest["summaries"],
        f"smallest_chunk_for_{_OVERHEAD_SHARE:.0%}_overhead_whole_records": smallest["records"],
        **stamp(f"python benchmarks/cluster.py --ships {args.ships} --variants {args.variants} --cluster {args.cluster}"),
    }
    width = max(len(k) for k in figures)
    for k, v in figures.items():
        print(f"{k:<{width}}  {v}")
    record("cluster", figures)


if __name__ == "__main__":
    main()
