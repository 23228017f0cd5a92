"""The tag server: the controller "CPU" of the HIL bench, holding the address space and running the control cycle.

One process, one zenoh session (role ``controller``, listening on the controller endpoint).
It owns the catalogue's tags and, every cycle (default 50 ms, the ship file's
``automation.cycle_time_s``), paced to absolute deadlines on the monotonic clock:

1. drains the writes that arrived since the last cycle (a RingChannel subscriber for the
   puts, a RingChannel queryable for the acknowledged writes: no Python callback runs on
   zenoh's threads for them, so a write storm costs the cycle its judging time and nothing
   else), judges each, applies the accepted ones in arrival order (the newest per tag wins)
   and counts the rejected ones; the plant's write batches were judged as they arrived, by
   the field intake (``server_controller._server_intake``), which republished their
   values at once on ``hil/<bench>/frame/plant``: the cycle applies its verdicts;
2. drains the plant's liveliness events and decides whether the field data are fresh;
3. steps the ShipController (dt = the cycle time, whatever the time scale) with op/lever,
   op/mode and the field measurements, if they are fresh; else holds its outputs;
4. publishes the ctrl/* DataValues and op/rudder (the helm order) as one frame on
   ``hil/<bench>/frame/ctrl`` (protocol.frame: the plant's commands in one message), then
   every tag's DataValue on ``hil/<bench>/tag/<path>``, the frame's first (one publisher per tag, declared once); swaps
   in the snapshot that Read answers from, acknowledges the accepted acknowledged writes,
   and publishes the rejection events.

Services (DESIGN.md, keys in ``protocol.keys``):

- Read: ``get`` on ``hil/<bench>/tag/<pattern>``: one reply per matching tag, from the last
  cycle's snapshot. A concrete path that is not a tag gets a BadNodeIdUnknown DataValue on
  its key; a pattern that matches nothing gets an error reply
  ``{"status": "BadNodeIdUnknown", "message": ...}``.
- Browse: ``get`` on ``hil/<bench>/browse``: the catalogue's descriptors, one JSON array.
- Write: ``put`` on ``hil/<bench>/write/<path>`` (cyclic; a rejection is only an event), or
  ``get`` with the payload (acknowledged): a Good write is answered with
  ``{"status": "Good", "message": ""}`` on the write key after the cycle that applied it
  (so a Read right after the reply sees the value), a rejected one by the same cycle with an
  error reply carrying ``{"status": "<Bad...>", "message": ...}``: at most one cycle
  (50 ms at the defaults) after it arrived. The order of the checks is in
  ``server_controller._server_writes``. The writer's role comes from the attachment
  (``protocol.roles``); none means operator.

Live tuning: ``op/adaptive`` and ``op/tuning/*`` (delta_rpm, n_th, delta_phi) start with the
ship file's values; an accepted write changes the controller from the next cycle on
(``ShipController.set_tuning``), every block keeping its state, as a real automation takes a
new parameter between two task cycles.

Rejection event, published on ``hil/<bench>/event/write_rejected`` (UTF-8 JSON, encoding
application/json): one per writer and cycle summing its rejected writes, cyclic or acknowledged
(how, and the ``"others"`` event beyond 8 writers, in server_controller._server_rejects)::

    {"kind": "write_rejected", "path": "<the first rejected tag path, or the key if it names no tag>",
     "status": "<its StatusCode name>", "message": "<why>", "writer": "<role or null>",
     "client": "<client id or null>", "time": <unix s, the cycle that judged it>,
     "count": <the writer's rejected writes in that cycle>}

The channels hold ``write_ring`` puts and ``query_ring`` acknowledged writes between two
cycles; beyond that the oldest are dropped by zenoh, unjudged and uncounted. A cycle spends
at most ``write_budget`` (30 %) of its wall period judging writes, half for the operators'
(acknowledged writes first, then puts) and half for the plant's write batches, so that a
flood of either cannot starve the other: an operator's acknowledged write is applied within
a cycle while 50,000 bad puts a second arrive. The clock is read every few writes and a
batch holds one entry per tag at most (a larger one is refused whole, unvalidated), so the
budget holds per entry, not per batch of any size. Puts left when the
budget runs out are coalesced, the newest per tag judged first in the next cycle and the
others dropped and counted (``diag/ctrl/writes_dropped``); the acknowledged writes and
batches left wait in their rings (benchmarks/flood.py, tests/hil).

Read and Browse answer from callbacks, which only read the snapshot: a plain dict the cycle
swaps in whole and never changes after.

Plant presence: the server watches ``hil/<bench>/alive/plant`` and the age of the newest
field write (runtime.watchdog). While the token is present and that write is younger than
``field_timeout_s`` (0.5 s, wall clock), field/* and diag/plant/* are Good; after that they
read UncertainLastUsableValue, and BadNoCommunication once older than ``field_lost_s``
(3 s). While they are not Good the controller is not stepped: its integrators and ramps are
frozen and ctrl/* keep their last values as UncertainLastUsableValue (a cycle on frozen
measurements would wind the PIDs up against a plant that is not there). The change raises
the ``plant_lost`` alarm on ``hil/<bench>/event/alarm`` at once, within a second of the
plant's last data; fresh data clear it and the control resumes from the held state.

External controller (``controller --external URL --map FILE``): step 3 is a PLC's program over
OPC UA; what the cycle takes from it and offers it, and what a lost PLC changes (no cycle frame,
``plc_lost``), are in ``server_controller._server_external``. Everything else here stays as it is.

Time scale K: the wall period is the cycle time divided by K; the controller still steps by
the cycle time, so the bench runs K times faster than the wall clock. The diag/ctrl times
(exec, jitter, field age) are wall-clock milliseconds.

Cost of a cycle, measured on the 2-core bench machine (Python 3.11): the ShipController step
1.4-2 ms, judging a single write about 14 us, the plant's write batch of a step (36 entries)
about 0.3 ms (1.4 ms a cycle at the default 10 ms step, on the intake's thread), publishing the 68 tags 1.2-1.8 ms. At time scale 1 that is 5-10 % of
the 50 ms cycle; at time scale 10 the 5 ms wall period is not enough (see tests/hil).
"""

