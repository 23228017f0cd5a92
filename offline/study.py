"""The paper's sensitivity study (section 4.1, Figs. 9-23): the standard scheme against the adaptive logic
at several values of its one tuning parameter, run offline as one batch.

    slam start   delta_rpm (eq. 8, rpm) swept; the standard scheme of Fig. 1 beside it;
    crash stop   n_th (rpm) swept; the standard scheme beside it.

Every variant (and, with a Monte Carlo, every variant on every sampled ship) runs in a single
``run_manoeuvres`` batch, which costs far less per variant than separate runs. This module is
the computation: it builds the variants, runs the batch, tabulates the KPIs, and picks the
compromise; ``offline.findings`` checks the paper's findings against them, ``offline.report``
writes the files, ``offline.study_plots`` draws the figures, and ``offline.study_command`` ties
them together for ``hil-bench study``.

Design limits (``DesignLimits``, ours, the issue's): engine torque at most 100 % of QE_lim,
thrust at most the thrust-bearing limit, and no governor saturation beyond what the standard
scheme shows: no unbroken stretch on the governor's limit longer than ``max_limit_stretch_s``,
or at most ``max_limit_share`` of the standard scheme's time on it in the same manoeuvre on the
same ship (the paper's Fig. 16 comparison). A variant within them is *feasible*; the *compromise* is the feasible adaptive variant with the best objective (the
shortest time to 95 % speed, the shortest head reach).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from client_plant.config import PlantConfig
from runtime.errors import UserError
from offline.kpi import CRASH_STOP_KPIS, SLAM_START_KPIS, engine_limit_time
from offline.coupling import StopCriterion
from offline.manoeuvres import (
    CRASH_STOP,
    SLAM_START,
    EndCriteria,
    Keep,
    ManoeuvreResult,
    References,
    manoeuvre,
    run_manoeuvres,
)
from offline.robustness import DEFAULT_SEED, MonteCarloRanges, Perturbation, perturbed_plant, sample_perturbations
from offline.shipfile import ShipFile
from server_controller.config import AutomationConfig, ParameterNameError, ParameterValueError, set_by_dotted_name

__all__ = [
    "BatchRunner",
    "CRASH_STOP_STUDY",
    "TORQUE_SLACK_PCT",
    "SLAM_START_STUDY",
    "STUDIES",
    "DesignLimits",
    "STANDARD_LIMIT_KEY",
    "MonteCarloRun",
    "ShipSummary",
    "StudyRun",
    "StudySpec",
    "Variant",
    "check_run_options",
    "choose_compromise",
    "extra_kpis",
    "is_feasible",
    "kpi_names",
    "kpi_row",
    "limit_time",
    "objective_value",
    "parse_values",
    "run_variants",
    "ship_summary",
    "spec_for",
    "study_variants",
    "study_run",
    "whole_then_summaries",
    "violation",
]

BatchRunner = Callable[..., list[Any]]
"""What runs a batch, with ``run_manoeuvres``' arguments: ``run_manoeuvres`` itself (in this process), or ``offline.cluster.ClusterRunner`` (on a cluster)."""


@dataclass(frozen=True)
class StudySpec:
    """What one study sweeps: the manoeuvre, the dotted parameter, its default values and the objective.

    ``max_duration_s`` (s) caps every run of the study; ``objective`` is the KPI minimised by
    the compromise and by ``hil-bench tune``; ``tune_first_round`` and ``tune_bounds`` (in the
    parameter's unit) are the search's first grid and its outer limits.
    """

    kind: str
    param_name: str
    symbol: str
    unit: str
    defaults: tuple[float, ...]
    max_duration_s: float
    objective: str
    tune_first_round: tuple[float, ...]
    tune_bounds: tuple[float, float]


