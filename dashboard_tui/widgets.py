"""The panel's widgets: header, telegraph, trend chart, annunciators, event list, tag table.

Each widget displays a snapshot it is handed (``show(...)``) and holds no logic of the bench;
the panel's timer calls ``show`` after draining its source (STYLE.md habit 10). Text is built
with rich; the tag table is a DataTable keyed by tag path and changed with ``update_cell``.
Every view has a fixed size in the panel's CSS, draws through Textual's line API and is
redrawn only when its lines change (:class:`LinesView`).
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Collection, Iterable, Mapping, Sequence
from datetime import datetime
from typing import Final, TypeAlias

from rich.console import RenderableType
from rich.markup import escape
from rich.text import Text
from textual.strip import Strip
from textual.widget import Widget
from textual.widgets import DataTable

from dashboard_tui.alarms import Annunciator, Level, PanelEvent
from dashboard_tui.plot import PlotLine, render_plot
from dashboard_tui.state import PanelState, TagRow
from dashboard_tui.telegraph import FULL_AHEAD_PCT, FULL_ASTERN_PCT, LEVER_STEPS_PCT, nearest_step, step_label
from dashboard_tui.trends import ChartSpec, TrendSet
from protocol.catalogue import Catalogue, TagDescriptor, format_number
from protocol.datavalue import Scalar
from protocol.status import Severity, severity

__all__ = [
    "LEVEL_STYLES",
    "SEVERITY_STYLES",
    "TABLE_COLUMNS",
    "AnnunciatorStrip",
    "Cell",
    "EventList",
    "HeaderBar",
    "LinesView",
    "StatusLine",
    "TagTable",
    "TelegraphView",
    "TrendChart",
    "format_age",
    "format_value",
    "matches_filter",
]

SEVERITY_STYLES: Final = {Severity.GOOD: "green", Severity.UNCERTAIN: "bold yellow", Severity.BAD: "bold red"}
LEVEL_STYLES: Final = {Level.INFO: "white", Level.WARNING: "bold yellow", Level.ALARM: "bold white on red"}
_LOGIC_STYLES: Final = {
    "standard": "bold black on green",
    "slam_start": "bold black on yellow",
    "crash_stop": "bold white on red",
}
_ROLES: Final = ("controller", "plant", "operator", "logger")


def format_value(value: Scalar | None, descriptor: TagDescriptor | None = None) -> str:
    """A value as the table shows it: enumerations by name, numbers at their unit's precision (without a descriptor, about 6 digits)."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "true" if value else "false"
    if descriptor is not None and descriptor.enum_strings is not None and isinstance(value, int):
        names = descriptor.enum_strings
        return f"{names[value]} ({value})" if 0 <= value < len(names) else str(value)
    if isinstance(value, float) and descriptor is not None:
        return format_number(value, descriptor.unit)  # at the precision of its unit
    if isinstance(value, float):
        if value != 0.0 and (abs(value) >= 1e6 or abs(value) < 1e-3):
            return f"{value:.4e}"
        return f"{value:.6g}" if abs(value) >= 1000 else f"{value:.4f}".rstrip("0").rstrip(".") or "0"
    return str(value)


def format_age(seconds: float) -> str:
    """How long ago, to a tenth of a second under a minute."""
    if not math.isfinite(seconds):
        return "—"
    seconds = max(seconds, 0.0)
    if seconds < 60.0:
        return f"{seconds:.1f} s"
    if seconds < 3600.0:
        return f"{seconds / 60.0:.1f} min"
    return f"{seconds / 3600.0:.1f} h"


def _clock_time(t: float) -> str:
    """A unix time as the local wall-clock time of day, to the millisecond."""
    return datetime.fromtimestamp(t).strftime("%H:%M:%S.%f")[:-3]


def matches_filter(path: str, text: str, descriptor: TagDescriptor | None = None) -> bool:
    """True if a tag passes the table's filter: a glob (with ``*`` or ``?``) on the path, else a substring.

    The substring is looked for, case-insensitively, in the path and the description.
    """
    text = text.strip()
    if not text:
        return True
    if any(ch in text for ch in "*?["):
        return fnmatch.fnmatchcase(path, text)
    needle = text.lower()
    return needle in path.lower() or (descriptor is not None and needle in descriptor.description.lower())


