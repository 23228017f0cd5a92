"""The cycle's rejection summary: one event per writer, a bounded number of them, every rejection counted."""

from __future__ import annotations

import json

from protocol.roles import WriterIdentity
from protocol.status import StatusCode
from server_controller._server_rejects import MAX_WRITERS, RejectionSummary
from server_controller._server_writes import WriteVerdict


def _rejected(path: str, client: str | None) -> WriteVerdict:
    writer = WriterIdentity(role="operator", client=client)
    return WriteVerdict(f"hil/b/write/{path}", path, StatusCode.BadOutOfRange, f"{path} out of range", None, writer)


def test_a_flood_of_rejections_from_many_writers_is_a_bounded_number_of_events_that_count_them_all() -> None:
    summary = RejectionSummary()
    for i in range(4000):
        summary.add(_rejected("op/lever" if i % 2 else "op/mode", f"client-{i % 50}"))
    events = [json.loads(e) for e in summary.events(1.0e9)]
    assert len(events) == MAX_WRITERS + 1
    assert sum(e["count"] for e in events) == 4000
    assert events[0] == {
        "kind": "write_rejected", "path": "op/mode", "status": "BadOutOfRange", "message": "op/mode out of range",
        "writer": "operator", "client": "client-0", "time": 1.0e9, "count": 80,
    }
    assert events[-1]["others"] is True and events[-1]["writer"] is None
    assert summary.events(2.0e9) == []  # a cycle's summary is published once
