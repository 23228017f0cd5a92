"""Alarms and events: what the panel announces, from tag transitions, server events and liveliness.

Three levels, after the priorities of an alarm list (IEC 62682 / ISA-18.2 speak of
priorities; three are enough here): ``ALARM`` needs the operator now, ``WARNING`` says a
protection or a limit is acting, ``INFO`` records a change of state.

Rules on tag values (:class:`AlarmWatcher`):

============================================  =========  ==================================
tag                                           level      when
============================================  =========  ==================================
``field/<side>/overspeed_trip``               ALARM      rises (fuel cut off); INFO on reset
``field/<side>/governor_limit``               WARNING    rises (torque/power limiter on)
``ctrl/<side>/selected_pid``                  WARNING    S2 or S3 wins the min-select (one line per 5 s)
``ctrl/<side>/pitch_reduction``               WARNING    phi_r rises above 0.001 P/D
``diag/ctrl/plant_alive``                     ALARM      falls (controller holds outputs)
``diag/ctrl/overruns``, ``diag/plant/overruns``  WARNING  grows (at most one line per 30 s)
``ctrl/logic``                                INFO       changes (standard/slam/crash)
quality of op, ctrl, field, diag              by sev.    the worst StatusCode severity of
                                                         the group changes
============================================  =========  ==================================

A boolean seen for the first time counts as a rise from false: a panel started while an
engine is tripped shows the trip. Server events (``hil/<bench>/event/<kind>``, e.g.
``write_rejected``, whose JSON is documented in ``server_controller.tag_server``) become one
line each: WARNING for a rejected write, else the level their ``status`` implies.
The annunciator tiles (:func:`annunciators`) are the conditions active now.

Pure: values and times in, events out.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Final

from protocol.datavalue import DataValue, Scalar
from protocol.errors import UnknownStatusError
from protocol.status import Severity, StatusCode, from_name, severity

__all__ = [
    "GROUPS",
    "HANDOVER_REPORT_INTERVAL_S",
    "WATCHED_PATHS",
    "OVERRUN_REPORT_INTERVAL_S",
    "PITCH_REDUCTION_ACTING_PD",
    "AlarmWatcher",
    "Annunciator",
    "Level",
    "PanelEvent",
    "annunciators",
    "event_from_server",
    "event_from_presence",
]

SIDES: Final = ("port", "stbd")
GROUPS: Final = ("op", "ctrl", "field", "diag")
# Ours: 0.1 % of a full-ahead P/D of about 1: below it a reduction has no visible effect,
# and the PID's output settles to exactly 0 when QS < QS_lim (PAPER_NOTES.md section 2).
PITCH_REDUCTION_ACTING_PD: Final = 1e-3
# Ours: an overloaded machine overruns every few cycles, and the min-select hands over back
# and forth while a protection holds a limit; one line per 30 s (overruns) or 5 s (per
# shaftline's selected PID) keeps the list readable, and the annunciators show the state now.
OVERRUN_REPORT_INTERVAL_S: Final = 30.0
HANDOVER_REPORT_INTERVAL_S: Final = 5.0

_PIDS: Final = {0: "S1 speed regulation", 1: "S2 engine torque protection", 2: "S3 shaft torque protection"}
_LOGIC_NAMES: Final = ("standard", "slam_start", "crash_stop")  # ctrl/logic's enum_strings


class Level(IntEnum):
    """How urgent a panel event is."""

    INFO = 0
    WARNING = 1
    ALARM = 2


@dataclass(frozen=True)
class PanelEvent:
    """One line of the alarm and event list."""

    time: float  # unix s, on the source's clock
    level: Level
    source: str  # what raised it: a tag path, an event kind, a role, "panel"
    text: str


@dataclass(frozen=True)
class Annunciator:
    """One tile of the annunciator strip: lit (``active``) or dark."""

    label: str
    level: Level
    active: bool
    detail: str = ""


_SEVERITY_LEVEL: Final = {Severity.GOOD: Level.INFO, Severity.UNCERTAIN: Level.WARNING, Severity.BAD: Level.ALARM}
_SEVERITY_OF: Final = {code: severity(code) for code in StatusCode}  # severity() builds an enum per call: slow


class AlarmWatcher:
    """Turns the stream of tag values into events, keeping the previous value of each watched tag."""

    def __init__(self) -> None:
        """No value seen yet."""
        self._previous: dict[str, Scalar | None] = {}
        self._severity: dict[str, Severity] = {}
        self._worst: dict[str, Severity] = {}
        self._counts: dict[str, list[int]] = {}
        self._rules: dict[str, Any] = {}
        self._handover_at: dict[str, float] = {}
        self._overruns_reported: dict[str, tuple[int, float]] = {}

    def observe(self, path: str, value: DataValue | None, t: float) -> list[PanelEvent]:
        """The events that a new DataValue of ``path`` at ``t`` (s) raises (usually none).

        Args:
            path: the tag path.
            value: the DataValue received, None if it did not decode (counts as Bad).
            t: its receive time (s).
        """
        events = self._quality(path, value.status if value is not None else StatusCode.BadDecodingError, t)
        if value is None or value.value is None:
            return events
        previous = self._previous.get(path)
        current = value.value
        self._previous[path] = current
        rule = self._rules.get(path, _UNKNOWN)
        if rule is _UNKNOWN:
            rule = self._rules[path] = _rule_for(path)
        if rule is not None:
            events.extend(rule(self, path, previous, current, t))
        return events

    # ----------------------------------------------------------------- the rules

    def _boolean(self, path: str, previous: Scalar | None, current: Scalar, t: float) -> list[PanelEvent]:
        """Rising and falling edges of a protection flag."""
        side, name = path.split("/")[1], path.rsplit("/", 1)[1]
        was, now = bool(previous), bool(current)
        if was == now:
            return []
        if name == "overspeed_trip":
            if now:
                return [PanelEvent(t, Level.ALARM, path, f"{side} engine overspeed trip: fuel cut off")]
            return [PanelEvent(t, Level.INFO, path, f"{side} overspeed trip reset")]
        if now:
            return [PanelEvent(t, Level.WARNING, path, f"{side} governor on a limit (torque or power limiter)")]
        return [PanelEvent(t, Level.INFO, path, f"{side} governor off its limit")]

    def _selected_pid(self, path: str, previous: Scalar | None, current: Scalar, t: float) -> list[PanelEvent]:
        """The min-select handing over between speed regulation and the torque protections (rate-limited)."""
        side = path.split("/")[1]
        if previous == current or (previous is None and current == 0):
            return []
        if t - self._handover_at.get(path, -math.inf) < HANDOVER_REPORT_INTERVAL_S:
            return []
        self._handover_at[path] = t
        name = _PIDS.get(int(current), f"PID {current}")
        level = Level.INFO if current == 0 else Level.WARNING
        return [PanelEvent(t, level, path, f"{side} governor: {name}")]

    def _pitch_reduction(self, path: str, previous: Scalar | None, current: Scalar, t: float) -> list[PanelEvent]:
        """Pitch reduction for shaft over-torque starting or ending."""
        side = path.split("/")[1]
        was = float(previous or 0.0) > PITCH_REDUCTION_ACTING_PD
        now = float(current) > PITCH_REDUCTION_ACTING_PD
        if was == now:
            return []
        if now:
            return [PanelEvent(t, Level.WARNING, path, f"{side} pitch reduction acting (shaft over-torque)")]
        return [PanelEvent(t, Level.INFO, path, f"{side} pitch reduction ended")]

    def _plant_alive(self, path: str, previous: Scalar | None, current: Scalar, t: float) -> list[PanelEvent]:
        """The controller's view of the plant's data."""
        was = True if previous is None else bool(previous)
        if was == bool(current):
            return []
        if current:
            return [PanelEvent(t, Level.INFO, path, "plant data fresh: the controller is stepping")]
        return [PanelEvent(t, Level.ALARM, path, "plant data not fresh: the controller holds its outputs")]

    def _overruns(self, path: str, previous: Scalar | None, current: Scalar, t: float) -> list[PanelEvent]:
        """Cycles or steps that missed their deadline, reported at most every few seconds."""
        count = int(current)
        if path not in self._overruns_reported:
            self._overruns_reported[path] = (count, -math.inf)  # the count at start is the baseline, not news
            return []
        reported, at = self._overruns_reported[path]
        if count <= reported or t - at < OVERRUN_REPORT_INTERVAL_S:
            return []
        self._overruns_reported[path] = (count, t)
        who = "controller" if path.startswith("diag/ctrl") else "plant"
        return [PanelEvent(t, Level.WARNING, path, f"{who}: {count - reported} new overruns ({count} in all)")]

    def _logic(self, path: str, previous: Scalar | None, current: Scalar, t: float) -> list[PanelEvent]:
        """The ship-level logic in force changing."""
        if previous == current or previous is None:
            return []
        return [PanelEvent(t, Level.INFO, path, f"logic {_logic_name(previous)} -> {_logic_name(current)}")]

    # ------------------------------------------------------------------ quality

    def _quality(self, path: str, status: StatusCode, t: float) -> list[PanelEvent]:
        """An event when the worst severity of the tag's group changes."""
        group = path.split("/", 1)[0]
        if group not in GROUPS:
            return []
        counts = self._counts.setdefault(group, [0, 0, 0])  # tags of the group per Severity
        new = _SEVERITY_OF[status]
        old = self._severity.get(path)
        if old == new:
            return []
        if old is not None:
            counts[old] -= 1
        counts[new] += 1
        self._severity[path] = new
        worst = max(s for s in Severity if counts[s] > 0)
        before = self._worst.get(group, Severity.GOOD)
        self._worst[group] = worst
        if worst == before:
            return []
        detail = f" ({status.name} on {path})" if new == worst != Severity.GOOD else ""
        return [PanelEvent(t, _SEVERITY_LEVEL[worst], f"{group}/*", f"{group}/* quality {worst.name.lower()}{detail}")]