class LinesView(Widget):
    """A widget that shows lines of rich Text through Textual's line API, redrawn only when they change.

    Static widgets hand rich renderables to a rich console on every redraw; at the panel's
    refresh rate that was most of its CPU time. Here each line is turned into segments once
    per change, and an unchanged snapshot costs one comparison.
    """

    def __init__(self, *, id: str | None = None) -> None:  # noqa: A002
        """An empty view."""
        super().__init__(id=id)
        self._lines: list[Text] = []
        self._signature: tuple[object, ...] = ()
        self._strips: list[Strip] | None = None
        self._strips_width = -1

    def set_lines(self, lines: list[Text]) -> bool:
        """Show ``lines``; True if they differ from what is shown (and a redraw was asked for)."""
        signature = tuple((line.plain, tuple(line.spans), str(line.style)) for line in lines)
        if signature == self._signature:
            return False
        self._signature, self._lines, self._strips = signature, lines, None
        self.refresh()
        return True

    @property
    def lines(self) -> list[Text]:
        """The lines shown."""
        return self._lines

    def render_line(self, y: int) -> Strip:
        """Line ``y`` of the content, cropped or padded to the width."""
        width = self.content_size.width
        if self._strips is None or self._strips_width != width:
            base = self.rich_style
            console = self.app.console
            self._strips = [
                Strip(list(line.render(console))).apply_style(base).crop_extend(0, width, base) for line in self._lines
            ]
            self._strips_width = width
        if y < len(self._strips):
            return self._strips[y]
        return Strip.blank(width, self.rich_style)


def _spread(left: Text, right: Text, width: int) -> Text:
    """``left`` and ``right`` on one line of ``width`` cells, right-aligned, left cut if they do not fit."""
    room = max(width - right.cell_len - 1, 0)
    line = left.copy()
    line.truncate(room, overflow="ellipsis")
    line.append(" " * max(width - line.cell_len - right.cell_len, 1))
    line.append_text(right)
    return line


class HeaderBar(LinesView):
    """The top of the panel: what is shown, the logic in force (large), the mode, the roles present."""

    def show(self, state: PanelState, description: str, read_only: bool, now: float) -> None:
        """Render the header from the state."""
        width = max(self.content_size.width, 40)
        logic = state.logic()
        banner = Text(
            f"  {(logic or 'no data').replace('_', ' ').upper()}  ", style=_LOGIC_STYLES.get(logic or "", "reverse")
        )
        sides = "  ".join(f"{side} {state.enum_name(f'ctrl/{side}/logic') or '—'}" for side in ("port", "stbd"))
        mode = state.enum_name("op/mode", ("cruising", "manoeuvring"))
        adaptive = state.values.get("op/adaptive")
        top = Text.assemble(("HIL BENCH ", "bold"), (description, "cyan"))
        if read_only:
            top.append("   REPLAY: READ-ONLY, WRITES DISABLED", style="bold black on magenta")
        roles = self._roles(state.presence, state.start if state.starting else {})
        if state.starting:  # what the roles are doing, not the data they have not sent yet
            middle = Text.assemble(("LOGIC ", "bold"), ("  STARTING  ", "bold black on cyan"))
            middle.append("  " + state.start_line(now), style="bold cyan")
            clock = Text(datetime.fromtimestamp(now).strftime("%H:%M:%S"), style="bold")
            self.set_lines([_spread(top, roles, width), _spread(middle, clock, width)])
            return
        middle = Text.assemble(("LOGIC ", "bold"), banner, ("  " + sides, "dim"))
        status = Text.assemble(
            ("MODE ", "bold"),
            ((mode or "—").upper(), "bold cyan"),
            ("   ADAPTIVE ", "bold"),
            ("on" if adaptive else "off" if adaptive is False else "—", "bold green" if adaptive else "yellow"),
            ("   ", ""),
            (_sim_time(state), "dim"),
            ("   " + datetime.fromtimestamp(now).strftime("%H:%M:%S"), "bold"),
        )
        self.set_lines([_spread(top, roles, width), _spread(middle, status, width)])

    @staticmethod
    def _roles(presence: Mapping[str, bool], starting: Collection[str] = ()) -> Text:
        """A dot per role: green present, yellow starting, red gone, dim never seen."""
        out = Text()
        for role in _ROLES:
            seen = presence.get(role)
            if not seen and role in starting:
                out.append(f"◐ {role}  ", style="bold yellow")
                continue
            style = "bold green" if seen else ("bold red" if seen is False else "dim")
            out.append("● " if seen else "○ ", style=style)
            out.append(f"{role}  ", style=style if seen is not None else "dim")
        return out


