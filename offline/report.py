"""The edge of the study and the tuning: progress bars, kpis.csv, report.md, tune.json and the console summary.

Files of ``hil-bench study KIND --out DIR`` (DESIGN.md):

    kpis.csv     one row per variant: ``variant,logic,param_name,param_value`` (empty for the
                 standard scheme), DESIGN.md's KPIs of the manoeuvre, then
                 ``time_on_engine_limit_s`` (crash stop), ``longest_engine_limit_s``, ``ended_by``,
                 ``end_time_s`` and ``feasible`` (within ``offline.study.DesignLimits``); a KPI
                 not reached within the run is empty.
    report.md    the KPI table, the engine trips (side, time, cause), the compromise and why,
                 the paper's findings checked, the
                 figures inline, the parameter count, the Monte Carlo percentiles if any.
    *.png        ``offline.study_plots.STUDY_FIGURES`` (and monte_carlo.png).

``hil-bench tune`` writes ``tune.json`` (``param_name``, ``param_value``, ``feasible``, the
KPIs at the result, every evaluation, the Monte Carlo percentiles if any) and tune.png.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from pathlib import Path
from types import TracebackType
from typing import Any

from runtime.errors import UserError
from runtime.signals import interruptible
from offline.findings import findings
from offline.first_compile import compile_first_run
from offline.manoeuvres import IMO_STOPPING_LENGTHS, SLAM_START
from offline.robustness import PERCENTILES, MonteCarloRanges, kpi_percentiles
from offline.study import TORQUE_SLACK_PCT, DesignLimits, MonteCarloRun, StudyRun, is_feasible, kpi_names
from offline.study_plots import STUDY_FIGURES, monte_carlo_figure, study_figures
from server_controller.config import AutomationConfig, parameter_count

__all__ = [
    "Progress",
    "json_record",
    "kpi_columns",
    "markdown_table",
    "mc_record",
    "monte_carlo_section",
    "output_directory",
    "parameter_count_section",
    "study_markdown",
    "study_summary",
    "write_json",
    "write_kpis_csv",
    "write_study",
]

_KPI_DIGITS = {
    "time_to_95pct_speed_s": 1, "final_speed_kn": 2, "peak_engine_torque_pct": 1, "peak_thrust_pct": 1,
    "time_on_engine_limit_s": 2, "stopping_time_s": 1, "stopping_distance_m": 0, "stopping_distance_lengths": 2,
    "max_shaft_speed_rpm": 1, "longest_engine_limit_s": 2, "end_time_s": 1,
}


# --------------------------------------------------------------------- progress


class Progress:
    """Progress bars on stderr (rich), shown only on a terminal; a context manager.

    ``simulation(label, total_s)`` returns the callback ``run_manoeuvres`` calls with the
    simulated time; ``steps(label, total)`` one that advances by one step per call;
    ``chunks(label, total)`` one over a cluster's chunks (``offline.cluster.ChunkProgress``).
    """

    def __init__(self, compile_here: bool = True) -> None:
        """Bars on stderr if it is a terminal, nothing otherwise; ``compile_here``: the kernels in this process first."""
        from rich.console import Console

        self._compile = compile_here
        self._open = ExitStack()
        self._console = Console(stderr=True)
        self._bar: Any = None
        self._finish: dict[int, tuple[Any, float]] = {}
        if self._console.is_terminal:
            from rich.progress import BarColumn, Progress as RichProgress, TextColumn, TimeElapsedColumn

            self._bar = RichProgress(
                TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[done]}"),
                TimeElapsedColumn(), console=self._console,
            )

    def __enter__(self) -> Progress:
        """Start the display."""
        with ExitStack() as stack:
            stack.enter_context(interruptible())  # Ctrl-C ends a compile or a batch at once
            if self._compile:  # not where the batch runs on a cluster: its workers compile their own
                compile_first_run()
            if self._bar is not None:
                self._bar.start()
                stack.callback(self._bar.stop)
            self._open = stack.pop_all()  # kept open until __exit__; undone at once had the start failed
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        """Stop the display."""
        self._open.__exit__(kind, value, tb)

    def _task(self, label: str, total: float, done: str) -> Any:
        return None if self._bar is None else self._bar.add_task(label, total=total, done=done)

    def simulation(self, label: str, total_s: float) -> Callable[[float], None]:
        """A bar over ``total_s`` of simulated time (s); call the result with the time reached."""
        task = self._task(label, total_s, f"0 / {total_s:.0f} s simulated")

        def update(sim_time_s: float) -> None:
            if task is not None:
                self._bar.update(task, completed=sim_time_s, done=f"{sim_time_s:.0f} / {total_s:.0f} s simulated")

        self._finish[id(update)] = (task, total_s)
        return update

    def steps(self, label: str, total: int) -> Callable[[], None]:
        """A bar over ``total`` steps; call the result once per step done."""
        task = self._task(label, total, f"0 / {total}")
        count = [0]

        def tick() -> None:
            count[0] += 1
            if task is not None:
                self._bar.update(task, completed=count[0], done=f"{count[0]} / {total}")

        return tick

    def chunks(self, label: str, total: int) -> Callable[[int, int, int], None]:
        """A bar over a batch's ``total`` chunks on a cluster; call the result with (done, total, workers in use)."""
        task = self._task(label, total, f"0 / {total} chunks")

        def update(done: int, total_: int, workers: int) -> None:
            if task is not None:
                text = f"{done} / {total_} chunks, {workers} worker{'s' if workers != 1 else ''}"
                self._bar.update(task, completed=done, done=text)

        return update

    def done(self, callback: Callable[[float], None]) -> None:
        """Fill a simulation bar once its batch is over (it may end before its longest duration)."""
        task, total = self._finish.pop(id(callback), (None, 0.0))
        if task is not None:
            self._bar.update(task, completed=total, done="done")

    def note(self, text: str) -> None:
        """A line of progress text: above the bars on a terminal, on stdout otherwise."""
        if self._bar is not None:
            self._bar.console.print(text, highlight=False)
        else:
            print(text, flush=True)


