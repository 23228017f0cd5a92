"""The panel and the logger against a real bench: ``hil-bench controller`` and ``plant`` at time scale 5, by PID."""

from __future__ import annotations

import asyncio
import csv
import time
from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest
import zenoh
from textual.pilot import Pilot
from textual.widgets import Input, Static

from dashboard_tui.convert import column_name, convert_to_wide
from dashboard_tui.link import BenchLink
from dashboard_tui.panel import OperatorPanel
from dashboard_tui.screens import TuningScreen
from dashboard_tui.state import EVERY_SAMPLE_PATHS
from dashboard_tui.taglog import LoggerConfig, TagLogger
from dashboard_tui.telegraph import nearest_step
from dashboard_tui.widgets import EventList, HeaderBar, TagTable
from protocol.tag_table import default_catalogue
from protocol.datavalue import DataValue, decode, decode_write_reply, encode_write_request
from protocol.keys import tag_key, write_key
from protocol.status import StatusCode, is_bad

pytestmark = pytest.mark.long(37)  # s, its tests together: scheduled first (tests/conftest.py)

SIZE = (170, 50)


def read(tui, session: zenoh.Session, bench: str, path: str) -> DataValue:
    """The server's DataValue of ``path`` (Read service)."""
    replies = [r.ok for r in session.get(tag_key(path, bench=bench), timeout=tui.DEADLINE_S) if r.ok is not None]
    assert len(replies) == 1
    return decode(replies[0].payload)


def write(tui, session: zenoh.Session, bench: str, path: str, value: object) -> tuple[StatusCode, str]:
    """An acknowledged write straight to the server: its StatusCode and message."""
    payload = encode_write_request(value)  # type: ignore[arg-type]
    for reply in session.get(write_key(path, bench=bench), payload=payload, timeout=tui.DEADLINE_S):
        sample = reply.ok if reply.ok is not None else reply.err
        answer = decode_write_reply(sample.payload)  # type: ignore[union-attr]
        return answer.status, answer.message
    raise AssertionError("no reply to the write")