def _sim_time(state: PanelState) -> str:
    """Simulated time and time scale, from the plant's diagnostics."""
    sim = state.number("diag/plant/sim_time_s")
    scale = state.number("diag/plant/time_scale")
    if sim is None:
        return "t_sim —"
    return f"t_sim {sim:8.1f} s" + (f"  x{scale:g}" if scale is not None and scale != 1.0 else "")


class TelegraphView(LinesView):
    """The bridge telegraph: 21 steps, the server's lever, the order in flight, the ramped levers."""

    def show(self, state: PanelState, read_only: bool) -> None:
        """Render the telegraph from the state."""
        server = state.number("op/lever")
        reference = state.lever_reference()
        waiting = "op/lever" in state.pending
        ramped = {side: state.number(f"ctrl/{side}/lever_ramped") for side in ("port", "stbd")}
        lines = [
            Text.assemble(("LEVER ", "bold"), (_percent(server), "bold white")),
            Text.assemble(("ramped ", "dim"), *_ramped_parts(ramped)),
            Text(f"order  {reference:+.0f} % in flight" if waiting else "", style="bold yellow"),
            Text(),
        ]
        at_server = nearest_step(server) if server is not None else None
        at_order = nearest_step(reference) if waiting else None
        ramp_rows = {side: nearest_step(v) for side, v in ramped.items() if v is not None}
        for step in reversed(LEVER_STEPS_PCT):
            lines.append(_telegraph_row(step, at_server, at_order, ramp_rows))
        lines += [Text(), *_helm_lines(state), Text()]
        if read_only:
            lines.append(Text("read-only replay", style="bold magenta"))
        else:
            lines += [
                Text("+ / -  one step (10 %)", style="dim"),
                Text("f ahead  s stop  a astern", style="dim"),
                Text("[ port  ] stbd  \\ midships", style="dim"),
                Text("?  every key", style="dim"),
            ]
        self.set_lines(lines)


def _helm_lines(state: PanelState) -> list[Text]:
    """The helm order (and one in flight), each rudder's angle, the heading and the rate of turn."""
    order = state.number("op/rudder")
    line = Text.assemble(("HELM   ", "bold"), (_angle(order), "bold white"))
    if "op/rudder" in state.pending:
        wanted = state.reference("op/rudder")
        line.append(f"  -> {_angle(float(wanted))}" if isinstance(wanted, (int, float)) else "", style="bold yellow")
    rudders = Text("rudder ", style="dim")
    for side, style in (("port", "red"), ("stbd", "green")):
        angle = state.number(f"field/{side}/rudder_angle")
        shown = f"{angle:+5.1f}°  " if angle is not None else "  —    "
        rudders.append(f"{side[0].upper()} {shown}", style=style)
    heading, rate = state.number("field/ship/heading"), state.number("field/ship/yaw_rate")
    course = Text.assemble(("HEADING ", "bold"), (f"{heading:05.1f}°" if heading is not None else "—", "bold white"))
    if rate is not None:
        course.append(f"  {rate:+.2f}°/s", style="dim")
    return [line, rudders, course]


def _angle(value: float | None) -> str:
    """A helm angle as a helmsman says it: midships, or degrees to port or starboard."""
    if value is None:
        return "—"
    if abs(value) < 0.05:
        return "midships"
    return f"{abs(value):.0f}° {'stbd' if value > 0 else 'port'}"


def _percent(value: float | None) -> str:
    """A lever position as the telegraph's head line shows it."""
    return f"{value:+6.1f} %" if value is not None else "   — %"


def _ramped_parts(ramped: Mapping[str, float | None]) -> list[tuple[str, str]]:
    """The ramped lever of each side, in the side's colour."""
    parts: list[tuple[str, str]] = []
    for side, style in (("port", "red"), ("stbd", "green")):
        value = ramped.get(side)
        shown = f"{value:+6.1f} " if value is not None else "   —   "
        parts.append((f"{side[0].upper()} {shown}", style))
    return parts