SLAM_START_STUDY = StudySpec(
    kind=SLAM_START,
    param_name="slam_start.delta_rpm",
    symbol="delta_rpm",
    unit="rpm",
    # The paper's three cases on the reference ship (closed-loop runs, cruising mode, pitch PID
    # Ki = 4.8; 2026-12-23): 0.5 and 0.75 rpm reach 95 % speed in 102 and 96 s with 28 and 40 %
    # of the standard scheme's time on the governor limit; 1 rpm in 93.5 s against its 91.5 s
    # with 49 % (the compromise); 1.5 rpm keeps pace (91.3 s) but rides the limit for 81 s of its
    # 84. 0.25 rpm is slower still, and on the gas-turbine ship does not reach 95 % within 300 s.
    defaults=(0.5, 0.75, 1.0, 1.5),
    # 300 s: twice the paper's 140 s to full speed and above the slowest default's 108 s.
    max_duration_s=300.0,
    objective="time_to_95pct_speed_s",
    # The defaults, the slower 0.25 and the faster 2, 3 and 5 rpm: one batch of eight spanning
    # the whole useful range.
    tune_first_round=(0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0),
    tune_bounds=(0.1, 20.0),
)

CRASH_STOP_STUDY = StudySpec(
    kind=CRASH_STOP,
    param_name="crash_stop.threshold_rpm",
    symbol="n_th",
    unit="rpm",
    # On the reference ship (closed-loop runs, cruising mode; 2026-12-23) the idling shaft runs
    # down to the threshold with the pitch frozen, then the pitch is cut only as fast as the
    # windmilling speed allows (about 120 rpm with the design pitch at full speed): the stop
    # shortens steadily with n_th (100 rpm: 99 s, 5.3 L; 125 rpm: 73 s, 3.9 L; 140 rpm: 66 s,
    # 3.5 L) while the astern loads stay comparable (thrust 73-83 % of the bearing limit, engine
    # torque 83-88 % of QE_lim). The threshold must stay above the combinator's 96 rpm hold so
    # that the governor can regulate below it. The defaults span 105-125 rpm in steps of 5,
    # below the astern combinator's 130 rpm, where the idle switch's band keeps the engine signal
    # quiet; tune searches up to 150 rpm.
    defaults=(105.0, 110.0, 115.0, 120.0, 125.0),
    # 600 s, as `simulate crash-stop`: the slowest default stops in about 93 s on the reference
    # ship and in 268 s on the gas-turbine ship, whose idling turbine still drives the shaft
    # (its gas generator's idle power), so the pitch comes down only as the ship slows.
    max_duration_s=600.0,
    objective="stopping_distance_m",
    tune_first_round=(100.0, 105.0, 110.0, 115.0, 120.0, 125.0, 130.0, 140.0),
    # Lower bound just above the 96 rpm combinator hold (see above); upper bound 150 rpm, well
    # above the windmilling speed, where the pitch is never frozen.
    tune_bounds=(97.0, 150.0),
)

STUDIES = {SLAM_START: SLAM_START_STUDY, CRASH_STOP: CRASH_STOP_STUDY}
"""The study of each manoeuvre."""