# ------------------------------------------------------------------------ files


def output_directory(out: Path) -> Path:
    """Create ``out``; a failure is a UserError."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"cannot create output directory {out}: {err.strerror}") from None
    return out


def kpi_columns(kind: str) -> list[str]:
    """Header of kpis.csv for a manoeuvre, in order."""
    extra = (["time_on_engine_limit_s"] if kind != SLAM_START else []) + [
        "longest_engine_limit_s", "ended_by", "end_time_s", "feasible",
    ]
    return ["variant", "logic", "param_name", "param_value", *kpi_names(kind), *extra]


def _csv_cell(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.10g}"
    return str(v)


def write_kpis_csv(rows: Sequence[dict[str, Any]], kind: str, path: Path) -> Path:
    """kpis.csv: one row per variant, ``kpi_columns(kind)``; a KPI not reached is empty."""
    columns = kpi_columns(kind)
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for row in rows:
            w.writerow([_csv_cell(row[c]) for c in columns])
    return path


def _json_number(x: Any) -> Any:
    """JSON has no NaN or inf: a KPI that was not reached is null."""
    return None if isinstance(x, float) and not math.isfinite(x) else x


def json_record(data: Any) -> Any:
    """``data`` with every non-finite float replaced by null, recursively."""
    if isinstance(data, dict):
        return {str(k): json_record(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [json_record(v) for v in data]
    return _json_number(data)


# --------------------------------------------------------------------- markdown


def _cell(name: str, v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    if isinstance(v, float):
        return f"{v:.{_KPI_DIGITS.get(name, 2)}f}" if math.isfinite(v) else "not reached"
    return str(v) if v != "" else "-"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _kpi_table(run: StudyRun) -> str:
    columns = [c for c in kpi_columns(run.spec.kind) if c not in ("logic", "param_name", "param_value", "end_time_s")]
    rows = []
    for i, row in enumerate(run.rows):
        name = f"**{row['variant']}** (compromise)" if i == run.compromise else row["variant"]
        rows.append([name] + [_cell(c, row[c]) for c in columns[1:]])
    return markdown_table(columns, rows)


def _trips_section(run: StudyRun) -> str:
    """Which engine of which variant tripped, when and why; or that none did."""
    lines = [
        f"- {variant.name}: {trip.text()}"
        for variant, result in zip(run.variants, run.results)
        for trip in result.trips
    ]
    body = "\n".join(lines) if lines else "No engine tripped in any variant."
    return "## Engine trips\n\n" + body


def _limits_text(limits: DesignLimits) -> str:
    return (
        f"engine torque at most {limits.max_engine_torque_pct:g} % of QE_lim, thrust at most "
        f"{limits.max_thrust_pct:g} % of the thrust-bearing limit, and governor saturation kept short or below the "
        f"standard scheme's (no unbroken stretch on the governor's limit longer than {limits.max_limit_stretch_s:g} s, "
        f"or at most {100 * limits.max_limit_share:g} % of the standard scheme's time on it)"
    )


def _compromise_section(run: StudyRun) -> str:
    spec, rows = run.spec, run.rows
    std = next((r for r in rows if r["logic"] == "standard"), None)
    lines = ["## The compromise", ""]
    goal = "the shortest time to 95 % speed" if spec.kind == SLAM_START else "the shortest stopping distance"
    if run.compromise is None:
        lines.append(
            f"No adaptive value keeps within the design limits ({_limits_text(run.limits)}), so no compromise is "
            f"chosen: widen the sweep with `--values`, or let `hil-bench tune {spec.kind}` search."
        )
        return "\n".join(lines)
    c = rows[run.compromise]
    lines.append(
        f"**{spec.symbol} = {c['param_value']:g} {spec.unit}**: {goal} ({spec.objective} = "
        f"{_cell(spec.objective, c[spec.objective])}) among the adaptive values that keep within the design limits: "
        f"{_limits_text(run.limits)}."
    )
    faster = [r for r in rows if r["logic"] == "adaptive" and not r["feasible"]]
    if faster:
        lines += ["", "Outside the limits:"]
        for r in faster:
            why = []
            if r["peak_thrust_pct"] > run.limits.max_thrust_pct:
                why.append(f"thrust {r['peak_thrust_pct']:.1f} %")
            if r["longest_engine_limit_s"] > run.limits.max_limit_stretch_s:
                share = r["time_on_engine_limit_s"] / std["time_on_engine_limit_s"] if std and std["time_on_engine_limit_s"] > 0 else math.nan
                why.append(
                    f"governor saturated for {r['longest_engine_limit_s']:.1f} s at a stretch"
                    + (f", {r['time_on_engine_limit_s']:.1f} s in all ({100 * share:.0f} % of the standard scheme's)" if math.isfinite(share) else "")
                )
            if r["peak_engine_torque_pct"] > run.limits.max_engine_torque_pct + TORQUE_SLACK_PCT:
                why.append(f"engine torque {r['peak_engine_torque_pct']:.1f} %")
            lines.append(
                f"- {r['variant']}: {spec.objective} = {_cell(spec.objective, r[spec.objective])}, but " + "; ".join(why) + "."
            )
    saturated = [r for r in rows if r["logic"] == "adaptive" and not r["feasible"] and r["longest_engine_limit_s"] > run.limits.max_limit_stretch_s]
    if std is not None and spec.kind == SLAM_START:
        lines += ["", (
            f"Against the standard scheme: 95 % speed after {_cell('time_to_95pct_speed_s', c['time_to_95pct_speed_s'])} s "
            f"against {_cell('time_to_95pct_speed_s', std['time_to_95pct_speed_s'])} s, with {c['time_on_engine_limit_s']:.1f} s on the governor "
            f"limit against {std['time_on_engine_limit_s']:.1f} s. The paper finds the two times about equal (140 s) "
            "with the compromise off the engine's maximum power line; here the compromise keeps pace, but reaches the "
            "limit too, for less time (the findings below say why)."
            + (
                " The adaptive values that ride on the limit longer come closer to the standard scheme's time: "
                + "; ".join(
                    f"{r['variant']}: {_cell('time_to_95pct_speed_s', r['time_to_95pct_speed_s'])} s, "
                    f"{r['time_on_engine_limit_s']:.1f} s on the limit"
                    for r in saturated
                )
                + "."
                if saturated else ""
            )
            + " This study varies delta_rpm only: the pitch-increment gains and the n_bar slope are the ship file's."
        )]
    if std is not None and spec.kind != SLAM_START:
        lines += ["", (
            "The standard scheme: " + (
                f"stops in {std['stopping_time_s']:.1f} s over {std['stopping_distance_lengths']:.2f} ship lengths, "
                f"the shaft at {std['max_shaft_speed_rpm']:.1f} rpm at most, astern thrust "
                f"{std['peak_thrust_pct']:.1f} % of the thrust-bearing limit."
                + _standard_against_compromise(run, std)
                if math.isfinite(std["stopping_time_s"]) else
                f"not at rest after {std['end_time_s']:.0f} s: the windmilling propeller drives the idling engine to "
                f"{std['max_shaft_speed_rpm']:.1f} rpm at the shaft, the governor's overspeed cut-off and then its trip act, "
                "and with the engine stopped the propeller gives no astern thrust (the paper's argument for the "
                "adaptive logic)."
            )
        )]
    return "\n".join(lines)


def _standard_against_compromise(run: StudyRun, std: dict[str, Any]) -> str:
    """Where the standard crash stop beats the compromise: the paper's case for the logic does not show."""
    if run.compromise is None:
        return ""
    best = run.rows[run.compromise]
    tripped = any(r.trips for v, r in zip(run.variants, run.results) if v.logic == "standard")
    if tripped or not std["stopping_distance_m"] < best["stopping_distance_m"]:
        return ""
    return (
        f" That is a shorter stop than the compromise's ({best['stopping_distance_lengths']:.2f} ship lengths) with no "
        "overspeed trip: the paper's argument for the crash-stop logic, a windmilling propeller that overspeeds the "
        "idling engine under the standard scheme, does not show on this ship and propeller model."
    )


