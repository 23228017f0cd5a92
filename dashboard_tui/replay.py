"""Replay of a tag log into the panel: the rows played back on their receive times, at a chosen speed, read-only.

:class:`LogReplay` is a panel Source over a tag log CSV (and its rotated parts, if the side
file lists them). A reader thread parses the rows ahead, in chunks, into a bounded queue (it waits
when the queue is full, so memory stays bounded whatever the log's size); :meth:`LogReplay.drain`
hands over the rows whose ``recv_time`` the replay clock has reached. The replay clock
starts at the first row's ``recv_time`` and runs at ``speed`` times the wall clock; it can
be paused. Writes are refused (the panel says so); the catalogue comes from the side file.

Rows become what a live bench would have delivered: tag rows (and the plant frame's rows,
``hil/<bench>/frame/plant/<path>``, as samples of their tags) DataValues (a row whose fields
do not make a valid DataValue is counted in ``skipped``, as is a truncated last line),
event rows events, liveliness rows presence changes.
"""

from __future__ import annotations

import csv
import functools
import json
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Collection, Iterable, Iterator
from pathlib import Path
from typing import Final

from pydantic import ValidationError

from dashboard_tui.source import Batch, EventSample, PresenceChange, TagSample
from dashboard_tui.log_format import LOG_COLUMNS, LogRow, meta_path, parse_row
from protocol.catalogue import Catalogue, TagDescriptor
from protocol.datavalue import DataValue, Scalar
from protocol.errors import KeyLayoutError
from protocol.frame import PLANT_FRAME
from protocol.keys import ParsedKey, parse_key
from protocol.status import from_name

__all__ = ["LogReplay", "ReplayItem", "check_tag_log", "iter_log_lines", "log_parts", "read_meta", "row_to_item"]

ReplayItem = TagSample | EventSample | PresenceChange

_QUEUE_CHUNKS: Final = 64  # chunks parsed ahead: 32 768 rows, ~25 s of the bench at time scale 1
# Rows cross from the reader to the panel in chunks: one lock per row made the two threads
# fight over the queue (measured: a replay at x10 fell to x5).
_CHUNK_ROWS: Final = 512
_END: Final = object()  # the reader's last item
_PLANT_FRAME_PREFIX: Final = PLANT_FRAME + "/"  # a log row hil/<bench>/frame/plant/<path> (dashboard_tui.taglog)


def iter_log_lines(path: Path) -> Iterator[list[str]]:
    """The data rows of one log file as CSV fields: header skipped, a last line without newline skipped.

    A row the CSV reader refuses (a field over its 128 KiB limit) comes as an empty list.

    A writer killed mid-row leaves a last line without its newline: it is dropped rather than
    read as a short row (the flush writes whole rows, so only the last one can be cut).

    Raises:
        ValueError: the file does not start with the tag log's header.
    """
    with path.open("r", encoding="utf-8", newline="") as file:
        _check_header(path, file.readline())
        rows = csv.reader(_complete_lines(file))
        while True:
            try:
                row = next(rows)
            except StopIteration:
                return
            except csv.Error:
                # A row the CSV reader refuses (a field beyond its size limit): read on, the row
                # given as no fields, which no consumer takes for a row (the reader goes on
                # with the next line).
                row = []
            yield row


def check_tag_log(path: Path) -> None:
    """Refuse a file that is not a tag log, saying what it looks like instead.

    Raises:
        ValueError: its first line is not the tag log's header (an offline run's time series,
            a wide table, any other file).
        OSError: it cannot be read.
    """
    with path.open("r", encoding="utf-8", errors="replace", newline="") as file:
        _check_header(path, file.readline(4096))


def _check_header(path: Path, header: str) -> None:
    """The tag log's header, or a ValueError naming what the file is instead."""
    columns = header.rstrip("\r\n").split(",")
    if columns == list(LOG_COLUMNS):
        return
    if columns[:1] == ["time_s"] and "unix_time_s" in columns[1:2]:
        kind = "a wide table of hil-bench log-convert"
    elif columns[:1] == ["time_s"]:
        kind = "the time series of an offline run (hil-bench simulate)"
    else:
        kind = f"its first line is {header.strip()[:60]!r}"
    raise ValueError(
        f"{path}: not a tag log ({kind}); a tag log is what up, panel --log or hil-bench log write, "
        f"with the header {','.join(LOG_COLUMNS)}"
    )


def _complete_lines(file: Iterable[str]) -> Iterator[str]:
    """The lines of ``file`` up to, not including, a last one without its newline."""
    for line in file:
        if not line.endswith("\n"):
            return
        yield line


