"""The real-time plant: the ship model stepped at its fixed step, paced to the wall clock, a client of the tag server.

One process, one zenoh session (role ``plant``, connecting to the controller's endpoint).
Every step (default 10 ms, the ship file's ``plant.step``), paced to absolute deadlines
``t_k = t_0 + k h / K`` on the monotonic clock (K the time scale; the model always steps by
h, so the plant runs K times faster than the wall clock):

1. drains the commands that arrived since the last step (the controller's cycle frame
   ``hil/<bench>/frame/ctrl``, protocol.frame: a cycle's commands and the helm order
   op/rudder in one message; a RingChannel subscriber read with ``try_recv``) and applies
   the newest good ones; a Bad DataValue (a controller still waiting for data) changes
   nothing. The helm is taken from the frame only, never from a put on
   ``hil/<bench>/tag/op/rudder``, which anyone may make in plain mode;
2. steps the plant once (``client_plant.stepper``: the plant's one source, compiled, some
   10 us, or with ``model`` "numpy" the same functions uncompiled); the code is loaded or
   compiled before the session opens;
3. writes every field/* tag, diag/plant/sim_time_s, diag/plant/step_count and
   diag/plant/command_seq (the controller cycle whose commands the step held) in one write
   batch (protocol.frame), a ``put`` on ``hil/<bench>/writes`` carrying the plant's identity
   attachment (``{"role": "plant", ...}``) and one zenoh timestamp per step (the server takes
   it as the values' source time); every ``DIAG_EVERY`` steps the batch also holds the other
   diag/plant/* tags (overruns, start-lateness percentiles over a sliding window, step time,
   time scale). One message a step instead of 40 puts: 0.1 ms a step instead of 0.5 on the
   plant's side, and the server judges a batch in about half the time of the single puts.

Start state (ours): the ship at rest on heading 0, both engines at idle under their governor
(S = 0: idle speed, shaft at idle speed / gear ratio) and both propellers at the zero-thrust
pitch at bollard (``propeller.zero_thrust_pitch_ratio`` at beta = 0), the engines' steady
state holding that speed against the propeller's torque; so the plant sits still until the
controller commands it. Bringing the shafts to the lever-0 combinator point is the
controller's business.

State not finite (a NaN or infinity in any output of a step, e.g. a ship file whose inertias
the step cannot integrate): the plant raises the ``plant_state_invalid`` alarm on
``hil/<bench>/event/plant/alarm`` naming the first such signal and stops (exit 1); its NaN
torques never reach the controller as data.

Controller lost (its liveliness token ``hil/<bench>/alive/controller`` deleted, or no ctrl/*
command for ``command_timeout_s``): the plant holds its last commands (fail-as-set, the
marine convention for a failed CPP control), keeps stepping and writing in real time (the
writes go nowhere until a server is back), and raises the ``controller_lost`` alarm on
``hil/<bench>/event/plant/alarm`` (runtime.watchdog), naming the held commands; the panel
and the logger see it directly. Fresh commands clear it. Its own token is
``hil/<bench>/alive/plant``.
"""

from __future__ import annotations

import functools
import logging
import math
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

import zenoh
from pydantic import Field

from client_plant._runner_io import COMMAND_TAGS, FieldMap, apply_command, idle_inputs
from client_plant.faults import FaultInjector
from runtime.pacing import CollectorClock, OverrunLog, Pacer, check_spin, enter_real_time, settle_garbage_collector, sleep_unless
from protocol.faults import FAULT_EVENT, FaultReply, decode_fault_request
from protocol.status import StatusCode, is_bad
from runtime.browse import wait_for
from runtime.watchdog import Watchdog, WatchdogChange, alarm_event
from client_plant.config import PlantConfig, load_plant_config
from client_plant.first_compile import first_stepper
from client_plant.plant import PlantInputs, PlantParams, plant_params
from client_plant.stepper import MODELS, PlantStepError, PlantStepper, compiles_first, make_stepper, rest_state
from runtime.errors import UserError
from protocol.catalogue import UINT32_MAX
from protocol.tag_table import default_catalogue
from protocol.datavalue import JSON_ENCODING, DataValue, Scalar
from protocol.errors import DecodeError, ProtocolError
from protocol.frame import decode_frame, encode_write_values
from protocol.keys import alive_key, event_key, fault_key, frame_key, writes_key
from protocol.roles import encode_identity
from protocol.session import endpoints_of, open_session
from runtime.kernel_cache import compiled_with_notice
from runtime.process import ProcessConfig
from runtime.undeclare import undeclare_all