def _findings_section(run: StudyRun) -> str:
    lines = ["## The paper's findings on this ship", ""]
    for f in findings(run):
        lines.append(f"- {'**Holds**' if f.holds else '**Does not hold**'}: {f.claim} {f.evidence}")
        if f.explanation:
            lines.append(f"  {f.explanation}")
    return "\n".join(lines)


def _figures_section(run: StudyRun, paths: Sequence[Path]) -> str:
    captions = dict(STUDY_FIGURES[run.spec.kind])
    lines = ["## Figures", ""]
    for p in paths:
        lines += [f"### {captions.get(p.name, p.stem)}", "", f"![{captions.get(p.name, p.stem)}]({p.name})", ""]
    return "\n".join(lines).rstrip()


def parameter_count_section(automation: AutomationConfig) -> str:
    """The standard scheme's tuning parameters against the adaptive logic's, counted from ``automation``."""
    pc = parameter_count(automation)
    rows = [
        ["combinator points (n_c and phi_c at 21 lever steps, cruising and manoeuvring)", str(pc.combinator_points), "-"],
        ["lever ramp slopes (10 rpm acceleration, 10 rpm deceleration, 20 pitch)", str(pc.ramp_slopes), "-"],
        ["PID gains Kp, Ki, Kd of S1, S2, S3 and the pitch reduction", str(pc.pid_gains), "-"],
        ["adaptive logic: delta_rpm, n_th", "-", str(pc.adaptive_primary)],
        ["adaptive logic: phi_0, n_bar slope, Kp, Ki, Kd of its two pitch PIDs", "-", str(pc.adaptive - pc.adaptive_primary)],
        ["**total to tune for emergency manoeuvres**", f"**{pc.standard}**", f"**{pc.adaptive}**"],
    ]
    with_gains = pc.adaptive + pc.pid_gains
    return "\n".join([
        "## Parameters to tune",
        "",
        "Counted from the fields of the automation configuration in force (`server_controller.config.parameter_count`).",
        "",
        markdown_table(["what", "standard scheme", "adaptive logic"], rows),
        "",
        f"The adaptive logic needs {100 * pc.reduction:.1f} % fewer parameters tuned for the emergency manoeuvres "
        f"({100 * (1 - pc.adaptive_primary / pc.standard):.1f} % fewer counting only delta_rpm and n_th, the one value "
        f"per manoeuvre the paper sweeps). The paper claims about 80 %. The gap is in what is counted: if the "
        f"{pc.pid_gains} governor and pitch-reduction gains, which the adaptive logic still relies on, are counted on "
        f"its side too ({with_gains} parameters), the reduction is {100 * (1 - with_gains / pc.standard):.1f} %, close "
        "to the paper's figure; this configuration also holds one set of ramp slopes for both modes, where the paper "
        "counts most parameters twice.",
    ])