def _logic_name(code: Scalar | None) -> str:
    """The name of a logic code, or the code itself if it is not one of the three."""
    if isinstance(code, int) and not isinstance(code, bool) and 0 <= code < len(_LOGIC_NAMES):
        return _LOGIC_NAMES[code]
    return str(code)


_SIDE_RULES: Final = {
    "overspeed_trip": AlarmWatcher._boolean,
    "governor_limit": AlarmWatcher._boolean,
    "selected_pid": AlarmWatcher._selected_pid,
    "pitch_reduction": AlarmWatcher._pitch_reduction,
}
_PATH_RULES: Final = {
    "diag/ctrl/plant_alive": AlarmWatcher._plant_alive,
    "diag/ctrl/overruns": AlarmWatcher._overruns,
    "diag/plant/overruns": AlarmWatcher._overruns,
    "ctrl/logic": AlarmWatcher._logic,
}


_UNKNOWN: Final = object()

_SIDE_TAGS: Final = (
    "field/{side}/overspeed_trip",
    "field/{side}/governor_limit",
    "ctrl/{side}/selected_pid",
    "ctrl/{side}/pitch_reduction",
)
WATCHED_PATHS: Final = frozenset([*_PATH_RULES, *(tag.format(side=side) for side in SIDES for tag in _SIDE_TAGS)])
"""The tags whose every sample the rules must see (an edge may last less than a refresh)."""


