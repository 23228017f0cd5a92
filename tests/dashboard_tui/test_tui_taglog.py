"""The tag logger: the CSV row format, the bounded queue, real zenoh bursts, rotation, drops, SIGTERM/SIGINT."""

from __future__ import annotations

import csv
import io
import json
import signal
import subprocess
import threading
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from dashboard_tui.log_format import (
    LOG_COLUMNS,
    LogRecord,
    format_line,
    format_record,
    frame_records,
    iso_utc,
    meta_path,
    parse_iso_utc,
    parse_row,
    part_path,
)
from dashboard_tui.log_queue import DropOldestQueue
from dashboard_tui.replay import LogReplay
from dashboard_tui.taglog import LoggerConfig, TagLogger
from protocol.catalogue import encode_browse
from protocol.tag_table import default_catalogue
from protocol.datavalue import JSON_ENCODING, DataValue, Scalar, encode
from protocol.frame import PLANT_FRAME, encode_frame
from protocol.keys import browse_key, event_key, frame_key, tag_key
from protocol.status import StatusCode

OpenPeer = Callable[..., zenoh.Session]


def data_value(seq: int, value: Scalar | None = None, status: StatusCode = StatusCode.Good) -> DataValue:
    """A DataValue numbered ``seq``."""
    return DataValue(
        value=float(seq) if value is None and status is StatusCode.Good else value,
        status=status,
        source_ts=1_700_000_000.0 + seq * 0.05,
        server_ts=1_700_000_000.0 + seq * 0.05 + 0.001,
        seq=seq,
    )


def read_rows(*files: Path) -> list[list[str]]:
    """The data rows of log files (headers checked and left out)."""
    rows: list[list[str]] = []
    for path in files:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            assert next(reader) == list(LOG_COLUMNS)
            rows += list(reader)
    return rows


# ------------------------------------------------------------------- row format


scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=40),
)


@given(scalars, st.floats(0.0, 4e9), st.floats(0.0, 4e9), st.integers(0, 2**63 - 1), st.floats(0.0, 4e9))
def test_a_tag_row_reads_back_to_the_exact_datavalue(
    value: Scalar | None, source_ts: float, server_ts: float, seq: int, received: float
) -> None:
    dv = DataValue(value=value, source_ts=source_ts, server_ts=server_ts, seq=seq)
    row = parse_row(format_record(LogRecord(received, "hil/b/tag/op/lever", encode(dv), "tag")))
    assert row.key == "hil/b/tag/op/lever"
    assert (json.loads(row.value) if row.value else None) == value
    assert type(json.loads(row.value) if row.value else None) is type(value)
    assert (row.status, row.source_ts, row.server_ts, row.seq) == ("Good", source_ts, server_ts, seq)
    assert abs(row.recv_time - received) < 1e-6  # ISO 8601 keeps microseconds


def _same_line_as_the_csv_module(record: LogRecord) -> None:
    """The record's line reads back to exactly its fields, and is the csv module's line when no field holds a CR."""
    fields, line = format_record(record), format_line(record)
    assert list(csv.reader(io.StringIO(line, newline=""))) == [list(fields)]
    if not any("\r" in f for f in fields):  # the csv module leaves a CR unquoted with "\n" lines; we quote it
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(fields)
        assert line == buffer.getvalue()


statuses = st.sampled_from(list(StatusCode))
keys = st.one_of(st.just("hil/b/tag/op/lever"), st.text(min_size=1, max_size=30))


@given(scalars, statuses, st.floats(0.0, 4e9), st.floats(0.0, 4e9), st.integers(0, 2**63 - 1), st.floats(0.0, 4e9), keys)
def test_a_line_is_the_csv_modules_line_of_the_records_fields(
    value: Scalar | None, status: StatusCode, source_ts: float, server_ts: float, seq: int, received: float, key: str
) -> None:
    value = None if status.name.startswith("Bad") else value
    record = LogRecord(received, key, encode(DataValue(value=value, status=status, source_ts=source_ts, server_ts=server_ts, seq=seq)), "tag")
    _same_line_as_the_csv_module(record)


