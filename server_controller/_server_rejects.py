"""The cycle's rejected writes summed per writer: one ``write_rejected`` event each, not one per write.

Pure (no zenoh, no clock). A flood of bad writes made one event per rejection and every
subscriber got them all (a 3 s flood wrote 18.5 MB into the tag log); a cycle now publishes
at most one event per writer (role and client id of the attachment), the first rejection's
fields with ``"count"`` the writer's rejections in that cycle, and at most ``MAX_WRITERS`` of
them: the rejections of further writers (a flood may claim a new client id for each write)
are summed in one more event whose writer and client are null and ``"others"`` is true.
"""

from __future__ import annotations

from typing import Final

import pydantic_core

from server_controller._server_writes import WriteVerdict

__all__ = ["MAX_WRITERS", "REJECTION_EVENT", "RejectionSummary"]

REJECTION_EVENT: Final = "write_rejected"
MAX_WRITERS: Final = 8  # ours: a panel, a tool, the plant, a gateway and room; a flood's ids fold into one
_OTHERS: Final = ("", "")


class RejectionSummary:
    """The rejected writes of one cycle, by writer; the events that sum them up."""

    def __init__(self) -> None:
        """No rejection yet; at most ``MAX_WRITERS`` writers get an event of their own."""
        self._writers: dict[tuple[str, str], tuple[WriteVerdict, int]] = {}  # writer -> its first rejection, its count

    def add(self, verdict: WriteVerdict) -> None:
        """Count one rejected write."""
        writer = verdict.writer
        key = (writer.role, writer.client or "") if writer is not None else ("", "?")
        if key not in self._writers and len(self._writers) >= MAX_WRITERS:
            key = _OTHERS
        first, count = self._writers.get(key, (verdict, 0))
        self._writers[key] = (first, count + 1)

    def events(self, judged: float) -> list[bytes]:
        """One event per writer (schema in the ``server_controller.tag_server`` docstring), then none until rejections are added again."""
        events = [_event(first, count, judged, key == _OTHERS) for key, (first, count) in self._writers.items()]
        self._writers.clear()
        return events


def _event(verdict: WriteVerdict, count: int, judged: float, others: bool) -> bytes:
    """The JSON of a write_rejected event summing ``count`` rejections, the first being ``verdict``."""
    writer = None if others else verdict.writer
    event: dict[str, object] = {
        "kind": REJECTION_EVENT,
        "path": verdict.path if verdict.path is not None else verdict.key[:200],
        "status": verdict.status.name,
        "message": verdict.message[:1024],
        "writer": writer.role if writer is not None else None,
        "client": writer.client if writer is not None else None,
        "time": judged,
        "count": count,
    }
    if others:
        event["others"] = True
    return pydantic_core.to_json(event)
