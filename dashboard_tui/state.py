"""The panel's model: the latest value of every tag, trends, events, roles present, writes in flight.

:class:`PanelState` is what the panel's widgets display. The panel's timer drains its Source
and hands the batch to :meth:`PanelState.apply`; the widgets then render from the state.
No zenoh, no clock (times come with the samples and as arguments), no I/O: it is tested
on its own.

Writes in flight: the panel records each write it asks for (:meth:`PanelState.request_write`)
until its outcome comes back, in order (the link runs writes one at a time). The lever
position a new order starts from (:meth:`PanelState.lever_reference`) is the last one asked
for while writes are in flight, else the server's ``op/lever``: so ``+ + +`` pressed quickly
moves three steps, and a rejected write falls back to what the server holds.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Final

from dashboard_tui.alarms import WATCHED_PATHS, AlarmWatcher, Level, PanelEvent, event_from_presence, event_from_server
from dashboard_tui.role_logs import RoleLogLine
from dashboard_tui.source import Batch, TagSample, WriteOutcome
from dashboard_tui.trends import TrendSet
from protocol.catalogue import Catalogue
from protocol.datavalue import DataValue, Scalar
from protocol.status import StatusCode, is_good
from runtime.role_log import CompileNotice, parse_compile_notice

__all__ = [
    "DEFAULT_LOGIC_NAMES",
    "EVERY_SAMPLE_PATHS",
    "START_SETTLE_MAX_S",
    "START_SETTLE_S",
    "PanelState",
    "RateMeter",
    "RoleStart",
    "TagRow",
]

DEFAULT_LOGIC_NAMES: Final = ("standard", "slam_start", "crash_stop")  # ctrl/logic until the catalogue says
_RATE_WINDOW_S: Final = 2.0  # samples/s averaged over this long: steady to read, quick to follow
_GOOD: Final = frozenset(code for code in StatusCode if is_good(code))  # is_good builds an enum per call: slow

_ROLE_LINE_CHARS: Final = 110  # of a role's line in the events pane (three of its lines); the whole line is in the file
_LOG_LEVELS: Final = {
    logging.DEBUG: Level.INFO,
    logging.INFO: Level.INFO,
    logging.WARNING: Level.WARNING,
    logging.ERROR: Level.ALARM,
    logging.CRITICAL: Level.ALARM,
}


# Ours: the first seconds of the plant's data carry the start's transients (the governors on
# their limit for a step, a late first step); 2 s after the controller first has the plant's
# data the bench is running. 10 s after every role is present: a plant that does not feed
# the controller by then is not starting but failing, and its alarms must show.
START_SETTLE_S: Final = 2.0
START_SETTLE_MAX_S: Final = 10.0

EVERY_SAMPLE_PATHS: Final = frozenset(TrendSet.for_charts().paths) | WATCHED_PATHS
"""The tags whose every sample the panel uses (trends, alarm edges); of the others the latest per refresh is enough."""


@dataclass
class TagRow:
    """The latest DataValue of one tag, when it came, and how many samples of it have come."""

    value: DataValue | None  # None: the last sample did not decode
    recv_time: float  # unix s
    error: str | None
    samples: int


@dataclass
class RoleStart:
    """How the start of a role the panel waits for goes, from its log lines (``runtime.role_log``)."""

    compiling_since: float | None = None  # unix s; None: no compile said (yet)
    functions: int | None = None  # compiled so far, from its latest progress line
    compiled_in_s: float | None = None  # how long its compile took, once done

    def describe(self, role: str, now: float, present: bool) -> str:
        """One phrase: what the role is doing, e.g. ``plant starting: compiling its kernels (first run only), 12 s``."""
        if present:
            return f"{role} up"
        if self.compiled_in_s is not None:
            return f"{role} starting: kernels compiled in {self.compiled_in_s:.0f} s, connecting"
        if self.compiling_since is not None:
            done = f", {self.functions} functions" if self.functions else ""
            elapsed = max(now - self.compiling_since, 0.0)
            return f"{role} starting: compiling its kernels (first run only), {elapsed:.0f} s{done}"
        return f"{role} starting"


class RateMeter:
    """Events per second over a sliding window of drains."""

    def __init__(self, window_s: float = _RATE_WINDOW_S) -> None:
        """An empty meter averaging over ``window_s`` seconds."""
        self._window_s = window_s
        self._marks: deque[tuple[float, int]] = deque()
        self._total = 0

    def add(self, t: float, count: int) -> None:
        """``count`` more events by time ``t`` (s)."""
        self._total += count
        self._marks.append((t, self._total))
        while len(self._marks) > 2 and t - self._marks[1][0] >= self._window_s:
            self._marks.popleft()

    def rate(self) -> float:
        """Events per second between the oldest and the newest mark (0 until two marks)."""
        if len(self._marks) < 2:
            return 0.0
        (t0, n0), (t1, n1) = self._marks[0], self._marks[-1]
        return (n1 - n0) / (t1 - t0) if t1 > t0 else 0.0


class PanelState:
    """Everything the panel shows, updated from drained batches."""

    def __init__(
        self, *, trends: TrendSet | None = None, max_events: int = 500, starting: Sequence[str] = ()
    ) -> None:
        """An empty state: no catalogue, no tag, no event yet.

        Args:
            trends: the trend buffers (default: those of the panel's charts).
            max_events: how many events the list keeps.
            starting: the roles being started with the panel (``up``'s controller and plant):
                until they are up and the controller has the plant's data (and
                ``START_SETTLE_S`` more), the alarms a start raises are held back and the
                header says how their start goes.
        """
        self.catalogue: Catalogue | None = None
        self.tags: dict[str, TagRow] = {}
        self.values: dict[str, Scalar | None] = {}  # latest value per path, for quick lookups
        self.events: deque[PanelEvent] = deque(maxlen=max_events)
        self.presence: dict[str, bool] = {}
        self.trends = trends if trends is not None else TrendSet.for_charts()
        self.pending: dict[str, list[Scalar]] = {}
        self.last_write: WriteOutcome | None = None
        self.samples_total = 0
        self.finished = False
        self.rate = RateMeter()
        self.start: dict[str, RoleStart] = {role: RoleStart() for role in starting}
        self.starting = bool(starting)  # the start is under way: its alarms held back
        self._all_up_at: float | None = None  # when every role of the start was first present (unix s)
        self._fed_at: float | None = None  # when the controller first had the plant's data after that
        self._watcher = AlarmWatcher()

    # -------------------------------------------------------------------- updates

    def apply(self, batch: Batch, now: float) -> None:
        """Take in a drained batch; ``now`` (unix s, the source's clock) dates the sample rate."""
        if batch.catalogue is not None:
            self.catalogue = batch.catalogue
        for sample in batch.tags:
            self._apply_tag(sample)
        for event in batch.events:
            if not event.own:  # the outcome of our own write says it already
                self.events.append(event_from_server(event.kind, event.payload, event.text, event.recv_time))
        for change in batch.presence:
            if self.presence.get(change.role) != change.present:
                self.events.append(event_from_presence(change.role, change.present, change.recv_time))
            self.presence[change.role] = change.present
        for outcome in batch.writes:
            self._apply_outcome(outcome)
        if self.starting:
            self._follow_start(now)
        self.finished = self.finished or batch.finished
        received = len(batch.tags) + batch.superseded
        self.samples_total += received
        self.rate.add(now, received)

    def apply_role_lines(self, lines: Iterable[RoleLogLine]) -> None:
        """Take in what the roles wrote to their log files: each line an event (a compile's progress lines excepted)."""
        for item in lines:
            line = item.line
            notice = parse_compile_notice(line.text)
            if notice is not None and item.role in self.start:
                self._note_compile(self.start[item.role], notice, line.time or item.time)
            if notice is not None and notice.phase == "progress":
                continue
            level = _LOG_LEVELS.get(line.level, Level.WARNING)  # stray output (no level): a traceback, an error
            text = line.text if len(line.text) <= _ROLE_LINE_CHARS else line.text[: _ROLE_LINE_CHARS - 1] + "…"
            self.events.append(PanelEvent(item.time, level, item.role, f"{item.role}: {text}"))

    def _apply_tag(self, sample: TagSample) -> None:
        """The latest value of a tag, its trend, and the events its change raises."""
        row = self.tags.get(sample.path)
        if row is None:
            self.tags[sample.path] = TagRow(sample.value, sample.recv_time, sample.error, 1)
        else:
            row.value, row.recv_time, row.error, row.samples = (
                sample.value,
                sample.recv_time,
                sample.error,
                row.samples + 1,
            )
        value = sample.value.value if sample.value is not None else None
        self.values[sample.path] = value
        if sample.value is not None and sample.value.status in _GOOD:
            self.trends.add(sample.path, sample.recv_time, value)
        if not self.starting:  # a start's own alarms (data not there yet, first-step transients) held back
            self.events.extend(self._watcher.observe(sample.path, sample.value, sample.recv_time))

    @staticmethod
    def _note_compile(start: RoleStart, notice: CompileNotice, t: float) -> None:
        """A role's compile notice: started, how far, done."""
        if notice.phase == "compiling":
            start.compiling_since = t
        elif notice.phase == "progress":
            start.functions = notice.functions
            if start.compiling_since is None and notice.elapsed_s is not None:
                start.compiling_since = t - notice.elapsed_s
        else:
            start.compiled_in_s = notice.elapsed_s

    def _follow_start(self, now: float) -> None:
        """End the start once every role is up and the plant's data have flowed a while; watch the alarms afresh from there."""
        if not all(self.presence.get(role) for role in self.start):
            self._all_up_at = self._fed_at = None
            return
        if self._all_up_at is None:
            self._all_up_at = now
        if self._fed_at is None and self.values.get("diag/ctrl/plant_alive") is True:
            self._fed_at = now  # the controller has the plant's data: the plant steps
        fed_for = now - self._fed_at if self._fed_at is not None else -math.inf
        if fed_for >= START_SETTLE_S or now - self._all_up_at >= START_SETTLE_MAX_S:
            # Watched afresh: a condition still there (a Bad group, a trip) is raised by its next sample.
            self.starting = False
            self._watcher = AlarmWatcher()
            self.events.append(PanelEvent(now, Level.INFO, "panel", f"{' and '.join(self.start)} running"))

    def start_line(self, now: float) -> str:
        """How the start goes, a phrase per role (empty once the start is over)."""
        if not self.starting:
            return ""
        phrases = (start.describe(role, now, bool(self.presence.get(role))) for role, start in self.start.items())
        return "  ·  ".join(phrases)

    def _apply_outcome(self, outcome: WriteOutcome) -> None:
        """A write came back: no longer in flight, and a line in the event list."""
        waiting = self.pending.get(outcome.path)
        if waiting:
            waiting.pop(0)
            if not waiting:
                del self.pending[outcome.path]
        self.last_write = outcome
        shown = f"{outcome.path} = {outcome.value!r}"
        if is_good(outcome.status):
            self.events.append(
                PanelEvent(outcome.recv_time, Level.INFO, "panel", f"write {shown}: {outcome.status.name}")
            )
        else:
            detail = f": {outcome.message}" if outcome.message else ""
            text = f"write {shown} refused: {outcome.status.name}{detail}"
            self.events.append(PanelEvent(outcome.recv_time, Level.WARNING, "panel", text))

    def request_write(self, path: str, value: Scalar) -> None:
        """Record a write the panel is about to ask for (in flight until its outcome)."""
        self.pending.setdefault(path, []).append(value)

    def note(self, t: float, level: Level, text: str) -> None:
        """A line of the panel's own in the event list (a slam start asked for, a write refused locally)."""
        self.events.append(PanelEvent(t, level, "panel", text))

    # ------------------------------------------------------------------- queries

    def reference(self, path: str) -> Scalar | None:
        """The value a new order on ``path`` starts from: the last write in flight, else the server's."""
        waiting = self.pending.get(path)
        return waiting[-1] if waiting else self.values.get(path)

    def lever_reference(self) -> float:
        """The lever position a new order starts from (%): the last one in flight, else the server's, else 0."""
        value = self.reference("op/lever")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        return 0.0

    def number(self, path: str) -> float | None:
        """The latest value of a numeric tag, None if there is none."""
        value = self.values.get(path)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        return None

    def enum_name(self, path: str, fallback: tuple[str, ...] = ()) -> str | None:
        """The name of an enumeration tag's latest value, from the catalogue (else ``fallback``)."""
        value = self.values.get(path)
        if not isinstance(value, int) or isinstance(value, bool):
            return None
        names = fallback
        if self.catalogue is not None and path in self.catalogue:
            names = self.catalogue[path].enum_strings or fallback
        return names[value] if 0 <= value < len(names) else str(value)

    def logic(self) -> str | None:
        """The ship-level logic in force (ctrl/logic): standard, slam_start or crash_stop."""
        return self.enum_name("ctrl/logic", DEFAULT_LOGIC_NAMES)