class DesignLimits(BaseModel):
    """The limits a feasible tuning respects (the issue's constraints)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_engine_torque_pct: float = Field(
        default=100.0, gt=0.0, description="peak engine torque, % of the continuous limit QE_lim (%)"
    )
    max_thrust_pct: float = Field(
        default=100.0, gt=0.0, description="peak thrust magnitude, % of the thrust-bearing limit (%)"
    )
    max_limit_stretch_s: float = Field(
        default=5.0,
        ge=0.0,
        description=(
            "longest unbroken stretch on the governor's torque, smoke or acceleration limit (s). A sustained "
            "saturation (the paper's Fig. 16) lasts tens of seconds; an engine picking up load from idle rides "
            "its limiter for a while, which is the limiter's job, not a saturated governor: a diesel's smoke "
            "limiter clips the fuel for a sample or two while the turbocharger (3 s) builds boost, a gas "
            "turbine's acceleration schedule (about 12 s from idle to full) for 2 to 3 s in the gas-turbine "
            "ship's crash stops. 5 s tells the two apart"
        ),
    )
    max_limit_share: float = Field(
        default=0.5,
        ge=0.0,
        description=(
            "total time on the governor's limit as a share of the standard scheme's in the same manoeuvre (-), "
            "the alternative to max_limit_stretch_s. A slam start that keeps pace with the standard scheme "
            "ends on the limit in any logic: the design pitch at full rpm absorbs about 96 % of QE_lim at full "
            "speed, so the propeller is heavier than the engine until the last knot or two. The paper's claim "
            "(Fig. 16) is comparative, the standard scheme saturating through the last part of the "
            "manoeuvre; half its time is the margin asked of the adaptive logic"
        ),
    )


# The governor's torque limiter clips the fuel at the envelope's, and QE follows through the
# fuel lag, so a capped torque reads up to about 0.0005 % above QE_lim (measured on the reference
# ship); 0.01 percentage points (8 N m) keeps a capped torque at 100 % and no more.
TORQUE_SLACK_PCT = 0.01


@dataclass(frozen=True)
class Variant:
    """One column of a study: ``name``, ``logic`` ("standard"/"adaptive"), the swept value (None: standard)."""

    name: str
    logic: str
    param_value: float | None
    automation: AutomationConfig


@dataclass(frozen=True)
class MonteCarloRun:
    """Every variant on ``perturbations`` ships: ``kpis[v][i]`` the KPIs of variant v on ship i, ``ends_on_limit[v][i]`` whether that run ends on the governor limit."""

    perturbations: tuple[Perturbation, ...]
    seed: int
    ranges: MonteCarloRanges
    kpis: tuple[tuple[dict[str, float], ...], ...]
    ends_on_limit: tuple[tuple[bool, ...], ...]


@dataclass(frozen=True)
class StudyRun:
    """A finished study: the variants, their runs, one KPI row each and the compromise (its findings: offline.findings)."""

    spec: StudySpec
    ship: ShipFile
    limits: DesignLimits
    variants: tuple[Variant, ...]
    results: tuple[ManoeuvreResult, ...]
    rows: tuple[dict[str, Any], ...]
    compromise: int | None
    monte_carlo: MonteCarloRun | None = None
    wall_time_s: float = 0.0
    figures: tuple[Path, ...] = field(default=())


# ----------------------------------------------------------------------- variants


def parse_values(text: str, spec: StudySpec) -> tuple[float, ...]:
    """``--values a,b,c`` as sorted distinct finite positive numbers; a mistake is a one-line UserError."""
    parts = [p.strip() for p in text.split(",")]
    if not text.strip() or any(not p for p in parts):
        raise UserError(f"--values {text!r}: expected numbers separated by commas, e.g. 1,1.5,2 ({spec.unit})")
    values = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise UserError(f"--values {text!r}: {p!r} is not a number") from None
        if not (math.isfinite(v) and v > 0.0):
            raise UserError(f"--values {text!r}: {spec.symbol} must be a positive number of {spec.unit}, got {p}")
        values.append(v)
    if len(set(values)) != len(values):
        raise UserError(f"--values {text!r}: each value once, please")
    return tuple(sorted(values))


def _with_value(automation: AutomationConfig, spec: StudySpec, value: float) -> AutomationConfig:
    """The adaptive automation with the swept parameter at ``value``; a rejected value is a UserError."""
    try:
        config = set_by_dotted_name(automation, spec.param_name, value)
    except (ParameterNameError, ParameterValueError) as err:
        raise UserError(" ".join(str(err).split())) from None
    return config.model_copy(update={"adaptive": True})


def _label(spec: StudySpec, value: float) -> str:
    return f"{spec.symbol}={value:g}"


def study_variants(
    automation: AutomationConfig, spec: StudySpec, values: Sequence[float], standard: bool = True
) -> list[Variant]:
    """The standard scheme (first, when ``standard``) and the adaptive logic at each value, ascending."""
    variants = [Variant("standard", "standard", None, automation.model_copy(update={"adaptive": False}))] if standard else []
    variants += [Variant(_label(spec, v), "adaptive", float(v), _with_value(automation, spec, v)) for v in sorted(values)]
    return variants


# ------------------------------------------------------------------------ KPIs


def _limit_times(result: ManoeuvreResult) -> tuple[float, float]:
    """The run's total and longest time on the governor limit (s), any side."""
    return engine_limit_time(result.series.time_s, result.series.plant.governor_limit[:, 0])


