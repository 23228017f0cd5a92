"""The coupled run of ``offline.coupling`` through the compiled plant and controller kernels.

``run_compiled`` takes the same ``CoupledSystem`` and gives the same samples as
``offline.coupling.run``, cycle for cycle, recorded ship by ship (``ShipRecords``): the
controller samples the plant at its cycle start (``measure_row``), steps once
(``ship_step_row``), then the plant steps m = T / dt times with the commands held
(``plant_steps``), each ship on its own through a chunk of cycles (``prange`` over the ships
once the batch is large enough to pay for the threads).
The plant's and the controller's own step functions do the work (``client_plant.plant``,
``server_controller.ship_controller``), the same the real-time plant and the tag server call;
this driver adds the loop over cycles and ships, the recording and the end criterion, compiled
as ``runtime.jit`` compiles every kernel.

What stays in Python is what a caller may change: the bridge program, the stop criteria
(evaluated every cycle on the sampled outputs, as ``run`` does), the recording and the
progress callback. At the end the plant and controller states are written back into the
``CoupledSystem``, so it can go on with the reference step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from client_plant import plant as P
from offline.coupling import BridgeProgram, CoupledSystem, RunTiming, StopCriterion, TimeSeries
from runtime.jit import borrowing_kernel, dynamic_schedule, inline_kernel, kernel, parallel_kernel, prange
from runtime.kernel_cache import refresh_kernel_caches
from runtime.pages import fresh_rows
from server_controller import ship_controller as ctrl
from server_controller.adaptive import LOGIC_STANDARD
from server_controller.ship_controller import OUT_SIZE, ShipController, output_field, outputs_of, ship_step_row

__all__ = ["CHUNK_CYCLES", "KERNEL_MODULES", "PARALLEL_FROM_BATCH", "KernelEnd", "ShipRecords", "end_step", "run_compiled"]

PARALLEL_FROM_BATCH = 8
"""Smallest batch stepped on several threads: below it, starting the threads costs more than they save."""

CHUNK_CYCLES = 100
"""Controller cycles each ship runs on its own between two returns to Python (progress, load balance)."""


KERNEL_MODULES = (*P.KERNEL_MODULES, *ctrl.KERNEL_MODULES, "offline.compiled")
"""The modules of the offline run's numba-cached code: both sides' kernels and this driver."""

refresh_kernel_caches(KERNEL_MODULES)  # before any kernel is loaded from numba's cache: the first call loads it

_ENGINE_SIGNAL, _PITCH_COMMAND, _LEVER_SPEED_RAMPED, _LEVER_PITCH_RAMPED, _LOGIC = (
    2 * ctrl.OUTPUT_FIELDS.index(name)  # the port slot of each in an output row; starboard's follows
    for name in ("engine_signal", "pitch_command", "lever_speed_ramped", "lever_pitch_ramped", "logic")
)
_LOGIC_STANDARD = float(LOGIC_STANDARD)  # as the output row holds it
_U = P.output_offset("nu")  # surge speed u (m/s) in a plant output row
_PLANT_OUT, _MEAS = P.OUT_SIZE, P.MEAS_SIZE  # floats of a plant output row and of a measurement row
_END_REACHED, _END_TIMED_OUT = 1, 2  # the end reasons: ended, timed out (0: running)


@inline_kernel
def _record_sample(i: int, plant_rows: np.ndarray, j: int, ctrl_row: np.ndarray, rec_plant: np.ndarray,
                   rec_ctrl: np.ndarray) -> None:
    """Sample ``i`` of one ship: plant output row ``j`` of the cycle and the controller's row, into the ship's records (N, ...)."""
    for q in range(plant_rows.shape[1]):
        rec_plant[i, q] = plant_rows[j, q]
    for q in range(ctrl_row.shape[0]):
        rec_ctrl[i, q] = ctrl_row[q]


@inline_kernel
def end_step(
    cycle: int, time_s: float, lever: float, u: float, row: np.ndarray, crash: bool, max_duration_s: float,
    settled: int, history: np.ndarray, window: int, tolerance: float,
) -> tuple[int, int]:  # fmt: skip
    """One controller cycle of a manoeuvre's end criterion (``offline.manoeuvres``' module doc): (settled, reason).

    A crash stop has ended when the ship's surge speed ``u`` (m/s) is at or below zero; a slam
    start when the controller has been settled (both ramps at the ``lever``, the standard logic
    in force: ``row`` is the cycle's controller output row) for more than ``window`` cycles and
    ``u`` has moved by less than ``tolerance`` (m/s) over them. ``settled`` counts the settled
    cycles so far, ``history`` (window + 1) keeps the speeds of the last cycles (updated in
    place); ``reason`` 0 running, 1 ended, 2 its ``max_duration_s`` passed at ``time_s`` (s).
    """
    steady_now = True
    for i in range(2):
        steady_now = steady_now and (
            row[_LEVER_SPEED_RAMPED + i] == lever and row[_LEVER_PITCH_RAMPED + i] == lever
            and row[_LOGIC + i] == _LOGIC_STANDARD
        )  # fmt: skip
    settled = settled + 1 if steady_now else 0
    slots = window + 1
    history[cycle % slots] = u
    earlier = history[(cycle - window) % slots]
    reached = u <= 0.0 if crash else (settled > window and abs(u - earlier) < tolerance)
    if reached:
        return settled, _END_REACHED
    if time_s >= max_duration_s - 1e-9:
        return settled, _END_TIMED_OUT
    return settled, 0


@kernel
def _ship_run(
    b: int, k0: int, k1: int, start: int, base: int, m: int, every: int, cycles: int, dt_c: float, dt: float,
    cols: np.ndarray, lever: np.ndarray, mode: np.ndarray, rudder: np.ndarray,
    xp: Any, xc: Any, pp: Any, pc: Any,
    ctrl_out: np.ndarray, rec_plant: np.ndarray, rec_ctrl: np.ndarray,
    use_end: bool, end: np.ndarray, settled: np.ndarray, history: np.ndarray, window: int, tolerance: float,
    reason: np.ndarray, last_cycle: np.ndarray, sample: np.ndarray,
) -> None:
    """Cycles k0 ... k1 - 1 of ship ``b``, as ``offline.coupling.run`` takes them, up to the ship's end.

    Plant step s (counted from the system's start) is sample (s - base) / every where every divides
    it; ``ctrl_out[b]`` holds the ship's controller row of the last cycle; ``last_cycle[b]`` is set to the
    cycle in which the ship's run ended (its criterion held, or the last cycle), -1 while it runs;
    ``sample[b]`` is left holding the plant's output row at the start of the chunk's last cycle.
    """
    if last_cycle[b] >= 0:
        return
    # The ship's states and parameters taken out of their lists once for the chunk, put back at its end.
    plant, ctrl, plant_params, ctrl_params = xp[b], xc[b], pp[b], pc[b]
    # This ship's rows of the shared arrays, taken once: a view made every cycle would count
    # references on the whole array's, which the threads stepping the other ships count on too.
    history_b, rec_plant_b, rec_ctrl_b = history[b], rec_plant[b], rec_ctrl[b]
    lever_b, rudder_b, mode_b = lever[b], rudder[b], mode[b]
    # The scratch of the measurement and of the cycle's m plant rows; the cycle's call borrows its
    # arrays (no reference counting), so it writes the controller's row in place.
    plant_out, meas_b, ctrl_b = np.zeros((m, _PLANT_OUT)), np.zeros(_MEAS), ctrl_out[b]
    crash, longest = end[b, 0] > 0.5, end[b, 1]
    for k in range(k0, k1):
        first = start + k * m
        col = cols[k]
        plant, ctrl = _ship_cycle_rows(dt_c, dt, lever_b[col], mode_b, rudder_b[col], plant, ctrl, plant_params,
                                       ctrl_params, meas_b, ctrl_b, plant_out)  # fmt: skip
        if first % every == 0:
            _record_sample((first - base) // every, plant_out, 0, ctrl_b, rec_plant_b, rec_ctrl_b)
        if use_end:
            settled[b], r = end_step(k, first * dt, lever_b[col], plant_out[0, _U], ctrl_b, crash, longest,
                                     settled[b], history_b, window, tolerance)  # fmt: skip
            if r != 0:
                reason[b] = r
                last_cycle[b] = k
                break
        if k == cycles:
            last_cycle[b] = k
            break
        for j in range(1, m):
            if (first + j) % every == 0:
                _record_sample((first + j - base) // every, plant_out, j, ctrl_b, rec_plant_b, rec_ctrl_b)
    xp[b], xc[b] = plant, ctrl
    for q in range(plant_out.shape[1]):  # the last cycle's first plant row: what a criterion in Python reads
        sample[b, q] = plant_out[0, q]


@borrowing_kernel
def _ship_cycle_rows(
    dt_c: float, dt: float, lever: float, mode: float, rudder: float, plant: P.PlantState, ctrl: Any,
    plant_params: P.PlantParams, ctrl_params: Any, meas: np.ndarray, ctrl_row: np.ndarray, plant_out: np.ndarray,
) -> tuple[P.PlantState, Any]:  # fmt: skip
    """One controller cycle of one ship with its orders given: sample, command, m plant steps, their m output rows in ``plant_out``."""
    loads = P.propeller_loads(plant, plant_params)
    P.measure_loaded(plant, plant_params, loads, meas)
    ctrl = ship_step_row(dt_c, ctrl, lever, mode, meas, ctrl_params, ctrl_row)
    c = ctrl_row
    inputs = P.PlantInputs((c[_ENGINE_SIGNAL], c[_ENGINE_SIGNAL + 1]), (c[_PITCH_COMMAND], c[_PITCH_COMMAND + 1]), rudder)
    # The first step starts from the sampled state: its propeller loads are the sample's.
    plant = P.plant_steps(dt, plant, inputs, plant_params, loads, plant_out)
    return plant, ctrl


@parallel_kernel
def _run_ships(
    k0: int, k1: int, start: int, base: int, m: int, every: int, cycles: int, dt_c: float, dt: float,
    cols: np.ndarray, lever: np.ndarray, mode: np.ndarray, rudder: np.ndarray,
    xp: Any, xc: Any, pp: Any, pc: Any,
    ctrl_out: np.ndarray, rec_plant: np.ndarray, rec_ctrl: np.ndarray,
    use_end: bool, end: np.ndarray, settled: np.ndarray, history: np.ndarray, window: int, tolerance: float,
    reason: np.ndarray, last_cycle: np.ndarray, sample: np.ndarray, order: np.ndarray,
) -> None:
    """Cycles k0 ... k1 - 1 of the ships ``order`` lists, each on its own through them (``_ship_run``), shared among threads."""
    for j in prange(order.shape[0]):
        b = order[j]
        _ship_run(b, k0, k1, start, base, m, every, cycles, dt_c, dt, cols, lever, mode, rudder, xp, xc, pp, pc,
                  ctrl_out, rec_plant, rec_ctrl, use_end, end, settled, history, window, tolerance,
                  reason, last_cycle, sample)


class KernelEnd(Protocol):
    """The manoeuvres' end criterion as the kernel evaluates it (``offline.manoeuvres.ManoeuvreEnd``).

    Its properties are ``ManoeuvreEnd``'s, which documents them. After the run, ``reason`` holds
    per variant 0 (ran to the end of the duration), 1 (its criterion held) or 2 (its own longest
    duration passed).
    """

    reason: np.ndarray

    @property
    def crash(self) -> np.ndarray: ...

    @property
    def max_duration_s(self) -> np.ndarray: ...

    @property
    def window(self) -> int: ...

    @property
    def speed_tolerance_m_s(self) -> float: ...


class _Sampled:
    """A sample's outputs read field by field off the kernel's rows, as a stop criterion asks for them.

    Stands in for ``PlantOutputs`` or ``ShaftlineOutputs`` (same attribute names, same arrays):
    a criterion reads a few fields a cycle, so the rest is never unpacked.
    """

    def __init__(self, rows: np.ndarray, field: Callable[[np.ndarray, str], np.ndarray]) -> None:
        self._rows, self._field = rows, field

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self._field(self._rows, name)
        except KeyError:
            raise AttributeError(name) from None


def run_compiled(
    system: CoupledSystem,
    program: BridgeProgram,
    duration_s: float,
    stop: StopCriterion | None = None,
    sample_interval_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    progress_every_s: float = 5.0,
    end: KernelEnd | None = None,
) -> ShipRecords:
    """``offline.coupling.run`` through the kernels: same arguments, same samples (``batch()`` is ``run``'s series), same end.

    Args:
        system, program, duration_s, sample_interval_s, progress, progress_every_s: as ``run``.
        stop: a stop criterion in Python, evaluated every cycle on the sampled outputs: the
            ships then run one cycle at a time.
        end: or the manoeuvres' own criterion, evaluated in the kernel: the ships then run
            ``CHUNK_CYCLES`` cycles at a time; its ``reason`` is set at the end.

    A variant whose criterion has held is not stepped any further (``run`` steps it on; its
    rows after the end are cut either way), so the state left in ``system`` for it is the one
    at the end of the cycle in which it ended.

    Raises:
        TypeError: the system's controller is not a ``ShipController``.
        ValueError: both ``stop`` and ``end`` are given.
    """
    if not isinstance(system.controller, ShipController):  # one the kernel mirrors, refused before anything runs
        raise TypeError(f"the compiled run needs a ShipController, got {type(system.controller).__name__}")
    tm = RunTiming.of(system, duration_s, sample_interval_s, progress_every_s)
    if stop is not None and end is not None:
        raise ValueError("give either stop (evaluated in Python) or end (evaluated in the kernel), not both")
    batch = program.lever_pct.shape[0]
    # Each side's own lists of states (stepped in place) and parameters, one entry per ship.
    xc, pc = system.controller.kernel_data
    xp, pp = system.plant.kernel_data
    ctrl_out = np.zeros((batch, OUT_SIZE))
    cycle_steps = tm.start + np.arange(tm.cycles + 1) * tm.m
    cols = np.maximum(np.searchsorted(program.times_s, cycle_steps * tm.dt + 1e-12, side="right") - 1, 0)
    base = -(-tm.start // tm.every) * tm.every  # the first sampled plant step
    samples = max((int(cycle_steps[-1]) - base) // tm.every + 1, 0)
    # Ship by ship: each ship writes, and its KPIs later read, a contiguous block of its own.
    rec_plant = fresh_rows((batch, samples, P.OUT_SIZE))  # ordinary pages: fresh huge ones cost the first batches most
    rec_ctrl = fresh_rows((batch, samples, OUT_SIZE))
    sample = np.zeros((batch, P.OUT_SIZE))
    es = _EndState.of(end, batch)
    last_cycle = np.full(batch, -1, dtype=np.int64)
    decided = np.zeros(batch, dtype=bool)
    plant_sample, ctrl_sample = _Sampled(sample, P.output_field), _Sampled(ctrl_out, output_field)
    chunk = 1 if stop is not None else min(CHUNK_CYCLES, tm.report_every) if progress is not None else CHUNK_CYCLES
    for k0 in range(0, tm.cycles + 1, chunk):
        k1 = min(k0 + chunk, tm.cycles + 1)
        # Only the ships still running, so that the threads share what is left evenly.
        order = np.flatnonzero(last_cycle < 0)
        args = (k0, k1, tm.start, base, tm.m, tm.every, tm.cycles, tm.dt_c, tm.dt, cols, program.lever_pct,
                program.mode, program.rudder_rad, xp, xc, pp, pc, ctrl_out)
        ends = (es.use, es.params, es.settled, es.history, es.window, es.tolerance, es.reason, last_cycle, sample)
        if batch >= PARALLEL_FROM_BATCH:
            with dynamic_schedule():  # ships end at different times: a thread takes the next as it is free
                _run_ships(*args, rec_plant, rec_ctrl, *ends, order)
        else:  # too few ships to pay for the threads
            for b in order:
                _ship_run(b, *args, rec_plant, rec_ctrl, *ends)
        if stop is not None:  # cycle k0 stepped: its criterion on the cycle's sample, as ``run`` takes it
            lever = program.lever_pct[:, cols[k0]]
            newly = stop.update(float(cycle_steps[k0] * tm.dt), lever, plant_sample, ctrl_sample) & ~decided
            last_cycle[newly], decided = k0, decided | newly
        if np.all(last_cycle >= 0):
            break
        if progress is not None:
            for k in range(k0, k1):
                if k % tm.report_every == 0:
                    progress(float(cycle_steps[k] * tm.dt))
    if end is not None:
        end.reason = es.reason.copy()
    system._steps += (int(last_cycle.max()) + 1) * tm.m  # the plant and the controller stepped their own states in place
    stopped = decided if stop is not None else es.reason != 0
    return _ship_records(program, tm, base, cycle_steps, cols, rec_plant, rec_ctrl, last_cycle, stopped)


@dataclass
class _EndState:
    """The kernel's copy of the manoeuvres' end criterion: parameters, state and outcome per ship."""

    use: bool
    params: np.ndarray  # (B, 2): crash stop 1.0 / slam start 0.0, longest run (s)
    window: int  # cycles
    tolerance: float  # (m/s)
    settled: np.ndarray  # cycles the controller has been settled, (B,)
    history: np.ndarray  # surge speeds of the last window + 1 cycles, (B, window + 1)
    reason: np.ndarray  # 0 running, 1 reached, 2 timed out, (B,)

    @classmethod
    def of(cls, end: KernelEnd | None, batch: int) -> _EndState:
        """From ``end``, or a criterion that never holds."""
        window, tolerance = (end.window, end.speed_tolerance_m_s) if end is not None else (1, 0.0)
        params = np.zeros((batch, 2))
        if end is not None:
            params[:, 0], params[:, 1] = np.asarray(end.crash, dtype=np.float64), end.max_duration_s
        return cls(
            use=end is not None,
            params=params,
            window=window,
            tolerance=tolerance,
            settled=np.zeros(batch, dtype=np.int64),
            history=np.zeros((batch, window + 1)),
            reason=np.zeros(batch, dtype=np.int64),
        )


@dataclass(frozen=True)
class ShipRecords:
    """The compiled run's samples ship by ship: each variant's record one block of its own (B, N, ...).

    ``variant`` cuts a variant out as a copy of its two blocks, fields as views of them (one copy
    a side instead of one a field); ``batch`` gives the whole run as ``run``'s ``TimeSeries``.
    """

    time_s: np.ndarray  # (N,) s
    lever_pct: np.ndarray  # (N, B) %
    mode: np.ndarray  # (B,)
    plant: np.ndarray  # plant output rows (B, N, P.OUT_SIZE)
    controller: np.ndarray  # controller output rows (B, N, OUT_SIZE)
    end_index: np.ndarray  # each variant's last sample (B,)
    stopped: np.ndarray  # (B,)

    def variant(self, b: int, copy: bool = True) -> TimeSeries:
        """Variant ``b`` alone (B = 1), cut at its end, as ``TimeSeries.variant`` gives it: arrays of its own, or views."""
        upto = int(self.end_index[b]) + 1
        plant, ctrl_rows = self.plant[b : b + 1, :upto], self.controller[b : b + 1, :upto]
        if copy:
            plant, ctrl_rows = plant.copy(), ctrl_rows.copy()
        return TimeSeries(
            time_s=self.time_s[:upto].copy(),
            lever_pct=self.lever_pct[:upto, b : b + 1].copy(),
            mode=np.full((upto, 1), self.mode[b]),
            plant=P.outputs_of(plant.transpose(1, 0, 2), copy=False),
            controller=outputs_of(ctrl_rows.transpose(1, 0, 2), copy=False),
            end_index=np.array([upto - 1]),
            stopped=self.stopped[b : b + 1].copy(),
        )

    def batch(self) -> TimeSeries:
        """The whole run as ``run`` records it (N, B, ...), views of the record.

        A variant that ended earlier holds its last sample after its end: written into the
        record's rows past ``end_index``, which no ``variant`` reads.
        """
        n = self.time_s.shape[0]
        for b in np.flatnonzero(self.end_index < n - 1):
            last = self.end_index[b]
            self.plant[b, last + 1 :] = self.plant[b, last]
            self.controller[b, last + 1 :] = self.controller[b, last]
        return TimeSeries(
            time_s=self.time_s,
            lever_pct=self.lever_pct,
            mode=np.broadcast_to(self.mode, (n, self.mode.shape[0])).copy(),
            plant=P.outputs_of(self.plant.transpose(1, 0, 2), copy=False),  # views of the record, made for them
            controller=outputs_of(self.controller.transpose(1, 0, 2), copy=False),
            end_index=self.end_index,
            stopped=self.stopped,
        )


def _ship_records(
    program: BridgeProgram, tm: RunTiming, base: int, cycle_steps: np.ndarray, cols: np.ndarray,
    rec_plant: np.ndarray, rec_ctrl: np.ndarray, last_cycle: np.ndarray, stopped: np.ndarray,
) -> ShipRecords:
    """The record of the ships' run, cut where the last ship ended."""
    own_last = (cycle_steps[last_cycle] - base) // tm.every  # each ship's last sample
    n = int(own_last.max()) + 1
    steps = base + np.arange(n) * tm.every
    at = cols[(steps - tm.start) // tm.m]
    return ShipRecords(
        time_s=steps * tm.dt,
        lever_pct=program.lever_pct[:, at].T.copy(),
        mode=program.mode,
        plant=rec_plant[:, :n],
        controller=rec_ctrl[:, :n],
        end_index=np.where(stopped, own_last, n - 1),
        stopped=stopped,
    )
