"""The roles' log files followed by the panel: new lines read as they come, shown in the events pane."""

from __future__ import annotations

import asyncio
import logging
from pathlib import Path

from dashboard_tui.panel import OperatorPanel
from dashboard_tui.role_logs import RoleLogTail, parse_role_log_option
from dashboard_tui.source import Batch
from dashboard_tui.widgets import AnnunciatorStrip, EventList, HeaderBar

LINE = "2026-12-24T01:07:11.123Z {level} {text}\n"


def _texts(tail: RoleLogTail) -> list[tuple[str, int | None, str]]:
    tail.poll()
    return [(item.role, item.line.level, item.line.text) for item in tail.drain()]


def test_a_file_is_read_line_by_line_as_it_grows_and_from_its_start_when_written_anew(tmp_path: Path) -> None:
    path = tmp_path / "run.plant.log"
    tail = RoleLogTail({"plant": path}, clock=lambda: 100.0)
    assert _texts(tail) == []  # not there yet: looked for again
    path.write_text(LINE.format(level="INFO", text="controller present") + "2026-12-24T01:07:12.0")
    assert _texts(tail) == [("plant", logging.INFO, "controller present")]  # the unfinished line waits
    with path.open("a") as f:
        f.write("00Z WARNING overrun at step 3\n")
    assert _texts(tail) == [("plant", logging.WARNING, "overrun at step 3")]
    path.write_text("hil-bench plant: error: bad\n")  # a new run
    assert _texts(tail) == [("plant", None, "error: bad")]
    tail.close()


def test_role_log_options_are_role_equals_file() -> None:
    assert parse_role_log_option("plant=logs/a=b.log") == ("plant", Path("logs/a=b.log"))
    for bad in ("plant", "=x.log", "plant="):
        try:
            parse_role_log_option(bad)
        except ValueError:
            continue
        raise AssertionError(bad)


class _Quiet:
    read_only, description = False, "scripted"

    def now(self) -> float:
        return 1e9

    def drain(self) -> Batch:
        return Batch()

    def write(self, path: str, value: object) -> None:
        pass

    def close(self) -> None:
        pass


def test_the_panel_shows_the_roles_lines_in_its_events_pane_but_not_a_compiles_progress(tmp_path: Path) -> None:
    controller, plant = tmp_path / "c.log", tmp_path / "p.log"
    controller.write_text(LINE.format(level="INFO", text="plant present"))
    plant.write_text(
        LINE.format(level="INFO", text="compiling the plant's kernels: 12 functions compiled in 5 s")
        + LINE.format(level="WARNING", text="overrun at step 812")
        + "hil-bench plant: error: no controller\n"
    )
    tail = RoleLogTail({"controller": controller, "plant": plant})
    tail.poll()

    async def main() -> list[str]:
        app = OperatorPanel(_Quiet(), role_logs=tail)  # type: ignore[arg-type]
        async with app.run_test(size=(170, 50)) as pilot:
            await pilot.pause()
            app.refresh_panel(full=True)
            return [line.plain for line in app.query_one(EventList).lines]

    shown = "\n".join(asyncio.run(main()))
    assert "info  controller: plant present" in shown
    assert "WARN  plant: overrun at step 812" in shown
    assert "WARN  plant: error: no controller" in shown
    assert "functions compiled" not in shown


def test_while_the_roles_start_the_header_says_what_they_do_and_no_tile_alarms(tmp_path: Path) -> None:
    controller, plant = tmp_path / "c.log", tmp_path / "p.log"
    controller.write_text(LINE.format(level="INFO", text="compiled the controller's kernels in 14.2 s"))
    plant.write_text(LINE.format(level="INFO", text="compiling the plant's kernels: first run only, about 20 s; cached"))
    tail = RoleLogTail({"controller": controller, "plant": plant})
    tail.poll()

    async def main() -> tuple[list[str], list[str]]:
        app = OperatorPanel(_Quiet(), role_logs=tail)  # type: ignore[arg-type]
        async with app.run_test(size=(200, 50)) as pilot:
            await pilot.pause()
            app.refresh_panel(full=True)
            return [line.plain for line in app.query_one(HeaderBar).lines], [
                line.plain for line in app.query_one(AnnunciatorStrip).lines
            ]

    header, tiles = asyncio.run(main())
    assert "STARTING" in header[1] and "NO DATA" not in header[1]
    assert "controller starting: kernels compiled in 14 s, connecting" in header[1]
    assert "plant starting: compiling its kernels (first run only), " in header[1]
    assert "◐ controller" in header[0] and "◐ plant" in header[0]
    assert "PLANT DATA starting" in tiles[-2] and "CONTROLLER starting" in tiles[-2]