__all__ = [
    "DIAG_EVERY",
    "STATE_ALARM",
    "PlantStateError",
    "PlantRunner",
    "PlantRunnerConfig",
    "PreparedPlant",
    "RunnerStats",
    "describe_stats",
    "load_plant_config",
    "prepare_plant",
    "rest_state",
    "run_plant",
]

_log = logging.getLogger(__name__)
# The plant's code on a cold cache, its steps in a child meanwhile (client_plant.first_compile), measured on the
# project's 2-core machine beside the controller's compile as `up` runs them: 22-27 s (2026-12-25).
_COMPILE_S: Final = 25

# Ours: the statistics every 10 steps (10 Hz at the default step) keep the write rate close
# to the field tags' own; sim time and step count go every step, with the field values.
DIAG_EVERY: Final = 10
PLANT_ALARM_EVENT: Final = "plant/alarm"  # hil/<bench>/event/plant/alarm, the plant's alarms
STATE_ALARM: Final = "plant_state_invalid"  # a NaN or infinity in the plant's state: the plant stops


class PlantStateError(UserError):
    """The plant's state went NaN or infinite: it stopped (exit 1), the alarm naming the signal."""

    exit_code = 1

_TIME_PATHS: Final = ("diag/plant/sim_time_s", "diag/plant/step_count", "diag/plant/command_seq")
_STAT_PATHS: Final = (
    "diag/plant/overruns",
    "diag/plant/jitter_p50_ms",
    "diag/plant/jitter_p99_ms",
    "diag/plant/jitter_max_ms",
    "diag/plant/step_time_ms",
    "diag/plant/time_scale",
)  # in the order of _statistics
_COMMAND_RING: Final = 16  # one frame a controller cycle: room for many cycles between two steps


class PlantRunnerConfig(ProcessConfig):
    """How to run the real-time plant: bench id, endpoints (ProcessConfig), ship file, step, time scale.

    Default endpoints: it dials the controller's (tcp/127.0.0.1:7447, tls/ in secure mode) and
    listens on a loopback port the OS picks.
    """
    ship: Path | None = Field(default=None, description="Ship file (TOML); None for the packaged frigate (no unit).")
    step_s: float | None = Field(
        default=None,
        gt=0.0,
        le=0.05,
        description="Fixed physics step h in simulated seconds (s); None for the ship file's plant.step.",
    )
    time_scale: float = Field(
        default=1.0,
        gt=0.0,
        le=1000.0,
        description="Simulated seconds per wall-clock second (1); the wall period is h over it.",
    )
    jitter_window: int = Field(default=1000, ge=10, description="Steps in the jitter statistics' window (1).")
    # 0.5 s: ten cycles of the default 50 ms controller; half the 1 s zenoh lease.
    command_timeout_s: float = Field(
        default=0.5, gt=0.0, description="Wall-clock age (s) beyond which the commands are stale (held)."
    )
    command_lost_s: float = Field(
        default=3.0, gt=0.0, description="Wall-clock age (s) beyond which the commands count as lost (held)."
    )
    model: Literal["compiled", "numpy"] = Field(
        default="compiled", description=f"The plant model stepped: one of {', '.join(MODELS)} (no unit)."
    )
    fmu: Path | None = Field(default=None, description="A co-simulation FMU stepped in place of the built-in model (no unit).")
    fmu_map: Path | None = Field(default=None, description="The FMU's map of inputs and outputs to tags (client_plant.fmu_map).")
    # 2 s: four zenoh link retries; a tag server that is up routes within milliseconds of the link.
    route_wait_s: float = Field(
        default=2.0,
        ge=0.0,
        le=60.0,
        description="Wall seconds (s) the first step waits for a subscriber of the plant's writes (the tag server).",
    )


@dataclass(frozen=True)
class RunnerStats:
    """What a run of the plant did, for its exit summary."""

    steps: int
    sim_time_s: float
    overruns: int
    resyncs: int
    jitter_p50_ms: float
    jitter_p99_ms: float
    jitter_max_ms: float