from __future__ import annotations

import functools
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

import zenoh
from pydantic import Field, ValidationError

from runtime.errors import UserError, describe_validation_error
from protocol.catalogue import SIDES, UINT32_MAX, Catalogue, encode_browse
from protocol.tag_table import default_catalogue
from protocol.datavalue import JSON_ENCODING, encode_fields, encode_write_reply
from protocol.errors import ProtocolError
from protocol.frame import encode_frame
from protocol.keys import (
    alive_key,
    browse_key,
    event_key,
    frame_key,
    tag_key,
    tag_pattern,
    write_key,
    write_pattern,
)
from protocol.roles import decode_identity
from protocol.session import endpoints_of, open_session
from runtime.kernel_cache import compiled_with_notice
from runtime.process import ProcessConfig
from protocol.status import StatusCode
from server_controller._server_intake import FieldIntake, source_time
from server_controller._server_control import (
    MEASUREMENT_PATHS,
    RETAINED_OP,
    RETAINED_SIGNALS,
    ControlTask,
    held_mismatch,
    measurements_from_tags,
    resume_of,
    retained_values,
    tuning_values,
)
from server_controller._server_plausibility import WINDOW_S as FREEZE_WINDOW_S, FreezeCheck
from server_controller._server_rejects import REJECTION_EVENT, RejectionSummary
from server_controller._server_external import EXTERNAL_ALARM, ExternalControl
from server_controller._server_retain import RetainWriter, load_retained
from server_controller.ship_controller import Resume, compiles_first
from runtime.pacing import Pacer, check_spin, enter_real_time, settle_garbage_collector, sleep_unless
from runtime.undeclare import undeclare_all
from runtime.watchdog import Watchdog, WatchdogChange, alarm_event
from server_controller._server_space import AddressSpace, Group
from server_controller._server_writes import BatchJudge, WriteVerdict, judge_write
from server_controller.config import (
    AutomationConfig,
    ParameterNameError,
    ParameterValueError,
    load_automation_config,
    set_by_dotted_name,
)
from ships import ShipFileError, default_ship_path, ship_identity

__all__ = [
    "LIVE_READ_ONLY",
    "REJECTION_EVENT",
    "PreparedController",
    "ServerStats",
    "TagServer",
    "TagServerConfig",
    "describe_stats",
    "load_automation",
    "prepare_controller",
    "run_tag_server",
]

_log = logging.getLogger(__name__)
_COMPILE_S: Final = 20  # the controller's code on a cold cache, measured on the project's 2-core machine beside the plant's as `up` runs them (15-20 s)

ALARM_EVENT: Final = "alarm"  # runtime.watchdog's alarm events
# Every op/* tag of the catalogue is applied live (op/adaptive and op/tuning/* through
# ShipController.set_tuning), so none is refused as not writable.
LIVE_READ_ONLY: Final = frozenset[str]()

# Ours: the percentile of a 1000-sample window costs ~50 us; every 10th cycle is enough for a
# statistic over 50 s of cycles.
_STATS_EVERY: Final = 10
_FIELD_AGE_MAX_MS: Final = 1.0e7  # the EU high of diag/ctrl/field_age_ms
# Write batches held while the field intake is busy (it takes each as it arrives): 2.5 s of the
# default step, room for a long stall of the intake's thread on a busy host (64 lost batches
# there); each holds its receive buffer (up to 64 KiB), so the ring bounds that memory too (16 MiB).
_BATCH_RING: Final = 256
# The operator's orders the plant takes from the cycle frame, with ctrl/*: the helm goes to the
# steering gear directly, and a put on tag/op/rudder by anyone is not the server's value.
FRAMED_OP: Final = ("op/rudder",)
# What the plant_lost alarm means, raised (True) and cleared, and what the controller does.
_PLANT_MESSAGE: Final = {
    True: "plant lost: field data stale, integrators frozen, ctrl/* held at their last values",
    False: "plant back: field data fresh, control resumed from the held state",
}


