"""The bench's alarms and events as OPC UA events: what the panel's alarm list shows, for a SCADA's alarm system.

The same lines as the operator panel's (``dashboard_tui.alarms``, pure): the edges of the
protections and limits in the tag values (an engine's overspeed trip, a governor on its
limit, a torque protection winning the min-select, the pitch reduction, the plant's data not
fresh, overruns, the logic in force, each group's quality), every server and plant event
(``hil/<bench>/event/**``: the watchdogs' alarms, rejected writes, faults injected) and the
controller or the plant joining or leaving. Each becomes an event of BaseEventType emitted by
the Server object (``i=2253``), so a client subscribes to the Server's events (asyncua's
``uasubscribe -e``), with:

=============  ===============================================================================
field          what
=============  ===============================================================================
Message        the panel's line, e.g. ``port engine overspeed trip: fuel cut off``
Severity       900 for an alarm, 500 for a warning, 100 for information (OPC UA's 1-1000)
SourceName     what raised it: a tag path, an event kind (``alarm``, ``write_rejected``), a role
SourceNode     the tag's Variable when a tag raised it, else the Server object
Time           when it happened on the bench: the tag's source time, the event's own time
=============  ===============================================================================

asyncua has no Alarms and Conditions state machine (no acknowledge or confirm, no
ConditionRefresh), so these are plain events: an alarm's activation and its clearing are
two events, as the panel lists them.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from datetime import datetime, timezone
from typing import Final

from asyncua import Server, ua
from asyncua.server.event_generator import EventGenerator

from dashboard_tui.alarms import AlarmWatcher, Level, PanelEvent, event_from_presence, event_from_server
from protocol.datavalue import DataValue
from protocol.errors import KeyLayoutError
from protocol.keys import parse_key

__all__ = ["SEVERITY", "BenchEvents"]

SEVERITY: Final = {Level.INFO: 100, Level.WARNING: 500, Level.ALARM: 900}
"""The OPC UA Severity (1-1000) of each level of the panel's list."""


class BenchEvents:
    """Turns the bench's tag values, events and presence changes into OPC UA events of the Server object."""

    def __init__(self, server: Server, nodes: Mapping[str, ua.NodeId], bench: str) -> None:
        """Events on ``server``; ``nodes`` the Variable of each tag path; ``bench`` the bench id."""
        self._server = server
        self._nodes = nodes
        self._bench = bench
        self._watcher = AlarmWatcher()
        self._generator: EventGenerator | None = None
        self.emitted = 0

    async def start(self) -> None:
        """Make the event generator (the Server object emits)."""
        self._generator = await self._server.get_event_generator(ua.ObjectIds.BaseEventType, ua.ObjectIds.Server)

    async def tag(self, path: str, dv: DataValue) -> None:
        """A tag's new DataValue: the alarms its edges raise."""
        for event in self._watcher.observe(path, dv, dv.source_ts):
            await self._emit(event)

    async def bench_event(self, key: str, payload: bytes) -> None:
        """A server or plant event (``hil/<bench>/event/<kind>``)."""
        try:
            parsed = parse_key(key)
        except KeyLayoutError:
            return
        if parsed.kind != "event" or parsed.bench != self._bench:
            return
        text = payload.decode("utf-8", "replace")
        try:
            decoded = json.loads(text)
        except (ValueError, RecursionError):
            decoded = None
        body = decoded if isinstance(decoded, dict) else None
        when = body.get("time") if body is not None else None
        t = float(when) if isinstance(when, (int, float)) and not isinstance(when, bool) and 0 < when < 3.3e10 else time.time()
        await self._emit(event_from_server(parsed.rest, body, text, t))

    async def presence(self, role: str, present: bool) -> None:
        """The controller or the plant joining or leaving (other roles are not the bench's alarms)."""
        if role in ("controller", "plant"):
            await self._emit(event_from_presence(role, present, time.time()))

    async def _emit(self, event: PanelEvent) -> None:
        """Trigger one OPC UA event."""
        generator = self._generator
        if generator is None:
            return
        generator.event.Severity = SEVERITY[event.level]
        generator.event.SourceName = event.source
        generator.event.SourceNode = self._nodes.get(event.source, ua.NodeId(ua.ObjectIds.Server))
        await generator.trigger(time_attr=datetime.fromtimestamp(event.time, timezone.utc), message=event.text)
        self.emitted += 1
