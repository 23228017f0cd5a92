"""The panel's modal screens: the crash stop confirmation, the tuning parameter editor, fault injection.

The tuning editor writes through the panel (acknowledged writes) and shows the StatusCode the
server returned for the last of them; it parses what is typed and nothing more, the server
judges the value (type, range, whether the parameter may change while running).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Final

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Label, Static

from dashboard_tui.source import WriteOutcome
from dashboard_tui.state import PanelState
from dashboard_tui.telegraph import LeverOrder
from dashboard_tui.widgets import SEVERITY_STYLES, format_value
from protocol.faults import FaultCommandError, FaultReply, FaultRequest, parse_fault_command
from protocol.status import severity

__all__ = ["TUNING_PATHS", "ConfirmCrashStop", "FaultScreen", "KeysScreen", "TuningScreen", "parse_number"]

TUNING_PATHS: Final = ("op/tuning/delta_rpm", "op/tuning/n_th", "op/tuning/delta_phi")
"""The adaptive logics' tuning parameters (PAPER_NOTES.md sections 2-4): delta_rpm, n_th, delta_phi."""


def parse_number(text: str) -> float | None:
    """The number typed in an editor field, or None if it is not a finite number."""
    try:
        value = float(text.strip().replace(",", "."))
    except ValueError:
        return None
    return value if value == value and abs(value) != float("inf") else None


class ConfirmCrashStop(ModalScreen[bool]):
    """Asks before a crash stop: the lever jumps from ahead to full astern."""

    BINDINGS = [
        Binding("y,enter", "confirm", "Crash stop"),
        Binding("n,escape", "cancel", "Cancel"),
    ]
    DEFAULT_CSS = """
    ConfirmCrashStop { align: center middle; }
    ConfirmCrashStop > Vertical {
        width: 64; height: auto; padding: 1 2; border: thick $error; background: $surface;
    }
    ConfirmCrashStop Label { width: 100%; margin: 1 0 0 0; }
    """

    def __init__(self, order: LeverOrder) -> None:
        """A confirmation of ``order`` (a crash stop)."""
        super().__init__()
        self.order = order

    def compose(self) -> ComposeResult:
        """The question."""
        with Vertical():
            yield Static(Text("CRASH STOP", style="bold white on red", justify="center"))
            yield Label(
                f"Lever {self.order.from_pct:+.0f} % -> {self.order.target_pct:+.0f} % (full astern).\n"
                "The crash stop logic takes over: pitch reversal, engine to idle above n_th."
            )
            yield Label(Text("y / Enter: crash stop     n / Esc: cancel", style="bold"))

    def action_confirm(self) -> None:
        """Go ahead."""
        self.dismiss(True)

    def action_cancel(self) -> None:
        """Do not move the lever."""
        self.dismiss(False)


class TuningScreen(ModalScreen[None]):
    """The editor of the tuning parameters: one field per parameter, Enter writes it."""

    BINDINGS = [Binding("escape", "close", "Close")]
    DEFAULT_CSS = """
    TuningScreen { align: center middle; }
    TuningScreen > Vertical {
        width: 86; height: auto; padding: 1 2; border: thick $primary; background: $surface;
    }
    TuningScreen Input { margin: 0 0 1 0; }
    TuningScreen Label { width: 100%; }
    #tuning-outcome { height: 3; }
    """

    def __init__(self, state: PanelState, write: Callable[[str, float], None], read_only: bool) -> None:
        """An editor reading current values from ``state`` and writing with ``write(path, value)``."""
        super().__init__()
        self._state = state
        self._write = write
        self._read_only = read_only
        self._shown: WriteOutcome | None = state.last_write

    def compose(self) -> ComposeResult:
        """A label and a field per parameter, then the outcome line."""
        with Vertical():
            yield Static(Text("TUNING PARAMETERS  (Enter: write, Esc: close)", style="bold"))
            for path in TUNING_PATHS:
                yield Label(self._describe(path), id=f"label-{_widget_id(path)}")
                yield Input(placeholder="new value", id=f"input-{_widget_id(path)}", disabled=self._read_only)
            yield Static(self._outcome_text(None), id="tuning-outcome")

    def _describe(self, path: str) -> Text:
        """Path, current value, unit, range and description of one parameter."""
        catalogue = self._state.catalogue
        descriptor = catalogue.get(path) if catalogue is not None else None
        value = format_value(self._state.values.get(path), descriptor)
        text = Text.assemble((path, "bold cyan"), ("  now ", "dim"), (value, "bold"))
        if descriptor is not None:
            low_high = f"  [{descriptor.eu_range[0]:g}, {descriptor.eu_range[1]:g}]" if descriptor.eu_range else ""
            text.append(f" {descriptor.unit}{low_high}\n", style="dim")
            text.append(descriptor.description, style="italic dim")
        return text

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Write the typed value of the field's parameter."""
        path = _path_of(event.input.id or "")
        value = parse_number(event.value)
        if path is None:
            return
        if value is None:
            self.query_one("#tuning-outcome", Static).update(Text(f"{event.value!r} is not a number", style="bold red"))
            return
        self._write(path, value)
        self.query_one("#tuning-outcome", Static).update(Text(f"writing {path} = {value:g} ...", style="yellow"))

    def refresh_from_state(self) -> None:
        """Show new current values and the outcome of the last write, if it changed.

        The panel's refresh timer may call this before the screen has mounted its widgets;
        a query that finds nothing then leaves the update to the next refresh.
        """
        if not self.query("#tuning-outcome"):
            return
        for path in TUNING_PATHS:
            for label in self.query(f"#label-{_widget_id(path)}").results(Label):
                label.update(self._describe(path))
        outcome = self._state.last_write
        if outcome is not self._shown:
            self._shown = outcome
            self.query_one("#tuning-outcome", Static).update(self._outcome_text(outcome))

    def _outcome_text(self, outcome: WriteOutcome | None) -> Text:
        """The last write's StatusCode, coloured by severity, and the server's message."""
        if self._read_only:
            return Text("replay: read-only, writes disabled", style="bold magenta")
        if outcome is None:
            return Text("no write yet", style="dim")
        text = Text.assemble(
            ("last write ", "dim"),
            (f"{outcome.path} = {outcome.value!r}: ", ""),
            (outcome.status.name, SEVERITY_STYLES[severity(outcome.status)]),
        )
        if outcome.message:
            text.append(f"\n{outcome.message}", style="dim")
        return text

    def action_close(self) -> None:
        """Back to the panel."""
        self.dismiss(None)


