"""log-convert: a long tag log to a wide CSV, one column per tag, one row per distinct time, sample and hold."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from dashboard_tui.convert import MAX_COLUMNS, convert_to_wide, run_convert_command, wide_cell
from dashboard_tui.log_format import LOG_COLUMNS, LogRecord, format_record, meta_path
from runtime.errors import UserError
from protocol.datavalue import DataValue, Scalar, encode
from protocol.status import StatusCode

T0 = 1_700_000_000.0


def tag(path: str, value: Scalar | None, source_ts: float, status: StatusCode = StatusCode.Good) -> LogRecord:
    """A tag row of bench ``b`` received a little after its source time."""
    dv = DataValue(value=value, status=status, source_ts=T0 + source_ts, server_ts=T0 + source_ts, seq=0)
    return LogRecord(T0 + source_ts + 0.002, f"hil/b/tag/{path}", encode(dv), "tag")


def write_log(path: Path, records: list[LogRecord], tail: str = "") -> Path:
    """A tag log of ``records``, optionally ending with a cut ``tail`` (no newline)."""
    with path.open("w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(LOG_COLUMNS)
        for record in records:
            writer.writerow(format_record(record))
        f.write(tail)
    return path


def read_wide(path: Path) -> list[list[str]]:
    """The wide CSV's rows, header first."""
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.reader(f))


RECORDS = [
    tag("a", 1.0, 0.000),
    tag("b", True, 0.000),
    tag("a", 2.0, 0.050),
    LogRecord(T0 + 0.06, "hil/b/event/write_rejected", json.dumps({"status": "BadOutOfRange"}).encode(), "event"),
    tag("b", False, 0.0504),  # rounds onto a's 0.050 row
    LogRecord(T0 + 0.07, "hil/b/alive/plant", b"false", "alive"),
    tag("a", 3.0, 0.100),
    tag("b", True, 0.075),  # arrives late, within the reorder window: takes its place in time
    tag("a", None, 0.125, StatusCode.BadWaitingForInitialData),
]


def test_a_long_log_becomes_one_row_per_distinct_time_and_one_column_per_tag(tmp_path: Path) -> None:
    log = write_log(tmp_path / "run.csv", RECORDS, tail="2026-01-01T00:00:00.000000Z,hil/b/tag/a,9.0,Go")
    stats = convert_to_wide([log], tmp_path / "wide.csv")
    assert read_wide(tmp_path / "wide.csv") == [
        ["time_s", "unix_time_s", "a", "b"],
        ["0.000", f"{T0:.3f}", "1.0", "1"],
        ["0.050", f"{T0 + 0.050:.3f}", "2.0", "0"],
        ["0.075", f"{T0 + 0.075:.3f}", "2.0", "1"],
        ["0.100", f"{T0 + 0.100:.3f}", "3.0", "1"],
        ["0.125", f"{T0 + 0.125:.3f}", "", "1"],  # a Bad value is an empty cell
    ]
    assert (stats.rows_in, stats.rows_out, stats.columns, stats.skipped) == (7, 5, 2, 1)


def test_the_catalogue_in_the_side_file_orders_the_columns(tmp_path: Path) -> None:
    log = write_log(tmp_path / "run.csv", RECORDS)
    meta_path(log).write_text(json.dumps({"catalogue": [{"path": "b"}, {"path": "a"}]}))
    convert_to_wide([log], tmp_path / "wide.csv")
    assert read_wide(tmp_path / "wide.csv")[0] == ["time_s", "unix_time_s", "b", "a"]


def test_the_parts_of_a_rotated_log_convert_as_one(tmp_path: Path) -> None:
    whole = write_log(tmp_path / "whole.csv", RECORDS)
    first = write_log(tmp_path / "p.csv", RECORDS[:4])
    second = write_log(tmp_path / "p.1.csv", RECORDS[4:])
    convert_to_wide([whole], tmp_path / "w1.csv")
    convert_to_wide([first, second], tmp_path / "w2.csv")
    assert read_wide(tmp_path / "w1.csv") == read_wide(tmp_path / "w2.csv")


def test_a_coarser_resolution_merges_close_times(tmp_path: Path) -> None:
    log = write_log(tmp_path / "run.csv", RECORDS)
    convert_to_wide([log], tmp_path / "wide.csv", resolution_s=0.08)
    rows = read_wide(tmp_path / "wide.csv")
    # 0 -> 0.00; 0.05, 0.0504, 0.075 and 0.1 -> 0.08; 0.125 -> 0.16
    assert [r[0] for r in rows[1:]] == ["0.00", "0.08", "0.16"]
    assert rows[2][2:] == ["3.0", "1"]  # of each tag, the newest value within the row's time


def test_a_sample_older_than_the_reorder_window_and_than_the_held_value_is_dropped_and_counted(tmp_path: Path) -> None:
    records = [tag("a", 1.0, 0.0), tag("a", 2.0, 5.0), tag("a", 3.0, 10.0), tag("a", 7.0, 1.0)]
    log = write_log(tmp_path / "run.csv", records)
    stats = convert_to_wide([log], tmp_path / "wide.csv", reorder_window_s=2.0)
    rows = read_wide(tmp_path / "wide.csv")
    assert [r[2] for r in rows[1:]] == ["1.0", "2.0", "3.0"]  # the 1 s sample came once 5 s was held
    assert stats.late == 1


