"""``hil-bench study``: the sensitivity study run, checked against the paper and written out.

The command on top of ``offline.study`` (the batch and its KPIs), ``offline.report`` (the files,
with the paper's findings of ``offline.findings``) and ``offline.study_plots`` (the figures).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from offline import report
from offline.robustness import DEFAULT_SEED
from offline.shipfile import load_ship
from offline.study import check_run_options, parse_values, spec_for, study_run, study_variants

__all__ = ["batch_runner", "main"]


@contextmanager
def batch_runner(cluster: str | None, chunk_variants: int | None, bar: report.Progress, label: str) -> Iterator[Any]:
    """``run_manoeuvres`` in this process (``cluster`` None), or a runner on the cluster at ``cluster`` with a bar per batch.

    Raises:
        UserError: a bad address or chunk size; UnreachableError: no scheduler there.
    """
    from offline.manoeuvres import run_manoeuvres

    if cluster is None:
        yield run_manoeuvres
        return
    from offline.cluster import DEFAULT_CHUNK_VARIANTS, connect

    with connect(cluster, chunk_variants or DEFAULT_CHUNK_VARIANTS) as runner:
        runner.on_chunks = lambda total: bar.chunks(f"{label}: {total} chunks on {cluster}", total)
        yield runner


def main(
    manoeuvre_kind: str,
    out: Path,
    values: str | None = None,
    monte_carlo: int = 0,
    seed: int = DEFAULT_SEED,
    duration_s: float | None = None,
    ship: Path | None = None,
    cluster: str | None = None,
    chunk_variants: int | None = None,
) -> int:
    """``hil-bench study``: run the sweep, write kpis.csv, the figures and report.md into ``out``.

    Args:
        manoeuvre_kind: "slam-start" or "crash-stop".
        out: output directory (created).
        values: ``--values a,b,c`` (the swept parameter's unit); None: the study's defaults.
        monte_carlo: number of sampled ships (0: none).
        seed: seed of the sampled ships.
        duration_s: longest simulated time (s); None: the study's default.
        ship: ship file; None: the packaged reference frigate.
        cluster: ``--cluster`` (``offline.cluster``): a scheduler address or ``local:N``; None: in this process.
        chunk_variants: ``--chunk``, most variants per chunk on a cluster; None: the default.

    Returns:
        The exit code, 0.

    Raises:
        UserError: a mistake in the options or the ship file, before anything is written.
    """
    spec = spec_for(manoeuvre_kind)
    parsed = parse_values(values, spec) if values is not None else None
    check_run_options(monte_carlo, duration_s, cluster, chunk_variants)
    shipfile = load_ship(ship)
    study_variants(shipfile.automation, spec, parsed or spec.defaults)  # rejects a bad value before any run
    variants = len(parsed or spec.defaults) + 1
    label = f"study {spec.kind}: {variants} variants" + (f" x {monte_carlo + 1} ships" if monte_carlo else "")
    with report.Progress(compile_here=cluster is None) as bar, batch_runner(cluster, chunk_variants, bar, label) as runner:
        out = report.output_directory(out)  # once the cluster is there: an unreachable one leaves nothing behind
        task = bar.simulation(label, duration_s or spec.max_duration_s) if cluster is None else None
        run = study_run(shipfile, spec, parsed, monte_carlo, seed, max_duration_s=duration_s, progress=task, runner=runner)
        if task is not None:
            bar.done(task)
        paths = report.write_study(run, out, bar)
    print(report.study_summary(run, paths))
    return 0
