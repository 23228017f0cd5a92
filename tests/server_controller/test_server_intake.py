"""The tag server's field intake: each plant batch judged on arrival, republished as the plant frame, handed to the cycle.

Real zenoh sessions on loopback (multicast off): the intake on a listening peer, the plant's
batches put by a peer of its own with the plant's identity and a zenoh timestamp, the plant
frame received by a third peer. The server's clock is injected.
"""

from __future__ import annotations

import functools
import queue
from collections.abc import Iterator
from contextlib import ExitStack

import pytest
import zenoh
from support import DEADLINE_S, free_endpoint, wait_until

from protocol.frame import PLANT_FRAME, decode_frame, encode_write_values
from protocol.keys import frame_key, writes_key
from protocol.roles import decode_identity, encode_identity
from protocol.session import make_config, open_session
from protocol.status import StatusCode
from protocol.tag_table import default_catalogue
from server_controller._server_intake import FieldIntake, _refilled
from server_controller._server_writes import judge_batch

SERVER_TIME = 1_800_000_000.25  # the injected clock: the instant the server holds a batch (unix s)
CATALOGUE = default_catalogue()


def _judge(sample: zenoh.Sample) -> list:
    return judge_batch(
        CATALOGUE, str(sample.key_expr), sample.payload, sample.attachment.to_bytes() if sample.attachment else None,
        identity=functools.lru_cache(maxsize=8)(decode_identity),
    )  # fmt: skip


@pytest.fixture
def link() -> Iterator[tuple[FieldIntake, zenoh.Session, queue.Queue[bytes]]]:
    """A started intake on a server peer, a plant peer, and the plant frames a third peer receives."""
    endpoint = free_endpoint()
    frames: queue.Queue[bytes] = queue.Queue()
    with ExitStack() as stack:
        server = stack.enter_context(open_session(make_config("controller", listen=[endpoint], connect=[])))
        intake = FieldIntake(server, "tb", _judge, ring=64, budget=0.3, clock=lambda: SERVER_TIME)
        stack.callback(intake.close)
        intake.start()
        plant = stack.enter_context(open_session(make_config("plant", listen=[], connect=[endpoint])))
        panel = stack.enter_context(open_session(make_config("operator", listen=[], connect=[endpoint])))
        sub = panel.declare_subscriber(frame_key(PLANT_FRAME, bench="tb"), lambda s: frames.put(s.payload.to_bytes()))
        stack.callback(sub.undeclare)
        # the server must know of the third peer's subscriber before a batch comes, or its frame goes to nobody
        probe = server.declare_publisher(frame_key(PLANT_FRAME, bench="tb"))
        assert wait_until(lambda: bool(probe.matching_status.matching))
        probe.undeclare()
        yield intake, plant, frames


def _put(plant: zenoh.Session, items: list, role: str = "plant") -> float:
    """Put a write batch as the plant does, stamped; its timestamp (unix s)."""
    publisher = plant.declare_publisher(writes_key(bench="tb"))
    try:
        assert wait_until(lambda: bool(publisher.matching_status.matching))
        stamp = plant.new_timestamp()
        publisher.put(encode_write_values(items), attachment=encode_identity(role, client="test"), timestamp=stamp)
    finally:
        publisher.undeclare()
    return stamp.get_time_as_ntp64().as_secs_f64()


def _taken(intake: FieldIntake):
    got = []
    assert wait_until(lambda: (batch := intake.take()) is not None and not got.append(batch))
    return got[0]


def test_a_batch_is_republished_at_once_with_the_plant_s_time_the_server_s_and_a_seq_per_tag(link) -> None:
    intake, plant, frames = link
    source = _put(plant, [("field/ship/speed", 12.5, None), ("field/port/governor_limit", True, None), ("diag/plant/step_count", 1, None)])
    frame = decode_frame(frames.get(timeout=DEADLINE_S))
    assert {path: dv.value for path, dv in frame.items()} == {
        "field/ship/speed": 12.5, "field/port/governor_limit": True, "diag/plant/step_count": 1,
    }  # fmt: skip
    assert {(dv.status, dv.source_ts, dv.server_ts, dv.seq) for dv in frame.values()} == {(StatusCode.Good, source, SERVER_TIME, 1)}
    taken = _taken(intake)
    assert (taken.source_ts, taken.server_ts) == (source, SERVER_TIME)
    assert [(v.path, v.status) for v in taken.verdicts] == [(p, StatusCode.Good) for p in frame]
    _put(plant, [("field/ship/speed", 12.6, None)])
    again = decode_frame(frames.get(timeout=DEADLINE_S))
    assert again["field/ship/speed"].seq == 2  # the second value the server took of that tag


def test_a_rejected_entry_is_handed_to_the_cycle_but_never_republished(link) -> None:
    intake, plant, frames = link
    _put(plant, [("field/ship/speed", 1e9, None), ("field/ship/heading", 90.0, None), ("op/lever", 10.0, None)])
    frame = decode_frame(frames.get(timeout=DEADLINE_S))
    assert list(frame) == ["field/ship/heading"]  # out of range left out; op/* is no plant tag
    statuses = {v.path: v.status for v in _taken(intake).verdicts}
    assert statuses == {  # the plant may not write op/* (least privilege)
        "field/ship/speed": StatusCode.BadOutOfRange, "field/ship/heading": StatusCode.Good,
        "op/lever": StatusCode.BadUserAccessDenied,
    }  # fmt: skip


def test_a_reported_failure_is_republished_with_its_status_and_no_value(link) -> None:
    _, plant, frames = link
    _put(plant, [("field/port/shaft_speed", 100.0, None)])
    frames.get(timeout=DEADLINE_S)
    _put(plant, [("field/port/shaft_speed", None, StatusCode.BadSensorFailure)])
    dv = decode_frame(frames.get(timeout=DEADLINE_S))["field/port/shaft_speed"]
    assert (dv.value, dv.status, dv.seq) == (None, StatusCode.BadSensorFailure, 2)


def test_a_batch_of_another_role_is_judged_and_nothing_of_it_republished(link) -> None:
    intake, plant, frames = link
    _put(plant, [("field/ship/speed", 12.5, None)], role="operator")
    assert [v.status for v in _taken(intake).verdicts] == [StatusCode.BadUserAccessDenied]
    _put(plant, [("field/ship/speed", 12.75, None)])
    assert decode_frame(frames.get(timeout=DEADLINE_S))["field/ship/speed"].value == 12.75  # the first frame is the plant's


def test_close_ends_the_thread_blocked_on_its_channel(link) -> None:
    intake, _, _ = link
    thread = intake._thread
    assert thread is not None and thread.is_alive()
    intake.close()
    assert not thread.is_alive()
    intake.close()  # twice is fine


def test_the_intake_s_credit_grows_by_its_share_of_the_wall_clock_and_stops_at_its_cap(monkeypatch) -> None:
    monkeypatch.setattr("server_controller._server_intake.time.monotonic", lambda: 10.0)
    assert _refilled(-0.002, 9.99, 0.3, 0.015) == pytest.approx((0.001, 10.0))  # 10 ms of wall clock: 3 ms of work
    assert _refilled(0.0, 0.0, 0.3, 0.015) == (0.015, 10.0)  # an idle spell saves up no more than the cap