class PlantRunner:
    """The plant model, its publishers and command subscribers on one open zenoh session."""

    def __init__(self, session: zenoh.Session, config: PlantRunnerConfig, params: PlantParams) -> None:
        """Declare the write publishers, the command subscribers and the liveliness parts on ``session``."""
        self._session = session
        self._config = config
        self._params = params
        self._fields = FieldMap.from_catalogue(default_catalogue())
        self._pacer = Pacer(params.step / config.time_scale, window=config.jitter_window, spin_s=config.spin_s)
        self._attachment = encode_identity("plant", client=f"plant-{os.getpid()}")
        self._declared: list[object] = []
        self._declare()
        self._controller_present = False
        self._last_command: float | None = None  # monotonic time of the newest command frame
        self._command_seq = 0  # the controller cycle (its ctrl/* seq) whose commands the plant holds
        self._faults = FaultInjector(self._fields.paths)
        self._values: list[bool | int | float | str] = []  # the last step's field values, before the faults
        self._watchdog = Watchdog(config.command_timeout_s, max(config.command_lost_s, config.command_timeout_s))

    def _declare(self) -> None:
        """The write-batch publisher, two ring subscribers, the token and the controller watch."""
        s, bench = self._session, self._config.bench
        self._batch_pub = s.declare_publisher(
            writes_key(bench=bench),
            encoding=JSON_ENCODING,
            # DROP: a congested link loses a step's values, the next step brings new ones.
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME,
        )
        self._commands = s.declare_subscriber(frame_key("ctrl", bench=bench), zenoh.handlers.RingChannel(_COMMAND_RING))
        self._controller_events = s.liveliness().declare_subscriber(
            alive_key("controller", bench=bench), zenoh.handlers.RingChannel(16), history=True
        )
        self._alarm_pub = s.declare_publisher(event_key(PLANT_ALARM_EVENT, bench=bench), encoding=JSON_ENCODING)
        self._fault_pub = s.declare_publisher(event_key(FAULT_EVENT, bench=bench), encoding=JSON_ENCODING)
        # answered in the step loop, like the server's writes: no callback touches the model's state
        self._fault_queries = s.declare_queryable(fault_key(bench=bench), zenoh.handlers.RingChannel(64))
        self._declared += [
            self._batch_pub, self._commands, self._controller_events, self._alarm_pub, self._fault_pub, self._fault_queries
        ]
        self._token = s.liveliness().declare_token(alive_key("plant", bench=bench))

    def close(self) -> None:
        """Undeclare everything."""
        undeclare_all(reversed(self._declared))
        self._declared.clear()
        self._token.undeclare()

    def __enter__(self) -> PlantRunner:
        """The runner itself."""
        return self

    def __exit__(self, *_exc: object) -> None:
        """Close on every way out."""
        self.close()

    def run(self, stop: threading.Event, model: PlantStepper) -> RunnerStats:
        """Step ``model`` until ``stop`` is set; returns the run's statistics."""
        pacer = self._pacer
        inputs = idle_inputs()
        steps, sim_time = 0, float(model.state.time)
        self._await_route(stop)
        settle_garbage_collector()
        sleep = sleep_unless(stop)  # made once: the loop is the real-time path
        pacer.start()
        explain = OverrunLog()
        with CollectorClock() as collector:
            try:
                while pacer.wait(sleep):
                    steps, sim_time, inputs = self._step(steps, model, inputs, pacer, explain, collector)
            except PlantStepError as error:  # the values written so far stay
                self._alarm_stop("plant_stopped", f"plant stopped: {error}")
                raise
        p50, p99, peak = pacer.jitter.stats()
        return RunnerStats(steps, sim_time, pacer.overruns, pacer.resyncs, p50 * 1e3, p99 * 1e3, peak * 1e3)

    def _await_route(self, stop: threading.Event) -> None:
        """Hold the first step until the writes have a subscriber, for at most ``route_wait_s``.

        A step put before the tag server's intake is routed goes nowhere: the log would open on a
        later step than the plant's first. A plant alone steps after the wait, and says so.
        """
        wait_s = self._config.route_wait_s
        if not wait_for(lambda: stop.is_set() or self._routed(), wait_s) and not self._routed():
            _log.warning("nothing takes the plant's writes after %.3g s: stepping without a tag server", wait_s)

    def _routed(self) -> bool:
        """Whether something takes the plant's writes (their publisher matches a subscriber)."""
        return bool(self._batch_pub.matching_status.matching)  # type: ignore[attr-defined]

    def _step(
        self, steps: int, model: PlantStepper, inputs: PlantInputs, pacer: Pacer, explain: OverrunLog, collector: CollectorClock
    ) -> tuple[int, float, PlantInputs]:
        """One paced step: commands, model, field writes; an overrun is explained in the log."""
        clock = time.perf_counter
        gc_before = collector.spent_s
        t0 = clock()
        inputs = self._drain_commands(inputs)
        self._watch_controller(inputs)
        self._serve_faults()
        t1 = clock()
        sim_time, self._values = model.step_fields(inputs, self._fields)
        invalid = model.non_finite()
        if invalid is not None:
            self._stop_invalid(invalid, sim_time)
        t2 = clock()
        self._write(self._values, sim_time, steps)
        t3 = clock()
        overruns = pacer.overruns
        pacer.done()
        if pacer.overruns > overruns:  # say where the time went, so an overrun can be traced
            _explain_overrun(explain, pacer, steps + 1, (t1 - t0, t2 - t1, t3 - t2), collector.spent_s - gc_before)
        return steps + 1, sim_time, inputs

    def _alarm_stop(self, alarm: str, message: str) -> None:
        """Log ``message`` and raise the ``alarm`` of a plant that stops (``plant_stopped``, ``STATE_ALARM``)."""
        _log.error("%s", message)
        self._alarm_pub.put(alarm_event(alarm, WatchdogChange(True, StatusCode.BadInternalError), message, time.time()))

    def _drain_commands(self, inputs: PlantInputs) -> PlantInputs:
        """Apply every command received since the last step, oldest first; note the controller's presence."""
        while (event := self._controller_events.try_recv()) is not None:
            present = event.kind == zenoh.SampleKind.PUT
            if present != self._controller_present:
                _log.info("controller %s", "present" if present else "lost: holding the last commands")
            self._controller_present = present
        now = time.monotonic()
        while (sample := self._commands.try_recv()) is not None:
            self._last_command = now
            for path, dv in _frame_commands(sample.payload):
                for due_path, due in self._faults.commands(now, path, dv):
                    inputs = self._applied(inputs, due_path, due)
        for due_path, due in self._faults.due_commands(now):  # delayed ones now due
            inputs = self._applied(inputs, due_path, due)  # type: ignore[arg-type]
        return inputs

    def _stop_invalid(self, signal: str, sim_time: float) -> None:
        """Raise the plant_state_invalid alarm naming ``signal`` and stop: a state that is not finite never comes back.

        Raises:
            PlantStateError: always.
        """
        message = (
            f"plant stopped: its state is not finite ({signal} is NaN or infinite at {sim_time:.2f} s simulated): "
            "the ship file's physics cannot be integrated at this step"
        )
        self._alarm_stop(STATE_ALARM, message)
        raise PlantStateError(message)

    def _applied(self, inputs: PlantInputs, path: str, dv: DataValue) -> PlantInputs:
        """``inputs`` with one command applied; a good ctrl/* one's cycle noted as the one held."""
        if path.startswith("ctrl/") and not is_bad(dv.status):
            self._command_seq = dv.seq
        return apply_command(inputs, path, dv)

    def _serve_faults(self) -> None:
        """Answer the fault requests waiting (protocol.faults); announce each change as an event."""
        while (query := self._fault_queries.try_recv()) is not None:
            request = None
            with query:
                try:
                    request = decode_fault_request(query.payload) if query.payload is not None else None
                except DecodeError as error:
                    reply = FaultReply(status=error.status, message=str(error), active=self._faults.active)
                else:
                    if request is None:
                        reply = FaultReply(status=StatusCode.BadDecodingError, message="a fault request needs a payload")
                    elif not self._values:
                        reply = FaultReply(status=StatusCode.BadWaitingForInitialData, message="no step yet")
                    else:
                        reply = self._faults.request(request, self._values)
                query.reply(fault_key(bench=self._config.bench), reply.model_dump_json(), encoding=JSON_ENCODING)
            if request is not None and request.action != "list" and reply.status is StatusCode.Good:
                active = "; ".join(f.describe() for f in reply.active) or "none"
                _log.warning("fault injection: %s; active: %s", reply.message, active)
                self._fault_pub.put(reply.model_dump_json())

    def _watch_controller(self, inputs: PlantInputs) -> None:
        """Announce a lost or recovered controller (runtime.watchdog); the commands are held meanwhile."""
        change = self._watchdog.step(time.monotonic(), self._controller_present, self._last_command)
        if change is None:
            return
        if change.active:
            held = ", ".join(
                f"{side} engine {100 * inputs.engine_signal[0, i]:.1f} % pitch {inputs.pitch_command[0, i]:.3f}"
                for i, side in enumerate(("port", "stbd"))
            )
            message = f"controller lost: commands stale, held as set ({held})"
        else:
            message = "controller back: commands fresh again"
        (_log.warning if change.active else _log.info)(message)
        self._alarm_pub.put(alarm_event("controller_lost", change, message, time.time()))

    def _write(self, values: list[bool | int | float | str], sim_time: float, index: int) -> None:
        """Put this step's field values, time and, every DIAG_EVERY steps, the statistics, as one write batch.

        A fault's delayed outputs due now go first, each step's in a batch of its own.
        """
        paths = self._fields.paths
        # NaN is not JSON: the tag goes stale and the server reports it so
        batches: list[list[_Write]]
        if self._faults.passes_through:  # the common case, without a FieldWrite a tag
            batches = [[(path, value, None) for path, value in zip(paths, values, strict=True) if _json_number(value)]]
        else:
            batches = [
                [(paths[w.index], w.value, w.status) for w in batch if _json_number(w.value)]
                for batch in self._faults.outputs(time.monotonic(), values)
            ]
        timing = (min(sim_time, 1.0e7), min(index + 1, UINT32_MAX), min(self._command_seq, UINT32_MAX))
        own: list[_Write] = [(p, v, None) for p, v in zip(_TIME_PATHS, timing)]
        if index % DIAG_EVERY == 0:
            own += [(p, v, None) for p, v in zip(_STAT_PATHS, self._statistics())]
        if batches:
            batches[-1] += own  # this step's: its field values, then its time and statistics
        else:
            batches.append(own)  # the step's outputs are held back by a delay fault
        stamp = self._session.new_timestamp()
        for items in batches:
            self._batch_pub.put(encode_write_values(items), attachment=self._attachment, timestamp=stamp)

    def _statistics(self) -> tuple[int, float, float, float, float, float]:
        """diag/plant/* statistics in their catalogue order and units (ms of wall clock)."""
        p50, p99, peak = (min(v * 1e3, 60_000.0) for v in self._pacer.jitter.stats())
        overruns = min(self._pacer.overruns, UINT32_MAX)
        return overruns, p50, p99, peak, self._params.step * 1e3, self._config.time_scale


