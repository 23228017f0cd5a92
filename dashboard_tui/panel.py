"""The operator panel: a Textual app over a live bench or a replayed log.

Screen (two tabs; ``1`` and ``2`` switch):

- header: the bench shown, the roles present (liveliness), the logic in force (ctrl/logic,
  in a coloured banner: green standard, yellow slam start, red crash stop), mode, adaptive,
  simulated time;
- Overview: the telegraph (21 steps, the server's lever, an order in flight, the ramped
  levers), the trends (ship speed; shaft speed, pitch with their setpoints; engine torque;
  thrust; lever and engine signals; both shaftlines), the annunciators and the alarm and
  event list;
- Tags: the live tag table (path, value, unit, status coloured by severity, age, source
  time, description) with a filter (``/``: a substring, or a glob such as
  ``field/*/pitch``);
- a status line: samples/s, refresh time, the logger's rows and drops, the last write.

Keys: ``+``/``-`` one telegraph step (10 %), ``f`` full ahead, ``s`` stop, ``a`` full astern
(a crash stop asks for a confirmation first), ``m`` cruising/manoeuvring, ``[``/``]`` helm
5 degrees to port/starboard, ``\\`` midships, ``t`` the tuning editor, ``w`` the trend window
(1, 2, 5, 10 min), ``p`` pause a replay, ``q`` quit.

How it keeps up with the full tag rate (STYLE.md habit 10): samples land in the source's
ring channels; a timer (``refresh_hz``, default 5 Hz) drains them into the PanelState and
the widgets render that snapshot (the trends and the table at 2 Hz, the rest at every
refresh, each view redrawn only when its content changed); writes and the browse query run in worker threads of the
source, whose outcomes come back with the next drain. Nothing in the event loop waits on the
network or on a file.
"""

from __future__ import annotations

import asyncio
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from rich.text import Text
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Footer, Input, TabbedContent, TabPane

from dashboard_tui.alarms import Level, annunciators
from dashboard_tui.link import BenchLink
from dashboard_tui.replay import LogReplay
from dashboard_tui.role_logs import RoleLogTail
from dashboard_tui.screens import ConfirmCrashStop, FaultScreen, KeysScreen, TuningScreen
from dashboard_tui.source import Source
from dashboard_tui.state import EVERY_SAMPLE_PATHS, PanelState
from dashboard_tui.taglog import LoggerConfig, TagLogger
from dashboard_tui.telegraph import LeverMove, LeverOrder, order_lever
from dashboard_tui.trends import CHARTS
from dashboard_tui.widgets import (
    SEVERITY_STYLES,
    AnnunciatorStrip,
    EventList,
    HeaderBar,
    StatusLine,
    TagTable,
    TelegraphView,
    TrendChart,
)
from runtime.errors import UserError
from runtime.signals import parent_of
from protocol.datavalue import Scalar
from protocol.errors import ProtocolError
from protocol.faults import FaultRequest
from protocol.keys import DEFAULT_BENCH, validate_bench_id
from protocol.session import Network, endpoints_of, open_session
from protocol.status import severity

__all__ = [
    "DEFAULT_REFRESH_HZ",
    "FilterInput",
    "HELM_LIMIT_DEG",
    "HELM_STEP_DEG",
    "SLOW_VIEWS_HZ",
    "TREND_WINDOWS_S",
    "OperatorPanel",
    "PanelScreen",
    "run_panel",
    "run_replay",
]

# 5 Hz: a human reads no faster, and a refresh (drain ~1 400 samples, six plots, the table)
# costs a few ms, so the event loop stays free for keys.
DEFAULT_REFRESH_HZ: Final = 5.0
# 2 Hz for the trends and the table: a trend column spans about 2 s of a 5 min window, and a
# number changing faster than twice a second cannot be read; they cost most of a refresh.
SLOW_VIEWS_HZ: Final = 2.0
TREND_WINDOWS_S: Final = (60.0, 120.0, 300.0, 600.0)  # "the last minutes"; 600 s is what the buffers hold
HELM_STEP_DEG: Final = 5.0  # one helm key press (deg)
_EXIT_GRACE_S: Final = 3.0  # ours: a panel on a live terminal exits in well under a second
# Ours: `up` stops the plant (5 s of grace at most) before it stops the panel; past this, the panel quits anyway.
_QUIT_WAIT_S: Final = 10.0
HELM_LIMIT_DEG: Final = 35.0  # hard over, op/rudder's EU range (SOLAS II-1 reg. 29)


