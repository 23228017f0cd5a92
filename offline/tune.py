"""`hil-bench tune`: find the best delta_rpm or n_th within the design limits, by a bracketing search in batches.

The paper tuned delta_rpm and n_th by trial and error; here a search does it. The objective
is the study's (``StudySpec.objective``): the shortest time to 95 % speed for the slam start,
the shortest head reach for the crash stop; the limits are ``offline.study.DesignLimits``
(engine torque at most 100 % of QE_lim, thrust at most the thrust-bearing limit, no governor
saturation beyond what the standard scheme shows, run once first as the reference). Each round is one ``run_manoeuvres`` batch of candidates, far cheaper per
candidate than separate runs.

Bracketing search (ours), over rounds k = 1 .. K:

    round 1     the study's first grid (its defaults among them, so the result can never be
                worse than the study's best feasible point);
    incumbent   the best evaluation so far: feasible before infeasible, then the smaller
                objective; among infeasible ones the smaller summed violation;
    round k+1   new candidates strictly between the incumbent and each of its two nearest
                evaluated neighbours (the search bounds where it has none), evenly spaced:
                two thirds of them on a side whose neighbour is outside the limits while the
                other is not (the limit lies there, and an objective that improves towards
                the limit has its best feasible point on it), half each otherwise.

Each round shrinks the bracket about the incumbent by the number of points per side plus
one; the result is the best evaluation of all rounds. No gradient is needed, so a KPI that is
flat (capped torque) or not reached (+inf) does no harm.

Runs end as soon as the search knows what it needs of a candidate (``DecidedStop``, ours):
the batch costs the simulated time of its slowest run, so a round is only as long as the
longest undecided candidate. A candidate is decided

    outside the limits   once a limit has been passed (its KPIs so far already show it);
    beaten               once it can no longer better the best candidate decided within the
                         limits, in this round or an earlier one (slam start: not at 95 %
                         speed at the best time to 95 % speed; crash stop: still moving with a
                         head reach beyond the best stopping distance);
    within the limits    slam start: at 95 % speed, the slam-start logic handed back to the
                         standard one on both shafts (pitch at design, n_bar at its top) and the
                         governor off its limit; from there the standard logic holds the
                         full-ahead point while the ship gains its last knots, so the propeller
                         only unloads and no KPI the search uses can change. Crash stop: at rest.

A decided run is ``ended_by`` "decided" and its KPIs are those of its record so far (a
beaten candidate's objective reads "not reached"; a slam start's ``final_speed_kn`` is the
speed at the decision).
"""

from __future__ import annotations

import math
import time
from functools import partial
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from client_plant import plant as P
from runtime.errors import UserError
from offline.manoeuvres import SLAM_START, References, run_manoeuvres
from offline.robustness import DEFAULT_SEED, MonteCarloRanges, perturbed_plant, sample_perturbations
from offline.shipfile import ShipFile, load_ship
from offline.study import (
    STANDARD_LIMIT_KEY,
    TORQUE_SLACK_PCT,
    BatchRunner,
    DesignLimits,
    MonteCarloRun,
    StudySpec,
    is_feasible,
    kpi_row,
    limit_time,
    objective_value,
    run_variants,
    study_variants,
    violation,
    whole_then_summaries,
)
from server_controller.adaptive import LOGIC_STANDARD
from server_controller.shaftline import ShaftlineOutputs

__all__ = [
    "BEATEN",
    "OUTSIDE",
    "WITHIN",
    "DecidedStop",
    "Evaluation",
    "SearchResult",
    "TuneRun",
    "bracketing_search",
    "grid_best",
    "main",
    "next_candidates",
    "tune",
    "tune_record",
]

Score = Callable[[Mapping[str, Any]], tuple[bool, float, float]]
"""KPIs -> (feasible, objective, violation)."""