def _rule_for(path: str) -> Any:
    """The rule that watches ``path``, or None."""
    rule = _PATH_RULES.get(path)
    if rule is not None:
        return rule
    parts = path.split("/")
    if len(parts) == 3 and parts[1] in SIDES and parts[0] in ("field", "ctrl"):
        return _SIDE_RULES.get(parts[2])
    return None


def event_from_server(kind: str, payload: Mapping[str, Any] | None, text: str, t: float) -> PanelEvent:
    """The panel line of a server event (e.g. ``write_rejected``, schema in server_controller.tag_server)."""
    if payload is None:
        return PanelEvent(t, Level.WARNING, kind, text[:200])
    status_name = payload.get("status")
    try:
        status = from_name(status_name) if isinstance(status_name, str) else None
    except UnknownStatusError:
        status = None
    message = str(payload.get("message") or "")
    if kind == "write_rejected":
        who = payload.get("writer") or "?"
        line = f"write rejected: {payload.get('path', '?')} {status_name} by {who}: {message}"
        return PanelEvent(t, Level.WARNING, kind, line)
    level = _SEVERITY_LEVEL[severity(status)] if status is not None else Level.INFO
    body = message or text
    return PanelEvent(t, level, kind, f"{kind}: {status_name + ' ' if status_name else ''}{body}"[:300])