class TagServerConfig(ProcessConfig):
    """How to run the tag server: bench id, endpoints (ProcessConfig), ship file, cycle time, time scale.

    Default endpoints: it listens on tcp/127.0.0.1:7447 (tls/ in secure mode) and dials none.
    """
    ship: Path | None = Field(default=None, description="Ship file (TOML); None for the packaged frigate (no unit).")
    cycle_time_s: float | None = Field(
        default=None,
        gt=0.0,
        le=1.0,
        description="Control cycle time in simulated seconds (s); None for the ship file's automation.cycle_time_s.",
    )
    time_scale: float = Field(
        default=1.0,
        gt=0.0,
        le=1000.0,
        description="Simulated seconds per wall-clock second (1); the wall period is the cycle time over it.",
    )
    # 0.5 s: ten default cycles, half the 1 s zenoh lease after which a hung plant's token goes.
    field_timeout_s: float = Field(
        default=0.5, gt=0.0, description="Wall-clock age (s) beyond which field data are no longer fresh."
    )
    # 3 s: six times the staleness limit, long enough for a plant restart (about 1-2 s) to
    # come back as Uncertain data rather than lost ones.
    field_lost_s: float = Field(
        default=3.0, gt=0.0, description="Wall-clock age (s) beyond which field data are BadNoCommunication."
    )
    jitter_window: int = Field(default=1000, ge=10, description="Cycles in the jitter statistics' window (1).")
    retain: Path | None = Field(
        default=None, description="Retain file: op/*, the governor signals and each side's logic kept across a restart (no unit)."
    )
    model: Literal["compiled", "numpy"] = Field(
        default="compiled",
        description="The controller's code: compiled, or numpy, the same source run uncompiled "
        "(the process must have imported its models so: runtime.switch.import_models_as) (no unit).",
    )
    # 60 s: a restart takes seconds; a lever remembered for longer is no longer the bridge's.
    retain_max_age_s: float = Field(
        default=60.0, gt=0.0, description="A retain file older than this (s, wall clock) is ignored."
    )
    # 2048: the 2,000-put storm the bench is tested with; a cycle drains what its budget left
    # (_carry_puts), so the ring bounds that drain's cost too (some 1-2 ms)
    write_ring: int = Field(default=2048, ge=1, description="Puts held between two cycles at most (1).")
    query_ring: int = Field(default=1024, ge=1, description="Acknowledged writes held between two cycles (1).")
    # 0.3: judging a write costs about 14 us, so a 50 ms cycle judges about 1,000 writes (half
    # the operators', half the plant's) and still has most of its period for the control step
    # and the publication; a burst beyond that waits in the rings or is coalesced.
    write_budget: float = Field(
        default=0.3, gt=0.0, le=0.8, description="Share of the wall period a cycle may spend judging writes (1)."
    )


@dataclass(frozen=True)
class ServerStats:
    """What a run of the tag server did, for its exit summary."""

    cycles: int
    overruns: int
    resyncs: int
    jitter_p50_ms: float
    jitter_p99_ms: float
    jitter_max_ms: float
    write_rejects: int


def load_automation(ship: Path | None, cycle_time_s: float | None = None) -> AutomationConfig:
    """The ``[automation]`` section of a ship file, with the cycle time overridden if given.

    Raises:
        UserError: the file is missing, not TOML, or its section is invalid (one line).
    """
    path = default_ship_path() if ship is None else Path(ship)
    try:
        config = load_automation_config(path)
    except ShipFileError as error:
        raise UserError(str(error)) from None
    except ValidationError as error:
        raise UserError(f"ship file {path}: {describe_validation_error(error, 'automation')}") from None
    except ParameterNameError as error:
        raise UserError(f"ship file {path}: {error}") from None
    if cycle_time_s is None:
        return config
    try:
        return set_by_dotted_name(config, "cycle_time_s", cycle_time_s)
    except ParameterValueError as error:
        raise UserError(f"--cycle {cycle_time_s}: {error}") from None


