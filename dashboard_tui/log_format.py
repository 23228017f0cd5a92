"""The tag log's file format: its columns, how a record becomes a CSV line and a line becomes a row, its file names.

Columns exactly ``recv_time,key,value,status,source_ts,server_ts,seq`` (DESIGN.md, "Files");
what each holds for a tag sample, an event, a liveliness change and a payload that is no
DataValue is ``dashboard_tui.taglog``'s module docstring. ``format_line`` is the writer's fast
path, ``format_record`` the reference it is pinned to; ``parse_row`` reads a line back.
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Final, Literal, NamedTuple

from protocol.datavalue import Scalar, decode
from protocol.errors import DecodeError
from protocol.frame import split_frame
from protocol.status import StatusCode, is_bad

__all__ = [
    "LOG_COLUMNS",
    "META_FORMAT",
    "LogRecord",
    "LogRow",
    "RecordKind",
    "csv_line",
    "format_line",
    "format_record",
    "frame_records",
    "iso_utc",
    "meta_path",
    "parse_iso_utc",
    "parse_row",
    "parse_unix_time",
    "part_path",
    "value_text",
]

LOG_COLUMNS: Final = ("recv_time", "key", "value", "status", "source_ts", "server_ts", "seq")
META_FORMAT: Final = "hil-bench tag log 1"

RecordKind = Literal["tag", "event", "alive", "frame"]


class LogRecord(NamedTuple):
    """What a callback hands the writer: receive time, key, raw payload, and which kind of key."""

    recv_time: float  # unix s
    key: str
    payload: bytes  # the sample's payload; b"true"/b"false" for a liveliness change
    kind: RecordKind  # "frame": a plant frame, logged as its values' rows (frame_records)


@dataclass(frozen=True)
class LogRow:
    """One parsed row of a tag log; ``value`` is the column's text (JSON, or empty for null)."""

    recv_time: float  # unix s
    key: str
    value: str
    status: str
    source_ts: float | None
    server_ts: float | None
    seq: int | None


def iso_utc(t: float) -> str:
    """``t`` (unix s) as ISO 8601 UTC with microseconds: ``2025-05-01T12:00:00.123456Z``."""
    micros = round(t * 1e6)
    seconds, fraction = divmod(micros, 1_000_000)
    return f"{_iso_second(seconds)}.{fraction:06d}Z"


@functools.lru_cache(maxsize=4)
def _iso_second(seconds: int) -> str:
    """The date and time of a whole unix second (cached: a log's rows share their second by the thousand)."""
    return datetime.fromtimestamp(seconds, UTC).strftime("%Y-%m-%dT%H:%M:%S")


def parse_iso_utc(text: str) -> float:
    """Unix seconds of an ISO 8601 time; a time without an offset is read as UTC.

    Raises:
        ValueError: not an ISO 8601 time.
    """
    moment = datetime.fromisoformat(text)
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=UTC)
    return moment.timestamp()


_LATEST_TIME_S: Final = 32503680000.0  # 3000-01-01 UTC: a later timestamp is not a bench's


def parse_unix_time(text: str) -> float:
    """A logged timestamp (unix s), finite and between 1970 and the year 3000.

    Raises:
        ValueError: not a number, or one no clock of a bench gives (NaN, 1e308, negative).
    """
    t = float(text)
    if not 0.0 <= t <= _LATEST_TIME_S:  # NaN fails both comparisons
        raise ValueError(f"timestamp {text!r} is not a time of a bench")
    return t