_Write = tuple[str, Scalar | None, StatusCode | None]  # a tag's write in a batch: path, value, reported status


def _json_number(value: Scalar | None) -> bool:
    """False for a NaN or infinite float, which JSON cannot carry; True for every other value."""
    return not (isinstance(value, float) and not math.isfinite(value))


def _explain_overrun(
    explain: OverrunLog, pacer: Pacer, step_index: int, phases: tuple[float, float, float], collected_s: float
) -> None:
    """Log (rate-limited) how late an overrunning step started, how long its phases ran and the collector's share (s)."""
    commands, model, writes = (x * 1e3 for x in phases)
    line = explain.note(
        time.monotonic(),
        f"overrun at step {step_index}: started {pacer.last_lateness_s * 1e3:.2f} ms late, ran "
        f"{pacer.last_exec_s * 1e3:.2f} ms (commands {commands:.2f}, model {model:.2f}, field writes {writes:.2f} ms; "
        f"garbage collector {collected_s * 1e3:.2f} ms of it) of a {pacer.period_s * 1e3:.4g} ms period",
    )
    if line is not None:
        _log.warning("%s", line)


def _frame_commands(payload: zenoh.ZBytes) -> list[tuple[str, DataValue]]:
    """The commands of a cycle frame, in their order; an undecodable frame is logged and ignored."""
    try:
        frame = decode_frame(payload)
    except DecodeError as error:
        _log.warning("ignored a command frame: %s", error)
        return []
    return [(path, frame[path]) for path in COMMAND_TAGS if path in frame]


