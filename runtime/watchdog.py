"""The communication watchdog both sides run on the other, and the alarm event it raises.

A :class:`Watchdog` is a pure block: each cycle (or step) it is told whether its partner is
present and when the partner's data last arrived (monotonic seconds), and it answers with
the quality its partner's data now have and, on a change, the alarm to announce:

- Good while the partner is present and its data are younger than ``stale_after_s``;
- UncertainLastUsableValue once they are older, or the partner's liveliness token is gone,
  while younger than ``lost_after_s``;
- BadNoCommunication after that (BadWaitingForInitialData if nothing ever arrived).

The alarm is raised when the data stop being Good and cleared when they are Good again,
so with the 1 s zenoh lease and ``stale_after_s`` of 0.5 s a lost partner is announced
within a second (at once when its process ends: TCP closes and its token goes).

Alarm event, on ``hil/<bench>/event/alarm`` (the controller's) or
``hil/<bench>/event/plant/alarm`` (the plant's), UTF-8 JSON::

    {"kind": "alarm", "alarm": "<name>", "active": true|false, "status": "<StatusCode name>",
     "message": "<what it means and what is done>", "time": <unix s>}
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from protocol.status import StatusCode

__all__ = ["Watchdog", "WatchdogChange", "alarm_event"]


@dataclass(frozen=True)
class WatchdogChange:
    """A change of the alarm: raised (active) or cleared."""

    active: bool
    status: StatusCode  # the partner's data quality that raised or cleared it


@dataclass
class Watchdog:
    """The partner's data quality over time, and the alarm changes; one ``step`` per cycle."""

    stale_after_s: float  # data older than this (s) are no longer fresh
    lost_after_s: float  # data older than this (s) count as lost: BadNoCommunication
    _status: StatusCode = field(default=StatusCode.BadWaitingForInitialData, init=False)
    _alarm: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        """Refuse timeouts that cannot order: 0 < stale_after_s <= lost_after_s."""
        if not 0.0 < self.stale_after_s <= self.lost_after_s:
            raise ValueError(f"need 0 < stale_after_s <= lost_after_s, got {self.stale_after_s}, {self.lost_after_s}")

    @property
    def status(self) -> StatusCode:
        """The partner's data quality after the last step."""
        return self._status

    @property
    def alarm(self) -> bool:
        """True while the alarm stands."""
        return self._alarm

    def step(self, now: float, present: bool, last_data: float | None) -> WatchdogChange | None:
        """Judge the partner at monotonic time ``now`` (s); the alarm's change, if any.

        Args:
            now: monotonic time (s).
            present: the partner's liveliness token is there.
            last_data: monotonic time (s) its data last arrived, None if never.
        """
        if last_data is None:
            self._status = StatusCode.BadWaitingForInitialData
            return None  # nothing to lose yet: no alarm before the first data
        age = now - last_data
        if present and age < self.stale_after_s:
            self._status = StatusCode.Good
        elif age < self.lost_after_s:
            self._status = StatusCode.UncertainLastUsableValue
        else:
            self._status = StatusCode.BadNoCommunication
        raised = self._status is not StatusCode.Good
        if raised == self._alarm:
            return None
        self._alarm = raised
        return WatchdogChange(raised, self._status)


def alarm_event(name: str, change: WatchdogChange, message: str, time: float) -> bytes:
    """The alarm event's JSON bytes (module docstring)."""
    return json.dumps(
        {
            "kind": "alarm",
            "alarm": name,
            "active": change.active,
            "status": change.status.name,
            "message": message,
            "time": time,
        }
    ).encode()