def test_a_late_sample_newer_than_the_held_value_is_held_from_the_next_row(tmp_path: Path) -> None:
    records = [tag("a", 1.0, 0.0), tag("b", 5.0, 5.0), tag("b", 6.0, 10.0), tag("a", 7.0, 1.0)]
    log = write_log(tmp_path / "run.csv", records)
    convert_to_wide([log], tmp_path / "wide.csv", reorder_window_s=2.0)
    rows = read_wide(tmp_path / "wide.csv")
    assert [r[2:] for r in rows[1:]] == [["1.0", ""], ["7.0", "5.0"], ["7.0", "6.0"]]


def test_an_unchanged_value_republished_with_its_old_time_adds_no_row_and_no_late_count(tmp_path: Path) -> None:
    records = [tag("op/lever", 50.0, 0.0)] + [
        r for k in range(1, 40) for r in (tag("x", float(k), k * 0.5), tag("op/lever", 50.0, 0.0))
    ]
    log = write_log(tmp_path / "run.csv", records)
    stats = convert_to_wide([log], tmp_path / "wide.csv", reorder_window_s=2.0)
    assert stats.rows_out == 40 and stats.late == 0


def test_the_time_axis_can_be_the_receive_time(tmp_path: Path) -> None:
    log = write_log(tmp_path / "run.csv", RECORDS)
    convert_to_wide([log], tmp_path / "wide.csv", time_base="recv")
    rows = read_wide(tmp_path / "wide.csv")
    assert rows[1][1] == f"{T0 + 0.002:.3f}"


@pytest.mark.parametrize(
    ("value", "cell"), [("true", "1"), ("false", "0"), ("", ""), ("12.5", "12.5"), ('"a,b"', "a,b"), ("-3", "-3")]
)
def test_cells_are_numbers_where_the_log_holds_numbers_or_booleans(value: str, cell: str) -> None:
    assert wide_cell(value) == cell


def test_the_wide_table_reads_as_numbers_one_column_per_tag(tmp_path: Path) -> None:
    log = write_log(tmp_path / "run.csv", RECORDS)
    out = tmp_path / "wide.csv"
    convert_to_wide([log], out)
    try:
        import pandas  # type: ignore[import-not-found]
    except ImportError:
        rows = read_wide(out)
        assert all(len(row) == len(rows[0]) for row in rows)
        assert all(float(cell) == float(cell) for row in rows[1:] for cell in row if cell)
    else:
        frame = pandas.read_csv(out)
        assert list(frame.columns) == ["time_s", "unix_time_s", "a", "b"]
        assert all(kind.kind == "f" or kind.kind == "i" for kind in frame.dtypes)


def test_the_command_refuses_a_file_that_is_not_a_tag_log(tmp_path: Path) -> None:
    other = tmp_path / "other.csv"
    other.write_text("x,y\n1,2\n")
    with pytest.raises(UserError, match="not a tag log"):
        run_convert_command([other], tmp_path / "wide.csv")
    with pytest.raises(UserError, match="no such file"):
        run_convert_command([tmp_path / "missing.csv"], tmp_path / "wide.csv")


HOSTILE_ROWS = (
    f'{T0 + 1},hil/b/tag/a,"{"9" * 200_000}",Good,{T0 + 1},{T0 + 1},1',  # a field over the CSV reader's limit
    f"{T0 + 2},hil/b/tag/a,1.0,Good,1e308,1e308,2",  # a time no clock gives
    f"{T0 + 3},hil/b/tag/a,1.0,Good,nan,nan,3",
)


def test_rows_no_bench_writes_are_skipped_and_counted_and_the_rest_converts(tmp_path: Path) -> None:
    log = write_log(tmp_path / "run.csv", RECORDS[:3], tail="\n".join(HOSTILE_ROWS) + "\n")
    stats = convert_to_wide([log], tmp_path / "wide.csv")
    assert stats.skipped == len(HOSTILE_ROWS)
    assert stats.rows_in == 3 and read_wide(tmp_path / "wide.csv")[0][2:] == ["a", "b"]


def test_a_log_of_more_tags_than_a_wide_table_takes_is_one_line_and_nothing_written(tmp_path: Path) -> None:
    log = write_log(tmp_path / "run.csv", [tag(f"x{i}", 1.0, 0.01 * i) for i in range(MAX_COLUMNS + 1)])
    with pytest.raises(UserError, match=f"{MAX_COLUMNS + 1} distinct tags"):
        run_convert_command([log], tmp_path / "wide.csv")
    assert not (tmp_path / "wide.csv").exists()


def test_the_wide_table_goes_into_a_new_folder_and_names_each_column_with_its_unit(tmp_path: Path) -> None:
    log = write_log(tmp_path / "run.csv", RECORDS)
    meta_path(log).write_text(json.dumps({"catalogue": [{"path": "a", "unit": "kn"}, {"path": "b", "unit": "1"}]}))
    out = tmp_path / "new" / "deeper" / "wide.csv"
    assert run_convert_command([log], out) == 0
    assert read_wide(out)[0] == ["time_s", "unix_time_s", "a [kn]", "b"]  # "1": no unit
    with pytest.raises(UserError, match="is the log being converted"):
        run_convert_command([log], log)