@dataclass(frozen=True)
class _Views:
    """The panel's widgets, found once at mount."""

    header: HeaderBar
    tabs: TabbedContent
    telegraph: TelegraphView
    charts: tuple[TrendChart, ...]
    annunciators: AnnunciatorStrip
    events: EventList
    table: TagTable
    filter: Input
    status: StatusLine


class FilterInput(Input):
    """The tag table's filter: what is typed is the filter's (digits and letters too) until Enter or Esc."""

    BINDINGS = [Binding("escape", "leave", "Back to the keys")]

    def action_leave(self) -> None:
        """Esc: the keys are the panel's again (the table has the focus), the filter stays as typed."""
        self.post_message(self.Submitted(self, self.value))


class PanelScreen(Screen[None]):
    """The panel's main screen: its layout and its keys (the actions are the app's)."""

    views: _Views | None = None

    BINDINGS = [
        Binding("plus,equals_sign", "app.lever('step_ahead')", "Lever +", key_display="+"),
        Binding("minus", "app.lever('step_astern')", "Lever -", key_display="-"),
        Binding("f", "app.lever('full_ahead')", "Full ahead"),
        Binding("s", "app.lever('stop')", "Stop"),
        Binding("a", "app.lever('full_astern')", "Full astern"),
        Binding("m", "app.toggle_mode", "Mode"),
        Binding("left_square_bracket", "app.helm(-1)", "Port", key_display="["),
        Binding("right_square_bracket", "app.helm(1)", "Stbd", key_display="]"),
        Binding("backslash", "app.helm(0)", "Midships", key_display="\\"),
        Binding("t", "app.tuning", "Tuning"),
        Binding("x", "app.faults", "Faults"),
        Binding("slash", "app.filter", "Filter"),
        Binding("w", "app.trend_window", "Window"),
        Binding("1", "app.tab('overview')", "Overview tab", show=False),
        Binding("2", "app.tab('tags')", "Tags tab", show=False),
        Binding("p", "app.pause", "Pause or resume a replay", show=False),
        Binding("question_mark", "app.keys", "Keys", key_display="?"),
    ]

    def compose(self) -> ComposeResult:
        """Header, the two tabs, the status line, the key footer."""
        yield HeaderBar(id="header")
        with TabbedContent(initial="overview"):
            with TabPane("Overview [1]", id="overview"):
                with Horizontal(id="overview-body"):
                    yield TelegraphView(id="telegraph")
                    with Vertical(id="trends"):
                        for index, spec in enumerate(CHARTS):
                            yield TrendChart(spec, axis=index == len(CHARTS) - 1, id=f"chart-{index}")
                    with Vertical(id="right"):
                        yield AnnunciatorStrip(id="annunciators")
                        yield EventList(id="events")
            with TabPane("Tags [2]", id="tags"):
                yield FilterInput(
                    placeholder="filter: a substring, or a glob such as field/*/pitch (Enter or Esc: back to the keys)",
                    id="filter",
                )
                yield TagTable(id="table")
        yield StatusLine(id="status")
        yield Footer()

    def active_bindings_help(self) -> list[tuple[str, str]]:
        """Every key of the panel and what it does, in the order of its bindings (the help screen's list)."""
        keys = [(b.key_display or b.key, b.description) for b in self.BINDINGS if isinstance(b, Binding)]
        keys.append(("q / Ctrl-C", "Quit (up: stops the bench)"))
        return keys

    def on_mount(self) -> None:
        """Titles, and the widgets the app updates (found once: the app's own queries search the active screen)."""
        self.views = _Views(
            header=self.query_one(HeaderBar),
            tabs=self.query_one(TabbedContent),
            telegraph=self.query_one(TelegraphView),
            charts=tuple(self.query(TrendChart)),
            annunciators=self.query_one(AnnunciatorStrip),
            events=self.query_one(EventList),
            table=self.query_one(TagTable),
            filter=self.query_one("#filter", Input),
            status=self.query_one(StatusLine),
        )
        self.views.telegraph.border_title = "TELEGRAPH"
        self.views.annunciators.border_title = "ANNUNCIATORS"
        self.views.events.border_title = "ALARMS AND EVENTS"