@dataclass(frozen=True)
class Evaluation:
    """One candidate evaluated: its value, round (1-based), KPIs, feasibility, objective and violation."""

    value: float
    round: int
    kpis: Mapping[str, Any]
    feasible: bool
    objective: float
    violation: float

    def rank(self) -> tuple[int, float, float, float]:
        """Sort key: feasible first, then the objective (infeasible: the violation first)."""
        if self.feasible:
            return (0, self.objective, 0.0, self.value)
        return (1, self.violation, self.objective, self.value)


@dataclass(frozen=True)
class SearchResult:
    """The best evaluation and every evaluation, in the order made."""

    best: Evaluation
    evaluations: tuple[Evaluation, ...]


def _spread(lo: float, hi: float, count: int) -> list[float]:
    """``count`` points evenly spaced strictly inside (lo, hi)."""
    return [float(x) for x in np.linspace(lo, hi, count + 2)[1:-1]] if count > 0 and hi > lo else []


def next_candidates(
    evaluations: Sequence[Evaluation], bounds: tuple[float, float], count: int, resolution: float
) -> list[float]:
    """The next round's values about the incumbent (module docstring); none once the bracket is below ``resolution``."""
    ordered = sorted(evaluations, key=lambda e: e.value)
    best = min(evaluations, key=Evaluation.rank)
    i = ordered.index(best)
    left = ordered[i - 1] if i > 0 else None
    right = ordered[i + 1] if i + 1 < len(ordered) else None
    lo = left.value if left is not None else min(bounds[0], best.value)
    hi = right.value if right is not None else max(bounds[1], best.value)
    sides = {"left": best.value - lo > resolution, "right": hi - best.value > resolution}
    if not any(sides.values()):
        return []
    # Outside the limits, not merely beaten (stopped early with no limit passed, violation 0).
    left_out = left is not None and not left.feasible and left.violation > 0.0
    right_out = right is not None and not right.feasible and right.violation > 0.0
    if not sides["left"] or not sides["right"]:
        n_left = count if sides["left"] else 0
    elif best.feasible and left_out != right_out:
        major = max(round(2 * count / 3), 1)
        n_left = major if left_out else count - major
    else:
        n_left = count // 2
    seen = [e.value for e in evaluations]
    fresh = _spread(lo, best.value, n_left) + _spread(best.value, hi, count - n_left)
    return [x for x in fresh if min(abs(x - s) for s in seen) > resolution / 2]


def bracketing_search(
    evaluate: Callable[[Sequence[float], Evaluation | None], Sequence[Mapping[str, Any]]],
    score: Score,
    first_round: Sequence[float],
    bounds: tuple[float, float],
    rounds: int = 3,
    per_round: int = 6,
    on_round: Callable[[int, Sequence[Evaluation], Evaluation], None] | None = None,
) -> SearchResult:
    """Search ``bounds`` for the best value: ``first_round`` first, then ``rounds - 1`` refinements.

    Args:
        evaluate: KPIs of each of a batch of values, in order (one batch per round), given the best
            evaluation so far (None in the first round), which it may use to cut runs short.
        score: (feasible, objective, violation) of a value's KPIs.
        first_round: the first round's values.
        bounds: (low, high) outer limits of the search.
        rounds: number of rounds, first included.
        per_round: candidates per refinement round.
        on_round: called after each round with its number, its evaluations and the best so far.

    Raises:
        ValueError: no first-round value, or values or bounds that are not ordered finite numbers.
    """
    firsts = sorted({float(v) for v in first_round})
    lo, hi = bounds
    if not firsts or not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError("the search needs first-round values and finite bounds low < high")
    resolution = 1e-3 * (hi - lo)
    done: list[Evaluation] = []
    values = firsts
    best: Evaluation | None = None
    for k in range(1, rounds + 1):
        if not values:
            break
        new = [Evaluation(v, k, kp, *score(kp)) for v, kp in zip(values, evaluate(values, best), strict=True)]
        done += new
        best = min(done, key=Evaluation.rank)
        if on_round is not None:
            on_round(k, new, best)
        values = next_candidates(done, (lo, hi), per_round, resolution)
    return SearchResult(min(done, key=Evaluation.rank), tuple(done))