class FaultScreen(ModalScreen[None]):
    """Fault injection: type a fault command (as ``hil-bench fault``), see the plant's answer and the active faults."""

    BINDINGS = [Binding("escape", "close", "Back")]
    DEFAULT_CSS = """
    FaultScreen { align: center middle; }
    FaultScreen > Vertical {
        width: 90; height: auto; padding: 1 2; border: thick $warning; background: $surface;
    }
    FaultScreen Static { width: 100%; margin: 1 0 0 0; }
    """

    def __init__(self, send: Callable[[FaultRequest], None] | None) -> None:
        """A fault editor sending requests with ``send`` (None: a replay, read-only)."""
        super().__init__()
        self._send = send

    def compose(self) -> ComposeResult:
        """The help, the command field and the answer."""
        with Vertical():
            yield Label("[b]Fault injection[/b] at the plant's field I/O (Esc: back)")
            yield Static(FAULT_HELP, id="fault-help")
            yield Input(placeholder="e.g. bad field/port/shaft_speed", id="fault-input", disabled=self._send is None)
            yield Static("replay: read-only" if self._send is None else "no request yet", id="fault-answer")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Parse the command; a malformed one is shown and never sent."""
        answer = self.query_one("#fault-answer", Static)
        try:
            request = parse_fault_command(event.value.split())
        except FaultCommandError as error:
            answer.update(Text(str(error), style="bold red"))
            return
        if self._send is not None:
            answer.update(Text(f"sent: {event.value}", style="dim"))
            self._send(request)

    def show_reply(self, reply: FaultReply) -> None:
        """The plant's StatusCode, its message and the faults now active."""
        text = Text.assemble((reply.status.name, SEVERITY_STYLES[severity(reply.status)]), f" {reply.message}")
        for fault in reply.active:
            text.append(f"\n  active: {fault.describe()}", style="yellow")
        self.query_one("#fault-answer", Static).update(text)

    def action_close(self) -> None:
        """Back to the panel."""
        self.dismiss(None)


class KeysScreen(ModalScreen[None]):
    """Every key of the panel, and those of its windows: ``?`` opens it, Esc or ``?`` closes it."""

    BINDINGS = [Binding("escape,question_mark", "close", "Close")]
    DEFAULT_CSS = """
    KeysScreen { align: center middle; }
    KeysScreen > Vertical {
        width: 80; height: auto; padding: 1 2; border: thick $primary; background: $surface;
    }
    """

    def __init__(self, keys: Sequence[tuple[str, str]]) -> None:
        """A list of ``keys``: what is pressed and what it does."""
        super().__init__()
        self._keys = keys

    def compose(self) -> ComposeResult:
        """The panel's keys, then those of the tag filter and the windows."""
        text = Text("KEYS  (Esc or ?: close)\n\n", style="bold")
        for key, what in (*self._keys, *WINDOW_KEYS):
            text.append(f"{key:>14}  ", style="bold cyan")
            text.append(f"{what}\n")
        with Vertical():
            yield Static(text, id="keys")

    def action_close(self) -> None:
        """Back to the panel."""
        self.dismiss(None)


WINDOW_KEYS: Final = (
    ("Enter / Esc", "in the tag filter: back to the keys (the filter stays as typed)"),
    ("Enter", "in the tuning editor: write the field's value; in the crash stop's question: go ahead"),
    ("Esc", "close the tuning editor, fault injection or this list; cancel a crash stop (n too)"),
)
"""The keys of the panel's input fields and windows, beside the panel's own."""


FAULT_HELP: Final = (
    "freeze TAG | bias TAG X | bad TAG | cut port|stbd | delay MS | clear [KIND [TARGET]] | list\n"
    "TAG: a field/* path. The controller holds its outputs on a Bad or stale measurement;\n"
    "a frozen or biased one it cannot tell from a true one (README, Faults)."
)


def _widget_id(path: str) -> str:
    """A widget id for a tag path (ids take no '/')."""
    return path.replace("/", "--")


def _path_of(widget_id: str, prefixes: Sequence[str] = ("input-",)) -> str | None:
    """The tag path of an editor field's id."""
    for prefix in prefixes:
        if widget_id.startswith(prefix):
            return widget_id[len(prefix) :].replace("--", "/")
    return None