@dataclass(frozen=True)
class PreparedPlant:
    """What a plant needs before it goes on the network: its parameters and its stepper, kernels loaded."""

    params: PlantParams
    model: PlantStepper


def prepare_plant(config: PlantRunnerConfig) -> PreparedPlant:
    """Load the ship and make the stepper (the kernels load, or compile first: said on the log before).

    Raises:
        UserError: a bad ship file, or a spin the wall period cannot hold.
    """
    plant_config = load_plant_config(config.ship, config.step_s)
    check_spin(config.spin_s, plant_config.step / config.time_scale)
    if config.fmu is None and config.fmu_map is not None:
        raise UserError("--map is the map of an FMU plant: give --fmu MODEL.fmu with it")
    if config.fmu is not None:  # an FMU in place of the built-in model: the ship file still names the bench's ship
        return _prepared_fmu(config, plant_params(plant_config))
    first = compiles_first(config.model)
    make = functools.partial(_stepper_of, config.model, plant_config, config.ship if first else None, first)
    # the parameters compile too (the propeller's zero-thrust pitch, the steady state): inside the notice
    return compiled_with_notice(_log, "plant", _COMPILE_S, make) if first else make()


def _stepper_of(model: Literal["compiled", "numpy"], plant_config: PlantConfig, ship: Path | None, first: bool) -> PreparedPlant:
    """The plant's parameters and its stepper from rest; on a first run, its steps compiled in a child meanwhile (``ship``'s)."""
    params = plant_params(plant_config)
    stepper = first_stepper(params, ship) if first else make_stepper(model, params, rest_state(params))
    return PreparedPlant(params, stepper)