def monte_carlo_section(
    names: Sequence[str], samples: Sequence[Sequence[dict[str, Any]]], kind: str, limits: DesignLimits,
    ranges: MonteCarloRanges, seed: int, figure: Path | None, ends_on_limit: Sequence[int] | None = None,
    focus: int | None = None,
) -> str:
    """Percentiles of every KPI of every variant over the sampled ships, the ranges and the seed.

    ``ends_on_limit``: per variant, how many of its runs end with the governor on its limit;
    ``focus``: the variant whose margin is discussed (the compromise or the tuned value).
    """
    n = len(samples[0]) if samples else 0
    lines = [
        "## Robustness (Monte Carlo)",
        "",
        f"{n} ships drawn uniformly and independently (`numpy.random.default_rng({seed})`; the same seed gives the "
        "same ships), each variant run on each of them in the same batch:",
        "",
        f"- hull fouling: frictional resistance R_F (1 + k1) raised by {ranges.fouling[0]:g} to {ranges.fouling[1]:g} "
        "(clean to heavy slime);",
        f"- displacement: {ranges.displacement[0]:g} to {ranges.displacement[1]:g} of the design (draught at constant "
        "form coefficients);",
        f"- engine health: {ranges.engine_health[0]:g} to {ranges.engine_health[1]:g} of the rated power (the "
        "automation keeps its QE_lim).",
        "",
        f"Percentiles P{PERCENTILES[0]:g} / P{PERCENTILES[1]:g} / P{PERCENTILES[2]:g} (inverted CDF; a KPI not reached "
        "ranks above every value):",
        "",
    ]
    keys = list(kpi_names(kind)) + ["longest_engine_limit_s"]
    header = ["variant", *keys, "within limits"] + (["ends on the limit"] if ends_on_limit is not None else [])
    rows = []
    for v, (name, col) in enumerate(zip(names, samples, strict=True)):
        pct = kpi_percentiles([{k: s[k] for k in keys} for s in col])
        ok = sum(is_feasible(s, limits) for s in col)
        cells = [" / ".join(_cell(k, pct[k][q]) for q in PERCENTILES) for k in keys]
        tail = [f"{ends_on_limit[v]} of {len(col)}"] if ends_on_limit is not None else []
        rows.append([name, *cells, f"{ok} of {len(col)}", *tail])
    lines.append(markdown_table(header, rows))
    if ends_on_limit is not None and kind == SLAM_START and max(ends_on_limit, default=0) > 0:
        lines += ["", (
            "A run that *ends* on the governor's limit is a ship whose full-ahead combinator point (design pitch at "
            "full rpm) needs more torque than its engine has: a fouled hull loads the propeller more at the same "
            "rpm, and a worn engine's limit lies below the nominal QE_lim, which the automation's S2 protection "
            "watches, so S2 never acts. The reference ship's light-running margin (full ahead at about 95 % of MCR) "
            "is then used up and the governor saturates in steady running, whatever delta_rpm is: this, not the "
            "transient of the slam start, dominates the time on the limit of these ships. A combinator with "
            "less full-ahead pitch, or a QE_lim tracking the engine's condition, would be the remedy."
        )]
    if focus is not None and samples:
        col = samples[focus]
        ok = sum(is_feasible(x, limits) for x in col)
        lines += ["", (
            f"{names[focus]}: {ok} of {len(col)} sampled ships stay within the design limits. "
            + ("A value tuned to the limits of the ship as designed leaves no margin for a ship in service: tune on "
               "the heaviest credible condition, or keep a margin below the tuned value." if ok < len(col) else
               "It keeps its margin over the sampled conditions.")
        )]
    if figure is not None:
        lines += ["", f"![KPI percentiles over the sampled ships]({figure.name})"]
    return "\n".join(lines)