def grid_best(evaluations: Sequence[Evaluation], grid: Sequence[float]) -> Evaluation | None:
    """The best feasible evaluation among the values of ``grid`` (the study's defaults), None if none."""
    on_grid = [e for e in evaluations if e.feasible and any(math.isclose(e.value, g, rel_tol=1e-12) for g in grid)]
    return min(on_grid, key=Evaluation.rank) if on_grid else None


# --------------------------------------------------------------- early decisions

WITHIN, OUTSIDE, BEATEN = "within the limits", "outside the limits", "beaten"
"""How a candidate was decided (``decision`` in tune.json)."""
_DECISIONS = ("undecided", OUTSIDE, BEATEN, WITHIN)


class DecidedStop:
    """Per-candidate stop of a search batch: outside the limits, beaten, or within the limits (module docstring).

    Fed every controller cycle with the sampled plant outputs, as the KPIs are computed, so the
    running peaks and the governor-limit stretch are those the KPIs will show.
    """

    def __init__(
        self, refs: References, kind: str, limits: DesignLimits, incumbent: float, cycle_time_s: float,
        standard_limit_s: float = math.nan,
    ) -> None:
        """Candidates with maxima ``refs``; ``incumbent`` the best objective known within the limits (inf: none).

        ``standard_limit_s``: the standard scheme's time on the governor limit (s; NaN: unknown),
        the reference of ``DesignLimits.max_limit_share``.
        """
        b = refs.length.shape[0]
        self._share_limit = limits.max_limit_share * standard_limit_s
        self._slam = kind == SLAM_START
        self._limits, self._dt = limits, cycle_time_s
        self._target = 0.95 * refs.full_ahead_speed
        self._thrust_limit = refs.thrust_bearing_limit
        self._torque_limit = refs.engine_torque_limit
        self._incumbent = incumbent
        self._t95 = np.full(b, np.nan)
        self._stretch = np.zeros(b)
        self._total = np.zeros(b)
        self._on = np.zeros(b, dtype=bool)
        self._longest = np.zeros(b)
        self._thrust = np.zeros(b)
        self._torque = np.full(b, -np.inf)
        self._windmilled = np.zeros((b, 2), dtype=bool)
        self._x0: npt.NDArray[np.float64] | None = None
        self._ended = np.zeros(b, dtype=bool)
        self._reason = np.zeros(b, dtype=np.int64)  # index into _DECISIONS, 0 while undecided

    def decision(self, b: int) -> str:
        """How candidate ``b`` was decided: ``WITHIN``, ``OUTSIDE``, ``BEATEN`` or "undecided"."""
        return _DECISIONS[int(self._reason[b])]

    def _outside(self, plant: P.PlantOutputs) -> npt.NDArray[np.bool_]:
        """Update the running loads; true where a limit has been passed."""
        # As offline.kpi.engine_limit_time: a sample on the limit counts for the interval to the
        # next sample, so the stretch known now is that of the samples before this one.
        self._stretch = np.where(self._on, self._stretch + self._dt, 0.0)
        self._longest = np.maximum(self._longest, self._stretch)
        self._total = self._total + np.where(self._on, self._dt, 0.0)
        self._on = np.any(plant.governor_limit, axis=1)
        thrust = plant.thrust if self._slam else -plant.thrust  # the crash stop's load is astern thrust
        self._thrust = np.maximum(self._thrust, np.max(thrust, axis=1))
        self._windmilled = self._windmilled | (plant.propeller_torque <= 0.0)
        counted = self._windmilled if not self._slam else np.ones_like(self._windmilled)
        self._torque = np.maximum(self._torque, np.max(np.where(counted, plant.engine_torque, -np.inf), axis=1))
        lim = self._limits
        # Half a sample of slack: the KPI sums sample intervals, so a stretch of exactly the
        # tolerance must not be decided outside here and read as inside there. Saturation is
        # outside once both of its readings are (DesignLimits); a NaN share limit never holds.
        slack = 0.5 * self._dt
        saturated = (self._longest > lim.max_limit_stretch_s + slack) & ~(self._total <= self._share_limit + slack)
        return (
            saturated
            | (100.0 * self._thrust / self._thrust_limit > lim.max_thrust_pct)
            | (100.0 * self._torque / self._torque_limit > lim.max_engine_torque_pct + TORQUE_SLACK_PCT)
        )

    def update(
        self, time_s: float, lever_pct: npt.NDArray[np.float64], plant: P.PlantOutputs, controller: ShaftlineOutputs
    ) -> npt.NDArray[np.bool_]:
        """Advance one cycle at ``time_s`` (s); true where the candidate is decided."""
        outside = self._outside(plant)
        u = plant.nu[:, 0]
        if self._slam:
            self._t95 = np.where(np.isnan(self._t95) & (u >= self._target), time_s, self._t95)
            handed_back = np.all(controller.logic == LOGIC_STANDARD, axis=1) & ~np.any(plant.governor_limit, axis=1)
            within = ~np.isnan(self._t95) & handed_back & ~outside
            objective, pending = self._t95, np.isnan(self._t95)
            beaten_at = time_s
        else:
            self._x0 = plant.eta[:, 0].copy() if self._x0 is None else self._x0
            reach = plant.eta[:, 0] - self._x0
            within = (u <= 0.0) & ~outside
            objective, pending = reach, u > 0.0
            beaten_at = reach
        fresh = within & ~self._ended
        if np.any(fresh):
            self._incumbent = min(self._incumbent, float(np.min(objective[fresh])))
        beaten = pending & (beaten_at > self._incumbent)
        decided = outside | within | beaten
        reason = np.where(outside, 1, np.where(within, 3, 2))
        self._reason = np.where(decided & ~self._ended, reason, self._reason)
        self._ended = self._ended | decided
        return decided