class TagServer:
    """The address space, the services and the control cycle on one open zenoh session."""

    def __init__(
        self,
        session: zenoh.Session,
        config: TagServerConfig,
        automation: AutomationConfig,
        control: ControlTask | ExternalControl,
    ) -> None:
        """Declare every publisher, queryable, subscriber and the liveliness token on ``session``.

        ``control``: the control task, made before the session opened (a compiled one loads its
        kernel when made), or an external controller (its PLC reached).
        """
        self._session = session
        self._config = config
        self._catalogue: Catalogue = default_catalogue()
        self._control = control
        self._automation = automation
        self._side_ctrl = {side: [p for p in self._catalogue if p.startswith(f"ctrl/{side}/")] for side in SIDES}
        ranges = {p: self._catalogue[p].eu_range or (-math.inf, math.inf) for p in MEASUREMENT_PATHS}
        window = max(1, math.ceil(FREEZE_WINDOW_S / self._control.cycle_time_s))
        self._freeze_check = FreezeCheck(MEASUREMENT_PATHS, ranges, window)
        self._external = self._control if isinstance(self._control, ExternalControl) else None
        self._external_lost = False  # the external controller is lost: no cycle frame to the plant
        now = time.time()
        ship = ship_identity(config.ship)
        owner = f"{config.bench} {ship}"  # a retain file is this bench's and this ship's
        retained = {} if config.retain is None else load_retained(
            config.retain, self._catalogue, now, config.retain_max_age_s, owner
        )
        kept_op = {path: value for path, value in retained.items() if path in RETAINED_OP}
        initial = {
            "op/lever": 0.0,
            "op/mode": 0,
            "op/rudder": 0.0,
            **tuning_values(automation),
            **kept_op,
            "diag/ctrl/ship": ship,  # a log names its ship (hil-bench compare checks it)
        }
        self._space = AddressSpace(self._catalogue, initial, now, framed=FRAMED_OP)
        for path, value in kept_op.items():
            self._control.apply_tuning(path, value)
        signals = [retained.get(path) for path in RETAINED_SIGNALS]
        self._retain_now = False  # an op/* write this cycle: kept even before the first step
        self._retainer = RetainWriter(config.retain, owner) if config.retain is not None else None
        # the governor signals to take over at the first step, when the plant holds them
        self._warm: tuple[tuple[float, float], Resume] | None = (
            (tuple(map(float, signals)), resume_of(retained)) if None not in signals else None  # type: ignore[arg-type]
        )
        self._identity = functools.lru_cache(maxsize=64)(decode_identity)
        self._batch_judge = BatchJudge(self._catalogue, identity=self._identity, read_only=LIVE_READ_ONLY)
        self._pacer = Pacer(
            self._control.cycle_time_s / config.time_scale, window=config.jitter_window, spin_s=config.spin_s
        )
        # half the write budget for the operators' writes, half for the plant's (_apply_writes)
        self._operator_budget_s = self._plant_budget_s = (
            config.write_budget / 2 * self._control.cycle_time_s / config.time_scale
        )
        self._carried: dict[str, zenoh.Sample] = {}  # write key -> the newest put the last cycle left
        self._dropped = 0  # puts dropped unjudged (_carry_puts)
        self._rejections = RejectionSummary()
        self._tag_keys = tuple(tag_key(path, bench=config.bench) for path in self._space.paths)
        self._tag_exprs = tuple((key, zenoh.KeyExpr(key)) for key in self._tag_keys)
        self._write_keys = {write_key(path, bench=config.bench): path for path in self._catalogue}
        self._snapshot: dict[str, bytes] = {}
        self._browse = encode_browse(self._catalogue)
        self._plant_present = False
        self._last_field_mono: float | None = None  # the cycle that last took a field write
        self._plant_watchdog = Watchdog(config.field_timeout_s, max(config.field_lost_s, config.field_timeout_s))
        self._plant_change: WatchdogChange | None = None  # this cycle's change of the plant_lost alarm
        self._invalid: tuple[str, ...] = ()  # measurements the controller cannot use (measurement_invalid)
        self._last_field_source: float | None = None  # that write's source time (unix s)
        self._stepped = False
        self._write_rejects = 0
        self._jitter_p99 = 0.0  # s, refreshed every _STATS_EVERY cycles
        self._declare()
        quality = self._quality(stepped=False)
        self._snapshot = self._publish_snapshot(quality, publish=False, ctrl=self._space.publish(quality, framed=True))

    # ----------------------------------------------------------------- declarations

    def _declare(self) -> None:
        """Publishers per tag, the event publisher, the three services, the liveliness parts."""
        s, bench = self._session, self._config.bench
        cyclic = {
            "encoding": JSON_ENCODING,
            # DROP: a slow subscriber (a panel) must never stall the control cycle.
            "congestion_control": zenoh.CongestionControl.DROP,
            "priority": zenoh.Priority.REAL_TIME,
        }
        self._publishers = [s.declare_publisher(key, **cyclic) for key in self._tag_keys]
        # express: the frame leaves at once instead of waiting in a batch with the tags after it
        self._frame_pub = s.declare_publisher(frame_key("ctrl", bench=bench), express=True, **cyclic)
        self._event_pub = s.declare_publisher(event_key(REJECTION_EVENT, bench=bench), **cyclic)
        self._alarm_pub = s.declare_publisher(event_key(ALARM_EVENT, bench=bench), **cyclic)
        self._declared: list[object] = [*self._publishers, self._frame_pub, self._event_pub, self._alarm_pub]
        self._declared.append(s.declare_queryable(tag_pattern("**", bench=bench), self._on_read, complete=True))
        self._declared.append(s.declare_queryable(browse_key(bench=bench), self._on_browse, complete=True))
        writes = write_pattern("**", bench=bench)
        # complete: the tools ask complete queryables only (runtime.browse), as for Read and Browse
        self._write_queries = s.declare_queryable(
            writes, zenoh.handlers.RingChannel(self._config.query_ring), complete=True
        )
        self._write_samples = s.declare_subscriber(writes, zenoh.handlers.RingChannel(self._config.write_ring))
        # the plant's batches: judged as they arrive and republished on frame/plant (_server_intake)
        self._intake = FieldIntake(s, bench, self._judge_batch, ring=_BATCH_RING, budget=self._config.write_budget)
        self._declared += [self._write_queries, self._write_samples]
        self._plant_events = s.liveliness().declare_subscriber(
            alive_key("plant", bench=bench), zenoh.handlers.RingChannel(64), history=True
        )
        self._declared.append(self._plant_events)
        self._token = s.liveliness().declare_token(alive_key("controller", bench=bench))

    def close(self) -> None:
        """Refuse the writes still waiting, then undeclare everything (a callback left declared hangs the exit)."""
        while (query := self._write_queries.try_recv()) is not None:
            _reply_status(query, StatusCode.BadShutdown, "the tag server is stopping")
        self._intake.close()
        undeclare_all(reversed(self._declared))
        self._declared.clear()
        self._token.undeclare()
        if self._retainer is not None:
            self._retainer.close()  # the last values offered reach the file

    def __enter__(self) -> TagServer:
        """The server itself."""
        return self

    def __exit__(self, *_exc: object) -> None:
        """Close on every way out."""
        self.close()

    # ------------------------------------------------------------- services

    def _judge(self, key: str, payload: zenoh.ZBytes | None, attachment: zenoh.ZBytes | None) -> WriteVerdict:
        """The verdict on one write."""
        return judge_write(
            self._catalogue,
            self._config.bench,
            key,
            payload,
            _bytes_of(attachment),
            identity=self._identity,
            read_only=LIVE_READ_ONLY,
            known_keys=self._write_keys,
        )

    def _judge_batch(self, batch: zenoh.Sample) -> list[WriteVerdict]:
        """The verdicts on a write batch (protocol.frame), one per entry."""
        return self._batch_judge(str(batch.key_expr), batch.payload, _bytes_of(batch.attachment))

    def _on_read(self, query: zenoh.Query) -> None:
        """Read: the snapshot's DataValues of the tags the selector matches."""
        with query:
            snapshot = self._snapshot  # replaced whole by the cycle, never changed in place
            selector = query.key_expr
            key = str(selector)
            payload = snapshot.get(key)
            if payload is not None:
                query.reply(key, payload, encoding=JSON_ENCODING)
            elif matched := [k for k, expr in self._tag_exprs if selector.intersects(expr)]:
                for k in matched:
                    query.reply(k, snapshot[k], encoding=JSON_ENCODING)
            elif "*" in key:
                query.reply_err(encode_write_reply(StatusCode.BadNodeIdUnknown, f"no tag matches {key}"), encoding=JSON_ENCODING)
            else:
                now = time.time()
                query.reply(key, encode_fields(None, StatusCode.BadNodeIdUnknown, now, now, 0), encoding=JSON_ENCODING)

    def _on_browse(self, query: zenoh.Query) -> None:
        """Browse: the catalogue's node descriptors."""
        with query:
            query.reply(browse_key(bench=self._config.bench), self._browse, encoding=JSON_ENCODING)

    # ------------------------------------------------------------------------ cycle

    def run(self, stop: threading.Event) -> ServerStats:
        """Run the control cycle until ``stop`` is set; returns the run's statistics."""
        pacer = self._pacer
        settle_garbage_collector()
        self._intake.start()
        sleep = sleep_unless(stop)  # made once: the loop is the real-time path
        pacer.start()
        cycles = 0
        while pacer.wait(sleep):
            self._cycle(cycles)
            cycles += 1
            pacer.done()
        p50, p99, peak = pacer.jitter.stats()
        return ServerStats(
            cycles, pacer.overruns, pacer.resyncs, p50 * 1e3, p99 * 1e3, peak * 1e3, self._write_rejects
        )

    def _cycle(self, index: int) -> None:
        """One control cycle (steps 1-4 of the module docstring)."""
        now, mono = time.time(), time.monotonic()
        acks = self._apply_writes(now)
        fresh = self._field_fresh(mono)
        invalid = self._invalid_measurements(mono) if fresh else self._invalid
        held = _degraded(invalid)  # a shaftline whose measurements cannot be used is held alone
        meas = measurements_from_tags(self._space.value) if fresh and not all(held) else None
        stepped = meas is not None
        if self._external is not None:  # the control step is the PLC's (controller --external)
            stepped = self._external_step(self._external, stepped, now)
        elif meas is not None:
            lever, mode = self._space.value("op/lever"), self._space.value("op/mode")
            if self._warm is not None:  # a restart: take over the held commands without a jump ...
                why = held_mismatch(self._warm[0], self._space.value, self._automation)
                if why:  # ... if the plant holds them: else a cold start, from the measurements
                    _log.warning("retained commands not taken over: %s; cold start", why)
                else:
                    self._control.restart(float(lever), int(mode), *self._warm)  # type: ignore[arg-type]
                self._warm = None
            outputs = self._control.step(float(lever), int(mode), meas, held)  # type: ignore[arg-type]
            produced = time.time()
            self._space.set_many(outputs, produced)  # stamped when produced: the exchange starts here
            for path in (p for side, h in zip(SIDES, held, strict=True) if h for p in self._side_ctrl[side]):
                self._space.report(path, StatusCode.UncertainLastUsableValue, produced, produced)  # held, as set
            self._stepped = True
        quality = self._quality(stepped)
        ctrl = self._publish_frame(quality)  # the plant's commands go before anything else is done
        self._space.set_many(self._diagnostics(index, fresh), now)
        stale_before = mono - self._config.field_timeout_s
        self._snapshot = self._publish_snapshot(quality, publish=True, stale_before=stale_before, ctrl=ctrl)
        for query in acks:
            _reply_status(query, StatusCode.Good, "")
        for event in self._rejections.events(now):  # one per writer, not one per rejected write
            self._event_pub.put(event)
        if (change := self._plant_change) is not None:
            self._alarm_pub.put(alarm_event("plant_lost", change, _PLANT_MESSAGE[change.active], now))
        # every cycle, the file a write behind at most: a restart takes over the last commands and setpoints
        if self._retainer is not None and (self._retain_now or self._stepped):
            self._retain_now = False
            self._retainer.offer(retained_values(self._space.value), now)
        if invalid != self._invalid:
            self._alarm_pub.put(_measurement_alarm(invalid, now))
            self._invalid = invalid
        if self._external is not None:  # the PLC's inputs, written in the cycle's idle time
            self._external.offer_inputs(self._space.value)

    def _external_step(self, external: ExternalControl, take: bool, now: float) -> bool:
        """The external controller's part of the cycle (``server_controller._server_external``); True if its commands were taken."""
        cycle = external.take_commands(take)
        stamp = time.time()  # stamped when taken: the exchange with the plant starts here
        self._space.set_many(cycle.values, stamp)
        for path, status in cycle.reported:
            self._space.report(path, status, stamp, stamp)
        self._stepped |= bool(cycle.values)
        self._external_lost = cycle.lost
        if cycle.change is not None:
            _log.log(logging.WARNING if cycle.change.active else logging.INFO, "%s", cycle.message)
            self._alarm_pub.put(alarm_event(EXTERNAL_ALARM, cycle.change, cycle.message, now))
        return cycle.taken

    def _apply_writes(self, now: float) -> list[zenoh.Query]:
        """Judge and apply the writes of the three channels; the queries to acknowledge.

        The two half budgets of the module docstring: the operators' (acknowledged writes,
        then the puts carried over (_carry_puts), then the new puts, each in arrival order)
        and the plant's batches. The clock is read every 16 puts and every acknowledged write
        and batch, so no cycle judges more than some 90 entries beyond its budget.
        """
        acks: list[zenoh.Query] = []
        deadline = time.monotonic() + self._operator_budget_s
        while time.monotonic() <= deadline and (query := self._write_queries.try_recv()) is not None:
            verdict = self._judge(str(query.key_expr), query.payload, query.attachment)
            if self._take(verdict, now, now):
                acks.append(query)
            else:
                _reply_status(query, verdict.status, verdict.message)
        carried, self._carried = self._carried, {}
        for sample in carried.values():
            self._take_put(sample, now)
        count = 0
        while not (count % 16 == 0 and time.monotonic() > deadline):  # the clock read every 16 puts
            sample = self._write_samples.try_recv()
            if sample is None:
                break
            count += 1
            self._take_put(sample, now)
        else:  # the budget ran out with puts left
            self._carry_puts()
        deadline = time.monotonic() + self._plant_budget_s
        while time.monotonic() <= deadline and (batch := self._intake.take()) is not None:
            for verdict in batch.verdicts:  # judged on arrival (_server_intake), one entry per tag at most
                self._take(verdict, batch.source_ts, batch.server_ts)
        return acks

    def _take_put(self, sample: zenoh.Sample, now: float) -> None:
        """Judge one cyclic put and apply it or count it."""
        verdict = self._judge(str(sample.key_expr), sample.payload, sample.attachment)
        self._take(verdict, source_time(sample, now), now)

    def _carry_puts(self) -> None:
        """Drain the puts the budget left, keeping the newest per tag for the next cycle; the rest are dropped (counted).

        A cyclic put is the latest value of its tag, so an older one superseded by a newer is
        lost to nobody; a put on no tag of the catalogue would be refused anyway. At most the
        ring's size is drained, so a flood faster than the drain cannot hold the cycle.
        """
        for _ in range(self._config.write_ring):
            sample = self._write_samples.try_recv()
            if sample is None:
                return
            key = str(sample.key_expr)
            if key in self._write_keys:
                self._dropped += key in self._carried
                self._carried.pop(key, None)  # re-inserted last: the carried keep their arrival order
                self._carried[key] = sample
            else:
                self._dropped += 1

    def _take(self, verdict: WriteVerdict, source_ts: float, now: float) -> bool:
        """Apply an accepted write (True), or count a rejected one in the cycle's summary (False)."""
        if not verdict.accepted:
            self._write_rejects += 1
            self._rejections.add(verdict)
            return False
        assert verdict.path is not None  # a Good verdict names its tag
        if verdict.reported is not None:  # the plant reports a failed sensor: the tag goes Bad, its value stays
            self._space.report(verdict.path, verdict.reported, source_ts, now)
        else:
            assert verdict.value is not None  # a Good write carries a value
            self._space.set(verdict.path, verdict.value, source_ts, now)
        self._control.apply_tuning(verdict.path, verdict.value)
        self._retain_now |= verdict.path in RETAINED_OP  # an operator's order is kept at once
        if verdict.path.startswith("field/"):
            self._last_field_mono = time.monotonic()
            self._last_field_source = source_ts
        return True

    def _invalid_measurements(self, mono: float) -> tuple[str, ...]:
        """The measurements the controller cannot use this cycle: reported Bad, not written lately, or frozen."""
        space, timeout = self._space, self._config.field_timeout_s
        frozen = self._freeze_check.step(space.value)
        invalid = []
        for path in MEASUREMENT_PATHS:
            reported = space.reported(path)
            if reported is not None:
                invalid.append(f"{path} {reported.name}")
            elif space.age(path, mono) > timeout:
                invalid.append(f"{path} stale")
            elif path in frozen:
                invalid.append(f"{path} frozen")
        return tuple(invalid)

    def _field_fresh(self, mono: float) -> bool:
        """Drain the plant's liveliness events; True if it is present and its field data recent."""
        while (sample := self._plant_events.try_recv()) is not None:
            present = sample.kind == zenoh.SampleKind.PUT
            if present != self._plant_present:
                _log.info("plant %s", "present" if present else "lost")
            self._plant_present = present
        self._plant_change = self._plant_watchdog.step(mono, self._plant_present, self._last_field_mono)
        return self._plant_watchdog.status is StatusCode.Good

    def _diagnostics(self, index: int, fresh: bool) -> list[tuple[str, bool | int | float]]:
        """The diag/ctrl/* values of this cycle (times in wall-clock ms)."""
        pacer = self._pacer
        if index % _STATS_EVERY == 0:
            self._jitter_p99 = pacer.jitter.stats()[1]
        values: list[tuple[str, bool | int | float]] = [
            ("diag/ctrl/cycle_count", min(index, UINT32_MAX)),
            ("diag/ctrl/overruns", min(pacer.overruns, UINT32_MAX)),
            ("diag/ctrl/cycle_time_ms", self._control.cycle_time_s * 1e3),
            ("diag/ctrl/exec_time_ms", pacer.last_exec_s * 1e3),
            ("diag/ctrl/jitter_p99_ms", self._jitter_p99 * 1e3),
            ("diag/ctrl/plant_alive", fresh),
            ("diag/ctrl/write_rejects", min(self._write_rejects, UINT32_MAX)),
            ("diag/ctrl/writes_dropped", min(self._dropped, UINT32_MAX)),
        ]
        if self._last_field_source is not None:
            age_ms = (time.time() - self._last_field_source) * 1e3  # unix clocks of writer and server
            values.append(("diag/ctrl/field_age_ms", min(max(age_ms, 0.0), _FIELD_AGE_MAX_MS)))
        return values

    def _quality(self, stepped: bool) -> dict[Group, StatusCode]:
        """The quality of each group of tags this cycle (the rules in ``server_controller._server_space``)."""
        plant = self._plant_watchdog.status
        held = StatusCode.UncertainLastUsableValue if self._stepped else StatusCode.BadWaitingForInitialData
        return {
            "op": StatusCode.Good,
            "ctrl": StatusCode.Good if stepped else held,
            "field": plant,
            "diag/plant": plant,
            "diag/ctrl": StatusCode.Good,
        }

    def _publish_frame(self, quality: dict[Group, StatusCode]) -> list[tuple[str, bytes]]:
        """Encode the ctrl/* tags and publish them at once as the cycle frame; the encoded tags.

        Before the diagnostics and the other 51 tags are even encoded: the plant's commands
        leave the server within about 0.1 ms of the control step (benchmarks/exchange.py).
        """
        ctrl = self._space.publish(quality, framed=True)
        if not self._external_lost:  # a lost PLC sends the plant nothing: it holds its commands (fail-as-set)
            self._frame_pub.put(encode_frame(ctrl))
        return ctrl

    def _publish_snapshot(
        self,
        quality: dict[Group, StatusCode],
        *,
        publish: bool,
        ctrl: list[tuple[str, bytes]],
        stale_before: float | None = None,
    ) -> dict[str, bytes]:
        """Encode every tag (ctrl/* given, already encoded), publish it if asked; the new snapshot (key -> DataValue JSON)."""
        encoded = ctrl + self._space.publish(quality, stale_before, framed=False)
        if publish:
            for (_, payload), publisher in zip(encoded, self._publishers, strict=True):
                publisher.put(payload)
        return {key: payload for key, (_, payload) in zip(self._tag_keys, encoded, strict=True)}