class OperatorPanel(App[int]):
    """The operator panel over a Source (a live BenchLink or a LogReplay)."""

    TITLE = "hil-bench panel"
    CSS = """
    Screen { layout: vertical; }
    HeaderBar { height: 2; padding: 0 1; background: $boost; }
    TabbedContent { height: 1fr; }
    TabPane { padding: 0; }
    #overview-body { height: 1fr; }
    TelegraphView { width: 34; height: 1fr; border: round $primary; border-title-style: bold; padding: 0 1; }
    #trends { width: 1fr; }
    #right { width: 50; }
    AnnunciatorStrip { height: 8; border: round $warning-darken-3; }
    EventList { height: 1fr; border: round $primary; }
    #filter { height: 3; }
    TagTable { height: 1fr; }
    StatusLine { height: 1; background: $panel; padding: 0 1; }
    """
    # Ctrl-C quits as `up` says it stops the bench (Textual binds it to copy and a hint instead;
    # an operator's reflex wins over copying out of the filter or tuning fields).
    BINDINGS = [Binding("q", "quit", "Quit"), Binding("ctrl+c", "quit", "Quit", show=False, priority=True)]

    def __init__(
        self,
        source: Source,
        *,
        logger: TagLogger | None = None,
        role_logs: RoleLogTail | None = None,
        refresh_hz: float = DEFAULT_REFRESH_HZ,
        handle_sigterm: bool = False,
        on_hangup: Callable[[], None] | None = None,
        on_terminate: Callable[[], None] | None = None,
        on_quit: Callable[[], bool] | None = None,
    ) -> None:
        """A panel over ``source``; with ``logger``, its rows and drops show in the status line.

        Args:
            source: what to display (and write to, unless read-only).
            logger: the tag logger running beside the panel, if any.
            role_logs: the roles' log files followed (``up``'s controller and plant): their lines
                in the events pane.
            refresh_hz: how often the source is drained and the screen redrawn (Hz).
            handle_sigterm: quit cleanly on SIGTERM (when run as a program, not in tests).
            on_hangup: called on SIGHUP (the terminal went away), instead of a normal exit.
            on_terminate: called on SIGTERM (with ``handle_sigterm``) before the normal exit.
            on_quit: called when the operator quits; True when it has asked another (`up`) to stop
                the bench, which ends the panel in its turn: the panel then waits for it.
        """
        super().__init__()
        self.source = source
        self.logger = logger
        self.role_logs = role_logs
        self.state = PanelState(starting=role_logs.roles if role_logs is not None else ())
        self.refresh_hz = refresh_hz
        self.window_index = TREND_WINDOWS_S.index(300.0)
        self.filter_text = ""
        self.refresh_ms = 0.0  # wall time the last refresh took (ms)
        self._slow_drawn_at = -math.inf  # perf_counter time of the last redraw of trends and table
        self._handle_sigterm = handle_sigterm
        self._on_hangup = on_hangup
        self._on_terminate = on_terminate
        self._on_quit = on_quit
        self._quit_asked = False
        self._main = PanelScreen()

    # --------------------------------------------------------------------- layout

    def get_default_screen(self) -> Screen[None]:
        """The panel's screen (its keys are inactive while a modal screen is up)."""
        return self._main

    def on_mount(self) -> None:
        """The refresh timer, and SIGTERM and SIGHUP when run as a program."""
        self.set_interval(1.0 / self.refresh_hz, self.refresh_panel)
        loop = asyncio.get_running_loop()
        if self._handle_sigterm:
            loop.add_signal_handler(signal.SIGTERM, self._terminate)
        if self._on_hangup is not None:
            loop.add_signal_handler(signal.SIGHUP, self._on_hangup)

    async def action_quit(self) -> None:
        """Quit; with ``on_quit`` asking `up`, wait for it to stop the bench (the plant first); a second quit at once."""
        if self._on_quit is None or self._quit_asked or not self._on_quit():
            self.exit()
            return
        self._quit_asked = True
        self.notify("stopping the bench: the plant first, then the panel once its last steps are logged")
        self.set_timer(_QUIT_WAIT_S, self.exit)  # `up` gone silent: the panel goes anyway

    async def action_help_quit(self) -> None:
        """Ctrl-C where Textual would only hint at ctrl+q (its system binding, should a widget take the key first): quit."""
        await self.action_quit()

    def _terminate(self) -> None:
        """SIGTERM: what must be saved first, then the normal exit."""
        if self._on_terminate is not None:
            self._on_terminate()
        self.exit()

    # -------------------------------------------------------------------- refresh

    def refresh_panel(self, *, full: bool = False) -> None:
        """Drain the source into the state, then show the state (the timer's callback).

        Args:
            full: redraw the trends and the table now, not at their own, slower rate.
        """
        started = time.perf_counter()
        batch = self.source.drain()
        now = self.source.now()
        self.state.apply(batch, now)
        if self.role_logs is not None:
            self.state.apply_role_lines(self.role_logs.drain())
        slow = full or started - self._slow_drawn_at >= 1.0 / SLOW_VIEWS_HZ
        if self._main.views is not None:
            self._show(self._main.views, now, slow)
        if slow:
            self._slow_drawn_at = started
        self.refresh_ms = (time.perf_counter() - started) * 1e3

    def _show(self, views: _Views, now: float, slow: bool) -> None:
        """Hand the state's snapshot to every visible widget (the trends and the table only if ``slow``)."""
        state, source = self.state, self.source
        views.header.show(state, source.description, source.read_only, now)
        active = views.tabs.active
        if active == "overview":
            views.telegraph.show(state, source.read_only)
            span = TREND_WINDOWS_S[self.window_index]
            for chart in views.charts if slow else ():
                chart.show(state.trends, now, span)
            dropped = self.logger.stats().dropped if self.logger is not None else 0
            starting = state.start if state.starting else ()
            views.annunciators.show(annunciators(state.values, state.presence, dropped, starting))
            views.events.show(state.events)
        elif active == "tags" and slow:
            views.table.show(state.tags, state.catalogue, now, self.filter_text)
        # The refresh timer can fire once more while the app tears its screens down on exit.
        stack = self.screen_stack
        if stack and isinstance(stack[-1], TuningScreen):
            stack[-1].refresh_from_state()
        views.status.show(self._status_line())

    def _status_line(self) -> Text:
        """Rates, refresh time, logger, last write."""
        state = self.state
        line = Text(f"{state.rate.rate():6.0f} samples/s  {len(state.tags)} tags  ", style="dim")
        line.append(f"refresh {self.refresh_hz:g} Hz {self.refresh_ms:5.1f} ms  ", style="dim")
        line.append(f"trends {TREND_WINDOWS_S[self.window_index] / 60:g} min  ", style="dim")
        if self.logger is not None:
            stats = self.logger.stats()
            style = "bold yellow" if stats.dropped else "dim"
            line.append(
                f"log {stats.files[-1].name if stats.files else '-'}: {stats.rows} rows, {stats.dropped} dropped  ",
                style=style,
            )
        if state.finished:
            line.append("replay finished  ", style="bold magenta")
        elif getattr(self.source, "paused", False):
            line.append("replay paused  ", style="bold magenta")
        outcome = state.last_write
        if outcome is not None:
            line.append(f"last write {outcome.path} = {outcome.value!r}: ", style="dim")
            line.append(outcome.status.name, style=SEVERITY_STYLES[severity(outcome.status)])
        return line

    # -------------------------------------------------------------------- actions

    def _require_views(self) -> _Views:
        """The main screen's widgets (keys only reach the actions once it is mounted)."""
        assert self._main.views is not None
        return self._main.views

    def request_write(self, path: str, value: Scalar) -> None:
        """Ask the source for an acknowledged write, unless it is read-only (then say so)."""
        if self.source.read_only:
            self.state.note(self.source.now(), Level.INFO, f"replay is read-only: {path} = {value!r} not written")
            self.notify("Replay: read-only, writes are disabled.", severity="warning")
            return
        self.state.request_write(path, value)
        self.source.write(path, value)

    def action_lever(self, move: str) -> None:
        """A telegraph key: order the lever, asking first if the order is a crash stop."""
        order = order_lever(self.state.lever_reference(), LeverMove(move))
        if not order.changes:
            return
        if order.needs_confirmation and not self.source.read_only:
            self.push_screen(ConfirmCrashStop(order), callback=lambda confirmed: self._send_lever(order, confirmed))
            return
        self._send_lever(order, True)

    def _send_lever(self, order: LeverOrder, confirmed: bool | None) -> None:
        """Write the lever order (if confirmed) and note the adaptive logic it starts."""
        now = self.source.now()
        if not confirmed:
            self.state.note(now, Level.INFO, "crash stop cancelled")
            return
        if order.slam_start:
            self.state.note(now, Level.INFO, f"slam start: lever {order.from_pct:+.0f} % -> +100 %")
        if order.crash_stop:
            self.state.note(now, Level.WARNING, f"crash stop: lever {order.from_pct:+.0f} % -> -100 %")
        self.request_write("op/lever", order.target_pct)

    def action_toggle_mode(self) -> None:
        """Switch between cruising and manoeuvring (op/mode)."""
        current = self.state.reference("op/mode")
        self.request_write("op/mode", 0 if current == 1 else 1)

    def action_helm(self, direction: int) -> None:
        """Helm order (op/rudder) one step to port (-1) or starboard (+1), or midships (0)."""
        current = self.state.reference("op/rudder")
        angle = float(current) if isinstance(current, (int, float)) and not isinstance(current, bool) else 0.0
        target = 0.0 if direction == 0 else min(max(angle + direction * HELM_STEP_DEG, -HELM_LIMIT_DEG), HELM_LIMIT_DEG)
        if target != angle:
            self.request_write("op/rudder", target)

    def action_keys(self) -> None:
        """Show every key of the panel."""
        self.push_screen(KeysScreen(self._main.active_bindings_help()))

    def action_tuning(self) -> None:
        """Open the tuning editor."""
        self.push_screen(TuningScreen(self.state, self.request_write, self.source.read_only))

    def action_faults(self) -> None:
        """Open fault injection (live benches only)."""
        fault = getattr(self.source, "fault", None)
        screen = FaultScreen(None if self.source.read_only or fault is None else self._send_fault)
        self._fault_screen = screen
        self.push_screen(screen)

    def _send_fault(self, request: FaultRequest) -> None:
        """Send on the link's worker; the reply lands on the fault screen through the event loop."""
        future = self.source.fault(request)  # type: ignore[attr-defined]
        screen = self._fault_screen
        future.add_done_callback(lambda done: self.call_from_thread(screen.show_reply, done.result()))

    def action_filter(self) -> None:
        """Show the tag table and put the cursor in its filter."""
        self._require_views().tabs.active = "tags"
        self._require_views().filter.focus()

    def action_trend_window(self) -> None:
        """The next trend window (1, 2, 5, 10 min)."""
        self.window_index = (self.window_index + 1) % len(TREND_WINDOWS_S)
        self.refresh_panel(full=True)

    def action_tab(self, tab: str) -> None:
        """Show a tab."""
        # A focused widget in the pane being hidden hands focus to its neighbour in the same
        # pane, which activates that pane again (Textual 8): let go of the focus first.
        self.set_focus(None)
        self._require_views().tabs.active = tab
        self.refresh_panel(full=True)

    def action_pause(self) -> None:
        """Pause or resume a replay."""
        toggle = getattr(self.source, "toggle_pause", None)
        if toggle is not None:
            toggle()

    def on_input_changed(self, event: Input.Changed) -> None:
        """The filter's text is the table's filter from the next refresh on (a rebuild per key would lag)."""
        if event.input.id == "filter":
            self.filter_text = event.value

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Enter in the filter goes back to the table."""
        if event.input.id == "filter":
            self._require_views().table.focus()

    def on_tabbed_content_tab_activated(self, _event: TabbedContent.TabActivated) -> None:
        """Redraw at once when the tab changes."""
        self.refresh_panel(full=True)


def run_panel(
    bench: str = DEFAULT_BENCH,
    connect: list[str] | None = None,
    log_file: Path | None = None,
    *,
    log_max_bytes: int | None = None,
    log_keep: int | None = None,
    refresh_hz: float = DEFAULT_REFRESH_HZ,
    network: Network | None = None,
    role_logs: Mapping[str, Path] | None = None,
) -> int:
    """Run the operator panel on a live bench until the operator quits; the exit code.

    Args:
        bench: the bench id.
        connect: zenoh endpoints to connect to; None for the controller's default endpoint.
        log_file: if given, every exchanged tag and event is logged to this CSV meanwhile.
        log_max_bytes: rotate the log past this size (bytes).
        log_keep: keep the newest this many parts of the log (None: all).
        refresh_hz: screen refresh rate (Hz).
        network: zenoh mode, secure directory (the panel's certificate) and site file.
        role_logs: the log file of each role ``up`` started, followed into the events pane.

    Raises:
        UserError: a bad bench id, endpoint, secure directory or zenoh file, or a session
            zenoh refuses to open.
    """
    try:
        validate_bench_id(bench)
        config = (network or Network()).config("operator", connect=connect or None, bench=bench)
        endpoints = list(endpoints_of(config, "connect"))
        log_config = None
        if log_file is not None:
            log_config = LoggerConfig(
                out=log_file, bench=bench, max_bytes=log_max_bytes, keep=log_keep, connect=tuple(endpoints)
            )
    except ProtocolError as error:
        raise UserError(str(error)) from None
    try:
        with open_session(config) as session:
            return _run_live(session, bench, endpoints, log_config, refresh_hz, role_logs or {})
    except ProtocolError as error:
        raise UserError(str(error)) from None


def _run_live(
    session: object,
    bench: str,
    endpoints: list[str],
    log_config: LoggerConfig | None,
    refresh_hz: float,
    role_logs: Mapping[str, Path],
) -> int:
    """The panel on an open session, with the logger beside it; everything undeclared on the way out."""
    link = BenchLink(session, bench, connect=endpoints, every_sample=EVERY_SAMPLE_PATHS)  # type: ignore[arg-type]
    logger = TagLogger(session, log_config) if log_config is not None else None  # type: ignore[arg-type]
    tail = RoleLogTail(role_logs) if role_logs else None
    up = parent_of()  # a child of `up`, which stops the plant before the panel

    def finish_log() -> None:
        if logger is not None:
            if up is not None:  # the plant's last steps may still be on their way through the server
                logger.settle()
            logger.stop()

    def ask_up() -> bool:
        # `up` stops the plant, waits for it, then the panel: the log keeps the plant's last steps
        if up is None:
            return False
        try:
            os.kill(up, signal.SIGINT)
        except ProcessLookupError:
            return False
        return True

    def hang_up() -> None:
        # Textual 8's shutdown waits forever on a terminal that is gone (its writer queue never
        # drains), so on SIGHUP the log is finished here and the process ends at once.
        finish_log()
        link.close()
        os._exit(128 + signal.SIGHUP)

    def terminate() -> None:
        # SIGTERM: `up` stopping the bench, or the kernel's word that `up` died. The terminal
        # may be gone with it (Textual's exit would then hang, above): the log is finished
        # first, and the exit gets a few seconds before the process ends without it.
        finish_log()
        fallback = threading.Timer(_EXIT_GRACE_S, os._exit, args=(128 + signal.SIGTERM,))
        fallback.daemon = True  # a normal exit does not wait for it
        fallback.start()

    try:
        if logger is not None:
            logger.start()
        if tail is not None:
            tail.start()
        panel = OperatorPanel(
            link,
            logger=logger,
            role_logs=tail,
            refresh_hz=refresh_hz,
            handle_sigterm=True,
            on_hangup=hang_up,
            on_terminate=terminate,
            on_quit=ask_up,
        )
        result = panel.run()
    finally:
        if tail is not None:
            tail.close()
        if logger is not None:
            summary = logger.stop().describe()
            try:
                print(f"hil-bench panel: log: {summary}", file=sys.stderr)
            except OSError:
                pass  # the terminal is gone: nobody to tell, the log is written
        link.close()
    return int(result or 0)


def run_replay(log: Path, speed: float = 1.0, *, refresh_hz: float = DEFAULT_REFRESH_HZ) -> int:
    """Play a tag log back into the panel, read-only, at ``speed`` times real time; the exit code.

    Raises:
        UserError: no such log, not a tag log, or a speed that is not positive.
    """
    try:
        replay = LogReplay(log, speed, every_sample=EVERY_SAMPLE_PATHS)
    except (ValueError, FileNotFoundError) as error:
        raise UserError(str(error)) from None
    except OSError as error:
        raise UserError(f"{log}: {error.strerror}") from None

    def hang_up() -> None:
        os._exit(128 + signal.SIGHUP)  # nothing to save; see _run_live

    try:
        result = OperatorPanel(replay, refresh_hz=refresh_hz, handle_sigterm=True, on_hangup=hang_up).run()
    finally:
        replay.close()
    return int(result or 0)