def study_markdown(run: StudyRun, figures: Sequence[Path], mc_figure: Path | None = None) -> str:
    """The text of report.md."""
    spec = run.spec
    kind = "Slam start" if spec.kind == SLAM_START else "Crash stop"
    values = ", ".join(f"{v.param_value:g}" for v in run.variants if v.logic == "adaptive")
    intro = (
        f"# {kind} study: {spec.symbol} sweep\n\n"
        f"Ship: {run.ship.name} (`{run.ship.path.name}`). The standard scheme (paper Fig. 1) against the adaptive logic "
        f"at {spec.symbol} = {values} {spec.unit} (`{spec.param_name}`), every other parameter from the ship file. "
        f"{'Lever 0 to +100 %' if spec.kind == SLAM_START else 'Lever +100 to -100 %'} at t = 0 from steady running, "
        f"cruising mode, runs of at most {max(r.manoeuvre.max_duration_s for r in run.results):g} s, all variants in "
        f"one batch ({run.wall_time_s:.0f} s wall).\n\n"
        "Percentages as in the paper: torque of QE_lim (the continuous engine torque limit), thrust of the "
        "thrust-bearing limit, speeds of their full-ahead values."
    )
    if spec.kind != SLAM_START:
        intro += (
            " Crash-stop loads are those of the manoeuvre (`offline/kpi.py`): `peak_thrust_pct` is the largest astern "
            "thrust, `peak_engine_torque_pct` and `max_shaft_speed_rpm` count from the first instant the propeller "
            "windmills (the full-ahead state at t = 0 is not a load of the manoeuvre). Requirement: head reach at most "
            f"{IMO_STOPPING_LENGTHS:g} ship lengths (IMO MSC.137(76))."
        )
    parts = [
        intro,
        "## KPIs\n\n" + _kpi_table(run) + "\n\n`longest_engine_limit_s`: longest unbroken stretch on the governor's "
        "torque or smoke limit; `feasible`: within the design limits below.",
        _trips_section(run),
        _compromise_section(run),
        _findings_section(run),
        _figures_section(run, figures),
        parameter_count_section(run.ship.automation),
    ]
    if run.monte_carlo is not None:
        mc = run.monte_carlo
        parts.append(monte_carlo_section(
            [v.name for v in run.variants], mc.kpis, spec.kind, run.limits, mc.ranges, mc.seed, mc_figure,
            [sum(col) for col in mc.ends_on_limit], run.compromise,
        ))
    return "\n\n".join(parts) + "\n"