# ------------------------------------------------------------------------ tuning


@dataclass(frozen=True)
class TuneRun:
    """A finished tuning: the search, the study's grid best, the Monte Carlo at the result, the wall time."""

    spec: StudySpec
    ship: ShipFile
    limits: DesignLimits
    search: SearchResult
    grid: Evaluation | None
    monte_carlo: MonteCarloRun | None
    wall_time_s: float


def _scorer(spec: StudySpec, limits: DesignLimits) -> Score:
    def score(kpis: Mapping[str, Any]) -> tuple[bool, float, float]:
        k = dict(kpis)
        # A beaten candidate stopped before its loads were known: never counted within the limits.
        feasible = is_feasible(k, limits) and k.get("decision") != BEATEN
        return feasible, objective_value(k, spec), violation(k, limits)

    return score


def tune(
    ship: ShipFile,
    spec: StudySpec,
    rounds: int = 2,
    per_round: int = 10,
    first_round: Sequence[float] | None = None,
    monte_carlo: int = 0,
    seed: int = DEFAULT_SEED,
    ranges: MonteCarloRanges = MonteCarloRanges(),
    limits: DesignLimits = DesignLimits(),
    max_duration_s: float | None = None,
    progress: Callable[[int, int], Callable[[float], None] | None] | None = None,
    on_round: Callable[[int, Sequence[Evaluation], Evaluation], None] | None = None,
    runner: BatchRunner = run_manoeuvres,
) -> TuneRun:
    """Search the study's parameter, then run the result on ``monte_carlo`` sampled ships.

    Args:
        ship: the ship file.
        spec: the study whose parameter, objective, first grid and bounds are used.
        rounds: search rounds (the first is the grid).
        per_round: candidates per refinement round.
        first_round: the first grid (default ``spec.tune_first_round``).
        monte_carlo: sampled ships for the robustness of the result (0: none).
        seed: seed of the sampled ships.
        ranges: ranges of the sampled ships.
        limits: the design limits.
        max_duration_s: longest run (s); default ``spec.max_duration_s``.
        progress: ``progress(round, candidates)`` gives the callback of that round's batch (round 0:
            the Monte Carlo).
        on_round: called after each round (see ``bracketing_search``).
        runner: runs each batch: in this process (default) or on a cluster (``offline.cluster``).
    """
    start = time.perf_counter()
    grid = tuple(spec.tune_first_round if first_round is None else first_round)
    round_no = [0]
    reference = _standard_limit_time(ship, spec, max_duration_s, runner)

    def evaluate(values: Sequence[float], best: Evaluation | None) -> list[dict[str, Any]]:
        round_no[0] += 1
        variants = study_variants(ship.automation, spec, values, standard=False)
        callback = progress(round_no[0], len(values)) if progress is not None else None
        incumbent = best.objective if best is not None and best.feasible else math.inf
        # A factory that pickles (it travels to a cluster's worker); each result names its decision.
        stop = partial(
            DecidedStop, kind=spec.kind, limits=limits, incumbent=incumbent, cycle_time_s=ship.automation.cycle_time_s,
            standard_limit_s=reference,
        )  # fmt: skip
        results = run_variants(
            [ship.plant] * len(variants), [v.automation for v in variants], spec, max_duration_s, callback, stop, runner
        )
        by_value = {}
        for v, r in zip(variants, results, strict=True):
            row = kpi_row(spec, v, r, limits, reference)
            decided = r.ended_by == "decided"
            row["decision"] = r.decision if decided else (WITHIN if row["feasible"] else OUTSIDE)
            row["feasible"] = row["decision"] == WITHIN
            by_value[v.param_value] = row
        return [by_value[float(x)] for x in values]

    search = bracketing_search(evaluate, _scorer(spec, limits), grid, spec.tune_bounds, rounds, per_round, on_round)
    defaults = [v for v in spec.defaults if v in grid] or list(grid)
    mc = (
        _monte_carlo(ship, spec, search.best.value, monte_carlo, seed, ranges, max_duration_s, progress, runner)
        if monte_carlo else None
    )  # fmt: skip
    return TuneRun(spec, ship, limits, search, grid_best(search.evaluations, defaults), mc, time.perf_counter() - start)