def event_from_presence(role: str, present: bool, t: float) -> PanelEvent:
    """The panel line of a process joining or leaving; losing the controller or the plant is an alarm."""
    if present:
        return PanelEvent(t, Level.INFO, f"alive/{role}", f"{role} connected")
    level = Level.ALARM if role in ("controller", "plant") else Level.INFO
    return PanelEvent(t, level, f"alive/{role}", f"{role} disconnected")


def annunciators(
    value: Mapping[str, Scalar | None],
    presence: Mapping[str, bool],
    logger_dropped: int = 0,
    starting: Collection[str] = (),
) -> tuple[Annunciator, ...]:
    """The annunciator tiles for the current tag values, roles present and logger drops.

    Args:
        value: the latest value of each tag path (missing: not received yet).
        presence: which roles' liveliness tokens are present.
        logger_dropped: samples the tag logger has dropped so far.
        starting: the roles whose start is under way: their tiles say so, dark, rather than
            alarm that they are not there yet.
    """
    tiles: list[Annunciator] = []
    for side in SIDES:
        tiles.append(
            Annunciator(f"{side.upper()} OVERSPEED", Level.ALARM, bool(value.get(f"field/{side}/overspeed_trip")))
        )
    for side in SIDES:
        tiles.append(
            Annunciator(f"{side.upper()} GOV LIMIT", Level.WARNING, bool(value.get(f"field/{side}/governor_limit")))
        )
    for side in SIDES:
        pid = value.get(f"ctrl/{side}/selected_pid")
        acting = isinstance(pid, int) and not isinstance(pid, bool) and pid in (1, 2)
        detail = _PIDS.get(pid, "")[:2] if acting else ""  # type: ignore[arg-type]
        tiles.append(Annunciator(f"{side.upper()} Q PROT", Level.WARNING, acting, detail))
    for side in SIDES:
        reduction = value.get(f"ctrl/{side}/pitch_reduction")
        acting = isinstance(reduction, (int, float)) and float(reduction) > PITCH_REDUCTION_ACTING_PD
        tiles.append(Annunciator(f"{side.upper()} PITCH RED", Level.WARNING, acting))
    plant_alive = value.get("diag/ctrl/plant_alive")
    lost = {
        "plant": plant_alive is False or not presence.get("plant", False),
        "controller": not presence.get("controller", False),
    }
    for role, label in (("plant", "PLANT DATA"), ("controller", "CONTROLLER")):
        if role in starting:
            tiles.append(Annunciator(label, Level.ALARM, False, "starting"))
        else:
            tiles.append(Annunciator(label, Level.ALARM, lost[role]))
    tiles.append(
        Annunciator("LOG DROPS", Level.WARNING, logger_dropped > 0, str(logger_dropped) if logger_dropped else "")
    )
    return tuple(tiles)