@pytest.mark.parametrize(
    "payload",
    [
        b'{"value":0.10000000000000000555,"status":"Good","source_ts":1.50,"server_ts":2,"seq":7}',  # not shortest
        b'{"value":-0,"status":"Good","source_ts":1.0,"server_ts":2.0,"seq":7}',
        b'{"value":1.5,"status":"BadTimeout","source_ts":1.0,"server_ts":2.0,"seq":7}',  # Bad with a value
        b'{"value":1.5,"status":"Nonsense","source_ts":1.0,"server_ts":2.0,"seq":7}',
        b'{"value":1.5,"status":"Good","source_ts":1.0,"server_ts":2.0,"seq":99999999999999999999}',
        b'{"value":1e5,"status":"Good","source_ts":1.0,"server_ts":2.0,"seq":7}',
        b'{"status":"Good","value":1.5,"source_ts":1.0,"server_ts":2.0,"seq":7}',
        b'{"value":"a,\\"b","status":"Good","source_ts":1.0,"server_ts":2.0,"seq":7}',
    ],
)
def test_a_line_of_any_payload_is_the_full_decodes_line(payload: bytes) -> None:
    record = LogRecord(3.0, "hil/b/tag/op/lever", payload, "tag")
    _same_line_as_the_csv_module(record)


@given(st.binary(max_size=120), keys)
def test_a_line_of_arbitrary_bytes_is_the_full_decodes_line(payload: bytes, key: str) -> None:
    record = LogRecord(3.0, key, payload, "tag")
    _same_line_as_the_csv_module(record)


def test_a_bad_value_is_an_empty_value_field() -> None:
    dv = DataValue(value=None, status=StatusCode.BadWaitingForInitialData, source_ts=1.0, server_ts=2.0, seq=3)
    fields = format_record(LogRecord(0.0, "hil/b/tag/field/ship/speed", encode(dv), "tag"))
    assert fields[2:] == ("", "BadWaitingForInitialData", "1.0", "2.0", "3")


def test_an_event_row_holds_the_event_json_its_status_and_time() -> None:
    event = {"kind": "write_rejected", "path": "op/lever", "status": "BadOutOfRange", "time": 12.5, "message": "a, b"}
    text = json.dumps(event)
    fields = format_record(LogRecord(13.0, "hil/b/event/write_rejected", text.encode(), "event"))
    assert fields[1:] == ("hil/b/event/write_rejected", text, "BadOutOfRange", "12.5", "", "")


def test_a_liveliness_row_says_true_when_the_token_appears_and_false_when_it_goes() -> None:
    assert format_record(LogRecord(0.0, "hil/b/alive/plant", b"true", "alive"))[2:] == ("true", "", "", "", "")
    assert format_record(LogRecord(0.0, "hil/b/alive/plant", b"false", "alive"))[2] == "false"


def test_a_payload_that_is_no_datavalue_is_logged_as_bad_decoding() -> None:
    fields = format_record(LogRecord(0.0, "hil/b/tag/op/lever", b"{not json", "tag"))
    assert fields[2:] == ("{not json", "BadDecodingError", "", "", "")


def test_receive_times_are_iso_8601_utc_with_microseconds() -> None:
    assert iso_utc(0.5) == "1970-01-01T00:00:00.500000Z"
    assert parse_iso_utc("1970-01-01T00:00:01.250000Z") == 1.25
    assert parse_iso_utc("1970-01-01T00:00:01") == 1.0  # no offset: UTC


def test_rotated_parts_are_named_after_the_log() -> None:
    assert [part_path(Path("d/run.csv"), i).as_posix() for i in range(3)] == ["d/run.csv", "d/run.1.csv", "d/run.2.csv"]
    assert meta_path(Path("d/run.csv")).name == "run.csv.meta.json"


# ---------------------------------------------------------------------- queue


def test_a_full_queue_drops_its_oldest_items_and_counts_them() -> None:
    queue: DropOldestQueue[int] = DropOldestQueue(3)
    for item in range(5):
        queue.put(item)
    assert queue.drain() == [2, 3, 4]
    assert (queue.dropped, queue.received) == (2, 5)
    assert queue.drain() == []


