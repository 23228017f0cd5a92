"""``hil-bench log-convert``: a long tag log to a wide CSV, one column per tag, one row per distinct time.

Definition of the wide table (ours; the contract asks for "one column per tag, pandas-friendly"):

- columns: ``time_s`` (seconds since the first row), ``unix_time_s``, then one column per
  tag path seen in the log, named by the path and its unit (``field/ship/speed [kn]``; the
  path alone without a unit or without the catalogue), in catalogue order when the side file
  has the catalogue, else in order of first appearance;
- rows: one per distinct time, the time being each tag sample's ``source_ts`` (default),
  the logger's ``recv_time`` or the ``server_ts``, rounded to ``resolution_s`` (default
  1 ms: a controller cycle publishes all its tags within a fraction of a millisecond, and
  the fastest step on the bench is 10 ms / time scale);
- cells: sample and hold, every tag's latest value at or before the row's time; empty
  before a tag's first value and while its value is null (a Bad status). Booleans are
  written 1 and 0, so that every column of the default catalogue is numeric; numbers as in
  the log; strings as text.

Source timestamps arrive almost, not exactly, in order (the plant's field values carry the
plant's time, the controller's outputs the cycle's), so rows are re-ordered in a window of
``reorder_window_s`` (default 10 s) of log time before they are emitted: memory stays bounded
for a log of any length. A sample whose time has been written out already cannot take its
place: it is held from the next row on if it is newer than the tag's held value, else
dropped (the server republishes an unchanged operator input with its old source time every
cycle: those are dropped, being no news); one that disagrees with the held value is counted
as late.

The plant frame's rows (``hil/<bench>/frame/plant/<path>``: every field/* and diag/plant/*
value at the plant's rate) are samples of their tags like the cycle's rows of the same tags,
so the wide table has a row per plant step; a cycle's row that repeats a framed value sets
the same value at the same time.

Event and liveliness rows are not tags and are left out; a truncated last line (a logger
killed mid-row) is skipped, as is any row that does not parse (both counted).
"""

from __future__ import annotations

import csv
import heapq
import json
import math
import sys
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal, Protocol

from dashboard_tui.replay import check_tag_log, iter_log_lines, read_meta
from dashboard_tui.log_format import parse_iso_utc, parse_unix_time
from runtime.errors import UserError

__all__ = [
    "DEFAULT_REORDER_WINDOW_S",
    "DEFAULT_RESOLUTION_S",
    "MAX_COLUMNS",
    "ConvertStats",
    "TimeBase",
    "column_name",
    "convert_to_wide",
    "run_convert_command",
    "wide_cell",
]

TimeBase = Literal["source", "recv", "server"]
DEFAULT_RESOLUTION_S: Final = 0.001
MAX_COLUMNS: Final = 2000
"""Most distinct tags a wide table takes: the catalogue has about a hundred, a log of many benches a few hundred."""
DEFAULT_REORDER_WINDOW_S: Final = 10.0  # far beyond the ~1 s by which source times can trail receive order
_TAG_MARK: Final = "/tag/"
_FRAME_MARK: Final = "/frame/plant/"  # a plant frame's value (dashboard_tui.taglog)


def _tag_path(key: str) -> str | None:
    """The tag path of a tag row's or a plant-frame row's key, None for any other key."""
    for mark in (_TAG_MARK, _FRAME_MARK):
        cut = key.find(mark)
        if cut >= 0:
            return key[cut + len(mark) :]
    return None


@dataclass(frozen=True)
class ConvertStats:
    """What a conversion did."""

    rows_in: int  # tag rows read
    rows_out: int  # wide rows written
    columns: int  # tag columns
    skipped: int  # rows that did not parse, truncated last lines included
    late: int  # samples older than the rows already written that disagreed with the held value


@dataclass(frozen=True, slots=True)
class _Sample:
    """One tag sample on its tick (time / resolution, an integer)."""

    tick: int
    path: str
    cell: str


def column_name(path: str, unit: str | None) -> str:
    """A wide column's name: the tag path, and its unit in brackets when it has one (``field/ship/speed [kn]``)."""
    return f"{path} [{unit}]" if unit else path