def _bytes_of(payload: zenoh.ZBytes | None) -> bytes | None:
    """An attachment as bytes, None if there is none."""
    return payload.to_bytes() if payload is not None else None


def _degraded(invalid: tuple[str, ...]) -> tuple[bool, bool]:
    """Per side (port, starboard), whether a measurement of that shaftline is among the ``invalid`` ones."""
    return tuple(any(i.startswith(f"field/{side}/") for i in invalid) for side in SIDES)  # type: ignore[return-value]


def _measurement_alarm(invalid: tuple[str, ...], now: float) -> bytes:
    """The measurement_invalid alarm: raised naming the degraded shaftlines and the measurements at fault, cleared when all are valid again."""
    if invalid:
        change = WatchdogChange(True, StatusCode.BadSensorFailure if any(" Bad" in i for i in invalid) else StatusCode.UncertainLastUsableValue)
        held = [side for side, h in zip(SIDES, _degraded(invalid), strict=True) if h]
        kept = [side for side in SIDES if side not in held]
        rest = f"; {kept[0]} keeps its control" if kept else ""
        message = (
            f"{' and '.join(held)} shaftline degraded: measurements invalid: {', '.join(invalid)}; its integrators "
            f"frozen, ctrl/{{{','.join(held)}}}/* held at their last values{rest}"
        )
    else:
        change, message = WatchdogChange(False, StatusCode.Good), "measurements valid again: control resumed"
    return alarm_event("measurement_invalid", change, message, now)