def extra_kpis(result: ManoeuvreResult, limit: tuple[float, float] | None = None) -> dict[str, Any]:
    """The study's columns beyond DESIGN.md's KPIs: governor saturation, end of the run.

    ``time_on_engine_limit_s`` (crash stop; the slam start has it among its KPIs) and
    ``longest_engine_limit_s`` (s) from ``offline.kpi.engine_limit_time`` (``limit``: the run's
    ``_limit_times`` if already taken); ``ended_by`` and ``end_time_s`` (s).
    """
    s, (total, longest) = result.series, _limit_times(result) if limit is None else limit
    extra: dict[str, Any] = {}
    if result.manoeuvre.kind == CRASH_STOP:
        extra["time_on_engine_limit_s"] = total
    extra |= {"longest_engine_limit_s": longest, "ended_by": result.ended_by, "end_time_s": float(s.time_s[-1])}
    return extra


def limit_time(result: ManoeuvreResult) -> float:
    """Total time on the governor limit of a run (s), any side: ``offline.kpi.engine_limit_time``."""
    return _limit_times(result)[0]


STANDARD_LIMIT_KEY = "standard_time_on_engine_limit_s"
"""Row key of the standard scheme's time on the governor limit (s) in the same manoeuvre on the same ship."""


@dataclass(frozen=True)
class ShipSummary:
    """What a Monte Carlo keeps of a sampled ship's run: its KPIs (``extra_kpis`` among them), its time on the governor limit (s) and whether it ends there."""

    kpis: dict[str, Any]
    limit_time_s: float
    ends_on_limit: bool


def ship_summary(result: ManoeuvreResult) -> ShipSummary:
    """A run's ``ShipSummary``: some hundred bytes where its record takes about a megabyte."""
    limit = _limit_times(result)  # once: the extra KPIs and the summary's limit time share it
    ends_on_limit = bool(result.series.plant.governor_limit[-1].any())
    return ShipSummary(dict(result.kpis) | extra_kpis(result, limit), limit[0], ends_on_limit)


def whole_then_summaries(whole: int, b: int, result: ManoeuvreResult) -> ManoeuvreResult | ShipSummary:
    """The batch's first ``whole`` results kept whole (the ship as designed), the others' summaries (``offline.manoeuvres.Keep``)."""
    return result if b < whole else ship_summary(result)


def _saturation_excess(kpis: dict[str, Any], limits: DesignLimits) -> float:
    """How far the governor saturation lies outside its limit, as a fraction (<= 0 within it).

    The lesser of the two readings: the longest stretch against ``max_limit_stretch_s``, the
    total time against ``max_limit_share`` of the standard scheme's (when the row carries it).
    """
    stretch = (kpis["longest_engine_limit_s"] - limits.max_limit_stretch_s) / max(limits.max_limit_stretch_s, 1.0)
    reference = limits.max_limit_share * float(kpis.get(STANDARD_LIMIT_KEY, math.nan))
    if not math.isfinite(reference):
        return stretch
    return min(stretch, (kpis["time_on_engine_limit_s"] - reference) / max(reference, 1.0))