def wide_cell(value_text: str) -> str:
    """The wide table's cell for a log ``value`` column: booleans as 1/0, strings unquoted, null empty."""
    if value_text in ("", "null"):
        return ""
    if value_text == "true":
        return "1"
    if value_text == "false":
        return "0"
    if value_text.startswith('"'):
        try:
            text = json.loads(value_text)
        except ValueError:
            return value_text
        return text if isinstance(text, str) else value_text
    return value_text


def _tag_samples(
    files: Sequence[Path], time_base: TimeBase, resolution_s: float, counts: dict[str, int]
) -> Iterator[_Sample]:
    """The tag rows of the log files, in file order, as samples on ticks."""
    for path in files:
        for fields in iter_log_lines(path):
            sample = _sample(fields, time_base, resolution_s)
            if sample is None:
                if len(fields) != 7 or _tag_path(fields[1]) is not None:
                    counts["skipped"] += 1
                continue
            counts["rows_in"] += 1
            yield sample
        counts["skipped"] += _truncated_tail(path)


def _sample(fields: list[str], time_base: TimeBase, resolution_s: float) -> _Sample | None:
    """A tag row as a sample, None if it is not a tag row or does not parse."""
    if len(fields) != 7:
        return None
    recv, key, value, _status, source_ts, server_ts, _seq = fields
    path = _tag_path(key)
    if path is None or not key.startswith("hil/"):
        return None
    try:
        moment = {
            "source": lambda: parse_unix_time(source_ts),
            "server": lambda: parse_unix_time(server_ts),
            "recv": lambda: parse_iso_utc(recv),
        }[time_base]()
    except ValueError:
        return None
    if not math.isfinite(moment):
        return None
    return _Sample(round(moment / resolution_s), path, wide_cell(value))


def _truncated_tail(path: Path) -> int:
    """1 if the file's last line has no newline (a row cut short), else 0."""
    with path.open("rb") as file:
        file.seek(0, 2)
        if file.tell() == 0:
            return 0
        file.seek(-1, 2)
        return 0 if file.read(1) == b"\n" else 1


def _columns(files: Sequence[Path], catalogue_order: Sequence[str]) -> list[str]:
    """The tag paths of the log: catalogue order first, then any other in order of appearance."""
    seen: dict[str, None] = {}
    for path in files:
        for fields in iter_log_lines(path):
            if len(fields) == 7 and (tag := _tag_path(fields[1])) is not None:
                seen.setdefault(tag, None)
    ordered = [p for p in catalogue_order if p in seen]
    return ordered + [p for p in seen if p not in set(ordered)]


def convert_to_wide(
    files: Sequence[Path],
    out: Path,
    *,
    time_base: TimeBase = "source",
    resolution_s: float = DEFAULT_RESOLUTION_S,
    reorder_window_s: float = DEFAULT_REORDER_WINDOW_S,
) -> ConvertStats:
    """Write the wide CSV of a long tag log (module docstring); two passes over the files.

    Args:
        files: the log's files, in order (the parts of a rotated log).
        out: the wide CSV to write.
        time_base: which time makes the rows: source_ts, recv_time or server_ts.
        resolution_s: times within this of each other share a row (s).
        reorder_window_s: how far back in log time a sample may arrive and still take its place (s).

    Raises:
        ValueError: a file that is not a tag log, more than MAX_COLUMNS tags, or a non-positive resolution.
    """
    if not resolution_s > 0.0:
        raise ValueError(f"the resolution must be > 0, got {resolution_s}")
    meta = read_meta(files[0])
    catalogue = meta.get("catalogue") if meta is not None else None
    listed = catalogue if isinstance(catalogue, list) else []
    described = [d for d in listed if isinstance(d, dict) and isinstance(d.get("path"), str)]
    order = [d["path"] for d in described]
    units = {d["path"]: d["unit"] for d in described if isinstance(d.get("unit"), str) and d["unit"] not in ("", "1")}
    columns = _columns(files, order)
    if len(columns) > MAX_COLUMNS:
        raise ValueError(
            f"{files[0]}: {len(columns)} distinct tags, more than the {MAX_COLUMNS} a wide table takes "
            "(a bench has about a hundred; every row would hold them all): not converted"
        )
    index = {path: i for i, path in enumerate(columns)}
    counts = {"rows_in": 0, "skipped": 0}
    window = max(int(round(reorder_window_s / resolution_s)), 0)
    decimals = max(0, -math.floor(math.log10(resolution_s)))
    with out.open("w", encoding="utf-8", newline="") as file:
        writer = csv.writer(file, lineterminator="\n")
        writer.writerow(["time_s", "unix_time_s", *(column_name(path, units.get(path)) for path in columns)])
        emitter = _Emitter(writer, len(columns), resolution_s, decimals)
        heap: list[tuple[int, int, _Sample]] = []
        newest = None
        for order_no, sample in enumerate(_tag_samples(files, time_base, resolution_s, counts)):
            heapq.heappush(heap, (sample.tick, order_no, sample))
            newest = sample.tick if newest is None else max(newest, sample.tick)
            while heap and heap[0][0] < newest - window:
                emitter.take(heapq.heappop(heap)[2], index)
        while heap:
            emitter.take(heapq.heappop(heap)[2], index)
        emitter.finish()
    return ConvertStats(counts["rows_in"], emitter.rows, len(columns), counts["skipped"], emitter.late)