def _prepared_fmu(config: PlantRunnerConfig, params: PlantParams) -> PreparedPlant:
    """The FMU plant of ``config``, its communication step the plant's step (client_plant.fmu_plant)."""
    if config.fmu_map is None:
        raise UserError("--fmu needs --map FILE: which FMU input takes which command, which output feeds which tag")
    try:
        from client_plant.fmu_plant import open_fmu
    except ImportError as error:  # fmpy is the [fmi] extra
        raise UserError(f"--fmu needs fmpy ({error}); pip install 'ship-propulsion-hil-bench[fmi]'") from None
    model = open_fmu(config.fmu, config.fmu_map, config.step_s, params.step)
    check_spin(config.spin_s, model.step_size / config.time_scale)
    return PreparedPlant(params._replace(step=model.step_size), model)  # type: ignore[arg-type]


def run_plant(config: PlantRunnerConfig, stop: threading.Event, prepared: PreparedPlant | None = None) -> RunnerStats:
    """Open the plant's zenoh session and run in real time until ``stop`` is set (``prepared`` None: prepared here).

    Raises:
        UserError: a bad ship file or a session zenoh refuses to open.
    """
    prepared = prepared or prepare_plant(config)
    params, model = prepared.params, prepared.model
    try:
        if config.rt_priority is not None:  # before the session: zenoh's threads inherit the policy
            enter_real_time(config.rt_priority, _log)
        zenoh_config = config.network.config("plant", listen=config.listen, connect=config.connect, bench=config.bench)
        with open_session(zenoh_config) as session, PlantRunner(session, config, params) as runner:
            kind = f"FMU {config.fmu.name}" if config.fmu is not None else f"{config.model} model"
            _log.info(
                "bench %r via %s: %s, step %.4g ms, time scale %g (wall period %.4g ms), spin %.3g ms",
                config.bench,
                ", ".join(endpoints_of(zenoh_config, "connect")) or "gossip",
                kind,
                params.step * 1e3,
                config.time_scale,
                params.step * 1e3 / config.time_scale,
                config.spin_s * 1e3,
            )
            return runner.run(stop, model)
    except ProtocolError as error:
        raise UserError(str(error)) from None
    except PlantStepError as error:
        raise UserError(f"stopped: {error}") from None


def describe_stats(stats: RunnerStats) -> str:
    """One line summing up a run, for the log at exit."""
    return (
        f"{stats.steps} steps ({stats.sim_time_s:.1f} s simulated), {stats.overruns} overruns "
        f"({stats.resyncs} resyncs), start lateness p50 {stats.jitter_p50_ms:.3f} ms, "
        f"p99 {stats.jitter_p99_ms:.3f} ms, max {stats.jitter_max_ms:.3f} ms"
    )

