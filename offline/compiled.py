"""The coupled run of ``offline.coupling`` through the compiled plant and controller kernels.

``run_compiled`` takes the same ``CoupledSystem`` and gives the same ``TimeSeries`` as
``offline.coupling.run``, cycle for cycle: the controller samples the plant at its cycle
start (``plant_measure``), steps once (``controller_step``), then the plant steps m = T / dt
times with the commands held (``plant_step``), every ship of the batch in one call
(``numba.prange`` over the ships once the batch is large enough to pay for the threads).
The numpy models stay the reference; the kernels mirror them one ship at a time
(``client_plant.kernel``, ``server_controller.kernel``) and tests pin them together.

What stays in Python is what a caller may change: the bridge program, the stop criteria
(evaluated every cycle on the sampled outputs, as ``run`` does), the recording and the
progress callback. At the end the plant and controller states are written back into the
``CoupledSystem``, so it can go on with the reference step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from client_plant import kernel as plant_kernel
from offline._kernel_cache import refresh_kernel_caches
from offline.coupling import BridgeProgram, CoupledSystem, StopCriterion, TimeSeries, steps_per_interval
from server_controller import kernel as ctrl_kernel
from server_controller.ship_controller import ShipController

__all__ = ["PARALLEL_FROM_BATCH", "run_compiled"]

PARALLEL_FROM_BATCH = 8
"""Smallest batch stepped on several threads: below it, starting the threads costs more than they save."""

_CHUNK_SAMPLES = 1024  # recorded samples per preallocated chunk

refresh_kernel_caches()  # before any kernel is loaded from numba's cache: the first call loads it

_ENGINE_SIGNAL = ctrl_kernel.O_ENGINE_SIGNAL
_PITCH_COMMAND = ctrl_kernel.O_PITCH_COMMAND


@numba.njit(cache=True)
def _ship_cycle(
    b: int, dt_c: float, dt: float, lever: np.ndarray, mode: np.ndarray, rudder: np.ndarray,
    xp: np.ndarray, xc: np.ndarray, pp: np.ndarray, pc: np.ndarray,
    meas: np.ndarray, ctrl_out: np.ndarray, plant_out: np.ndarray,
) -> None:
    """One controller cycle of ship ``b``: sample, command, m plant steps (m = plant_out.shape[0])."""
    plant_kernel.plant_measure(xp[b], pp[b], meas[b])
    ctrl_kernel.controller_step(dt_c, lever[b], mode[b], meas[b], xc[b], pc[b], ctrl_out[b])
    c = ctrl_out[b]
    for j in range(plant_out.shape[0]):
        plant_kernel.plant_step(
            dt, xp[b], c[_ENGINE_SIGNAL], c[_ENGINE_SIGNAL + 1], c[_PITCH_COMMAND], c[_PITCH_COMMAND + 1],
            rudder[b], pp[b], plant_out[j, b],
        )


@numba.njit(cache=True)
def _cycle_serial(
    dt_c: float, dt: float, lever: np.ndarray, mode: np.ndarray, rudder: np.ndarray,
    xp: np.ndarray, xc: np.ndarray, pp: np.ndarray, pc: np.ndarray,
    meas: np.ndarray, ctrl_out: np.ndarray, plant_out: np.ndarray, running: np.ndarray,
) -> None:
    """One controller cycle of every ship still running, on this thread."""
    for b in range(xp.shape[0]):
        if running[b]:
            _ship_cycle(b, dt_c, dt, lever, mode, rudder, xp, xc, pp, pc, meas, ctrl_out, plant_out)


@numba.njit(cache=True, parallel=True)
def _cycle_parallel(
    dt_c: float, dt: float, lever: np.ndarray, mode: np.ndarray, rudder: np.ndarray,
    xp: np.ndarray, xc: np.ndarray, pp: np.ndarray, pc: np.ndarray,
    meas: np.ndarray, ctrl_out: np.ndarray, plant_out: np.ndarray, running: np.ndarray,
) -> None:
    """One controller cycle of every ship still running, the ships shared among numba's threads."""
    for b in numba.prange(xp.shape[0]):
        if running[b]:
            _ship_cycle(b, dt_c, dt, lever, mode, rudder, xp, xc, pp, pc, meas, ctrl_out, plant_out)


@dataclass
class _Buffers:
    """Everything one cycle reads and writes, allocated once."""

    xp: np.ndarray  # plant state rows (B, plant_kernel.STATE_SIZE)
    xc: np.ndarray  # controller state rows (B, ctrl_kernel.STATE_SIZE)
    pp: np.ndarray  # plant parameter records (B,)
    pc: np.ndarray  # controller parameter records (B,)
    meas: np.ndarray  # sampled measurements (B, MEAS_SIZE)
    ctrl_out: np.ndarray  # controller outputs of the cycle (B, ctrl_kernel.OUT_SIZE)
    plant_out: np.ndarray  # plant outputs at the start of each plant step (m, B, plant_kernel.OUT_SIZE)

    @classmethod
    def of(cls, system: CoupledSystem) -> _Buffers:
        """Pack the system's parameters and current states."""
        controller = _ship_controller(system)
        batch = system.params.batch
        return cls(
            xp=plant_kernel.pack_state(system.state),
            xc=ctrl_kernel.pack_state(controller),
            pp=plant_kernel.pack_params(system.params),
            pc=ctrl_kernel.pack_params(controller.params),
            meas=np.zeros((batch, plant_kernel.MEAS_SIZE)),
            ctrl_out=np.zeros((batch, ctrl_kernel.OUT_SIZE)),
            plant_out=np.zeros((system.substeps, batch, plant_kernel.OUT_SIZE)),
        )


