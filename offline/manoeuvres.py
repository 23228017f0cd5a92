"""The emergency manoeuvres of the paper (section 3): slam start and crash stop, run offline in batches.

A manoeuvre starts in steady straight running at the lever ``from_lever_pct``, plant and
controller alike, and moves the lever to ``to_lever_pct`` at t = 0:

    slam start   default from lever 0: shafts at the zero-thrust combinator point
                 (n_c(0), phi_c(0)), the ship at its thrust-resistance balance there (+0.014 kn
                 for the reference ship: the table's phi_0 = -0.051 against the propeller
                 model's -0.0516, so "at rest" to within that); lever +100 % at t = 0.
    crash stop   default from lever +100 %: steady full ahead; lever -100 % at t = 0.

Steady state at a lever L (ours, the combinator is the steady-state law): shaft speed n_c(L)
and pitch phi_c(L) of the mode's table, the ship at ``straight_running_balance`` for them,
the engine and its governor at the steady state holding n_c(L) against the propeller
(``client_plant.plant.initial_state``), and the controller reset at L with the governor
signal S that the plant's governor needs for that speed, so that nothing moves before t = 0.

End of a run (ours, written down here and in ``EndCriteria``):
    slam start   the ship is steady: the controller has settled (lever ramps at the lever and
                 the standard logic in force on both sides) and the ship speed has changed by
                 less than ``speed_tolerance_m_s`` over the last ``window_s`` since then;
    crash stop   the ship is at rest: surge speed u <= 0 (IMO MSC.137(76): the stopping test
                 ends when the ship is dead in the water);
    either       or the manoeuvre's ``max_duration_s`` has passed;
    decided      or, where the caller adds a stop criterion of its own (``run_manoeuvres(stop=)``,
                 e.g. a search that has learnt what it needs of a variant), that criterion held.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
import numpy.typing as npt

from client_plant import plant as P
from client_plant.governor import signal_for_speed
from client_plant.config import PlantConfig
from offline.compiled import end_step, run_compiled
from server_controller.ship_controller import OUT_SIZE as CTRL_OUT_SIZE
from offline.coupling import BridgeProgram, CoupledSystem, StopCriterion, TimeSeries, run
from offline.kpi import EngineTrip, Limits, crash_stop_kpis, engine_trips, slam_start_kpis
from server_controller.blocks import combinator_lookup
from server_controller.config import AutomationConfig
from server_controller.shaftline import ShaftlineOutputs, ShaftlineParams, shaftline_params
from server_controller.ship_controller import ShipController

__all__ = [
    "CRASH_STOP",
    "IMO_STOPPING_LENGTHS",
    "MANOEUVRES",
    "RECORD_BUDGET_BYTES",
    "SLAM_START",
    "EndCriteria",
    "Keep",
    "Manoeuvre",
    "ManoeuvreEnd",
    "ManoeuvreResult",
    "References",
    "crash_stop",
    "manoeuvre",
    "prepare",
    "run_manoeuvres",
    "shifted",
    "slam_start",
    "steady_point",
]

SLAM_START = "slam-start"
CRASH_STOP = "crash-stop"
MANOEUVRES = (SLAM_START, CRASH_STOP)

IMO_STOPPING_LENGTHS = 15.0
"""IMO MSC.137(76) Standards for ship manoeuvrability: track reach of the full astern stopping test <= 15 L."""

RECORD_BUDGET_BYTES = 1 << 30
"""The most a batch's record may take (bytes): the driver sizes it for every ship at every sample of
the longest run, so a larger batch runs in parts of ships, one after the other. Each ship's run is
its run alone, so the parts change no result (a 2,000-ship Monte Carlo of 5 crash-stop variants
would take 31 GiB at once)."""

_END_RUNNING, _END_CRITERION = 0, 1  # end reasons of offline.compiled.end_step (2: timed out)


@dataclass(frozen=True)
class Manoeuvre:
    """A lever movement from a steady state: ``from_lever_pct`` held, ``to_lever_pct`` from t = 0 (%).

    ``kind`` is ``SLAM_START`` or ``CRASH_STOP`` (it selects the end criterion and the KPIs),
    ``mode`` 0 cruising or 1 manoeuvring, ``max_duration_s`` (s) the longest run.
    """

    kind: str
    from_lever_pct: float
    to_lever_pct: float
    max_duration_s: float
    mode: int = 0

    def __post_init__(self) -> None:
        """Reject what no run can do."""
        if self.kind not in MANOEUVRES:
            raise ValueError(f"unknown manoeuvre {self.kind!r}; expected one of {', '.join(MANOEUVRES)}")
        for name in ("from_lever_pct", "to_lever_pct"):
            if not -100.0 <= getattr(self, name) <= 100.0:
                raise ValueError(f"{name} must lie within -100 ... +100 %, got {getattr(self, name)}")
        if self.from_lever_pct == self.to_lever_pct:
            raise ValueError(f"a {self.kind} needs a lever movement: from and to are both {self.to_lever_pct:+g} %")
        if not self.max_duration_s > 0.0:
            raise ValueError(f"max_duration_s must be positive, got {self.max_duration_s}")
        if self.mode not in (0, 1):
            raise ValueError(f"mode must be 0 (cruising) or 1 (manoeuvring), got {self.mode}")


# Longest runs (s): the paper's ship reaches full speed in about 140 s (section 4.1) and a
# frigate stops from full speed in 1-3 min; these caps are several times that, so only a run
# that never settles meets them.
_SLAM_START_MAX_S = 900.0
_CRASH_STOP_MAX_S = 600.0


def slam_start(from_lever_pct: float = 0.0, max_duration_s: float = _SLAM_START_MAX_S, mode: int = 0) -> Manoeuvre:
    """Slam start (paper 3.1): lever thrown to +100 % from ``from_lever_pct`` (%, default zero thrust)."""
    return Manoeuvre(SLAM_START, from_lever_pct, 100.0, max_duration_s, mode)


def crash_stop(from_lever_pct: float = 100.0, max_duration_s: float = _CRASH_STOP_MAX_S, mode: int = 0) -> Manoeuvre:
    """Crash stop (paper 3.2): lever thrown to -100 % from ``from_lever_pct`` (%, default full ahead)."""
    return Manoeuvre(CRASH_STOP, from_lever_pct, -100.0, max_duration_s, mode)


def manoeuvre(kind: str, from_lever_pct: float | None = None, max_duration_s: float | None = None) -> Manoeuvre:
    """The manoeuvre ``kind`` ("slam-start" or "crash-stop") with its defaults where an argument is None."""
    make: dict[str, Callable[..., Manoeuvre]] = {SLAM_START: slam_start, CRASH_STOP: crash_stop}
    if kind not in make:
        raise ValueError(f"unknown manoeuvre {kind!r}; expected one of {', '.join(MANOEUVRES)}")
    kwargs: dict[str, float] = {}
    if from_lever_pct is not None:
        kwargs["from_lever_pct"] = from_lever_pct
    if max_duration_s is not None:
        kwargs["max_duration_s"] = max_duration_s
    return make[kind](**kwargs)


# ---------------------------------------------------------------------- end criteria


@dataclass(frozen=True)
class EndCriteria:
    """When a run ends (see the module docstring).

    ``window_s`` (s) and ``speed_tolerance_m_s`` (m/s): the slam start is steady when the
    ship speed has changed by less than the tolerance over the window, after the controller
    has settled. Near full speed the reference frigate closes the gap to its final speed with
    a time constant tau = m' / (dR/du - dT/du) of about 10 s (measured on its slam starts,
    9-10 s), so a change below 0.01 m/s over 10 s leaves a gap of about
    0.01 / (exp(window / tau) - 1) = 0.006 m/s, 0.04 % of the full speed: far inside the 5 %
    of the speed KPIs. A slower ship (larger tau) ends with a proportionally larger gap.
    """

    window_s: float = 10.0  # (s)
    speed_tolerance_m_s: float = 0.01  # (m/s)


class ManoeuvreEnd:
    """Stop criterion of a batch of manoeuvres, elementwise over the variants (``StopCriterion``).

    ``reason`` per variant: 0 still running, 1 its criterion held (steady or at rest),
    2 its ``max_duration_s`` passed.
    """

    def __init__(self, manoeuvres: Sequence[Manoeuvre], cycle_time: float, criteria: EndCriteria) -> None:
        """Criteria of ``manoeuvres`` evaluated every controller cycle of ``cycle_time`` (s)."""
        self.criteria = criteria
        self._crash = np.array([m.kind == CRASH_STOP for m in manoeuvres])
        self._max = np.array([m.max_duration_s for m in manoeuvres])
        self._window = max(round(criteria.window_s / cycle_time), 1)
        self._history = np.zeros((len(manoeuvres), self._window + 1))  # each variant's speeds of the last cycles
        self._settled = np.zeros(len(manoeuvres), dtype=np.int64)  # cycles the controller has been settled
        self._cycle = 0
        self.reason = np.full(len(manoeuvres), _END_RUNNING, dtype=np.int64)

    @property
    def crash(self) -> npt.NDArray[np.bool_]:
        """True (B,) where the variant is a crash stop (ends at rest), false for a slam start (ends steady)."""
        return self._crash.copy()

    @property
    def max_duration_s(self) -> npt.NDArray[np.float64]:
        """Each variant's longest run (s), (B,)."""
        return self._max.copy()

    @property
    def window(self) -> int:
        """Controller cycles over which a slam start's speed must hold still."""
        return self._window

    @property
    def speed_tolerance_m_s(self) -> float:
        """Largest speed change over the window of a steady ship (m/s)."""
        return self.criteria.speed_tolerance_m_s

    def update(
        self, time_s: float, lever_pct: npt.NDArray[np.float64], plant: P.PlantOutputs, controller: ShaftlineOutputs
    ) -> npt.NDArray[np.bool_]:
        """Advance one cycle at ``time_s`` (s); true where the variant's run has ended (``offline.compiled.end_step``)."""
        rows = np.stack(
            [np.asarray(getattr(controller, name), dtype=np.float64) for name in ShaftlineOutputs._fields], axis=1
        ).reshape(len(self.reason), -1)  # the controller's output rows, (B, OUT_SIZE)
        ended = np.zeros(len(self.reason), dtype=bool)
        tolerance = self.criteria.speed_tolerance_m_s
        for b in range(len(self.reason)):
            self._settled[b], reason = end_step(
                self._cycle, time_s, float(lever_pct[b]), float(plant.nu[b, 0]), rows[b], bool(self._crash[b]),
                float(self._max[b]), int(self._settled[b]), self._history[b], self._window, tolerance,
            )  # fmt: skip
            ended[b] = reason != _END_RUNNING
            if self.reason[b] == _END_RUNNING:
                self.reason[b] = reason
        self._cycle += 1
        return ended