def is_feasible(kpis: dict[str, Any], limits: DesignLimits) -> bool:
    """True when the KPIs respect every design limit (NaN loads count as violations)."""
    checks = (
        kpis["peak_engine_torque_pct"] <= limits.max_engine_torque_pct + TORQUE_SLACK_PCT,
        kpis["peak_thrust_pct"] <= limits.max_thrust_pct,
        _saturation_excess(kpis, limits) <= 0.0,
    )
    return bool(all(checks))


def violation(kpis: dict[str, Any], limits: DesignLimits) -> float:
    """How far the KPIs lie outside the limits, each as a fraction of its limit, summed (0 when feasible)."""
    parts = (
        (kpis["peak_engine_torque_pct"] - limits.max_engine_torque_pct - TORQUE_SLACK_PCT) / limits.max_engine_torque_pct,
        (kpis["peak_thrust_pct"] - limits.max_thrust_pct) / limits.max_thrust_pct,
        _saturation_excess(kpis, limits),
    )
    return float(sum(max(p, 0.0) if math.isfinite(p) else math.inf for p in parts))


def objective_value(kpis: dict[str, Any], spec: StudySpec) -> float:
    """The KPI to minimise; not reached (NaN) is +inf."""
    v = float(kpis[spec.objective])
    return v if math.isfinite(v) else math.inf


def kpi_row(
    spec: StudySpec, variant: Variant, result: ManoeuvreResult, limits: DesignLimits, standard_limit_s: float = math.nan
) -> dict[str, Any]:
    """One kpis.csv row: variant, logic, param_name, param_value, DESIGN.md's KPIs, the extras, feasible.

    ``standard_limit_s``: the standard scheme's time on the governor limit in the same manoeuvre
    on the same ship (s; NaN: unknown), carried as ``STANDARD_LIMIT_KEY`` for the design limits.
    """
    row: dict[str, Any] = {
        "variant": variant.name,
        "logic": variant.logic,
        "param_name": spec.param_name if variant.param_value is not None else "",
        "param_value": variant.param_value if variant.param_value is not None else "",
    }
    row |= result.kpis
    row |= extra_kpis(result)
    row[STANDARD_LIMIT_KEY] = standard_limit_s
    row["feasible"] = is_feasible(row, limits)
    return row


def choose_compromise(rows: Sequence[dict[str, Any]], spec: StudySpec) -> int | None:
    """Index of the feasible adaptive row with the best objective (ties: the smaller value).

    None if no feasible adaptive row reached its objective (e.g. 95 % speed) within the run.
    """
    candidates = [
        i for i, r in enumerate(rows)
        if r["logic"] == "adaptive" and r["feasible"] and math.isfinite(objective_value(r, spec))
    ]
    if not candidates:
        return None
    return min(candidates, key=lambda i: (objective_value(rows[i], spec), rows[i]["param_value"]))


# --------------------------------------------------------------------- running


def run_variants(
    plants: Sequence[PlantConfig],
    automations: Sequence[AutomationConfig],
    spec: StudySpec,
    max_duration_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    stop: Callable[[References], StopCriterion] | None = None,
    runner: BatchRunner = run_manoeuvres,
    keep: Keep | None = None,
) -> list[Any]:
    """One batch: variant b is ``automations[b]`` on ``plants[b]``, all in the study's manoeuvre.

    ``stop`` adds a per-variant stop criterion (``run_manoeuvres``); ``progress`` gets the simulated
    time; ``runner`` runs the batch (default in this process); ``keep``, what of each result
    comes back (default all of it).
    """
    m = manoeuvre(spec.kind, max_duration_s=max_duration_s or spec.max_duration_s)
    return runner(plants, automations, [m] * len(plants), EndCriteria(), progress=progress, stop=stop, keep=keep)


