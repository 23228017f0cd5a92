"""A role's log file: the lines its handler writes read back with their level and message, and the compile notices."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from runtime.role_log import (
    COMPILED,
    COMPILING,
    COMPILING_PROGRESS,
    CompileNotice,
    file_handler,
    parse_compile_notice,
    parse_role_line,
)


def test_the_lines_of_a_roles_handler_read_back_with_their_level_and_message(tmp_path: Path) -> None:
    path = tmp_path / "run.plant.log"
    log = logging.getLogger("test.role_log")
    handler = file_handler(path)
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        log.info("controller present")
        log.warning("overrun at step %d: started %.2f ms late", 812, 3.1)
    finally:
        log.removeHandler(handler)
        handler.close()
    lines = path.read_text().splitlines()
    assert [parse_role_line(line).level for line in lines] == [logging.INFO, logging.WARNING]
    assert [parse_role_line(line).text for line in lines] == ["controller present", "overrun at step 812: started 3.10 ms late"]
    assert lines[0].split(" ", 1)[0].endswith("Z")  # the UTC time first


def test_a_line_not_of_the_roles_logger_has_no_level_and_loses_its_command_prefix() -> None:
    line = parse_role_line("hil-bench plant: error: ship file frigate.toml: not found\n")
    assert (line.level, line.text) == (None, "error: ship file frigate.toml: not found")
    assert parse_role_line("Traceback (most recent call last):").text == "Traceback (most recent call last):"


@pytest.mark.parametrize(
    ("text", "notice"),
    [
        (COMPILING.format(role="plant", about_s=20), CompileNotice("plant", "compiling", about_s=20)),
        (
            COMPILING_PROGRESS.format(role="controller", functions=23, elapsed_s=10.4),
            CompileNotice("controller", "progress", functions=23, elapsed_s=10.0),
        ),
        (COMPILED.format(role="plant", elapsed_s=29.41), CompileNotice("plant", "compiled", elapsed_s=29.4)),
        ("plant present", None),
    ],
)
def test_the_compile_notices_read_back_as_written(text: str, notice: CompileNotice | None) -> None:
    assert parse_compile_notice(text) == notice


def test_a_line_is_dated_by_the_utc_time_it_was_written() -> None:
    line = parse_role_line("2026-12-24T01:07:11.123Z INFO plant present")
    assert line.time == pytest.approx(1798074431.123)  # date -u -d 2026-12-24T01:07:11 +%s