def _telegraph_row(step: float, at_server: float | None, at_order: float | None, ramp: Mapping[str, float]) -> Text:
    """One step of the telegraph."""
    base = "green" if step > 0 else "red" if step < 0 else "bold white"
    name = step_label(step) if step in (FULL_AHEAD_PCT, 0.0, FULL_ASTERN_PCT) else ""
    marks = ("P" if ramp.get("port") == step else " ") + ("S" if ramp.get("stbd") == step else " ")
    row = Text(f"{name:>11} {step:+5.0f} ", style=base)
    if step == at_server:
        row.stylize("reverse")
        row.append("◀━━ ", style="bold white")
    elif step == at_order:
        row.append("◁┄┄ ", style="bold yellow")
    else:
        row.append("│   " if step != 0.0 else "┼   ", style="dim")
    row.append(marks[0], style="bold red")
    row.append(marks[1], style="bold green")
    return row


class TrendChart(LinesView):
    """One trend chart: a legend with the latest values, then a braille plot of the window."""

    DEFAULT_CSS = """
    TrendChart { height: 1fr; min-height: 4; border: round $primary-darken-2; padding: 0 1 0 0; }
    """

    def __init__(self, spec: ChartSpec, *, axis: bool = False, id: str | None = None) -> None:  # noqa: A002
        """A chart of ``spec``; with ``axis`` a time axis is drawn under it."""
        super().__init__(id=id)
        self.spec = spec
        self.axis = axis
        self.border_title = escape(f"{spec.title} [{spec.unit}]")

    def show(self, trends: TrendSet, now: float, span_s: float) -> None:
        """Draw the window ``span_s`` seconds before ``now`` (unix s) of ``trends`` at the current size."""
        width, height = self.content_size.width, self.content_size.height
        if width < 12 or height < 2:
            return
        legend = Text()
        for spec in self.spec.series:
            latest = trends.series(spec.path).latest()
            legend.append("┄ " if spec.setpoint else "━ ", style=spec.style)
            legend.append(f"{spec.label} ", style="dim")
            shown = "—" if math.isnan(latest) else format_number(latest, self.spec.unit)
            legend.append(shown + "  ", style=spec.style)
        plot_width = width - 8  # 7 characters of y labels and the axis
        plot_height = height - 1 - (1 if self.axis else 0)
        if plot_height < 1:
            self.set_lines([legend])
            return
        lines = [
            PlotLine(trends.series(spec.path).window(now, span_s, 2 * plot_width), spec.style)
            for spec in self.spec.series
        ]
        rows = render_plot(
            lines, plot_width, plot_height, span_s=span_s if self.axis else None, min_span=self.spec.min_span
        )
        self.set_lines([legend, *rows])


