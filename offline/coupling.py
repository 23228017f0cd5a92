"""Controller and plant of B ships stepped together in one process, each at its own cycle time.

Timing, with controller cycle T and plant step dt, T = m dt for an integer m::

    t_k = k T        y_k = measure(x(t_k))                   the controller samples the plant at its cycle start
                     c_k = controller.step(T, L(t_k), y_k)    the commands of cycle k
    [t_k, t_k + T)   x <- plant.step(dt, x, c_k), m times     commands held between cycles (zero-order hold)

The controller's computation takes no simulated time: a sample at t_k acts from t_k on. This
is the offline reference (ours); the real-time bench adds its exchange delays on top, and the
two must agree up to them (DESIGN.md). Everything here is pure and stepped: no clock, no
files; ``run`` records the time series into preallocated chunks of numpy arrays and reports
progress through a callback, so the caller owns the console and the files.

Every array carries the batch dimension B (docs/models.md): B variants run in one pass, with
no Python loop over them; variants that have met their end criterion keep being stepped
(their rows are simply cut at their end when read back), so one batch can hold different
manoeuvres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import numpy as np
import numpy.typing as npt

from client_plant import plant as P
from server_controller.shaftline import ShaftlineOutputs, ShaftMeasurements

__all__ = [
    "BridgeProgram",
    "Controller",
    "CoupledSystem",
    "CouplingError",
    "CycleSchedule",
    "Recorder",
    "RunTiming",
    "StopCriterion",
    "TimeSeries",
    "measure",
    "run",
    "steps_per_interval",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_CHUNK_SAMPLES = 1024  # samples per recording chunk: about 36 channels x 2 sides x 8 B = 0.6 MB per variant
_RATIO_TOLERANCE = 1e-9  # relative slack on T / dt, which is a ratio of two decimal floats


class CouplingError(ValueError):
    """Cycle times that cannot be coupled (the controller's period not a multiple of the plant step)."""


class Controller(Protocol):
    """What the coupling needs of a controller: its cycle time and one cycle step (``ShipController``)."""

    @property
    def cycle_time(self) -> float:
        """Controller cycle time T (s)."""
        ...

    def step(self, dt: float, lever_pct: npt.ArrayLike, mode: npt.ArrayLike, meas: ShaftMeasurements) -> Any:
        """Advance one cycle; the result has ``engine_signal`` and ``pitch_command``, (B, 2)."""
        ...


class StopCriterion(Protocol):
    """Per-variant end of a run, evaluated at each controller cycle start on the sampled signals."""

    def update(self, time_s: float, lever_pct: FloatArray, plant: P.PlantOutputs, controller: Any) -> BoolArray:
        """Advance with cycle ``time_s`` (s); true (B,) where the variant has reached its end."""
        ...


def steps_per_interval(interval_s: float, step_s: float, what: str = "interval") -> int:
    """The integer m with interval = m step.

    Raises:
        CouplingError: the interval is not a positive integer multiple of the step.
    """
    ratio = interval_s / step_s
    m = round(ratio)
    if m < 1 or abs(ratio - m) > _RATIO_TOLERANCE * max(ratio, 1.0):
        raise CouplingError(
            f"{what} {interval_s:g} s is not an integer multiple of the plant step {step_s:g} s"
        )
    return int(m)


def measure(plant: P.Plant) -> ShaftMeasurements:
    """What the automation reads from the plant now: n, pitch, QE, QS, engine speed, (B, 2).

    The same numbers ``client_plant.plant.plant_step`` reports as the outputs at the start of a
    step (``client_plant.plant.measure_row``), so that the controller can sample the plant
    before choosing the commands it holds over the cycle.
    """
    rows = plant.measure()
    return ShaftMeasurements(*(rows[:, 2 * j : 2 * j + 2] for j in range(5)))


@dataclass(frozen=True)
class BridgeProgram:
    """Piecewise-constant bridge orders of B ships: column k holds from ``times_s[k]`` on.

    Before ``times_s[0]`` the first column holds. ``lever_pct`` (%, -100 ... +100) and
    ``rudder_rad`` (helm order, rad, positive to starboard) have shape (B, K); ``mode``
    (0 cruising, 1 manoeuvring) shape (B,).
    """

    times_s: FloatArray
    lever_pct: FloatArray
    mode: FloatArray
    rudder_rad: FloatArray

    @classmethod
    def lever_step(cls, lever_pct: npt.ArrayLike, mode: npt.ArrayLike = 0, at_s: float = 0.0) -> BridgeProgram:
        """A lever moved to ``lever_pct`` ((B,), %) at ``at_s`` (s) and held there, helm amidships."""
        lever = np.atleast_1d(np.asarray(lever_pct, dtype=np.float64))[:, None]
        batch = lever.shape[0]
        return cls(
            times_s=np.array([at_s]),
            lever_pct=lever,
            mode=np.broadcast_to(np.asarray(mode, dtype=np.float64), (batch,)).copy(),
            rudder_rad=np.zeros((batch, 1)),
        )

    def column(self, time_s: float) -> int:
        """Index k of the orders in force at ``time_s`` (s)."""
        return max(int(np.searchsorted(self.times_s, time_s + 1e-12, side="right")) - 1, 0)


@dataclass(frozen=True)
class CycleSchedule:
    """When each controller cycle of a run happened, counted in plant steps: what ``replay`` reproduces.

    Cycle k measured the plant at the start of step ``sample_step[k]`` (the outputs at the start
    of that step) with the lever at ``lever_pct[k]`` (%), and its commands were held from step
    ``apply_step[k]`` on. The offline coupling's own schedule is ``sample_step = apply_step =
    k m``; a real-time run's is what its logs say: cycles late or early against the plant,
    commands taking effect a step or more after their sample, a cycle skipped.
    """

    sample_step: npt.NDArray[np.int64]
    apply_step: npt.NDArray[np.int64]
    lever_pct: FloatArray
    # The other bridge orders, per cycle where given (None: ``replay``'s arguments hold throughout):
    mode: FloatArray | None = None  # propulsion mode (0 cruising, 1 manoeuvring)
    rudder_rad: FloatArray | None = None  # helm order (rad), held with the cycle's commands
    # (cycle index, ShipController.set_tuning arguments): operator tuning taken before that cycle steps
    tuning: tuple[tuple[int, dict[str, float | bool]], ...] = ()

    def __post_init__(self) -> None:
        """Refuse a schedule that is not causal and in order.

        Raises:
            CouplingError: arrays of different lengths, a step before 0, steps going back, or
                commands applied before their sample.
        """
        k = len(self.sample_step)
        lengths = [len(a) for a in (self.apply_step, self.lever_pct, self.mode, self.rudder_rad) if a is not None]
        if any(n != k for n in lengths):
            raise CouplingError("a cycle schedule needs one sample step, apply step and lever per cycle (and mode and helm where given)")
        if k and (self.sample_step[0] < 0 or np.any(np.diff(self.sample_step) < 0) or np.any(np.diff(self.apply_step) < 0)):
            raise CouplingError("the cycles of a schedule must be in order, from step 0 on")
        if np.any(self.apply_step < self.sample_step):
            raise CouplingError("a cycle's commands cannot act before its sample")

    @classmethod
    def regular(cls, cycles: int, substeps: int, lever_pct: npt.ArrayLike) -> CycleSchedule:
        """The offline coupling's schedule: cycle k samples and commands at step k m (``lever_pct`` (%) per cycle)."""
        steps = np.arange(cycles, dtype=np.int64) * substeps
        return cls(steps, steps.copy(), np.broadcast_to(np.asarray(lever_pct, dtype=np.float64), (cycles,)).copy())


class CoupledSystem:
    """The controller and the plant of B ships, advanced one controller cycle at a time.

    ``cycle`` samples the plant (``measure``), steps the controller once with the bridge
    orders, then steps the plant m = T / dt times with the commands held. Both keep their own
    states (the plant's ship list, the controller's).
    """

    def __init__(self, controller: Controller, plant: P.Plant) -> None:
        """Couple ``controller`` (cycle T) with ``plant`` (step dt) in the plant's present state.

        Raises:
            CouplingError: T is not an integer multiple of dt.
        """
        self.controller = controller
        self.plant = plant
        self.substeps = steps_per_interval(controller.cycle_time, plant.step_size, "controller cycle time")
        self._steps = 0

    @property
    def states(self) -> tuple[P.PlantState, ...]:
        """Each ship's plant state now."""
        return self.plant.states

    @property
    def plant_steps(self) -> int:
        """Plant steps taken since the start (time = plant_steps * dt)."""
        return self._steps

    @property
    def time(self) -> float:
        """Simulated time since the start (s), counted in plant steps so it does not drift."""
        return self._steps * self.plant.step_size

    def cycle(
        self, lever_pct: npt.ArrayLike, mode: npt.ArrayLike, rudder_rad: npt.ArrayLike
    ) -> tuple[Any, tuple[P.PlantOutputs, ...]]:
        """One controller cycle: sample, command, m plant steps.

        Args:
            lever_pct: bridge lever (%), (B,).
            mode: propulsion mode (0 cruising, 1 manoeuvring), (B,).
            rudder_rad: helm order (rad), (B,).

        Returns:
            The controller's outputs of this cycle and the plant's outputs at the start of each
            of its m steps (the first one is the sample the controller read).
        """
        ctrl = self.controller.step(self.controller.cycle_time, lever_pct, mode, measure(self.plant))
        commands = _held(ctrl, rudder_rad)
        outs = tuple(self.plant.step(commands) for _ in range(self.substeps))
        self._steps += self.substeps
        return ctrl, outs

    def replay(
        self, schedule: CycleSchedule, steps: int, commands: P.PlantInputs, mode: npt.ArrayLike = 0.0
    ) -> list[P.PlantOutputs]:
        """Step the plant ``steps`` times, the controller cycling as ``schedule`` says; the outputs of each step.

        ``commands`` are held until the first cycle's take effect (a plant before its first
        command). The same functions in the same order as ``cycle``: on the regular schedule
        the two give the same numbers. The plant state and the step count advance.
        """
        return self.replay_recorded(schedule, steps, commands, mode)[0]

    def replay_recorded(
        self, schedule: CycleSchedule, steps: int, commands: P.PlantInputs, mode: npt.ArrayLike = 0.0
    ) -> tuple[list[P.PlantOutputs], list[Any]]:
        """``replay``, and the controller's outputs of each cycle run, in the schedule's order.

        The schedule's mode and helm orders, where it has them, replace ``mode`` and the helm of
        ``commands`` cycle by cycle; its tuning is taken before the cycle it names steps
        (``ShipController.set_tuning``), as the tag server takes an operator's write between cycles.
        """
        controller, plant = self.controller, self.plant
        tuning = dict(schedule.tuning)
        pending: list[tuple[int, P.PlantInputs]] = []
        outs: list[P.PlantOutputs] = []
        cycles: list[Any] = []
        k = 0
        for j in range(self._steps, self._steps + steps):
            while k < len(schedule.sample_step) and schedule.sample_step[k] <= j:
                if schedule.sample_step[k] < j:
                    raise CouplingError(f"cycle {k} samples step {schedule.sample_step[k]}, before the replay's step {j}")
                if k in tuning:
                    controller.set_tuning(**tuning[k])  # type: ignore[attr-defined]  # a ShipController
                lever = np.full(plant.batch, schedule.lever_pct[k])
                mode_k = mode if schedule.mode is None else np.full(plant.batch, schedule.mode[k])
                rudder = commands.rudder_order if schedule.rudder_rad is None else np.full(plant.batch, schedule.rudder_rad[k])
                ctrl = controller.step(controller.cycle_time, lever, mode_k, measure(plant))
                cycles.append(ctrl)
                pending.append((int(schedule.apply_step[k]), _held(ctrl, rudder)))
                k += 1
            while pending and pending[0][0] <= j:
                commands = pending.pop(0)[1]
            outs.append(plant.step(commands))
        self._steps += steps
        return outs, cycles


def _held(ctrl: Any, rudder_rad: FloatArray) -> P.PlantInputs:
    """The plant's inputs a cycle's outputs command, the helm order beside them."""
    return P.PlantInputs(
        engine_signal=np.asarray(ctrl.engine_signal, dtype=np.float64),
        pitch_command=np.asarray(ctrl.pitch_command, dtype=np.float64),
        rudder_order=np.asarray(rudder_rad, dtype=np.float64),
    )


D = TypeVar("D", P.PlantOutputs, ShaftlineOutputs)


def _rows(obj: D, upto: int, b: int, copy: bool = True) -> D:
    """The first ``upto`` samples of variant ``b`` of every field of ``obj``, (upto, 1, ...), copied (views with ``copy`` false)."""
    return type(obj)(**{name: _cut(getattr(obj, name)[:upto, b : b + 1], copy) for name in _names(obj)})


def _cut(rows: np.ndarray, copy: bool) -> np.ndarray:
    return rows.copy() if copy else rows


@dataclass(frozen=True)
class TimeSeries:
    """A recorded run of B variants: each field with a leading time axis (N, B, ...).

    ``plant`` and ``controller`` are the plant's and controller's output NamedTuples whose
    fields carry the time axis in front; ``lever_pct`` (%), ``mode`` (N, B). A variant's record
    ends at ``end_index`` (inclusive): where its stop criterion first held (``stopped``; a
    criterion may include a time limit of its own) or, if it never did, at the run's end.
    """

    time_s: FloatArray
    lever_pct: FloatArray
    mode: FloatArray
    plant: P.PlantOutputs
    controller: ShaftlineOutputs
    end_index: npt.NDArray[np.int64]
    stopped: BoolArray

    @property
    def batch(self) -> int:
        """Number of variants B."""
        return int(self.lever_pct.shape[1])

    def variant(self, b: int, copy: bool = True) -> TimeSeries:
        """Variant ``b`` alone (B = 1), cut at its end: arrays of its own, so that the batch's record can go.

        With ``copy`` false, views of the batch's record: for a look at the run that keeps none of it.
        """
        upto = int(self.end_index[b]) + 1
        return TimeSeries(
            time_s=_cut(self.time_s[:upto], copy),
            lever_pct=_cut(self.lever_pct[:upto, b : b + 1], copy),
            mode=_cut(self.mode[:upto, b : b + 1], copy),
            plant=_rows(self.plant, upto, b, copy),
            controller=_rows(self.controller, upto, b, copy),
            end_index=np.array([upto - 1]),
            stopped=self.stopped[b : b + 1].copy(),
        )


class Recorder:
    """Samples written into preallocated chunks of ``_CHUNK_SAMPLES`` rows, joined once at the end."""

    def __init__(self) -> None:
        self._chunks: list[dict[str, np.ndarray]] = []
        self._fill = _CHUNK_SAMPLES
        self.samples = 0

    def append(self, values: dict[str, np.ndarray]) -> None:
        """Write one sample (each value one array, any shape)."""
        if self._fill == _CHUNK_SAMPLES:
            self._chunks.append(
                {k: np.empty((_CHUNK_SAMPLES,) + np.shape(v), dtype=np.asarray(v).dtype) for k, v in values.items()}
            )
            self._fill = 0
        chunk = self._chunks[-1]
        for k, v in values.items():
            chunk[k][self._fill] = v
        self._fill += 1
        self.samples += 1

    def joined(self) -> dict[str, np.ndarray]:
        """Every channel as one array (N, ...)."""
        if not self._chunks:
            raise ValueError("nothing was recorded")
        parts = self._chunks[:-1] + [{k: v[: self._fill] for k, v in self._chunks[-1].items()}]
        return {k: np.concatenate([c[k] for c in parts]) for k in parts[0]}


def _names(obj: Any) -> tuple[str, ...]:
    """The field names of an output NamedTuple, class or instance."""
    return tuple(obj._fields)


def _flatten(prefix: str, obj: Any) -> dict[str, np.ndarray]:
    """The fields of a NamedTuple of arrays as ``prefix.name`` entries."""
    return {f"{prefix}.{name}": getattr(obj, name) for name in _names(obj)}


def _rebuild(cls: type[D], prefix: str, data: dict[str, np.ndarray]) -> D:
    """A dataclass of ``cls`` from the ``prefix.name`` entries of ``data``."""
    return cls(**{name: data[f"{prefix}.{name}"] for name in _names(cls)})


def _sample(time_s: float, lever: np.ndarray, mode: np.ndarray, plant: P.PlantOutputs, ctrl: Any) -> dict[str, Any]:
    """One recorded sample: time, bridge orders, and every plant and controller output."""
    orders = {"time": np.float64(time_s), "lever": lever, "mode": mode}
    return orders | _flatten("plant", plant) | _flatten("controller", ctrl)


@dataclass(frozen=True)
class RunTiming:
    """A run's cycle arithmetic: one place for ``run`` and the compiled run (``offline.compiled``)."""

    dt: float  # plant step (s)
    dt_c: float  # controller cycle (s)
    m: int  # plant steps per cycle
    every: int  # plant steps per sample
    cycles: int  # last cycle index
    report_every: int  # cycles between progress calls
    start: int  # plant steps taken before the run

    @classmethod
    def of(cls, system: CoupledSystem, duration_s: float, sample_interval_s: float | None, progress_every_s: float) -> RunTiming:
        """The timing of a run of ``system`` (``run``'s arguments).

        Raises:
            CouplingError: the sample interval is not a multiple of the plant step.
        """
        dt, m = system.plant.step_size, system.substeps
        return cls(
            dt=dt,
            dt_c=system.controller.cycle_time,
            m=m,
            every=steps_per_interval(sample_interval_s, dt, "sample interval") if sample_interval_s else m,
            cycles=max(math.floor(duration_s / (m * dt) + 1e-9), 0),
            report_every=max(round(progress_every_s / (m * dt)), 1),
            start=system.plant_steps,
        )


def run(
    system: CoupledSystem,
    program: BridgeProgram,
    duration_s: float,
    stop: StopCriterion | None = None,
    sample_interval_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    progress_every_s: float = 5.0,
) -> TimeSeries:
    """Run the coupled system until every variant has stopped or ``duration_s`` has passed.

    Args:
        system: the coupled controller and plant, in its starting state (time 0).
        program: the bridge orders over time.
        duration_s: longest simulated time (s); the last sample is at or before it.
        stop: per-variant end criterion (none: run the whole duration).
        sample_interval_s: recording interval (s), an integer multiple of the plant step;
            default one controller cycle.
        progress: called with the simulated time (s) every ``progress_every_s`` of it.
        progress_every_s: simulated time between two progress calls (s).

    Returns:
        The recorded time series of all variants.
    """
    tm = RunTiming.of(system, duration_s, sample_interval_s, progress_every_s)
    dt, m, every, cycles, report_every = tm.dt, tm.m, tm.every, tm.cycles, tm.report_every
    batch = program.lever_pct.shape[0]
    done = np.zeros(batch, dtype=bool)
    end_index = np.zeros(batch, dtype=np.int64)
    rec = Recorder()
    for k in range(cycles + 1):
        t = system.time
        col = program.column(t)
        lever, mode = program.lever_pct[:, col], program.mode
        first = system.plant_steps
        ctrl, outs = system.cycle(lever, mode, program.rudder_rad[:, col])
        if first % every == 0:
            rec.append(_sample(first * dt, lever, mode, outs[0], ctrl))
        if stop is not None:
            # A variant ends at the last sample taken at or before this cycle start.
            newly = stop.update(t, lever, outs[0], ctrl) & ~done
            end_index = np.where(newly, rec.samples - 1, end_index)
            done = done | newly
        if k == cycles or np.all(done):
            break
        for j in range(1, m):
            if (first + j) % every == 0:
                rec.append(_sample((first + j) * dt, lever, mode, outs[j], ctrl))
        if progress is not None and k % report_every == 0:
            progress(t)
    data = rec.joined()
    end_index = np.where(done, end_index, rec.samples - 1)
    return TimeSeries(
        time_s=data["time"],
        lever_pct=data["lever"],
        mode=data["mode"],
        plant=_rebuild(P.PlantOutputs, "plant", data),
        controller=_rebuild(ShaftlineOutputs, "controller", data),
        end_index=end_index,
        stopped=done,
    )