def _standard_limit_time(ship: ShipFile, spec: StudySpec, max_duration_s: float | None, runner: BatchRunner) -> float:
    """The standard scheme's time on the governor limit in the study's manoeuvre (s): one run."""
    (standard,) = study_variants(ship.automation, spec, [], standard=True)
    (result,) = run_variants([ship.plant], [standard.automation], spec, max_duration_s, runner=runner)
    return limit_time(result)


def _monte_carlo(
    ship: ShipFile, spec: StudySpec, value: float, n: int, seed: int, ranges: MonteCarloRanges,
    max_duration_s: float | None, progress: Callable[[int, int], Callable[[float], None] | None] | None,
    runner: BatchRunner,
) -> MonteCarloRun:
    """The tuned value on ``n`` sampled ships, with the standard scheme on each beside it, one batch."""
    ships = sample_perturbations(n, ranges, seed)
    standard, variant = study_variants(ship.automation, spec, [value], standard=True)
    callback = progress(0, 2 * n) if progress is not None else None
    plants = [perturbed_plant(ship.plant, p) for p in ships]
    autos = [variant.automation] * n + [standard.automation] * n
    keep = partial(whole_then_summaries, 0)  # every run a summary: the records stay where they ran
    summaries = run_variants(plants + plants, autos, spec, max_duration_s, callback, runner=runner, keep=keep)
    tuned, beside = summaries[:n], summaries[n:]
    kpis = tuple(r.kpis | {STANDARD_LIMIT_KEY: s.limit_time_s} for r, s in zip(tuned, beside, strict=True))
    return MonteCarloRun(tuple(ships), seed, ranges, (kpis,), (tuple(r.ends_on_limit for r in tuned),))


# ---------------------------------------------------------------------------- CLI


