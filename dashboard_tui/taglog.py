"""The tag logger: every exchanged DataValue and event to a long CSV, from a thread of its own.

The format is ``dashboard_tui.log_format``'s, the queue ``dashboard_tui.log_queue``'s and the
file rotation ``dashboard_tui.log_rotation``'s; here the subscriptions, the writer thread and
the side file.

File format (DESIGN.md, "Files"): UTF-8 CSV, header once per file, one row per sample,
columns exactly ``recv_time,key,value,status,source_ts,server_ts,seq``:

================  ===========================================================================
column            tag sample (``hil/<bench>/tag/<path>``)
================  ===========================================================================
``recv_time``     when the logger received it, ISO 8601 UTC with microseconds and ``Z``
``key``           the full zenoh key, e.g. ``hil/bench/tag/field/ship/speed``
``value``         the value as JSON: ``12.5``, ``true``, ``"text"``; empty for null (Bad)
``status``        the StatusCode name, e.g. ``Good``
``source_ts``     the DataValue's source timestamp, unix seconds (shortest exact repr)
``server_ts``     the DataValue's server timestamp, unix seconds
``seq``           the DataValue's per-tag sequence number
================  ===========================================================================

A plant frame (``hil/<bench>/frame/plant``, protocol.frame: every field/* and diag/plant/*
value the plant exchanged, republished by the server as it takes each of the plant's write
batches) is logged one row per value, as a tag sample whose ``key`` is the frame's key and
the tag's path, ``hil/<bench>/frame/plant/<path>``, e.g.
``hil/bench/frame/plant/field/ship/speed``: so the log holds every field value at the plant's
rate (100 rows a second per tag at the default 10 ms step), with its source timestamp (the
plant's step) and its ``seq`` (the server's count of that tag's values, one more a step), beside
the cycle's samples of the same tags on their own keys (``.../tag/field/ship/speed``, 20 a
second, ``seq`` counting the cycles), which the comparison with offline runs reads. Only the
values whose path matches ``pattern`` are logged; ``plant_frames`` False logs the cycle's alone.

Other rows (ours, the contract leaves them to us):

- an event (``hil/<bench>/event/<kind>``): ``value`` is the event's JSON text as received,
  ``status`` its ``status`` field and ``source_ts`` its ``time`` field when it has them,
  ``server_ts`` and ``seq`` empty;
- a liveliness change (``hil/<bench>/alive/<role>``): ``value`` ``true`` when the token
  appears, ``false`` when it goes, the other columns empty;
- a payload that is not a valid DataValue: ``value`` its text, ``status``
  ``BadDecodingError``, the timestamps and ``seq`` empty.

Side file ``<FILE>.meta.json``: bench id, pattern, endpoints, start and stop times, the
catalogue (the browse reply, null until the server answered), the files written, and the
row and drop counts; rewritten atomically when any of these changes and at the end.

Never blocking the bench: zenoh callbacks only stamp the receive time and append the raw
payload to a bounded queue (:class:`DropOldestQueue`); when the writer falls behind, the
oldest records go and are counted, and the count is logged (``logging``, at most once a
second) and shown in the panel. The writer thread decodes, formats and writes everything
queued every ``flush_interval_s`` (default 0.2 s, at most 0.5 s) and flushes the file, so a
crash loses at most that much. Rotation: past ``max_bytes`` the file is closed and
``<stem>.<n><suffix>`` opened (``run.csv``, ``run.1.csv``, ``run.2.csv``, ...), each with
its header; with ``keep``, opening one part more than that removes the oldest (the side file
lists the parts kept in ``files`` and those removed in ``removed``). :meth:`TagLogger.stop` undeclares the subscribers first, then writes and
flushes every queued row before it returns; ``hil-bench log`` calls it on SIGTERM/SIGINT.
"""

from __future__ import annotations

import json
import logging
import math
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import zenoh
from pydantic import BaseModel, ConfigDict, Field, field_validator

from dashboard_tui.log_format import LOG_COLUMNS, META_FORMAT, LogRecord, format_line, frame_records, iso_utc, meta_path
from dashboard_tui.log_queue import DropOldestQueue
from dashboard_tui.log_rotation import RotatingCsv
from protocol.catalogue import Catalogue, decode_browse
from protocol.errors import DecodeError
from protocol.frame import PLANT_FRAME, PLANT_GROUPS
from protocol.keys import (
    DEFAULT_BENCH,
    alive_key,
    alive_pattern,
    browse_key,
    event_pattern,
    frame_key,
    tag_pattern,
    validate_bench_id,
    validate_pattern,
)
from runtime.undeclare import undeclare_all