class _RowWriter(Protocol):
    """What the emitter writes rows to (a csv writer)."""

    def writerow(self, row: Iterable[str], /) -> object:
        """Write one row."""
        ...


class _Emitter:
    """Applies samples in tick order and writes a row whenever the tick moves on."""

    def __init__(self, writer: _RowWriter, width: int, resolution_s: float, decimals: int) -> None:
        """Nothing held yet."""
        self._writer = writer
        self._held = [""] * width
        self._held_tick = [-(2**62)] * width  # the tick each held value came from
        self._resolution_s = resolution_s
        self._decimals = decimals
        self._tick: int | None = None
        self._first: int | None = None
        self.rows = 0
        self.late = 0

    def take(self, sample: _Sample, index: dict[str, int]) -> None:
        """Hold the sample's value; write the row of the previous tick first if this one is newer."""
        column = index[sample.path]
        if self._tick is not None and sample.tick < self._tick:
            self.late += self._held[column] != sample.cell
            if sample.tick < self._held_tick[column]:
                return  # older than the value held: no news
        elif self._tick is not None and sample.tick > self._tick:
            self._write()
        if self._tick is None or sample.tick > self._tick:
            self._tick = sample.tick
        self._held[column] = sample.cell
        self._held_tick[column] = max(self._held_tick[column], sample.tick)

    def _write(self) -> None:
        """The row of the current tick."""
        assert self._tick is not None
        if self._first is None:
            self._first = self._tick
        relative = (self._tick - self._first) * self._resolution_s
        unix = self._tick * self._resolution_s
        digits = self._decimals
        self._writer.writerow([f"{relative:.{digits}f}", f"{unix:.{digits}f}", *self._held])
        self.rows += 1

    def finish(self) -> None:
        """The last row."""
        if self._tick is not None:
            self._write()


def run_convert_command(
    files: Sequence[Path],
    wide: Path,
    *,
    time_base: TimeBase = "source",
    resolution_s: float = DEFAULT_RESOLUTION_S,
) -> int:
    """The ``hil-bench log-convert`` command; the exit code.

    Raises:
        UserError: a missing file or one that is not a tag log.
    """
    for path in files:
        if not path.is_file():
            raise UserError(f"{path}: no such file")
    try:
        for path in files:
            check_tag_log(path)  # before anything is read or written
    except ValueError as error:
        raise UserError(str(error)) from None
    except OSError as error:
        raise UserError(f"{error.filename}: {error.strerror}") from None
    if wide.is_dir():
        raise UserError(f"--wide {wide}: is a directory")
    if any(wide.resolve() == path.resolve() for path in files):
        raise UserError(f"--wide {wide}: is the log being converted")
    try:
        wide.parent.mkdir(parents=True, exist_ok=True)  # a new folder for the table, as simulate --out makes its own
    except OSError as error:
        raise UserError(f"--wide {wide}: cannot create {wide.parent}: {error.strerror}") from None
    try:
        stats = convert_to_wide(files, wide, time_base=time_base, resolution_s=resolution_s)
    except (ValueError, UnicodeDecodeError) as error:
        raise UserError(str(error)) from None
    except OSError as error:
        raise UserError(f"{wide}: {error.strerror}") from None
    print(
        f"hil-bench log-convert: {stats.rows_in} samples -> {stats.rows_out} rows x {stats.columns} tags in {wide}"
        f" ({stats.skipped} rows skipped, {stats.late} late samples)",
        file=sys.stderr,
    )
    return 0