def _evaluation_record(e: Evaluation) -> dict[str, Any]:
    """One candidate in tune.json: ``feasible`` true within the limits, false outside them, null when beaten.

    A beaten candidate was stopped once it could no longer better the best one, within the
    limits while it ran: slower, not known to be outside them (``decision`` says which).
    """
    kpis = dict(e.kpis)
    feasible = None if kpis.get("decision") == BEATEN else e.feasible
    return {"round": e.round, "param_value": e.value, "violation": e.violation} | kpis | {"feasible": feasible}


def tune_record(run: TuneRun) -> dict[str, Any]:
    """The content of tune.json."""
    from offline.report import mc_record

    spec, best = run.spec, run.search.best
    kpis = {k: v for k, v in best.kpis.items() if k not in ("variant", "logic", "param_name", "param_value", "feasible")}
    record: dict[str, Any] = {
        "manoeuvre": spec.kind,
        "ship": run.ship.name,
        "param_name": spec.param_name,
        "param_value": best.value,
        "unit": spec.unit,
        "feasible": best.feasible,
        "objective": spec.objective,
    }
    record |= kpis
    record["limits"] = run.limits.model_dump()
    defaults = [e for e in run.search.evaluations if any(math.isclose(e.value, d) for d in spec.defaults)]
    record["grid"] = {
        "values": [e.value for e in run.search.evaluations if e.round == 1],
        "study_defaults": {f"{e.value:g}": e.kpis.get("decision", "") for e in defaults},
        "best_feasible_default": None if run.grid is None else {"param_value": run.grid.value, spec.objective: run.grid.objective},
    }
    record["evaluations"] = [_evaluation_record(e) for e in run.search.evaluations]
    if run.monte_carlo is not None:
        record["monte_carlo"] = mc_record(run.monte_carlo, 0, run.limits)
    record["wall_time_s"] = run.wall_time_s
    return record


def _round_line(spec: StudySpec, k: int, new: Sequence[Evaluation], best: Evaluation) -> str:
    """A round: its candidates, how many were within the limits, beaten and outside them; the best so far."""
    decided = [str(e.kpis.get("decision", WITHIN if e.feasible else OUTSIDE)) for e in new]
    texts = (
        (WITHIN, "within the limits"),
        (BEATEN, "beaten (no better than the best, within the limits while run)"),
        (OUTSIDE, "outside the limits"),
    )
    counts = ", ".join(f"{decided.count(d)} {text}" for d, text in texts if decided.count(d))
    obj = _objective_text(best.objective)
    state = "within the limits" if best.feasible else "outside the limits (least violation)"
    values = ", ".join(f"{e.value:.4g}" for e in sorted(new, key=lambda e: e.value))
    return (
        f"round {k}: {len(new)} candidates ({values}): {counts}; best so far {spec.symbol} = "
        f"{best.value:.4g} {spec.unit}, {spec.objective} = {obj}, {state}"
    )