__all__ = ["SETTLE_MOST_S", "SETTLE_QUIET_S", "LoggerConfig", "LoggerStats", "TagLogger", "browse_once"]

_log = logging.getLogger(__name__)

_DROP_REPORT_INTERVAL_S: Final = 1.0  # at most one "fell behind" line a second in the process log
_BROWSE_RETRY_S: Final = 1.0  # the server may come up after the logger: ask again this often
# Ours: once the plant has gone, the frames of its last steps still in the server come within
# milliseconds; a second without one means none is left (a stalled server aside), and a plant
# still running (frames every step) is not waited for beyond SETTLE_MOST_S.
SETTLE_QUIET_S: Final = 1.0
SETTLE_MOST_S: Final = 3.0


class LoggerConfig(BaseModel):
    """What the tag logger records, where, and how it bounds its memory and files."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    out: Path = Field(description="CSV file to write; rotated parts are named after it (no unit).")
    bench: str = Field(default=DEFAULT_BENCH, description="Bench id, the second chunk of every key (no unit).")
    pattern: str = Field(default="**", description="Tag path pattern to log, zenoh wildcards allowed (no unit).")
    events: bool = Field(default=True, description="Also log hil/<bench>/event/** and liveliness changes (no unit).")
    plant_frames: bool = Field(
        default=True,
        description="Also log the plant frames: every field/* and diag/plant/* value at the plant's rate (no unit).",
    )
    max_bytes: int | None = Field(
        default=None,
        ge=1024,
        description="Rotate to a new file once the current one exceeds this size (bytes); None: never.",
    )
    keep: int | None = Field(
        default=None,
        ge=1,
        description="Files kept, the current one included: a new one removes the oldest (1); None: all.",
    )
    # 200 000 records: 70 s of the bench's ~2 800 samples/s at time scale 2, about 40 MB.
    queue_capacity: int = Field(
        default=200_000, ge=1, description="Records held for the writer at most; beyond, the oldest drop (1)."
    )
    # 0.2 s: well inside the 0.5 s, and a few hundred rows per write at the bench's rate.
    flush_interval_s: float = Field(
        default=0.2, gt=0.0, le=0.5, description="Longest time between two flushes of the file (s)."
    )
    connect: tuple[str, ...] = Field(default=(), description="Zenoh endpoints, recorded in the side file (no unit).")

    @field_validator("bench")
    @classmethod
    def _bench_id(cls, bench: str) -> str:
        """A bench id of the key layout."""
        return validate_bench_id(bench)

    @field_validator("pattern")
    @classmethod
    def _pattern(cls, pattern: str) -> str:
        """A tag path pattern of the key layout, canonical."""
        return validate_pattern(pattern)


@dataclass(frozen=True)
class LoggerStats:
    """How far the logger has got: records received, rows written per kind, drops, files."""

    received: int
    rows: int
    tag_rows: int
    event_rows: int
    alive_rows: int
    dropped: int
    files: tuple[Path, ...]
    catalogue_known: bool
    frame_rows: int = 0  # the plant frames' values, one row each

    def describe(self) -> str:
        """One line: rows, kinds, drops and files."""
        files = ", ".join(str(p) for p in self.files) or "no file"
        return (
            f"{self.rows} rows ({self.tag_rows} tag samples, {self.frame_rows} plant-frame values, {self.event_rows} events, "
            f"{self.alive_rows} liveliness changes), {self.dropped} dropped, in {files}"
        )


@dataclass
class _Counts:
    """Rows written so far, per kind (the writer thread's alone)."""

    tag: int = 0
    event: int = 0
    alive: int = 0
    frame: int = 0  # rows of plant-frame values
    files: list[Path] = field(default_factory=list)

    @property
    def rows(self) -> int:
        """Rows of every kind."""
        return self.tag + self.event + self.alive + self.frame


class TagLogger:
    """Subscribes to the bench's tags (and events, liveliness) on an open session and writes the CSV log."""

    def __init__(self, session: zenoh.Session, config: LoggerConfig, *, clock: Any = time.time) -> None:
        """A logger on ``session``; nothing is declared or opened until :meth:`start`.

        Args:
            session: an open zenoh session (the logger's own, or the panel's).
            config: what to log and where.
            clock: the receive-time clock (unix s), injectable for tests.
        """
        self._session = session
        self.config = config
        self._clock = clock
        self._queue: DropOldestQueue[LogRecord] = DropOldestQueue(config.queue_capacity)
        self._stop = threading.Event()
        self._cancel = zenoh.CancellationToken()  # interrupts a browse query in flight at stop
        self._declared: list[Any] = []
        self._token: Any = None
        self._counts = _Counts()
        self._catalogue: Catalogue | None = None
        self._meta_dirty = threading.Event()
        self._started_at: float | None = None
        self._stopped_at: float | None = None
        self._threads: list[threading.Thread] = []
        self._started = False
        self._closed = False
        self._pattern = zenoh.KeyExpr(config.pattern)
        self._matches: dict[str, bool] = {}  # plant-frame paths against the pattern, as met
        self._frame_at = -math.inf  # monotonic time the last plant frame arrived

    # ------------------------------------------------------------------ life cycle

    def start(self) -> None:
        """Open the file, start the writer and browse threads, then subscribe."""
        if self._started:
            return
        self._started = True
        self._started_at = self._clock()
        self._csv = RotatingCsv(self.config.out, self.config.max_bytes, self.config.keep)
        self._counts.files = self._csv.parts
        self._write_meta()
        self._threads = [
            threading.Thread(target=self._run_writer, name="taglog-writer", daemon=True),
            threading.Thread(target=self._run_browse, name="taglog-browse", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        self._declare()

    def _declare(self) -> None:
        """The subscribers (callbacks: they only stamp and queue) and the logger's liveliness token."""
        s, bench = self._session, self.config.bench
        self._declared.append(s.declare_subscriber(tag_pattern(self.config.pattern, bench=bench), self._on_tag))
        if self.config.plant_frames and _may_match_plant(self.config.pattern):
            self._declared.append(s.declare_subscriber(frame_key(PLANT_FRAME, bench=bench), self._on_frame))
        if self.config.events:
            self._declared.append(s.declare_subscriber(event_pattern("**", bench=bench), self._on_event))
            self._declared.append(
                s.liveliness().declare_subscriber(alive_pattern(bench=bench), self._on_alive, history=True)
            )
        self._token = s.liveliness().declare_token(alive_key("logger", bench=bench))

    def settle(self, quiet_s: float = SETTLE_QUIET_S, most_s: float = SETTLE_MOST_S) -> bool:
        """Log on until no plant frame has come for ``quiet_s`` (at most ``most_s``); whether they went quiet.

        Once the plant has stopped, its last steps' frames may still be on their way through the
        server: `up` stops the plant first and its logger after, which settles before it stops.
        """
        deadline = time.monotonic() + most_s
        while True:
            quiet_at, now = self._frame_at + quiet_s, time.monotonic()
            if now >= quiet_at:
                return True
            if now >= deadline:
                return False
            time.sleep(min(quiet_at, deadline) - now)

    def stop(self) -> LoggerStats:
        """Unsubscribe, write and flush every queued row, close the file, finish the side file.

        Safe to call twice and before start; returns the final statistics.
        """
        if self._started and not self._closed:
            self._closed = True
            undeclare_all(reversed(self._declared))  # callback subscribers first: they would hang the exit
            self._declared.clear()
            if self._token is not None:
                undeclare_all([self._token])
                self._token = None
            self._stop.set()
            self._cancel.cancel()  # type: ignore[no-untyped-call]  # zenoh's stub leaves cancel() unannotated
            for thread in self._threads:
                thread.join()
            self._stopped_at = self._clock()
            self._write_meta()
        return self.stats()

    def __enter__(self) -> TagLogger:
        """Start, and stop on every way out."""
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        """Stop: every queued row is written."""
        self.stop()

    def stats(self) -> LoggerStats:
        """The counts so far (written rows lag received records by up to one flush interval)."""
        c = self._counts
        return LoggerStats(
            received=self._queue.received,
            rows=c.rows,
            tag_rows=c.tag,
            frame_rows=c.frame,
            event_rows=c.event,
            alive_rows=c.alive,
            dropped=self._queue.dropped,
            files=tuple(c.files),
            catalogue_known=self._catalogue is not None,
        )

    # ------------------------------------------------------------------- callbacks

    def _on_tag(self, sample: zenoh.Sample) -> None:
        """A tag sample: stamp and queue (nothing else on zenoh's thread)."""
        self._queue.put(LogRecord(self._clock(), str(sample.key_expr), sample.payload.to_bytes(), "tag"))

    def _on_frame(self, sample: zenoh.Sample) -> None:
        """A plant frame: stamp and queue whole (the writer cuts it into rows)."""
        self._frame_at = time.monotonic()
        self._queue.put(LogRecord(self._clock(), str(sample.key_expr), sample.payload.to_bytes(), "frame"))

    def _on_event(self, sample: zenoh.Sample) -> None:
        """An event: stamp and queue."""
        self._queue.put(LogRecord(self._clock(), str(sample.key_expr), sample.payload.to_bytes(), "event"))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        """A liveliness token appearing (PUT) or going (DELETE)."""
        present = sample.kind == zenoh.SampleKind.PUT
        self._queue.put(LogRecord(self._clock(), str(sample.key_expr), b"true" if present else b"false", "alive"))

    # --------------------------------------------------------------------- threads

    def _run_writer(self) -> None:
        """Write what is queued every flush interval; once more after stop, then close."""
        reported_drops, reported_at = 0, -math.inf
        try:
            while not self._stop.wait(self.config.flush_interval_s):
                self._write_batch()
                dropped = self._queue.dropped
                now = time.monotonic()
                if dropped > reported_drops and now - reported_at >= _DROP_REPORT_INTERVAL_S:
                    _log.warning(
                        "tag logger fell behind: %d records dropped (%d in all)", dropped - reported_drops, dropped
                    )
                    reported_drops, reported_at = dropped, now
            self._write_batch()
        finally:
            self._csv.close()
        if self._queue.dropped > reported_drops:
            _log.warning("tag logger dropped %d records in all", self._queue.dropped)

    def _write_batch(self) -> None:
        """Format and write every queued record, flush, and refresh the side file if needed."""
        records: list[LogRecord] = []
        counts = self._counts
        for record in self._queue.drain():
            if record.kind == "frame":
                values = frame_records(record, self._wanted)
                counts.frame += len(values)
                records += values
                continue
            if record.kind == "tag":
                counts.tag += 1
            elif record.kind == "event":
                counts.event += 1
            else:
                counts.alive += 1
            records.append(record)
        rotated = self._csv.write_lines(format_line(r) for r in records)
        self._csv.flush()
        if rotated or self._meta_dirty.is_set():
            self._meta_dirty.clear()
            self._write_meta()

    def _wanted(self, path: str) -> bool:
        """True if a plant frame's value of ``path`` matches the logger's pattern (the writer thread's alone)."""
        wanted = self._matches.get(path)
        if wanted is None:
            if len(self._matches) >= 4096:  # a forged frame's made-up paths: never an unbounded cache
                self._matches.clear()
            wanted = self._matches[path] = self._pattern.intersects(zenoh.KeyExpr(path))
        return wanted

    def _run_browse(self) -> None:
        """Ask the server for the catalogue until it answers (it may start after the logger)."""
        key = browse_key(bench=self.config.bench)
        while not self._stop.is_set():
            catalogue = browse_once(self._session, key, _BROWSE_RETRY_S, self._cancel)
            if catalogue is not None:
                self._catalogue = catalogue
                self._meta_dirty.set()
                return
            self._stop.wait(_BROWSE_RETRY_S)

    # ------------------------------------------------------------------ side file

    def _write_meta(self) -> None:
        """Rewrite ``<FILE>.meta.json`` atomically (write a temporary file, then rename)."""
        c = self.config
        stats = self.stats()
        rotating: RotatingCsv | None = getattr(self, "_csv", None)  # opened by start()
        meta = {
            "format": META_FORMAT,
            "bench": c.bench,
            "pattern": c.pattern,
            "events": c.events,
            "plant_frames": c.plant_frames,
            "connect": list(c.connect),
            "columns": list(LOG_COLUMNS),
            "started": iso_utc(self._started_at) if self._started_at is not None else None,
            "stopped": iso_utc(self._stopped_at) if self._stopped_at is not None else None,
            "files": [p.name for p in stats.files],
            "rows": stats.rows,
            "dropped": stats.dropped,
            "max_bytes": c.max_bytes,
            "keep": c.keep,
            "removed": [p.name for p in rotating.removed] if rotating is not None else [],
            "catalogue": self._catalogue.browse() if self._catalogue is not None else None,
        }
        target = meta_path(c.out)
        temporary = target.with_name(target.name + ".tmp")
        temporary.write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")
        os.replace(temporary, target)


def browse_once(
    session: zenoh.Session, key: str, timeout_s: float, cancel: zenoh.CancellationToken | None = None
) -> Catalogue | None:
    """The catalogue from one browse query on ``key``, or None if no valid reply came within ``timeout_s`` (s)."""
    try:
        for reply in session.get(key, timeout=timeout_s, cancellation_token=cancel):
            if reply.ok is not None:
                try:
                    return decode_browse(reply.ok.payload)
                except DecodeError as error:
                    _log.warning("browse reply not understood: %s", error)
    except zenoh.ZError as error:
        _log.debug("browse failed: %s", error)
    return None


def _may_match_plant(pattern: str) -> bool:
    """True if the tag pattern can match a tag the plant frame carries (field/*, diag/plant/*)."""
    expr = zenoh.KeyExpr(pattern)
    return any(expr.intersects(zenoh.KeyExpr(group + "**")) for group in PLANT_GROUPS)