def write_study(run: StudyRun, out: Path, bar: Progress | None = None) -> list[Path]:
    """Write the figures, kpis.csv and report.md of ``run`` into ``out``; returns every path written."""
    count = len(STUDY_FIGURES[run.spec.kind]) + (1 if run.monte_carlo is not None else 0)
    tick = bar.steps("figures", count) if bar is not None else None
    figures = study_figures(run, out, tick)
    mc_figure = None
    if run.monte_carlo is not None:
        mc = run.monte_carlo
        mc_figure = monte_carlo_figure(
            [v.name for v in run.variants], run.rows, mc.kpis, run.spec, out / "monte_carlo.png",
            f"KPIs over {len(mc.perturbations)} sampled ships (fouling, displacement, engine health)",
        )
        if tick is not None:
            tick()
    csv_path = write_kpis_csv(run.rows, run.spec.kind, out / "kpis.csv")
    md = out / "report.md"
    md.write_text(study_markdown(run, figures, mc_figure))
    return [csv_path, md, *figures] + ([mc_figure] if mc_figure is not None else [])


def study_summary(run: StudyRun, paths: Sequence[Path]) -> str:
    """What the console shows at the end of a study."""
    spec = run.spec
    keys = list(kpi_names(spec.kind))
    width = max(len(r["variant"]) for r in run.rows)
    lines = [f"study {spec.kind}: {len(run.variants)} variants, {run.wall_time_s:.1f} s wall"]
    lines.append(" " * (width + 2) + "  ".join(f"{k:>{max(len(k), 8)}}" for k in keys) + "  feasible")
    for r in run.rows:
        cells = "  ".join(f"{_cell(k, r[k]):>{max(len(k), 8)}}" for k in keys)
        lines.append(f"  {r['variant']:<{width}}{cells}  {'yes' if r['feasible'] else 'no'}")
    if run.compromise is not None:
        lines.append(f"compromise: {run.variants[run.compromise].name} {spec.unit}")
    else:
        lines.append("compromise: none within the design limits")
    for f in findings(run):
        lines.append(f"  [{'holds' if f.holds else 'does not hold'}] {f.claim}")
    for variant, result in zip(run.variants, run.results):
        lines.extend(f"  {variant.name}: {trip.text()}" for trip in result.trips)
    lines.append(f"written to {paths[0].parent} ({len(paths)} files)")
    return "\n".join(lines)


def write_json(record: dict[str, Any], path: Path) -> Path:
    """``record`` as JSON (non-finite numbers as null)."""
    path.write_text(json.dumps(json_record(record), indent=2, allow_nan=False) + "\n")
    return path


def mc_record(mc: MonteCarloRun, index: int, limits: DesignLimits) -> dict[str, Any]:
    """The Monte Carlo of variant ``index`` for a JSON file: ranges, seed, percentiles, share within the limits."""
    col = mc.kpis[index]
    return {
        "samples": len(col),
        "seed": mc.seed,
        "ranges": mc.ranges.model_dump(),
        "percentiles": {k: {f"p{q:g}": v for q, v in p.items()} for k, p in kpi_percentiles(col).items()},
        "within_limits": sum(is_feasible(s, limits) for s in col),
        "ends_on_engine_limit": sum(mc.ends_on_limit[index]),
    }
