"""The operator panel driven by keys (Textual's run_test, Pilot) over a scripted source: what it writes, shows, asks."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field

import pytest
from textual.pilot import Pilot
from textual.widgets import Input, Static, TabbedContent

from dashboard_tui.panel import OperatorPanel
from dashboard_tui.screens import ConfirmCrashStop, KeysScreen, TuningScreen
from dashboard_tui.source import Batch, TagSample, WriteOutcome
from dashboard_tui.widgets import EventList, HeaderBar, TagTable, TelegraphView, TrendChart
from protocol.tag_table import default_catalogue
from protocol.datavalue import DataValue, Scalar
from protocol.status import StatusCode

pytestmark = pytest.mark.long(32)  # s, its tests together: scheduled first (tests/conftest.py)

SIZE = (170, 50)


@dataclass
class ScriptedSource:
    """A Source whose batches the test hands over and whose writes it records."""

    read_only: bool = False
    description: str = "scripted bench"
    batches: list[Batch] = field(default_factory=list)
    writes: list[tuple[str, Scalar]] = field(default_factory=list)

    def now(self) -> float:
        return time.time()

    def drain(self) -> Batch:
        return self.batches.pop(0) if self.batches else Batch()

    def write(self, path: str, value: Scalar) -> None:
        self.writes.append((path, value))

    def close(self) -> None:
        pass


def values(**tags: Scalar) -> Batch:
    """A batch with one Good sample of each tag (``op__lever`` for ``op/lever``) and the catalogue."""
    now = time.time()
    samples = [
        TagSample(path.replace("__", "/"), DataValue(value=v, source_ts=now, server_ts=now, seq=1), now)
        for path, v in tags.items()
    ]
    return Batch(tags=samples, catalogue=default_catalogue())


def run(source: ScriptedSource, scenario: Callable[[OperatorPanel, Pilot[int]], Awaitable[None]]) -> None:
    """Run the panel over ``source`` headless and play ``scenario`` against it."""

    async def main() -> None:
        app = OperatorPanel(source, refresh_hz=5.0)
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            app.refresh_panel(full=True)  # the first batch now, not at the timer's first tick
            await scenario(app, pilot)

    asyncio.run(main())


def test_plus_and_minus_write_one_telegraph_step_each_from_the_order_in_flight() -> None:
    source = ScriptedSource(batches=[values(op__lever=30.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("plus", "plus", "minus", "equals_sign")

    run(source, scenario)
    assert source.writes == [("op/lever", 40.0), ("op/lever", 50.0), ("op/lever", 40.0), ("op/lever", 50.0)]


def test_full_ahead_from_stop_writes_plus_100_and_notes_a_slam_start() -> None:
    source = ScriptedSource(batches=[values(op__lever=0.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("f")
        assert any("slam start" in e.text for e in app.state.events)

    run(source, scenario)
    assert source.writes == [("op/lever", 100.0)]


def test_full_astern_from_ahead_asks_first_and_a_refusal_writes_nothing() -> None:
    source = ScriptedSource(batches=[values(op__lever=50.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("a")
        assert isinstance(app.screen, ConfirmCrashStop)
        await pilot.press("f")  # the panel's keys are dead while the question is up
        await pilot.press("n")
        assert not isinstance(app.screen, ConfirmCrashStop)

    run(source, scenario)
    assert source.writes == []


def test_a_confirmed_crash_stop_writes_minus_100_in_one_jump() -> None:
    source = ScriptedSource(batches=[values(op__lever=80.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("a")
        await pilot.press("y")

    run(source, scenario)
    assert source.writes == [("op/lever", -100.0)]


def test_full_astern_from_slow_ahead_needs_no_confirmation() -> None:
    source = ScriptedSource(batches=[values(op__lever=10.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("a")
        assert not isinstance(app.screen, ConfirmCrashStop)

    run(source, scenario)
    assert source.writes == [("op/lever", -100.0)]


def test_the_mode_key_switches_between_cruising_and_manoeuvring() -> None:
    source = ScriptedSource(batches=[values(op__mode=0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("m", "m")

    run(source, scenario)
    assert source.writes == [("op/mode", 1), ("op/mode", 0)]


def test_the_helm_keys_step_5_degrees_up_to_hard_over_and_back_to_midships() -> None:
    source = ScriptedSource(batches=[values(op__rudder=30.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("right_square_bracket", "right_square_bracket", "backslash")

    run(source, scenario)
    assert source.writes == [("op/rudder", 35.0), ("op/rudder", 0.0)]  # the second press finds it at 35


def test_the_logic_in_force_is_shown_in_the_header() -> None:
    source = ScriptedSource(batches=[values(ctrl__logic=2, ctrl__port__logic=2, ctrl__stbd__logic=2)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        header = app.query_one(HeaderBar)
        assert "CRASH STOP" in header.lines[1].plain
        assert any("white on red" in str(span.style) for span in header.lines[1].spans)

    run(source, scenario)


def test_the_telegraph_marks_the_servers_lever_and_an_order_in_flight() -> None:
    source = ScriptedSource(batches=[values(op__lever=20.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("plus")
        app.refresh_panel()
        rows = [line.plain for line in app.query_one(TelegraphView).lines]
        assert any("+20" in row and "◀" in row for row in rows)  # where the server has it
        assert any("+30" in row and "◁" in row for row in rows)  # where it was ordered

    run(source, scenario)


def test_the_tag_table_shows_each_tag_with_its_value_unit_and_status() -> None:
    now = time.time()
    uncertain = DataValue(value=12.5, status=StatusCode.UncertainLastUsableValue, source_ts=now, server_ts=now, seq=1)
    batch = values(op__lever=20.0, field__port__shaft_speed=150.3)
    batch.tags.append(TagSample("field/ship/speed", uncertain, now))
    source = ScriptedSource(batches=[batch])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("2")
        table = app.query_one(TagTable)
        assert table.row_count == len(default_catalogue())  # every tag of the catalogue, sampled or not
        lever = [str(cell) for cell in table.get_row("op/lever")]
        assert lever[:4] == ["op/lever", "20.0", "%", "Good"]
        speed = table.get_row("field/ship/speed")
        assert str(speed[1]) == "12.50" and str(speed[2]) == "kn" and str(speed[3]) == "UncertainLastUsableValue"
        assert "yellow" in str(speed[3].style)  # coloured by severity
        assert str(table.get_row("field/port/shaft_speed")[1]) == "150.3"

    run(source, scenario)


def test_the_filter_keeps_the_tags_that_match_a_glob() -> None:
    source = ScriptedSource(batches=[values(op__lever=20.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("slash")
        assert app.query_one(TabbedContent).active == "tags"
        await pilot.press(*"field/*/pitch", "enter")
        app.refresh_panel(full=True)  # the filter applies from the next refresh
        table = app.query_one(TagTable)
        assert [str(table.get_row_at(i)[0]) for i in range(table.row_count)] == ["field/port/pitch", "field/stbd/pitch"]
        await pilot.press("1")  # back to the overview, whatever had the focus
        assert app.query_one(TabbedContent).active == "overview"

    run(source, scenario)


def test_the_tuning_editor_writes_the_typed_value_and_shows_the_returned_status() -> None:
    source = ScriptedSource(batches=[values(op__tuning__delta_rpm=10.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("t")
        assert isinstance(app.screen, TuningScreen)
        app.screen.query_one("#input-op--tuning--delta_rpm", Input).focus()
        await pilot.press("9", "9", "enter")
        assert source.writes == [("op/tuning/delta_rpm", 99.0)]
        refused = WriteOutcome("op/tuning/delta_rpm", 99.0, StatusCode.BadOutOfRange, "99.0 is outside the range", 0.0)
        source.batches.append(Batch(writes=[refused]))
        app.refresh_panel()
        await pilot.pause()
        outcome = app.screen.query_one("#tuning-outcome", Static)
        assert "BadOutOfRange" in str(outcome.render())
        await pilot.press("escape")
        assert not isinstance(app.screen, TuningScreen)

    run(source, scenario)


def test_the_tuning_editor_refuses_text_that_is_not_a_number_without_writing() -> None:
    source = ScriptedSource(batches=[values(op__tuning__n_th=120.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("t")
        app.screen.query_one("#input-op--tuning--n_th", Input).focus()
        await pilot.press("x", "enter")
        assert "not a number" in str(app.screen.query_one("#tuning-outcome", Static).render())

    run(source, scenario)
    assert source.writes == []


def test_a_read_only_source_gets_no_write_and_the_panel_says_so() -> None:
    source = ScriptedSource(read_only=True, batches=[values(op__lever=50.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("plus", "a", "m")
        assert not isinstance(app.screen, ConfirmCrashStop)  # nothing to confirm: nothing is written
        assert "READ-ONLY" in app.query_one(HeaderBar).lines[0].plain
        app.refresh_panel()
        assert any("read-only" in line.plain for line in app.query_one(EventList).lines)

    run(source, scenario)
    assert source.writes == []


def test_a_refresh_after_the_screens_are_gone_on_exit_does_nothing_harmful() -> None:
    # The refresh timer may tick once more while the app tears its screens down on exit.
    source = ScriptedSource(batches=[values(op__lever=50.0)])

    async def main() -> OperatorPanel:
        app = OperatorPanel(source, refresh_hz=5.0)
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            app.refresh_panel(full=True)
        return app

    app = asyncio.run(main())
    assert app.screen_stack == []
    app.refresh_panel(full=True)  # the tick that once raised ScreenStackError


@pytest.mark.parametrize(
    "keys",
    [
        (),
        ("slash", "f"),  # typing in the tag filter
        ("2", "tab"),  # the tag table focused
        ("t",),  # the tuning editor, its first field focused
        ("x",),  # fault injection
        ("a",),  # the crash stop's confirmation
        ("ctrl+p",),  # Textual's command palette
    ],
)
def test_ctrl_c_quits_the_panel_from_every_screen_and_field(keys: tuple[str, ...]) -> None:
    # `up` says "Ctrl-C stops it": the panel, in the foreground, must quit on it, wherever the focus is.
    source = ScriptedSource(batches=[values(op__lever=50.0)])
    shown: list[object] = []

    async def main() -> OperatorPanel:
        app = OperatorPanel(source, refresh_hz=5.0)
        app.notify = lambda *args, **kwargs: shown.append(args)  # type: ignore[method-assign]
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            await pilot.press(*keys)
            await pilot.press("ctrl+c")
            await pilot.pause()
            assert not app.is_running
        return app

    app = asyncio.run(main())
    assert app.return_code == 0 and shown == []  # no "Press ctrl+q to quit" hint


def test_the_filter_takes_digits_and_esc_gives_the_keys_back() -> None:
    source = ScriptedSource(batches=[values(op__lever=20.0)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        await pilot.press("slash", "1", "2")
        assert app.query_one("#filter", Input).value == "12"  # typed into the filter, as the footer says
        footer = {b.binding.description for b in app.active_bindings.values() if b.binding.show}
        assert "Back to the keys" in footer
        await pilot.press("escape")
        assert not isinstance(app.focused, Input)
        await pilot.press("1")  # a key of the panel again
        assert app.query_one(TabbedContent).active == "overview"

    run(source, scenario)


def test_every_key_is_on_the_key_bar_or_the_keys_screen_and_the_helm_shows_with_the_heading() -> None:
    source = ScriptedSource(
        batches=[
            values(
                op__rudder=10.0,
                field__port__rudder_angle=8.0,
                field__stbd__rudder_angle=8.5,
                field__ship__heading=45.3,
                field__ship__yaw_rate=0.25,
            )
        ]
    )

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        shown = {b.binding.key_display for b in app.active_bindings.values() if b.binding.show}
        assert {"[", "]", "\\", "?"} <= shown  # the helm keys and the list of all keys, on the key bar
        telegraph = "\n".join(line.plain for line in app.query_one(TelegraphView).lines)
        assert "HELM   10° stbd" in telegraph and "P  +8.0°" in telegraph and "S  +8.5°" in telegraph
        assert "HEADING 045.3°  +0.25°/s" in telegraph
        await pilot.press("question_mark")
        assert isinstance(app.screen, KeysScreen)
        listed = str(app.screen.query_one("#keys", Static).render())
        for key, what in (("[", "Port"), ("\\", "Midships"), ("1", "Overview tab"), ("p", "Pause"), ("Esc", "")):
            assert key in listed and what in listed
        await pilot.press("question_mark")
        assert not isinstance(app.screen, KeysScreen)

    run(source, scenario)


def test_numbers_show_in_their_units_precision_in_the_trends_and_the_table() -> None:
    source = ScriptedSource(batches=[values(field__ship__speed=3.502e-05, field__port__shaft_speed=96.00130921558804)])

    async def scenario(app: OperatorPanel, pilot: Pilot[int]) -> None:
        legends = [chart.lines[0].plain for chart in app.query(TrendChart)]
        assert "speed 0.00" in legends[0] and "port 96.0 " in legends[1]
        await pilot.press("2")
        app.refresh_panel(full=True)
        table = app.query_one(TagTable)
        assert str(table.get_row("field/ship/speed")[1]) == "0.00"
        assert str(table.get_row("field/port/shaft_speed")[1]) == "96.0"

    run(source, scenario)


@pytest.mark.parametrize("key", ["q", "ctrl+c"])
def test_a_panel_under_up_asks_it_to_stop_the_bench_on_quit_and_quits_at_once_on_a_second(key: str) -> None:
    # `up` stops the plant first and the panel after, so that the log keeps the plant's last steps
    source = ScriptedSource(batches=[values(op__lever=50.0)])
    asked: list[str] = []

    async def main() -> tuple[bool, bool]:
        app = OperatorPanel(source, refresh_hz=5.0, on_quit=lambda: asked.append(key) is None)
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            await pilot.press(key)
            await pilot.pause()
            after_first = app.is_running
            await pilot.press(key)
            await pilot.pause()
            return after_first, app.is_running

    after_first, after_second = asyncio.run(main())
    assert asked == [key] and after_first and not after_second


def test_a_panel_whose_quit_nobody_takes_up_quits_at_once() -> None:
    source = ScriptedSource(batches=[values(op__lever=50.0)])

    async def main() -> bool:
        app = OperatorPanel(source, refresh_hz=5.0, on_quit=lambda: False)  # `up` already gone
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            await pilot.press("q")
            await pilot.pause()
            return app.is_running

    assert asyncio.run(main()) is False
