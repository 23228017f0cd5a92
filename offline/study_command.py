"""``hil-bench study``: the sensitivity study run, checked against the paper and written out.

The command on top of ``offline.study`` (the batch and its KPIs), ``offline.report`` (the files,
with the paper's findings of ``offline.findings``) and ``offline.study_plots`` (the figures).
"""

from __future__ import annotations

from pathlib import Path

from offline import report
from offline.robustness import DEFAULT_SEED
from offline.shipfile import load_ship
from offline.study import check_run_options, parse_values, spec_for, study_run, study_variants

__all__ = ["main"]


def main(
    manoeuvre_kind: str,
    out: Path,
    values: str | None = None,
    monte_carlo: int = 0,
    seed: int = DEFAULT_SEED,
    duration_s: float | None = None,
    ship: Path | None = None,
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

    Returns:
        The exit code, 0.

    Raises:
        UserError: a mistake in the options or the ship file, before anything is written.
    """
    spec = spec_for(manoeuvre_kind)
    parsed = parse_values(values, spec) if values is not None else None
    check_run_options(monte_carlo, duration_s)
    shipfile = load_ship(ship)
    study_variants(shipfile.automation, spec, parsed or spec.defaults)  # rejects a bad value before any run
    out = report.output_directory(out)
    variants = len(parsed or spec.defaults) + 1
    with report.Progress() as bar:
        task = bar.simulation(
            f"study {spec.kind}: {variants} variants" + (f" x {monte_carlo + 1} ships" if monte_carlo else ""),
            duration_s or spec.max_duration_s,
        )
        run = study_run(shipfile, spec, parsed, monte_carlo, seed, max_duration_s=duration_s, progress=task)
        bar.done(task)
        paths = report.write_study(run, out, bar)
    print(report.study_summary(run, paths))
    return 0