# ------------------------------------------------------------------- steady states


def steady_point(
    params: Sequence[ShaftlineParams], lever_pct: npt.ArrayLike, mode: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Combinator point (n_c rev/s, phi_c P/D), shape (B, 1), of B controllers at lever (%) and mode, (B,)."""
    lever = np.broadcast_to(np.asarray(lever_pct, dtype=np.float64).reshape(-1), (len(params),))
    m = np.broadcast_to(np.asarray(mode, dtype=np.float64).reshape(-1), (len(params),))
    points = [combinator_lookup(float(x), float(x), float(k), p.combinator) for x, k, p in zip(lever, m, params)]
    return np.array([[n] for n, _ in points]), np.array([[phi] for _, phi in points])


@dataclass(frozen=True)
class References:
    """The maxima the paper's percentages refer to, per variant (B,).

    ``full_ahead_speed`` (m/s): steady ship speed at lever +100 %, from the thrust-resistance
    balance at the full-ahead combinator point (the equilibrium model-report integrates to);
    ``full_ahead_shaft_speed`` (rev/s) and ``design_pitch`` (P/D): the combinator at +100 %;
    ``engine_torque_limit`` QE_lim (N m), ``thrust_bearing_limit`` (N), ``length`` Lpp (m),
    ``engine_rated_speed`` (rev/s at the engine, the overspeed trip's reference).
    """

    full_ahead_speed: np.ndarray
    full_ahead_shaft_speed: np.ndarray
    design_pitch: np.ndarray
    engine_torque_limit: np.ndarray
    thrust_bearing_limit: np.ndarray
    length: np.ndarray
    engine_rated_speed: np.ndarray

    def limits(self, b: int) -> Limits:
        """The KPI limits of variant ``b``."""
        return Limits(
            engine_torque=float(self.engine_torque_limit[b]),
            thrust_bearing=float(self.thrust_bearing_limit[b]),
            length=float(self.length[b]),
        )


def _references(
    plants: Sequence[PlantConfig], automations: Sequence[AutomationConfig], params: Sequence[P.PlantParams],
    ctrl: Sequence[ShaftlineParams],
) -> References:
    """The maxima of every variant."""
    n_max, phi_max = steady_point(ctrl, np.full(len(plants), 100.0), np.zeros(len(plants)))
    return References(
        full_ahead_speed=np.array(
            [P.straight_running_balance((n[0], n[0]), (phi[0], phi[0]), p) for n, phi, p in zip(n_max, phi_max, params)]
        ),
        full_ahead_shaft_speed=n_max[:, 0],
        design_pitch=phi_max[:, 0],
        engine_torque_limit=np.array([a.limits.engine_torque_limit_nm for a in automations]),
        thrust_bearing_limit=np.array([a.limits.thrust_bearing_limit_n for a in automations]),
        length=np.array([p.hull.length_pp for p in plants]),
        engine_rated_speed=np.array([p.prime_mover.rated_speed for p in params]),
    )


def prepare(
    plants: Sequence[PlantConfig],
    automations: Sequence[AutomationConfig],
    manoeuvres: Sequence[Manoeuvre],
    criteria: EndCriteria = EndCriteria(),
) -> tuple[CoupledSystem, BridgeProgram, ManoeuvreEnd, References]:
    """Couple B variants (one plant, automation and manoeuvre each) in their starting steady states.

    Raises:
        CouplingError: the controller cycle is not a multiple of the plant step.
        ValueError: the lists differ in length or the variants do not share one step or cycle.
    """
    if not len(plants) == len(automations) == len(manoeuvres) > 0:
        raise ValueError("one plant, one automation and one manoeuvre per variant are needed")
    built = {id(c): P.plant_params(c) for c in {id(c): c for c in plants}.values()}  # a config the variants share, once
    params = [built[id(c)] for c in plants]
    shaftlines = [shaftline_params(a) for a in automations]
    start = np.array([m.from_lever_pct for m in manoeuvres])
    mode = np.array([m.mode for m in manoeuvres])
    n0, phi0 = steady_point(shaftlines, start, mode)
    states = [P.initial_state(p, float(n[0]), float(phi[0]), math.nan) for p, n, phi in zip(params, n0, phi0)]
    signal = np.array([[signal_for_speed(p.shaftline.gear_ratio * s.n[0], p.prime_mover.governor)] * 2 for p, s in zip(params, states)])
    controller = ShipController(shaftlines, start, mode, signal)
    system = CoupledSystem(controller, P.Plant(params, states))
    program = BridgeProgram.lever_step([m.to_lever_pct for m in manoeuvres], mode)
    end = ManoeuvreEnd(manoeuvres, controller.cycle_time, criteria)
    return system, program, end, _references(plants, automations, params, controller.params)


# ------------------------------------------------------------------------- results


@dataclass(frozen=True)
class ManoeuvreResult:
    """One variant's run: its manoeuvre, logic, time series (B = 1), KPIs and end.

    ``logic`` is "adaptive" or "standard" (the automation's switch); ``ended_by`` "steady"
    (slam start), "at rest" (crash stop), "duration" or "decided" (a caller's stop criterion);
    ``references`` the maxima (B = 1); ``trips`` the engines that tripped, in order;
    ``decision`` how the caller's stop criterion decided the variant, where the criterion
    names it (its ``decision(b)``, e.g. ``offline.tune.DecidedStop``), "" otherwise.
    """

    manoeuvre: Manoeuvre
    logic: str
    series: TimeSeries
    kpis: dict[str, float]
    ended_by: str
    references: References
    trips: tuple[EngineTrip, ...] = ()
    decision: str = ""


def _kpis(m: Manoeuvre, s: TimeSeries, refs: References) -> dict[str, float]:
    """The DESIGN.md KPIs of one variant's series (B = 1)."""
    p, limits = s.plant, refs.limits(0)
    u = p.nu[:, 0, 0]
    if m.kind == SLAM_START:
        return slam_start_kpis(
            s.time_s, u, p.engine_torque[:, 0], p.thrust[:, 0], p.governor_limit[:, 0], limits,
            float(refs.full_ahead_speed[0]),
        )
    return crash_stop_kpis(
        s.time_s, u, p.eta[:, 0, 0], p.engine_torque[:, 0], p.thrust[:, 0], p.shaft_speed[:, 0], limits,
        p.propeller_torque[:, 0],
    )


class _EitherEnd:
    """The manoeuvres' own end or a caller's stop criterion, whichever holds first, per variant."""

    def __init__(self, end: ManoeuvreEnd, extra: StopCriterion) -> None:
        """Both criteria are updated every cycle (the manoeuvres' end keeps a history)."""
        self.end, self.extra = end, extra
        self.decided = np.zeros(end.reason.shape, dtype=bool)  # stopped by ``extra`` first

    def update(
        self, time_s: float, lever_pct: npt.NDArray[np.float64], plant: P.PlantOutputs, controller: ShaftlineOutputs
    ) -> npt.NDArray[np.bool_]:
        """Advance both; true where either has held."""
        before = self.end.reason != _END_RUNNING
        own = self.end.update(time_s, lever_pct, plant, controller)
        extra = np.asarray(self.extra.update(time_s, lever_pct, plant, controller), dtype=bool)
        self.decided = self.decided | (extra & ~own & ~before & ~self.decided)
        return own | extra


def _one(refs: References, b: int) -> References:
    """The references of variant ``b`` alone."""
    pick = lambda a: a[b : b + 1].copy()
    return References(*(pick(getattr(refs, f)) for f in refs.__dataclass_fields__))


Keep = Callable[[int, ManoeuvreResult], Any]
"""What a batch keeps of variant b's result, called as ``keep(b, result)`` with b its index in the whole batch.

Called where the batch runs (in this process, or on a cluster's worker), as each part or chunk
ends: a Monte Carlo keeps its sampled ships' KPIs there, not their records. While it runs, the
result's series are views of the batch's record, not copied: it returns the result itself to
keep it whole (then copied out), or values that hold none of its arrays.
"""


def shifted(keep: Keep, first: int) -> Keep:
    """``keep`` for a part of a batch whose first variant is variant ``first`` of the whole."""
    return partial(_shifted, keep, first)


def _shifted(keep: Keep, first: int, b: int, result: ManoeuvreResult) -> Any:
    return keep(first + b, result)


def _ships_per_part(automations: Sequence[AutomationConfig], manoeuvres: Sequence[Manoeuvre], sample_interval_s: float | None) -> int:
    """How many ships' records fit in ``RECORD_BUDGET_BYTES`` (at least one)."""
    interval = sample_interval_s or min(a.cycle_time_s for a in automations)
    samples = max(m.max_duration_s for m in manoeuvres) / interval + 2
    per_ship = samples * (P.OUT_SIZE + CTRL_OUT_SIZE + 2) * 8  # float64 rows of plant, controller, lever and mode
    return max(int(RECORD_BUDGET_BYTES // per_ship), 1)


def _run_in_parts(
    part: int,
    plants: Sequence[PlantConfig],
    automations: Sequence[AutomationConfig],
    manoeuvres: Sequence[Manoeuvre],
    criteria: EndCriteria,
    sample_interval_s: float | None,
    progress: Callable[[float], None] | None,
    progress_every_s: float,
    keep: Keep | None,
) -> list[Any]:
    """``run_manoeuvres`` of ``part`` ships at a time, in order; progress over the whole as one run's."""
    starts = range(0, len(plants), part)
    duration = max(m.max_duration_s for m in manoeuvres)
    results: list[Any] = []
    for k, i in enumerate(starts):
        shown = None if progress is None else (lambda t, k=k: progress((k * duration + t) / len(starts)))
        results += run_manoeuvres(
            plants[i : i + part], automations[i : i + part], manoeuvres[i : i + part], criteria,
            sample_interval_s, shown, progress_every_s, keep=None if keep is None else shifted(keep, i),
        )  # fmt: skip
    return results


def run_manoeuvres(
    plants: Sequence[PlantConfig],
    automations: Sequence[AutomationConfig],
    manoeuvres: Sequence[Manoeuvre],
    criteria: EndCriteria = EndCriteria(),
    sample_interval_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    progress_every_s: float = 1.0,
    stop: Callable[[References], StopCriterion] | None = None,
    compiled: bool = True,
    keep: Keep | None = None,
) -> list[Any]:
    """Run B variants in one batch until each has ended; one result per variant, in order.

    Args:
        plants: plant section of each variant.
        automations: automation section of each variant (``adaptive`` selects the logic).
        manoeuvres: manoeuvre of each variant (they may differ).
        criteria: end criteria.
        sample_interval_s: recording interval (s); default one controller cycle.
        progress: called with the simulated time (s) every ``progress_every_s`` of it.
        progress_every_s: simulated time between two progress calls (s).
        stop: makes, from the variants' references, a further per-variant stop criterion; a
            variant it ends first is ``ended_by`` "decided", its record cut there.
        compiled: step through the compiled kernels (``offline.compiled``, the default, tens
            of times faster) or through the numpy reference models (``offline.coupling.run``);
            both give the same series to within rounding.
        keep: what to keep of each variant's result (``Keep``); None: the result whole.
    """
    part = _ships_per_part(automations, manoeuvres, sample_interval_s)
    if compiled and stop is None and part < len(plants):  # a caller's criterion may compare ships: one batch
        return _run_in_parts(part, plants, automations, manoeuvres, criteria, sample_interval_s, progress, progress_every_s, keep)
    system, program, end, refs = prepare(plants, automations, manoeuvres, criteria)
    duration = max(m.max_duration_s for m in manoeuvres)
    either = _EitherEnd(end, stop(refs)) if stop is not None else None
    if not compiled:
        series = run(system, program, duration, either or end, sample_interval_s, progress, progress_every_s)
    else:
        # The manoeuvres' own end is evaluated in the kernel; a caller's criterion in Python.
        series = run_compiled(
            system, program, duration, either, sample_interval_s, progress, progress_every_s,
            end=None if either is not None else end,
        )
    results = []
    for b, m in enumerate(manoeuvres):
        one, r = series.variant(b, copy=keep is None), _one(refs, b)
        reason = int(end.reason[b])
        ended_by = "duration" if reason != _END_CRITERION else ("at rest" if m.kind == CRASH_STOP else "steady")
        if either is not None and either.decided[b]:
            ended_by = "decided"
        logic = "adaptive" if automations[b].adaptive else "standard"
        trips = engine_trips(one.time_s, one.plant.tripped[:, 0], one.plant.engine_speed[:, 0], float(r.engine_rated_speed[0]))
        named = getattr(either.extra, "decision", None) if either is not None and ended_by == "decided" else None
        decision = str(named(b)) if callable(named) else ""
        result = ManoeuvreResult(m, logic, one, _kpis(m, one, r), ended_by, r, trips, decision)
        kept = result if keep is None else keep(b, result)
        results.append(replace(result, series=series.variant(b)) if keep is not None and kept is result else kept)
    return results