class AnnunciatorStrip(LinesView):
    """The annunciator tiles, two per line: lit in their level's colour when active."""

    def show(self, tiles: Sequence[Annunciator]) -> None:
        """Render the tiles."""
        half = max((self.content_size.width - 1) // 2, 8)
        cells = [self._tile(tile, half) for tile in tiles]
        lines = []
        for i in range(0, len(cells), 2):
            line = cells[i].copy()
            if i + 1 < len(cells):
                line.append(" ")
                line.append_text(cells[i + 1])
            lines.append(line)
        self.set_lines(lines)

    @staticmethod
    def _tile(tile: Annunciator, width: int) -> Text:
        """One tile, ``width`` cells wide."""
        label = f"{tile.label} {tile.detail}".rstrip()
        style = LEVEL_STYLES[tile.level] if tile.active else "grey50 on grey15"
        if tile.active and tile.level is Level.WARNING:
            style = "bold black on yellow"
        return Text(label.center(width)[:width], style=style)


class EventList(LinesView):
    """The newest alarms and events, newest first, wrapped to the width, as many as fit."""

    def show(self, events: Iterable[PanelEvent]) -> None:
        """Render the newest events that fit."""
        width, height = max(self.content_size.width, 20), max(self.content_size.height, 1)
        newest = list(events)[-height:][::-1]
        if not newest:
            self.set_lines([Text("no event yet", style="dim")])
            return
        lines: list[Text] = []
        console = self.app.console
        for event in newest:
            line = Text(datetime.fromtimestamp(event.time).strftime("%H:%M:%S "), style="dim")
            tag = {Level.INFO: "info ", Level.WARNING: "WARN ", Level.ALARM: "ALARM"}[event.level]
            line.append(tag, style=LEVEL_STYLES[event.level])
            line.append(" " + event.text, style="bold" if event.level is Level.ALARM else "")
            lines.extend(line.wrap(console, width))
            if len(lines) >= height:
                break
        self.set_lines(lines[:height])


class StatusLine(LinesView):
    """One line at the bottom: rates, refresh time, logger, last write."""

    def show(self, line: Text) -> None:
        """Show ``line``."""
        self.set_lines([line])


Cell: TypeAlias = str | Text  # what a tag table cell holds

TABLE_COLUMNS: Final = ("path", "value", "unit", "status", "age", "source_ts", "description")
_COLUMN_LABELS: Final = ("Tag path", "Value", "Unit", "Status", "Age", "Source time", "Description")


class TagTable(DataTable[RenderableType]):
    """The live tag table: one row per tag (keyed by path), changed cell by cell."""

    def on_mount(self) -> None:
        """The columns."""
        self.cursor_type = "row"
        self.zebra_stripes = True
        widths = (30, 16, 6, 26, 8, 12, 72)  # fixed: an auto width re-measures every row on each change
        for key, label, width in zip(TABLE_COLUMNS, _COLUMN_LABELS, widths, strict=True):
            self.add_column(label, key=key, width=width)
        self._cells: dict[str, tuple[Cell, ...]] = {}
        self._filter = ""

    @property
    def filter_text(self) -> str:
        """The filter in force."""
        return self._filter

    def show(self, rows: Mapping[str, TagRow], catalogue: Catalogue | None, now: float, filter_text: str) -> None:
        """Bring the table to the given rows, adding, removing and updating cells as needed."""
        order = list(catalogue) if catalogue is not None else []
        paths = order + sorted(p for p in rows if catalogue is None or p not in catalogue)
        wanted = [p for p in paths if matches_filter(p, filter_text, catalogue.get(p) if catalogue else None)]
        if filter_text != self._filter or list(self._cells) != wanted[: len(self._cells)]:
            self._rebuild(wanted, rows, catalogue, now)
            self._filter = filter_text
            return
        for path in wanted:
            cells = _cells(path, rows.get(path), catalogue.get(path) if catalogue else None, now)
            if path not in self._cells:
                self.add_row(*cells, key=path)
                self._cells[path] = cells
                continue
            old = self._cells[path]
            for key, new, was in zip(TABLE_COLUMNS, cells, old, strict=True):
                if new != was:
                    self.update_cell(path, key, new)
            self._cells[path] = cells

    def _rebuild(self, wanted: list[str], rows: Mapping[str, TagRow], catalogue: Catalogue | None, now: float) -> None:
        """Start the rows over (a new filter, or the catalogue arrived)."""
        self.clear()
        self._cells = {}
        for path in wanted:
            cells = _cells(path, rows.get(path), catalogue.get(path) if catalogue else None, now)
            self.add_row(*cells, key=path)
            self._cells[path] = cells


def _cells(path: str, row: TagRow | None, descriptor: TagDescriptor | None, now: float) -> tuple[Cell, ...]:
    """The cells of one tag's row (rich Text compares by its text and styles, so unchanged cells are skipped)."""
    unit = descriptor.unit if descriptor is not None and descriptor.unit != "1" else ""  # '1': no unit
    description = descriptor.description if descriptor is not None else ""
    if row is None:
        return (path, Text("—", justify="right"), unit, Text("no sample yet", style="dim"), "", "", description)
    if row.value is None:
        status = Text(f"BadDecodingError: {row.error or ''}"[:40], style="bold red")
        return (path, Text("—", justify="right"), unit, status, format_age(now - row.recv_time), "", description)
    dv = row.value
    value = Text(format_value(dv.value, descriptor), justify="right")
    status = Text(dv.status.name, style=SEVERITY_STYLES[severity(dv.status)])
    return (path, value, unit, status, format_age(now - row.recv_time), _clock_time(dv.source_ts), description)