def _reply_status(query: zenoh.Query, status: StatusCode, message: str) -> None:
    """Finish an acknowledged write with ``{"status", "message"}``: an ok reply if Good, else an error reply."""
    with query:
        payload = encode_write_reply(status, message[:1024])
        if status is StatusCode.Good:
            query.reply(query.key_expr, payload, encoding=JSON_ENCODING)
        else:
            query.reply_err(payload, encoding=JSON_ENCODING)


@dataclass(frozen=True)
class PreparedController:
    """What a controller needs before it goes on the network: its automation and its control task, kernels loaded (or its PLC reached)."""

    automation: AutomationConfig
    control: ControlTask | ExternalControl


def prepare_controller(
    config: TagServerConfig, external: Callable[[AutomationConfig], ExternalControl] | None = None
) -> PreparedController:
    """Load the ship's automation and make the control task (a compiled one loads, or compiles first: said on the log).

    ``external``: the control step is another's (``controller --external``): it is made of the
    automation (its cycle) instead of the task, and raises what it raises (a bad map, a PLC not
    reached).

    Raises:
        UserError: a bad ship file, or a spin the wall period cannot hold.
    """
    automation = load_automation(config.ship, config.cycle_time_s)
    check_spin(config.spin_s, automation.cycle_time_s / config.time_scale)
    if external is not None:
        return PreparedController(automation, external(automation))
    make = functools.partial(ControlTask, automation, config.model)
    control = compiled_with_notice(_log, "controller", _COMPILE_S, make) if compiles_first(config.model) else make()
    return PreparedController(automation, control)