def main(
    manoeuvre_kind: str,
    out: Path | None = None,
    rounds: int = 2,
    monte_carlo: int = 0,
    seed: int = DEFAULT_SEED,
    duration_s: float | None = None,
    ship: Path | None = None,
    values: str | None = None,
    cluster: str | None = None,
    chunk_variants: int | None = None,
) -> int:
    """``hil-bench tune``: search, print each round, write tune.json and tune.png into ``out`` (if given).

    Args:
        manoeuvre_kind: "slam-start" or "crash-stop".
        out: output directory (created); None: print only.
        rounds: search rounds, the first grid included.
        monte_carlo: sampled ships for the robustness of the result (0: none).
        seed: seed of the sampled ships.
        duration_s: longest simulated time (s); None: the study's default.
        ship: ship file; None: the packaged reference frigate.
        values: ``--values a,b,c``, the first grid; None: the study's tuning grid.
        cluster: ``--cluster`` (``offline.cluster``): a scheduler address or ``local:N``; None: in this process.
        chunk_variants: ``--chunk``, most variants per chunk on a cluster; None: the default.

    Returns:
        The exit code, 0.

    Raises:
        UserError: a mistake in the options or the ship file, before anything runs.
    """
    from offline import report
    from offline.study import check_run_options, parse_values, spec_for
    from offline.study_command import batch_runner

    spec = spec_for(manoeuvre_kind)
    grid = parse_values(values, spec) if values is not None else spec.tune_first_round
    check_run_options(monte_carlo, duration_s, cluster, chunk_variants)
    if rounds < 1:
        raise UserError(f"--rounds {rounds}: at least one round")
    shipfile = load_ship(ship)
    study_variants(shipfile.automation, spec, grid, standard=False)  # rejects a bad value before any run
    total = duration_s or spec.max_duration_s
    with report.Progress(compile_here=cluster is None) as bar, batch_runner(
        cluster, chunk_variants, bar, f"tune {spec.kind}"
    ) as runner:
        if out is not None:  # once the cluster is there: an unreachable one leaves nothing behind
            out = report.output_directory(out)
        callbacks: list[Callable[[float], None]] = []

        def progress(k: int, n: int) -> Callable[[float], None] | None:
            if cluster is not None:  # the runner's bar over chunks instead
                return None
            label = f"tune {spec.kind}, round {k}/{rounds}: {n} candidates" if k else f"robustness: {n} sampled ships"
            for c in callbacks:
                bar.done(c)
            callbacks.append(bar.simulation(label, total))
            return callbacks[-1]

        def on_round(k: int, new: Sequence[Evaluation], best: Evaluation) -> None:
            bar.note(_round_line(spec, k, new, best))

        run = tune(
            shipfile, spec, rounds, first_round=grid, monte_carlo=monte_carlo, seed=seed, max_duration_s=duration_s,
            progress=progress, on_round=on_round, runner=runner,
        )
        for c in callbacks:
            bar.done(c)
        record = tune_record(run)
        if out is not None:
            _write(run, record, out)
    print(_summary(run, out))
    return 0


def _write(run: TuneRun, record: dict[str, Any], out: Path) -> None:
    from offline.report import write_json
    from offline.study_plots import monte_carlo_figure, tune_figure

    ev = run.search.evaluations
    tune_figure(
        [e.value for e in ev], [e.objective for e in ev], [str(e.kpis.get("decision", "")) for e in ev],
        [e.round for e in ev],
        run.search.best.value, run.spec, out / "tune.png",
    )
    if run.monte_carlo is not None:
        best = run.search.best
        monte_carlo_figure(
            [f"{run.spec.symbol}={best.value:.4g}"], [dict(best.kpis)], run.monte_carlo.kpis, run.spec,
            out / "monte_carlo.png", f"Tuned {run.spec.symbol} on {len(run.monte_carlo.perturbations)} sampled ships",
        )
    write_json(record, out / "tune.json")


def _objective_text(value: float) -> str:
    return f"{value:.1f}" if math.isfinite(value) else "not reached"


def _summary(run: TuneRun, out: Path | None) -> str:
    spec, best = run.spec, run.search.best
    obj = _objective_text(best.objective)
    lines = [
        f"tune {spec.kind}: {spec.symbol} = {best.value:.4g} {spec.unit} "
        f"({'within the design limits' if best.feasible else 'NOT within the design limits: least violation'}), "
        f"{spec.objective} = {obj}; {len(run.search.evaluations)} candidates in "
        f"{max(e.round for e in run.search.evaluations)} rounds, {run.wall_time_s:.1f} s wall",
    ]
    if run.grid is not None:
        lines.append(
            f"  best value of the study's defaults within the limits: {run.grid.value:g} {spec.unit}, "
            f"{spec.objective} = {_objective_text(run.grid.objective)}"
        )
    else:
        lines.append("  no value of the study's defaults was found within the limits (each one beaten or outside them)")
    if run.monte_carlo is not None:
        col = run.monte_carlo.kpis[0]
        ok = sum(is_feasible(s, run.limits) for s in col)
        lines.append(f"  on {len(col)} sampled ships: {ok} within the design limits")
    if out is not None:
        lines.append(f"written to {out / 'tune.json'}")
    return "\n".join(lines)