def read_meta(log: Path) -> dict[str, object] | None:
    """The side file of a log, or None if there is none (or it does not parse)."""
    try:
        meta = json.loads(meta_path(log).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) else None


def log_parts(log: Path, meta: dict[str, object] | None) -> list[Path]:
    """The files of a log in order: those the side file lists (next to ``log``), else ``log`` alone.

    The list starts at ``log``, or, once a rotation that keeps the newest parts removed it
    (the side file's ``removed``), at the oldest part kept.
    """
    files = meta.get("files") if meta is not None else None
    removed = meta.get("removed") if meta is not None else None
    if isinstance(files, list) and files and all(isinstance(f, str) for f in files):
        if files[0] == log.name or (isinstance(removed, list) and log.name in removed):
            return [log.with_name(name) for name in files if log.with_name(name).exists()]
    return [log]


def _catalogue_of(meta: dict[str, object] | None) -> Catalogue | None:
    """The catalogue recorded in the side file, if it is valid."""
    descriptors = meta.get("catalogue") if meta is not None else None
    if not isinstance(descriptors, list):
        return None
    try:
        return Catalogue(TagDescriptor.model_validate(d) for d in descriptors)
    except (ValidationError, ValueError):
        return None


def _json_value(text: str) -> Scalar | None:
    """The value column read back: JSON, empty for null."""
    if text == "":
        return None
    try:
        value = json.loads(text)
    except RecursionError:  # nesting deeper than the parser's stack: not a value a bench logs
        raise ValueError("a tag value nested too deep") from None
    if isinstance(value, (dict, list)):
        raise ValueError("a tag value is a scalar")
    return value  # type: ignore[no-any-return]


@functools.lru_cache(maxsize=1024)
def _parsed_key(key: str) -> ParsedKey | None:
    """The key taken apart, None if it is not of the layout (cached: a log has a hundred keys or so)."""
    try:
        return parse_key(key)
    except KeyLayoutError:
        return None


def row_to_item(row: LogRow) -> ReplayItem | None:
    """What a live bench would have delivered for a log row; None for a row of another kind.

    Raises:
        ValueError: a tag row whose fields do not make a valid DataValue.
    """
    parsed = _parsed_key(row.key)
    if parsed is None:
        return None
    if parsed.kind == "frame" and parsed.rest.startswith(_PLANT_FRAME_PREFIX):  # a plant frame's value of a tag
        parsed = parsed._replace(kind="tag", rest=parsed.rest[len(_PLANT_FRAME_PREFIX) :])
    if parsed.kind == "tag":
        if row.source_ts is None or row.server_ts is None or row.seq is None:
            return TagSample(parsed.rest, None, row.recv_time, f"{row.status}: {row.value[:60]}")
        try:
            dv = DataValue(
                value=_json_value(row.value),
                status=from_name(row.status),
                source_ts=row.source_ts,
                server_ts=row.server_ts,
                seq=row.seq,
            )
        except (ValidationError, ValueError) as error:
            raise ValueError(f"{row.key}: {error}") from None
        return TagSample(parsed.rest, dv, row.recv_time)
    if parsed.kind == "event":
        try:
            payload = json.loads(row.value)
        except (ValueError, RecursionError):
            payload = None
        return EventSample(parsed.rest, payload if isinstance(payload, dict) else None, row.value, row.recv_time)
    if parsed.kind == "alive":
        return PresenceChange(parsed.rest, row.value == "true", row.recv_time)
    return None