def _ship_controller(system: CoupledSystem) -> ShipController:
    if not isinstance(system.controller, ShipController):
        raise TypeError(f"the compiled run needs a ShipController, got {type(system.controller).__name__}")
    return system.controller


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


class _Record:
    """Samples in preallocated chunks: time, orders, and the raw plant and controller output rows."""

    def __init__(self, batch: int) -> None:
        self._batch = batch
        self._chunks: list[dict[str, np.ndarray]] = []
        self._fill = _CHUNK_SAMPLES
        self.samples = 0

    def _new_chunk(self) -> dict[str, np.ndarray]:
        n, b = _CHUNK_SAMPLES, self._batch
        return {
            "time": np.empty(n),
            "lever": np.empty((n, b)),
            "mode": np.empty((n, b)),
            "plant": np.empty((n, b, plant_kernel.OUT_SIZE)),
            "controller": np.empty((n, b, ctrl_kernel.OUT_SIZE)),
        }

    def append(self, time_s: float, lever: np.ndarray, mode: np.ndarray, plant: np.ndarray, ctrl: np.ndarray) -> None:
        """One sample (plant rows (B, OUT_SIZE), controller rows (B, OUT_SIZE))."""
        if self._fill == _CHUNK_SAMPLES:
            self._chunks.append(self._new_chunk())
            self._fill = 0
        c, i = self._chunks[-1], self._fill
        c["time"][i] = time_s
        c["lever"][i] = lever
        c["mode"][i] = mode
        c["plant"][i] = plant
        c["controller"][i] = ctrl
        self._fill += 1
        self.samples += 1

    def joined(self) -> dict[str, np.ndarray]:
        """Every channel as one array (N, ...)."""
        if not self._chunks:
            raise ValueError("nothing was recorded")
        parts = self._chunks[:-1] + [{k: v[: self._fill] for k, v in self._chunks[-1].items()}]
        return {k: np.concatenate([c[k] for c in parts]) for k in parts[0]}


def _write_back(system: CoupledSystem, buf: _Buffers, plant_steps: int) -> None:
    """Leave the system where the compiled run stopped, for the reference step to go on from."""
    ctrl_kernel.unpack_state(buf.xc, _ship_controller(system))
    system._state = plant_kernel.unpack_state(buf.xp)
    system._steps += plant_steps


def run_compiled(
    system: CoupledSystem,
    program: BridgeProgram,
    duration_s: float,
    stop: StopCriterion | None = None,
    sample_interval_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    progress_every_s: float = 5.0,
) -> TimeSeries:
    """``offline.coupling.run`` through the kernels: same arguments, same samples, same end.

    One difference, invisible in the result: a variant whose stop criterion has held is not
    stepped any further (``run`` steps it on and cuts its rows), so the state left in
    ``system`` for it is the state one cycle after its end.

    Raises:
        TypeError: the system's controller is not a ``ShipController``.
    """
    dt, m = system.params.step, system.substeps
    dt_c = _ship_controller(system).cycle_time
    every = steps_per_interval(sample_interval_s, dt, "sample interval") if sample_interval_s else m
    cycles = max(math.floor(duration_s / (m * dt) + 1e-9), 0)
    report_every = max(round(progress_every_s / (m * dt)), 1)
    batch = program.lever_pct.shape[0]
    buf = _Buffers.of(system)
    step_all = _cycle_parallel if batch >= PARALLEL_FROM_BATCH else _cycle_serial
    done = np.zeros(batch, dtype=bool)
    running = np.ones(batch, dtype=bool)
    plant_sample = _Sampled(buf.plant_out[0], plant_kernel.output_field)
    ctrl_sample = _Sampled(buf.ctrl_out, ctrl_kernel.output_field)
    end_index = np.zeros(batch, dtype=np.int64)
    rec = _Record(batch)
    start = system.plant_steps
    steps = 0
    for k in range(cycles + 1):
        first = start + steps
        t = first * dt
        col = program.column(t)
        lever, mode = program.lever_pct[:, col], program.mode
        step_all(dt_c, dt, lever, mode, program.rudder_rad[:, col], buf.xp, buf.xc, buf.pp, buf.pc,
                 buf.meas, buf.ctrl_out, buf.plant_out, running)
        steps += m
        if first % every == 0:
            rec.append(first * dt, lever, mode, buf.plant_out[0], buf.ctrl_out)
        if stop is not None:
            newly = stop.update(t, lever, plant_sample, ctrl_sample) & ~done
            end_index = np.where(newly, rec.samples - 1, end_index)
            done = done | newly
            # A variant's record ends at or before this cycle's start and its later rows are
            # cut, so an ended variant needs no more steps (the reference steps it on regardless).
            running = ~done
        if k == cycles or np.all(done):
            break
        for j in range(1, m):
            if (first + j) % every == 0:
                rec.append((first + j) * dt, lever, mode, buf.plant_out[j], buf.ctrl_out)
        if progress is not None and k % report_every == 0:
            progress(t)
    _write_back(system, buf, steps)
    data = rec.joined()
    return TimeSeries(
        time_s=data["time"],
        lever_pct=data["lever"],
        mode=data["mode"],
        plant=plant_kernel.unpack_outputs(data["plant"], copy=False),  # views of the record, made for them
        controller=ctrl_kernel.unpack_outputs(data["controller"], copy=False),
        end_index=np.where(done, end_index, rec.samples - 1),
        stopped=done,
    )