def run_tag_server(config: TagServerConfig, stop: threading.Event, prepared: PreparedController) -> ServerStats:
    """Open the controller's zenoh session, serve and control until ``stop`` is set.

    Raises:
        UserError: a bad ship file, or a session zenoh refuses to open (e.g. the port is in use).
    """
    automation, control = prepared.automation, prepared.control
    try:
        if config.rt_priority is not None:  # before the session: zenoh's threads inherit the policy
            enter_real_time(config.rt_priority, _log)
        zenoh_config = config.network.config("controller", listen=config.listen, connect=config.connect, bench=config.bench)
        with open_session(zenoh_config) as session, TagServer(session, config, automation, control) as server:
            period_ms = automation.cycle_time_s * 1e3
            _log.info(
                "bench %r on %s: %s, cycle %.4g ms, time scale %g (wall period %.4g ms), spin %.3g ms",
                config.bench,
                ", ".join(endpoints_of(zenoh_config, "listen")) or "no endpoint",
                control.describe if isinstance(control, ExternalControl) else f"{config.model} model",
                period_ms,
                config.time_scale,
                period_ms / config.time_scale,
                config.spin_s * 1e3,
            )
            return server.run(stop)
    except ProtocolError as error:
        raise UserError(str(error)) from None
    finally:
        if isinstance(control, ExternalControl):
            control.close()


def describe_stats(stats: ServerStats) -> str:
    """One line summing up a run, for the log at exit."""
    return (
        f"{stats.cycles} cycles, {stats.overruns} overruns ({stats.resyncs} resyncs), start lateness "
        f"p50 {stats.jitter_p50_ms:.3f} ms, p99 {stats.jitter_p99_ms:.3f} ms, max {stats.jitter_max_ms:.3f} ms, "
        f"{stats.write_rejects} writes rejected"
    )