class LogReplay:
    """A tag log played back as a read-only panel Source."""

    read_only = True

    def __init__(
        self,
        log: Path,
        speed: float = 1.0,
        *,
        clock: Callable[[], float] = time.monotonic,
        every_sample: Collection[str] | None = None,
    ) -> None:
        """Open ``log`` (and its parts) and start reading it ahead.

        Args:
            log: the tag log CSV (the first part if rotated).
            speed: log seconds played per wall-clock second (> 0).
            clock: a monotonic clock (s), injectable for tests.
            every_sample: the tag paths of which every sample is handed over; of the others
                only the newest of each drain (None: every sample), as BenchLink does.

        Raises:
            ValueError: a speed that is not positive, or a file that is not a tag log.
            FileNotFoundError: no such log.
        """
        if not speed > 0.0:
            raise ValueError(f"the replay speed must be > 0, got {speed}")
        meta = read_meta(log)
        self._parts = log_parts(log, meta)
        if not self._parts or not self._parts[0].is_file():
            raise FileNotFoundError(f"no tag log {log}")
        check_tag_log(self._parts[0])  # at once, not as an empty panel once the reader finds out
        self._log = log
        self.speed = float(speed)
        self._clock = clock
        self._catalogue = _catalogue_of(meta)
        self._catalogue_delivered = False
        self._queue: queue.Queue[list[object]] = queue.Queue(maxsize=_QUEUE_CHUNKS)
        self._stop = threading.Event()
        self._pending: deque[object] = deque()  # the current chunk, oldest first
        self._every_sample = None if every_sample is None else frozenset(every_sample)
        self._origin: float | None = None  # log time at the clock's start
        self._started = clock()
        self._paused_at: float | None = None
        self._done = False
        self.skipped = 0
        self.rows = 0
        self._queued_all = threading.Event()  # set once every row and the end mark are on the queue
        self._reader = threading.Thread(target=self._read, name="replay-reader", daemon=True)
        self._reader.start()

    @property
    def description(self) -> str:
        """The log and the speed."""
        return f"replay of {self._log.name} at x{self.speed:g}"

    @property
    def read_ahead(self) -> bool:
        """True once the reader has queued every row of the log and its end (drain sees them all from then on)."""
        return self._queued_all.is_set()

    @property
    def paused(self) -> bool:
        """True while the replay clock stands still."""
        return self._paused_at is not None

    def toggle_pause(self) -> None:
        """Stop or restart the replay clock."""
        now = self._clock()
        if self._paused_at is None:
            self._paused_at = now
        else:
            self._started += now - self._paused_at
            self._paused_at = None

    def now(self) -> float:
        """The replay clock: the log's time reached so far (unix s)."""
        if self._origin is None:
            return 0.0
        at = self._paused_at if self._paused_at is not None else self._clock()
        return self._origin + (at - self._started) * self.speed

    def drain(self) -> Batch:
        """The rows whose receive time the replay clock has reached."""
        due: list[object] = []
        now: float | None = None
        while not self._done:
            if not self._pending and not self._next_chunk():
                break
            item = self._pending[0]
            if item is _END:
                self._done = True
                break
            assert isinstance(item, (TagSample, EventSample, PresenceChange))
            if self._origin is None:
                self._origin = item.recv_time
                self._started = self._clock()
            if now is None:
                now = self.now()
            if item.recv_time > now:
                break
            due.append(self._pending.popleft())
        tags, superseded = self._latest_tags([i for i in due if isinstance(i, TagSample)])
        catalogue = None
        if self._catalogue is not None and not self._catalogue_delivered:
            self._catalogue_delivered = True
            catalogue = self._catalogue
        return Batch(
            tags=tags,
            events=[i for i in due if isinstance(i, EventSample)],
            presence=[i for i in due if isinstance(i, PresenceChange)],
            catalogue=catalogue,
            finished=self._done,
            superseded=superseded,
        )

    def _next_chunk(self) -> bool:
        """Take the next parsed chunk, if the reader has one ready."""
        try:
            self._pending.extend(self._queue.get_nowait())
        except queue.Empty:
            return False
        return True

    def _latest_tags(self, tags: list[TagSample]) -> tuple[list[TagSample], int]:
        """The samples to hand over (of the tags not in every_sample, the newest only) and how many were left out."""
        keep = self._every_sample
        if keep is None:
            return tags, 0
        newest = {sample.path: i for i, sample in enumerate(tags)}
        kept = [s for i, s in enumerate(tags) if s.path in keep or newest[s.path] == i]
        return kept, len(tags) - len(kept)

    def write(self, path: str, value: Scalar) -> None:
        """Refused: a replay is read-only (the panel does not call this; it says so instead)."""

    def _read(self) -> None:
        """The reader thread: parse every part's rows into chunks on the queue, then the end mark."""
        chunk: list[object] = []
        try:
            for part in self._parts:
                for fields in iter_log_lines(part):
                    item = self._parse(fields)
                    if item is not None:
                        chunk.append(item)
                    if len(chunk) >= _CHUNK_ROWS:
                        if not self._put(chunk):
                            return
                        chunk = []
        except (OSError, ValueError):
            self.skipped += 1  # an unreadable part ends the replay where it stands
        chunk.append(_END)
        if self._put(chunk):
            self._queued_all.set()

    def _parse(self, fields: list[str]) -> ReplayItem | None:
        """One row as a replay item, counting rows that do not parse."""
        try:
            item = row_to_item(parse_row(fields))
        except ValueError:
            self.skipped += 1
            return None
        self.rows += 1
        return item

    def _put(self, chunk: list[object]) -> bool:
        """Queue a chunk, waiting while the queue is full; False once the replay is closed."""
        while not self._stop.is_set():
            try:
                self._queue.put(chunk, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def close(self) -> None:
        """Stop the reader (safe to call twice)."""
        self._stop.set()
        self._reader.join()