def value_text(value: Scalar | None) -> str:
    """A value as the ``value`` column writes it: JSON, empty for null."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # shortest repr that reads back to the same double
    if isinstance(value, int):
        return str(value)
    return json.dumps(value, ensure_ascii=False)


def _event_fields(text: str) -> tuple[str, str]:
    """The ``status`` and ``source_ts`` columns of an event: its status and time fields, if any."""
    try:
        payload = json.loads(text)
    except (ValueError, RecursionError):  # a payload nested past the parser's stack is logged as text
        return "", ""
    if not isinstance(payload, dict):
        return "", ""
    status = payload.get("status")
    when = payload.get("time")
    time_text = ""
    if isinstance(when, (int, float)) and not isinstance(when, bool) and math.isfinite(when):
        time_text = repr(float(when))
    return (status if isinstance(status, str) else ""), time_text


def format_record(record: LogRecord) -> tuple[str, str, str, str, str, str, str]:
    """The seven CSV fields of a record (module docstring); never raises on a bad payload."""
    received = iso_utc(record.recv_time)
    if record.kind == "alive":
        return received, record.key, record.payload.decode("ascii", "replace"), "", "", "", ""
    if record.kind == "event":
        text = record.payload.decode("utf-8", "replace")
        status, source_ts = _event_fields(text)
        return received, record.key, text, status, source_ts, "", ""
    try:
        dv = decode(record.payload)
    except DecodeError:
        return received, record.key, record.payload.decode("utf-8", "replace"), "BadDecodingError", "", "", ""
    return (
        received,
        record.key,
        value_text(dv.value),
        dv.status.name,
        repr(dv.source_ts),
        repr(dv.server_ts),
        str(dv.seq),
    )


def frame_records(record: LogRecord, wanted: Callable[[str], bool] = lambda _path: True) -> list[LogRecord]:
    """The tag records of a plant frame's values whose path is ``wanted``: key ``<frame key>/<path>``, in the frame's order.

    A payload that is no frame is one tag record on the frame's key, which ``format_line``
    writes as a BadDecodingError row.
    """
    try:
        entries = split_frame(record.payload)
    except DecodeError:
        return [record._replace(kind="tag")]
    prefix = record.key + "/"
    return [LogRecord(record.recv_time, prefix + path, payload, "tag") for path, payload in entries if wanted(path)]


# A DataValue as our encoder writes it, with a value that is null, a boolean or a number in
# plain notation: the fields are read off the text, 1-2 us a row instead of 5-10 for a decode
# and a csv.writer line (benchmarks/logger_throughput.py). Anything else (strings, exponents,
# other key orders, invalid payloads) takes the full decode; a test pins the two to the same line.
_FAST_DATAVALUE: Final = re.compile(
    rb'\{"value":(null|true|false|-?[0-9]{1,18}(?:\.[0-9]{1,17})?),"status":"([A-Za-z]{1,64})",'
    rb'"source_ts":([0-9]{1,17}(?:\.[0-9]{1,17})?),"server_ts":([0-9]{1,17}(?:\.[0-9]{1,17})?),'
    rb'"seq":([0-9]{1,18})\}'
)
_STATUS_NAMES: Final = {code.name.encode(): (code.name, is_bad(code)) for code in StatusCode}
_CSV_SPECIAL: Final = frozenset(',"\r\n')


def format_line(record: LogRecord) -> str:
    """The record's CSV line (``format_record``'s fields, quoted as the csv module quotes them), ending in a newline."""
    recv_time, key, payload, kind = record
    if kind == "tag" and _plain_key(key):
        match = _FAST_DATAVALUE.fullmatch(payload)
        if match is not None:
            raw_value, raw_status, source, server, seq = match.groups()
            status = _STATUS_NAMES.get(raw_status)
            if status is not None and not (status[1] and raw_value != b"null"):
                return (
                    f"{iso_utc(recv_time)},{key},{_fast_value(raw_value)},{status[0]},"
                    f"{_timestamp_text(source)},{_timestamp_text(server)},{int(seq)}\n"
                )
    return csv_line(format_record(record))


@functools.lru_cache(maxsize=256)
def _plain_key(key: str) -> bool:
    """True if the key needs no CSV quoting (cached: a bench has a few hundred keys)."""
    return not _CSV_SPECIAL.intersection(key)


@functools.lru_cache(maxsize=256)
def _timestamp_text(raw: bytes) -> str:
    """A timestamp column from the number's text (cached: a cycle's tags share their timestamps)."""
    return repr(float(raw))


def _fast_value(raw: bytes) -> str:
    """The value column of a null, boolean or plain-notation number, as ``value_text`` writes it."""
    if raw == b"null":
        return ""
    if raw in (b"true", b"false"):
        return raw.decode()
    return repr(float(raw)) if b"." in raw else str(int(raw))


def csv_line(fields: Sequence[str]) -> str:
    """One CSV line of ``fields``, quoted where the csv module would (minimal quoting)."""
    return ",".join(f'"{f.replace(chr(34), chr(34) * 2)}"' if _CSV_SPECIAL.intersection(f) else f for f in fields) + "\n"


def parse_row(fields: Sequence[str]) -> LogRow:
    """A row of a tag log read back (the inverse of format_record, values kept as text).

    Raises:
        ValueError: not seven fields, or a time or number that does not parse.
    """
    if len(fields) != len(LOG_COLUMNS):
        raise ValueError(f"a tag log row has {len(LOG_COLUMNS)} fields, got {len(fields)}")
    recv, key, value, status, source_ts, server_ts, seq = fields
    return LogRow(
        recv_time=parse_iso_utc(recv),
        key=key,
        value=value,
        status=status,
        source_ts=parse_unix_time(source_ts) if source_ts else None,
        server_ts=parse_unix_time(server_ts) if server_ts else None,
        seq=int(seq) if seq else None,
    )


def meta_path(out: Path) -> Path:
    """The side file of a log: ``<FILE>.meta.json``."""
    return out.with_name(out.name + ".meta.json")


def part_path(out: Path, index: int) -> Path:
    """The ``index``-th file of a rotated log: ``out`` itself for 0, then ``<stem>.<index><suffix>``."""
    return out if index == 0 else out.with_name(f"{out.stem}.{index}{out.suffix}")