def study_run(
    ship: ShipFile,
    spec: StudySpec,
    values: Sequence[float] | None = None,
    monte_carlo: int = 0,
    seed: int = DEFAULT_SEED,
    ranges: MonteCarloRanges = MonteCarloRanges(),
    limits: DesignLimits = DesignLimits(),
    max_duration_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    runner: BatchRunner = run_manoeuvres,
) -> StudyRun:
    """Run the study as one batch: every variant on the ship as designed, then on ``monte_carlo`` sampled ships.

    Args:
        ship: the ship file (plant and automation).
        spec: the study.
        values: the swept values (default ``spec.defaults``).
        monte_carlo: number of sampled ships (0: none).
        seed: seed of the sampled ships.
        ranges: ranges of the sampled ships.
        limits: design limits for feasibility and the compromise.
        max_duration_s: longest run (s); default ``spec.max_duration_s``.
        progress: called with the simulated time (s) as the batch advances.
        runner: runs the batch: in this process (default) or on a cluster (``offline.cluster``).
    """
    variants = study_variants(ship.automation, spec, spec.defaults if values is None else values)
    ships = sample_perturbations(monte_carlo, ranges, seed) if monte_carlo else []
    plants = [ship.plant] * len(variants)
    autos = [v.automation for v in variants]
    for p in ships:
        plants += [perturbed_plant(ship.plant, p)] * len(variants)
        autos += [v.automation for v in variants]
    start = time.perf_counter()
    keep = partial(whole_then_summaries, len(variants)) if ships else None  # the sampled ships' records stay where they ran
    results = run_variants(plants, autos, spec, max_duration_s, progress, runner=runner, keep=keep)
    wall = time.perf_counter() - start
    nominal = results[: len(variants)]
    rows = tuple(kpi_row(spec, v, r, limits, limit_time(nominal[0])) for v, r in zip(variants, nominal, strict=True))
    mc = None
    if ships:
        per_ship = [results[len(variants) * (i + 1) : len(variants) * (i + 2)] for i in range(len(ships))]
        by_variant = [[per_ship[i][v] for i in range(len(ships))] for v in range(len(variants))]
        kpis = tuple(
            tuple(s.kpis | {STANDARD_LIMIT_KEY: per_ship[i][0].limit_time_s} for i, s in enumerate(col)) for col in by_variant
        )
        ends = tuple(tuple(s.ends_on_limit for s in col) for col in by_variant)
        mc = MonteCarloRun(tuple(ships), seed, ranges, kpis, ends)
    compromise = choose_compromise(rows, spec)
    return StudyRun(spec, ship, limits, tuple(variants), tuple(nominal), rows, compromise, mc, wall)


def kpi_names(kind: str) -> tuple[str, ...]:
    """DESIGN.md's KPIs of a manoeuvre, in order."""
    return SLAM_START_KPIS if kind == SLAM_START else CRASH_STOP_KPIS


# -------------------------------------------------------------------------- CLI


def spec_for(kind: str) -> StudySpec:
    """The study of a manoeuvre; an unknown one is a UserError."""
    if kind not in STUDIES:
        raise UserError(f"unknown manoeuvre {kind!r}; expected one of {', '.join(STUDIES)}")
    return STUDIES[kind]


def check_run_options(
    monte_carlo: int, duration_s: float | None, cluster: str | None = None, chunk_variants: int | None = None
) -> None:
    """The options shared by study and tune."""
    if cluster is not None:
        from offline.cluster import parse_address

        parse_address(cluster)
    if chunk_variants is not None and chunk_variants < 1:
        raise UserError(f"--chunk {chunk_variants}: at least one variant per chunk")
    if chunk_variants is not None and cluster is None:
        raise UserError("--chunk: only with --cluster (the batch in this process is not cut)")
    if monte_carlo < 0:
        raise UserError(f"--monte-carlo {monte_carlo}: the number of sampled ships must be 0 or more")
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0.0):
        raise UserError(f"--duration {duration_s:g}: must be a positive number of seconds")