def test_a_queue_takes_puts_from_many_threads_without_losing_count() -> None:
    queue: DropOldestQueue[int] = DropOldestQueue(1_000_000)
    threads = [threading.Thread(target=lambda: [queue.put(i) for i in range(2000)]) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(queue.drain()) == queue.received == 8000


# ------------------------------------------------------------- real zenoh runs


def _server_and_logger(
    tui, open_peer: OpenPeer, endpoint: str, out: Path, **config: object
) -> tuple[zenoh.Session, TagLogger]:
    """A listening peer that answers browse like a tag server, and a started logger connected to it."""
    server = open_peer("controller", listen=[endpoint])
    browse = encode_browse(default_catalogue())

    def on_browse(query: zenoh.Query) -> None:
        with query:
            query.reply(browse_key(bench="lg"), browse, encoding=JSON_ENCODING)

    server.declare_queryable(browse_key(bench="lg"), on_browse, complete=True)
    session = open_peer("logger", connect=[endpoint])
    logger = TagLogger(session, LoggerConfig(out=out, bench="lg", **config))  # type: ignore[arg-type]
    logger.start()
    return server, logger


def _matched(tui, session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A publisher that blocks rather than drops, once the logger's subscriber matches it."""
    publisher = session.declare_publisher(key, encoding=JSON_ENCODING, congestion_control=zenoh.CongestionControl.BLOCK)
    assert tui.wait_until(lambda: bool(publisher.matching_status.matching))  # type: ignore[attr-defined]
    return publisher


def test_a_burst_of_n_samples_becomes_n_rows_with_the_exact_columns(
    tui, open_peer: OpenPeer, endpoint: str, tmp_path: Path
) -> None:
    out = tmp_path / "run.csv"
    server, logger = _server_and_logger(tui, open_peer, endpoint, out)
    try:
        publisher = _matched(tui, server, tag_key("field/ship/speed", bench="lg"))
        n = 500
        for seq in range(n):
            publisher.put(encode(data_value(seq)))
        events = _matched(tui, server, event_key("write_rejected", bench="lg"))
        events.put(json.dumps({"kind": "write_rejected", "status": "BadNotWritable", "time": 1.0}))

        # Wait on the file, not on the count received: the logger's own liveliness token is a row too.
        def logged(kind: str) -> int:
            return sum(f"/{kind}/" in r[1] for r in read_rows(out))

        assert tui.wait_until(lambda: logged("event") == 1 and logged("tag") == n)
        assert tui.wait_until(lambda: logger.stats().catalogue_known)
    finally:
        stats = logger.stop()
    rows = read_rows(out)
    tags = [r for r in rows if r[1] == "hil/lg/tag/field/ship/speed"]
    assert [int(r[6]) for r in tags] == list(range(n))  # every sample once, in order
    assert [float(r[2]) for r in tags] == [float(s) for s in range(n)]
    assert all(r[3] == "Good" and float(r[4]) == data_value(int(r[6])).source_ts for r in tags)
    assert [r[3] for r in rows if "/event/" in r[1]] == ["BadNotWritable"]
    assert stats.tag_rows == n and stats.event_rows == 1 and stats.dropped == 0
    meta = json.loads(meta_path(out).read_text())
    assert meta["bench"] == "lg" and meta["files"] == ["run.csv"] and meta["rows"] == stats.rows
    assert [d["path"] for d in meta["catalogue"]] == list(default_catalogue())
    assert meta["started"].endswith("Z") and meta["stopped"].endswith("Z")


def test_rows_are_flushed_while_the_logger_runs(tui, open_peer: OpenPeer, endpoint: str, tmp_path: Path) -> None:
    out = tmp_path / "live.csv"
    server, logger = _server_and_logger(tui, open_peer, endpoint, out)
    try:
        publisher = _matched(tui, server, tag_key("op/lever", bench="lg"))
        for seq in range(20):
            publisher.put(encode(data_value(seq)))
        assert tui.wait_until(lambda: sum(1 for r in read_rows(out) if "/tag/" in r[1]) == 20)
    finally:
        logger.stop()


def test_a_log_past_its_size_limit_rotates_to_new_files_each_with_its_header(
    tui, open_peer: OpenPeer, endpoint: str, tmp_path: Path
) -> None:
    out = tmp_path / "rot.csv"
    limit = 4096
    server, logger = _server_and_logger(tui, open_peer, endpoint, out, max_bytes=limit, events=False)
    n = 300
    try:
        publisher = _matched(tui, server, tag_key("field/port/thrust", bench="lg"))
        for seq in range(n):
            publisher.put(encode(data_value(seq)))
        assert tui.wait_until(lambda: logger.stats().received >= n)
    finally:
        stats = logger.stop()
    files = [part_path(out, i) for i in range(len(stats.files))]
    assert list(stats.files) == files and len(files) >= 3
    longest_row = max(len(line.encode()) for f in files for line in f.read_text().splitlines(keepends=True))
    assert all(f.stat().st_size <= limit + longest_row for f in files)
    assert [int(r[6]) for r in read_rows(*files)] == list(range(n))
    assert json.loads(meta_path(out).read_text())["files"] == [f.name for f in files]


def test_a_log_that_keeps_its_newest_parts_removes_the_oldest_and_says_so_in_its_side_file(
    tui, open_peer: OpenPeer, endpoint: str, tmp_path: Path
) -> None:
    out = tmp_path / "kept.csv"
    server, logger = _server_and_logger(tui, open_peer, endpoint, out, max_bytes=4096, keep=2, events=False)
    n = 300
    try:
        publisher = _matched(tui, server, tag_key("field/port/thrust", bench="lg"))
        for seq in range(n):
            publisher.put(encode(data_value(seq)))
        assert tui.wait_until(lambda: logger.stats().received >= n)
    finally:
        stats = logger.stop()
    kept = sorted(tmp_path.glob("kept*.csv"))
    assert len(stats.files) == 2 and sorted(stats.files) == kept  # the newest two, each a whole log
    meta = json.loads(meta_path(out).read_text())
    assert meta["files"] == [f.name for f in stats.files] and meta["keep"] == 2
    assert meta["removed"][0] == "kept.csv" and len(meta["removed"]) >= 1
    seqs = [int(r[6]) for r in read_rows(*stats.files)]
    assert seqs == list(range(seqs[0], n))  # the newest rows, in order, none missing
    LogReplay(out).close()  # replayed by its first name, from the oldest part kept (no "no tag log")


def test_a_logger_that_falls_behind_drops_the_oldest_and_counts_them(
    tui, open_peer: OpenPeer, endpoint: str, tmp_path: Path
) -> None:
    out = tmp_path / "drops.csv"
    server, logger = _server_and_logger(
        tui, open_peer, endpoint, out, queue_capacity=50, flush_interval_s=0.5, events=False
    )
    n = 2000
    try:
        publisher = _matched(tui, server, tag_key("field/port/thrust", bench="lg"))
        for seq in range(n):
            publisher.put(encode(data_value(seq)))
        assert tui.wait_until(lambda: logger.stats().received >= n)
    finally:
        stats = logger.stop()
    seqs = [int(r[6]) for r in read_rows(out)]
    assert stats.dropped > 0 and stats.tag_rows + stats.dropped == n
    assert seqs == sorted(seqs) and seqs[-1] == n - 1  # the newest kept, the oldest gone
    assert json.loads(meta_path(out).read_text())["dropped"] == stats.dropped


def _logger_process(tui, out: Path, bench: str, endpoint: str, err: Path) -> subprocess.Popen[bytes]:
    """``hil-bench log`` of ``bench`` to ``out`` as a process of its own, stderr to ``err``."""
    with err.open("wb") as stderr:
        return subprocess.Popen(
            [*tui.PANEL_CLI, "log", "--out", str(out), "--bench", bench, "--connect", endpoint],
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            start_new_session=True,
        )


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_on_a_signal_the_logger_process_writes_every_row_it_received_and_exits_cleanly(
    tui, open_peer: OpenPeer, endpoint: str, tmp_path: Path, sig: int
) -> None:
    out, err = tmp_path / "sig.csv", tmp_path / "logger.err"
    server = open_peer("controller", listen=[endpoint])
    child = _logger_process(tui, out, "lg", endpoint, err)
    stop = threading.Event()
    published = [0]
    try:
        publisher = _matched(tui, server, tag_key("field/ship/speed", bench="lg"))

        def publish() -> None:
            while not stop.is_set():
                for _ in range(2):  # ~2 000 samples/s, the bench's own order of magnitude, evenly spread
                    publisher.put(encode(data_value(published[0])))
                    published[0] += 1
                stop.wait(0.001)

        feeder = threading.Thread(target=publish)
        feeder.start()
        try:
            assert tui.wait_until(lambda: out.exists() and len(read_rows(out)) >= 100), err.read_text()
            flushed_before = sum(1 for r in read_rows(out) if "/tag/" in r[1])
            # Some samples more after what was flushed, so that rows are queued when the signal comes.
            more = published[0] + 50
            assert tui.wait_until(lambda: published[0] >= more)
            code = tui.stop_process(child, sig)
        finally:
            stop.set()
            feeder.join()
    finally:
        tui.stop_process(child, signal.SIGKILL)
    assert code == 0, err.read_text()
    seqs = [int(r[6]) for r in read_rows(out) if r[1] == "hil/lg/tag/field/ship/speed"]
    assert seqs == list(range(len(seqs)))  # no gap, no duplicate: every sample received is a row
    assert len(seqs) > flushed_before  # the rows queued when the signal came were written too
    summary = err.read_text().strip().splitlines()[-1]
    assert f"({len(seqs)} tag samples" in summary and "0 dropped" in summary
    assert json.loads(meta_path(out).read_text())["stopped"] is not None


def test_the_log_command_stops_by_itself_after_its_duration(tui, endpoint: str, tmp_path: Path) -> None:
    out = tmp_path / "d.csv"
    done = subprocess.run(
        [*tui.PANEL_CLI, "log", "--out", str(out), "--connect", endpoint, "--duration", "0.5"],
        capture_output=True,
        timeout=tui.DEADLINE_S,
    )
    assert done.returncode == 0, done.stderr
    assert out.read_text().splitlines()[0] == ",".join(LOG_COLUMNS)


def test_a_killed_logger_keeps_every_row_its_periodic_flush_wrote_and_its_log_still_converts(
    tui, open_peer: OpenPeer, endpoint: str, tmp_path: Path
) -> None:
    from dashboard_tui.convert import convert_to_wide
    from dashboard_tui.replay import iter_log_lines

    out, err = tmp_path / "killed.csv", tmp_path / "logger.err"
    server = open_peer("controller", listen=[endpoint])
    child = _logger_process(tui, out, "lk", endpoint, err)

    def logged() -> list[int]:
        return [int(r[6]) for r in iter_log_lines(out) if len(r) == 7 and r[1] == "hil/lk/tag/field/ship/speed"]

    sent = 0
    try:
        publisher = _matched(tui, server, tag_key("field/ship/speed", bench="lk"))
        pause = threading.Event()
        while not (out.exists() and len(read_rows(out)) >= 200) and sent < 200_000:
            publisher.put(encode(data_value(sent)))
            sent += 1
            pause.wait(0.0005)
        for _ in range(500):  # rows that wait in the queue and the file buffer when the burst ends
            publisher.put(encode(data_value(sent)))
            sent += 1
        # Nothing more comes and nothing stops the logger: only its periodic flush puts them on disk.
        assert tui.wait_until(lambda: len(logged()) == sent), f"{len(logged())} of {sent} rows on disk"
        tui.stop_process(child, signal.SIGKILL)
    finally:
        tui.stop_process(child, signal.SIGKILL)
    seqs = logged()
    assert seqs == list(range(sent))  # what was flushed survives the kill, complete and in order
    wide = convert_to_wide([out], tmp_path / "wide.csv")
    assert wide.rows_in == len(seqs) and wide.rows_out > 0


# ------------------------------------------------------------------ plant frames


def _plant_frame(step: int) -> bytes:
    """The server's plant frame of one step: two field values and the step count, one source time."""
    stamp = 1_700_000_000.0 + step * 0.01
    entries = [
        ("field/ship/speed", encode(DataValue(value=0.1 * step, source_ts=stamp, server_ts=stamp + 3e-4, seq=step))),
        ("field/port/governor_limit", encode(DataValue(value=step % 2 == 0, source_ts=stamp, server_ts=stamp + 3e-4, seq=step))),
        ("diag/plant/step_count", encode(DataValue(value=step, source_ts=stamp, server_ts=stamp + 3e-4, seq=step))),
    ]
    return encode_frame(entries)


def test_a_plant_frame_is_one_row_per_value_on_the_frame_key_and_the_tag_path() -> None:
    record = LogRecord(1_700_000_000.5, "hil/lg/frame/plant", _plant_frame(7), "frame")
    rows = [parse_row(next(csv.reader([format_line(r)]))) for r in frame_records(record)]
    assert [r.key for r in rows] == [
        "hil/lg/frame/plant/field/ship/speed",
        "hil/lg/frame/plant/field/port/governor_limit",
        "hil/lg/frame/plant/diag/plant/step_count",
    ]
    assert [r.value for r in rows] == [repr(0.1 * 7), "false", "7"]
    assert {r.source_ts for r in rows} == {1_700_000_000.07} and {r.seq for r in rows} == {7}
    only_field = frame_records(record, lambda path: path.startswith("field/"))
    assert [r.key.rsplit("/", 1)[-1] for r in only_field] == ["speed", "governor_limit"]
    broken = frame_records(record._replace(payload=b"not a frame"))
    assert [format_record(r)[1:4] for r in broken] == [("hil/lg/frame/plant", "not a frame", "BadDecodingError")]


@pytest.mark.parametrize(("pattern", "logged"), [("**", 3 * 50), ("field/**", 2 * 50), ("ctrl/**", 0)])
def test_the_logger_writes_every_value_of_every_plant_frame_its_pattern_matches(
    tui, open_peer: OpenPeer, endpoint: str, tmp_path: Path, pattern: str, logged: int
) -> None:
    out = tmp_path / "run.csv"
    server, logger = _server_and_logger(tui, open_peer, endpoint, out, pattern=pattern)
    try:
        tags = _matched(tui, server, tag_key("ctrl/logic", bench="lg")) if pattern == "ctrl/**" else None
        frames = server.declare_publisher(frame_key(PLANT_FRAME, bench="lg"), congestion_control=zenoh.CongestionControl.BLOCK)
        if logged:
            assert tui.wait_until(lambda: bool(frames.matching_status.matching))
        for step in range(1, 51):
            frames.put(_plant_frame(step))
        if tags is not None:  # nothing of the frames to wait for: the cycle's tag after them, on the same link
            tags.put(encode(data_value(1)))
        assert tui.wait_until(lambda: sum("/frame/plant/" in r[1] or "/tag/" in r[1] for r in read_rows(out)) == max(logged, 1 if tags else 0))
    finally:
        stats = logger.stop()
    rows = [r for r in read_rows(out) if "/frame/plant/" in r[1]]
    assert len(rows) == logged and stats.frame_rows == logged
    steps = [int(r[2]) for r in rows if r[1].endswith("diag/plant/step_count")]
    assert steps == (list(range(1, 51)) if pattern == "**" else [])


def test_a_logger_settles_once_the_plant_frames_have_been_quiet_and_not_while_they_come(
    tui, open_peer: OpenPeer, endpoint: str, tmp_path: Path
) -> None:
    out = tmp_path / "run.csv"
    server, logger = _server_and_logger(tui, open_peer, endpoint, out)
    try:
        assert logger.settle(quiet_s=30.0, most_s=0.0)  # no frame ever: nothing to wait for
        frames = _matched(tui, server, frame_key(PLANT_FRAME, bench="lg"))
        frames.put(_plant_frame(1))
        assert tui.wait_until(lambda: _frame_in(out))  # written: its arrival was noted before it was queued
        assert not logger.settle(quiet_s=30.0, most_s=0.1)  # a frame just came: not quiet for 30 s within 0.1 s
        assert logger.settle(quiet_s=0.05, most_s=30.0)  # quiet for 50 ms after it, well within 30 s
    finally:
        logger.stop()
    assert [r[2] for r in read_rows(out) if r[1].endswith("frame/plant/diag/plant/step_count")] == ["1"]


def _frame_in(out: Path) -> bool:
    return out.exists() and any("/frame/plant/" in r[1] for r in read_rows(out))