async def until(pilot: Pilot[int], predicate: Callable[[], bool], timeout: float) -> bool:
    """Let the panel run until ``predicate`` holds (True) or ``timeout`` (s) passes (False)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        await pilot.pause(0.05)
    return True


def run_panel_on(tui, bench, scenario: Callable[[OperatorPanel, Pilot[int], zenoh.Session], Awaitable[None]]) -> None:
    """The panel on a live link to ``bench``, headless, playing ``scenario``; a second session reads the server."""
    with (
        tui.peer("operator", connect=(bench.endpoint,)) as session,
        tui.peer("operator", listen=(), connect=(bench.endpoint,)) as probe,
    ):
        link = BenchLink(session, bench.bench, connect=[bench.endpoint], every_sample=EVERY_SAMPLE_PATHS)
        try:

            async def main() -> None:
                app = OperatorPanel(link, refresh_hz=10.0)
                async with app.run_test(size=SIZE) as pilot:
                    assert await until(pilot, lambda: "op/lever" in app.state.values, tui.DEADLINE_S)
                    await scenario(app, pilot, probe)

            asyncio.run(main())
        finally:
            link.close()


def test_the_lever_keys_move_op_lever_on_the_server_and_start_the_adaptive_logics(tui, bench) -> None:
    async def scenario(app: OperatorPanel, pilot: Pilot[int], probe: zenoh.Session) -> None:
        start = nearest_step(float(read(tui, probe, bench.bench, "op/lever").value))  # type: ignore[arg-type]
        if start >= 100.0:
            await pilot.press("s")
            assert await until(pilot, lambda: read(tui, probe, bench.bench, "op/lever").value == 0.0, tui.DEADLINE_S)
            start = 0.0
        await pilot.press("plus")
        assert await until(
            pilot, lambda: read(tui, probe, bench.bench, "op/lever").value == start + 10.0, tui.DEADLINE_S
        )
        await pilot.press("f")
        assert await until(pilot, lambda: read(tui, probe, bench.bench, "op/lever").value == 100.0, tui.DEADLINE_S)
        assert await until(pilot, lambda: app.state.logic() == "slam_start", tui.DEADLINE_S)
        assert "SLAM START" in app.query_one(HeaderBar).lines[1].plain
        await pilot.press("a", "y")  # full astern from full ahead: confirmed crash stop
        assert await until(pilot, lambda: read(tui, probe, bench.bench, "op/lever").value == -100.0, tui.DEADLINE_S)
        assert await until(pilot, lambda: app.state.logic() == "crash_stop", tui.DEADLINE_S)
        assert app.state.presence.get("controller") and app.state.presence.get("plant")

    run_panel_on(tui, bench, scenario)


def test_the_table_shows_the_bench_tags_with_units_and_status(tui, bench) -> None:
    async def scenario(app: OperatorPanel, pilot: Pilot[int], probe: zenoh.Session) -> None:
        await pilot.press("2")
        table = app.query_one(TagTable)

        def shown() -> bool:
            try:
                row = [str(cell) for cell in table.get_row("field/ship/speed")]
            except Exception:  # the row is not there yet
                return False
            return row[2] == "kn" and row[3] == "Good"

        assert await until(pilot, shown, tui.DEADLINE_S)
        assert table.row_count == len(default_catalogue())
        assert [str(c) for c in table.get_row("field/port/shaft_speed")][2:4] == ["rpm", "Good"]
        assert [str(c) for c in table.get_row("op/lever")][2:4] == ["%", "Good"]

    run_panel_on(tui, bench, scenario)


def test_a_rejected_tuning_write_shows_the_status_the_server_returned(tui, bench) -> None:
    async def scenario(app: OperatorPanel, pilot: Pilot[int], probe: zenoh.Session) -> None:
        expected, _ = write(tui, probe, bench.bench, "op/tuning/delta_rpm", 99.0)  # out of its [0, 60] rpm
        assert is_bad(expected)
        await pilot.press("t")
        screen = app.screen
        assert isinstance(screen, TuningScreen)
        screen.query_one("#input-op--tuning--delta_rpm", Input).focus()
        await pilot.press("9", "9", "enter")
        outcome = screen.query_one("#tuning-outcome", Static)
        assert await until(pilot, lambda: expected.name in str(outcome.render()), tui.DEADLINE_S)
        assert app.state.last_write is not None and app.state.last_write.status is expected
        await pilot.press("escape")
        events = app.query_one(EventList)
        assert await until(pilot, lambda: any(expected.name in line.plain for line in events.lines), tui.DEADLINE_S)

    run_panel_on(tui, bench, scenario)


def test_the_logger_records_every_tag_of_the_bench_and_converts_to_one_column_each(tui, bench, tmp_path: Path) -> None:
    out = tmp_path / "bench.csv"
    catalogue = default_catalogue()
    with tui.peer("logger", connect=(bench.endpoint,)) as session:
        logger = TagLogger(session, LoggerConfig(out=out, bench=bench.bench))
        logger.start()
        try:
            assert tui.wait_until(lambda: logger.stats().catalogue_known and logger.stats().rows >= 5 * len(catalogue))
        finally:
            stats = logger.stop()
    assert stats.dropped == 0
    with out.open(newline="") as f:
        rows = list(csv.reader(f))[1:]
    logged = {r[1].split("/tag/", 1)[1] for r in rows if "/tag/" in r[1]}
    assert logged == set(catalogue)
    wide = tmp_path / "wide.csv"
    convert_to_wide([out], wide)
    with wide.open(newline="") as f:
        table = list(csv.reader(f))
    # catalogue order and units, from the side file
    assert table[0] == ["time_s", "unix_time_s", *(column_name(p, d.unit if d.unit != "1" else None) for p, d in catalogue.items())]
    assert "field/ship/speed [kn]" in table[0] and "op/mode" in table[0]
    assert len(table) > 2 and all(len(row) == len(table[0]) for row in table)


def test_the_fault_screen_sets_a_fault_at_the_plant_and_shows_its_answer(tui, bench) -> None:
    from dashboard_tui.screens import FaultScreen

    async def scenario(app: OperatorPanel, pilot: Pilot[int], probe: zenoh.Session) -> None:
        await pilot.press("x")
        assert await until(pilot, lambda: isinstance(app.screen, FaultScreen), tui.DEADLINE_S)
        field = app.screen.query_one("#fault-input", Input)
        answer = app.screen.query_one("#fault-answer", Static)
        field.value = "cut nowhere"
        await pilot.press("enter")
        assert await until(pilot, lambda: "port or stbd" in str(answer.render()), tui.DEADLINE_S)
        field.value = "bad field/ship/heading"
        await pilot.press("enter")
        assert await until(pilot, lambda: "active: bad field/ship/heading" in str(answer.render()), tui.DEADLINE_S)
        assert await until(
            pilot, lambda: read(tui, probe, bench.bench, "field/ship/heading").status is StatusCode.BadSensorFailure, tui.DEADLINE_S
        )
        field.value = "clear"
        await pilot.press("enter")
        assert await until(pilot, lambda: "cleared 1" in str(answer.render()), tui.DEADLINE_S)
        await pilot.press("escape")

    run_panel_on(tui, bench, scenario)


def test_the_link_hands_the_panel_every_plant_step_once(tui, bench) -> None:
    steps: list[int] = []
    with tui.peer("operator", connect=(bench.endpoint,)) as session:
        link = BenchLink(session, bench.bench, connect=[bench.endpoint])

        def drained() -> bool:
            for sample in link.drain().tags:
                if sample.path == "diag/plant/step_count" and sample.value is not None and sample.value.value is not None:
                    steps.append(int(sample.value.value))  # type: ignore[arg-type]
            return len(steps) >= 150

        try:
            assert tui.wait_until(drained)
        finally:
            link.close()
    tail = steps[3:]  # past a cycle's sample from before the first plant frame
    assert tail == list(range(tail[0], tail[0] + len(tail)))  # the plant's rate, each step once
