"""The tag server's address space: the current value of every tag, its quality, and its DataValue.

Owned by the control cycle alone (no zenoh, no clock: times are passed in). Each tag holds
its last value, source and server timestamps, and a publication counter ``seq`` (+1 every
time the tag's DataValue is encoded for publication, so subscribers can detect losses).

Quality is decided per group of tags at publication, not stored:

- ``op/*``: Good (the server's initial values, then the operators' writes);
- ``field/*`` and ``diag/plant/*``: the plant watchdog's status (runtime.watchdog): Good while
  the plant is present and fresh; when it is not, UncertainLastUsableValue, and
  BadNoCommunication once the newest field write is older than ``field_lost_s``;
  BadWaitingForInitialData while none was ever received;
- ``ctrl/*``: BadWaitingForInitialData until the first control step, Good on a cycle that
  stepped the controller, UncertainLastUsableValue on a cycle that held it (field data not
  fresh);
- ``diag/ctrl/*``: Good.

A Bad DataValue carries a null value (OPC UA Part 4, 7.7.1), whatever the tag last held.
"""

from __future__ import annotations

import math
import time
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass
from typing import Final, Literal

from protocol.catalogue import Catalogue
from protocol.datavalue import Scalar, encode_fields
from protocol.status import StatusCode, is_bad

__all__ = ["GROUPS", "AddressSpace", "Group", "group_of"]

Group = Literal["op", "ctrl", "field", "diag/plant", "diag/ctrl"]
GROUPS: Final[tuple[Group, ...]] = ("op", "ctrl", "field", "diag/plant", "diag/ctrl")


def group_of(path: str) -> Group:
    """The group of a catalogue path (``diag/plant/x`` is ``diag/plant``, ``op/tuning/x`` is ``op``).

    Raises:
        ValueError: a path outside the five groups.
    """
    head, _, rest = path.partition("/")
    if head == "diag":
        head = f"diag/{rest.partition('/')[0]}"
    if head not in GROUPS:
        raise ValueError(f"tag {path!r} belongs to none of {', '.join(GROUPS)}")
    return head  # type: ignore[return-value]


@dataclass
class _Entry:
    """One tag's state; mutable, touched only by the cycle."""

    value: Scalar | None
    source_ts: float
    server_ts: float
    seq: int = 0
    reported: StatusCode | None = None  # a Bad status its source reported (failed sensor), until a new value
    updated: float = 0.0  # monotonic time (s) of the last write or report


class AddressSpace:
    """Every tag of a catalogue with its current value; encodes the cycle's DataValues."""

    def __init__(
        self, catalogue: Catalogue, initial: Mapping[str, Scalar], start_time: float, framed: Collection[str] = ()
    ) -> None:
        """Tags of ``catalogue``, ``initial`` values (unix time ``start_time``), the rest empty.

        ``framed``: tags of other groups that go out with ctrl/* in the cycle frame (the helm order).

        Raises:
            KeyError: an initial value for a path not in the catalogue.
        """
        unknown = sorted(set(initial) - set(catalogue))
        if unknown:
            raise KeyError(f"initial value for unknown tag {unknown[0]!r}")
        # ctrl/* (and the framed tags) first: the plant's commands leave the server before the other
        # tags, so the command exchange does not wait for the whole cycle's publication (benchmarks/exchange.py).
        self._framed = {path for path in catalogue if group_of(path) == "ctrl" or path in framed}
        order = sorted(catalogue, key=lambda path: path not in self._framed)
        self._entries = {path: _Entry(initial.get(path), start_time, start_time) for path in order}
        self._groups = {path: group_of(path) for path in order}

    @property
    def paths(self) -> tuple[str, ...]:
        """Every tag path in publication order: ctrl/* first, then the catalogue's order."""
        return tuple(self._entries)

    def value(self, path: str) -> Scalar | None:
        """The tag's last value, None if it never had one."""
        return self._entries[path].value

    def set(self, path: str, value: Scalar, source_ts: float, server_ts: float) -> None:
        """Give the tag a new value (an accepted write, or the controller's own result)."""
        entry = self._entries[path]
        entry.value, entry.source_ts, entry.server_ts = value, source_ts, server_ts
        entry.reported, entry.updated = None, time.monotonic()

    def report(self, path: str, status: StatusCode, source_ts: float, server_ts: float) -> None:
        """Mark the tag with the Bad status its source reports (its last value is kept, not shown)."""
        entry = self._entries[path]
        entry.reported, entry.source_ts, entry.server_ts = status, source_ts, server_ts
        entry.updated = time.monotonic()

    def reported(self, path: str) -> StatusCode | None:
        """The Bad status the tag's source reported, None if it reports none."""
        return self._entries[path].reported

    def age(self, path: str, now: float) -> float:
        """Seconds (monotonic) since the tag was last written or reported."""
        return now - self._entries[path].updated

    def set_many(self, values: Iterable[tuple[str, Scalar]], timestamp: float) -> None:
        """Give several tags new values produced at ``timestamp`` (unix s)."""
        entries = self._entries
        for path, value in values:
            entry = entries[path]
            entry.value, entry.source_ts, entry.server_ts, entry.reported = value, timestamp, timestamp, None

    def publish(
        self,
        quality: Mapping[Group, StatusCode],
        stale_before: float | None = None,
        groups: Collection[Group] = GROUPS,
        framed: bool | None = None,
    ) -> list[tuple[str, bytes]]:
        """The DataValues of the tags of ``groups``, encoded, in publication order (``paths``); each one's ``seq`` advances by one.

        A cycle publishes each group once, ctrl/* first (tag_server), so every tag's ``seq``
        counts the cycles.

        Args:
            quality: the quality of each group this cycle (see the module docstring); a tag
                that never held a value is BadWaitingForInitialData whatever its group's.
            stale_before: monotonic time (s); a field/* tag of a Good group not written since
                then reads UncertainLastUsableValue (one shaftline's link cut, say).
            groups: the groups to encode (default all).
            framed: True for the cycle frame's tags alone (ctrl/* and the ``framed`` ones, first in
                ``paths``), False for all the others; None: ``groups`` decides.
        """
        encoded: list[tuple[str, bytes]] = []
        for path, entry in self._entries.items():
            group = self._groups[path]
            if group not in groups if framed is None else (path in self._framed) is not framed:
                continue
            entry.seq += 1
            status = quality[group]
            if entry.reported is not None:
                status = entry.reported
            elif stale_before is not None and group == "field" and entry.updated < stale_before and status is StatusCode.Good:
                status = StatusCode.UncertainLastUsableValue
            value = entry.value
            if value is None:
                status = StatusCode.BadWaitingForInitialData
            elif type(value) is float and not math.isfinite(value):
                # A non-finite result is not JSON; report it rather than stop the cycle.
                status = StatusCode.BadInternalError
            if is_bad(status):
                value = None
            # the DataValue model's checks without building one: every tag, every cycle
            encoded.append((path, encode_fields(value, status, entry.source_ts, entry.server_ts, entry.seq)))
        return encoded
