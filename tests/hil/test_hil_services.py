"""The tag server's services against a real controller process: browse, read, write, events, presence, a write storm."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator

import pytest
import zenoh

from protocol.catalogue import decode_browse
from protocol.tag_table import default_catalogue
from protocol.datavalue import decode, decode_write_reply, encode_write_request
from protocol.frame import decode_frame
from protocol.keys import alive_key, browse_key, event_key, frame_key, tag_key, tag_path_from_key, tag_pattern, write_key
from protocol.roles import encode_identity
from protocol.status import StatusCode

PLANT = encode_identity("plant", "test-plant")


@pytest.fixture(scope="module")
def server(hil, tmp_path_factory) -> Iterator:
    """A controller at time scale 1 with no plant, for the whole module."""
    with hil.running_bench(tmp_path_factory.mktemp("services"), with_plant=False) as bench:
        yield bench


@pytest.fixture
def session(hil, server) -> Iterator[zenoh.Session]:
    with hil.operator_session(server.endpoint) as s:
        assert hil.wait_for_server(s, server.bench)
        yield s


def test_browse_answers_with_the_whole_catalogue(server, session) -> None:
    replies = [r.ok for r in session.get(browse_key(bench=server.bench), timeout=5.0) if r.ok is not None]
    assert len(replies) == 1
    catalogue = decode_browse(replies[0].payload)
    assert list(catalogue) == list(default_catalogue())
    lever = json.loads(replies[0].payload.to_bytes())[0]
    assert {"path", "data_type", "access", "unit", "eu_range", "description"} <= set(lever)


def test_reading_one_tag_gives_its_datavalue(hil, server, session) -> None:
    # Until the server's first cycle has set it, a diag tag is BadWaitingForInitialData (OPC UA's
    # word for it); the server is reachable a moment before that cycle on a loaded machine.
    assert hil.wait_until(lambda: hil.read(session, server.bench, "diag/ctrl/cycle_time_ms").status is StatusCode.Good)
    dv = hil.read(session, server.bench, "diag/ctrl/cycle_time_ms")
    assert (dv.value, dv.status) == (50.0, StatusCode.Good)
    assert dv.server_ts >= dv.source_ts > 1.0e9


def test_a_wildcard_read_gives_one_reply_per_matching_tag(server, session) -> None:
    replies = list(session.get(tag_pattern("ctrl/*/engine_signal", bench=server.bench), timeout=5.0))
    keys = sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)
    assert keys == [tag_key(f"ctrl/{side}/engine_signal", bench=server.bench) for side in ("port", "stbd")]
    everything = [r for r in session.get(tag_pattern("**", bench=server.bench), timeout=5.0) if r.ok is not None]
    assert len(everything) == len(default_catalogue())


def test_reading_an_unknown_tag_is_bad_node_id_unknown_in_json(hil, server, session) -> None:
    assert hil.read(session, server.bench, "op/no_such_tag").status is StatusCode.BadNodeIdUnknown
    replies = list(session.get(tag_pattern("op/nothing/*", bench=server.bench), timeout=5.0))
    assert len(replies) == 1 and replies[0].err is not None
    assert decode_write_reply(replies[0].err.payload).status is StatusCode.BadNodeIdUnknown
    assert str(replies[0].err.encoding) == "application/json"  # as every other reply of the server


def test_an_acknowledged_write_is_good_and_read_back_at_once(hil, server, session) -> None:
    reply = hil.write(session, server.bench, "op/lever", 35.0)
    assert reply.status is StatusCode.Good
    dv = hil.read(session, server.bench, "op/lever")
    assert (dv.value, dv.status) == (35.0, StatusCode.Good)


def test_an_accepted_write_is_published_on_its_tag_key(hil, server, session) -> None:
    subscriber = session.declare_subscriber(tag_key("op/rudder", bench=server.bench), zenoh.handlers.FifoChannel(256))
    try:
        assert hil.wait_until(lambda: subscriber.try_recv() is not None)  # the subscription has reached the server
        assert hil.write(session, server.bench, "op/rudder", -12.5).status is StatusCode.Good
        seen = []
        assert hil.wait_until(lambda: _collect(subscriber, seen) and seen[-1].value == -12.5)
    finally:
        subscriber.undeclare()


def test_a_cyclic_put_changes_the_tag(hil, server, session) -> None:
    publisher = hil.matched_publisher(session, write_key("op/lever", bench=server.bench))
    try:
        publisher.put(encode_write_request(-20.0))
        assert hil.wait_until(lambda: hil.read(session, server.bench, "op/lever").value == -20.0)
    finally:
        publisher.undeclare()


REJECTIONS = [
    ("op/no_such_tag", 1.0, None, StatusCode.BadNodeIdUnknown),
    ("ctrl/port/engine_signal", 50.0, None, StatusCode.BadNotWritable),
    ("op/tuning/delta_rpm", 500.0, None, StatusCode.BadOutOfRange),
    ("op/lever", "fast", None, StatusCode.BadTypeMismatch),
    ("op/lever", 250.0, None, StatusCode.BadOutOfRange),
    ("field/ship/speed", 10.0, None, StatusCode.BadUserAccessDenied),
    ("diag/plant/overruns", 0, None, StatusCode.BadUserAccessDenied),
]


@pytest.mark.parametrize(("path", "value", "attachment", "status"), REJECTIONS)
def test_a_rejected_acknowledged_write_gets_its_code_changes_nothing_and_raises_an_event(
    hil, server, session, path, value, attachment, status
) -> None:
    events = session.declare_subscriber(
        event_key("write_rejected", bench=server.bench), zenoh.handlers.FifoChannel(1024)
    )
    try:
        _await_subscription(hil, session, server.bench)
        before = _value(hil, session, server.bench, path)
        reply = hil.write(session, server.bench, path, value, attachment)
        assert reply.status is status and reply.message
        assert _value(hil, session, server.bench, path) == before
        event = _next_event(hil, events, path)
        assert event["kind"] == "write_rejected"
        assert (event["status"], event["writer"]) == (status.name, "operator")
        assert event["message"] and event["time"] > 1.0e9
    finally:
        events.undeclare()


def test_a_rejected_cyclic_put_is_only_an_event(hil, server, session) -> None:
    events = session.declare_subscriber(
        event_key("write_rejected", bench=server.bench), zenoh.handlers.FifoChannel(1024)
    )
    publisher = hil.matched_publisher(session, write_key("field/port/pitch", bench=server.bench))
    try:
        _await_subscription(hil, session, server.bench)
        publisher.put(encode_write_request(9.0), attachment=PLANT)  # P/D 9 is outside [-2, 2]
        event = _next_event(hil, events, "field/port/pitch")
        assert (event["status"], event["writer"], event["client"]) == ("BadOutOfRange", "plant", "test-plant")
    finally:
        publisher.undeclare()
        events.undeclare()


def test_field_tags_follow_the_plants_presence(hil, server, session) -> None:
    bench = server.bench
    path = "field/stbd/rudder_angle"
    assert hil.read(session, bench, path).status is StatusCode.BadWaitingForInitialData
    assert hil.write(session, bench, path, 4.0, PLANT).status is StatusCode.Good
    absent = hil.read(session, bench, path)
    assert (absent.value, absent.status) == (4.0, StatusCode.UncertainLastUsableValue)
    token = session.liveliness().declare_token(alive_key("plant", bench=bench))
    try:

        def fresh() -> bool:
            hil.write(session, bench, path, 5.0, PLANT)
            return hil.read(session, bench, path).status is StatusCode.Good

        assert hil.wait_until(fresh)
        assert hil.read(session, bench, "diag/ctrl/plant_alive").value is True
        assert hil.read(session, bench, "ctrl/port/engine_signal").status is StatusCode.BadWaitingForInitialData
    finally:
        token.undeclare()
    assert hil.wait_until(lambda: hil.read(session, bench, path).status is StatusCode.UncertainLastUsableValue)
    assert hil.read(session, bench, "diag/ctrl/plant_alive").value is False


def test_a_write_storm_does_not_stall_the_control_cycle(hil, server, session) -> None:
    """2,000 puts as fast as possible: the cycle goes on through the storm and the newest value wins.

    How well the cycle keeps its period under a storm is a figure of benchmarks/upsets.py,
    not asserted here.
    """
    bench = server.bench
    publisher = hil.matched_publisher(session, write_key("op/lever", bench=bench))
    try:
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/cycle_count").status is StatusCode.Good)
        start = hil.read(session, bench, "diag/ctrl/cycle_count").value
        seen = [start]
        for i in range(2000):
            publisher.put(encode_write_request(round(i * 0.04 - 40.0, 2)))  # the last is 39.96
            if i % 500 == 499:
                seen.append(hil.read(session, bench, "diag/ctrl/cycle_count").value)
        assert hil.wait_until(lambda: hil.read(session, bench, "op/lever").value == 39.96)
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/cycle_count").value >= seen[-1] + 20)
        assert seen == sorted(seen)  # the count never goes back: the same cycle ran on
        assert hil.read(session, bench, "op/lever").value == 39.96  # nothing older overtook the newest
    finally:
        publisher.undeclare()


@pytest.mark.parametrize(
    ("args", "code", "expected"),
    [
        (["write", "op/lever", "25"], 0, "Good"),
        (["write", "op/lever", "125"], 1, "BadOutOfRange"),
        (["write", "op/mode", "manoeuvring"], 0, "Good"),
        (["write", "ctrl/logic", "1"], 1, "BadNotWritable"),
        (["read", "op/mode"], 0, "op/mode  manoeuvring  Good"),
        (["read", "op/nothing"], 1, "BadNodeIdUnknown"),
        (["tags", "diag/ctrl/*"], 0, "diag/ctrl/cycle_time_ms"),
        (["watch", "diag/ctrl/cycle_count", "--count", "3"], 0, "diag/ctrl/cycle_count"),
    ],
)
def test_the_command_line_tools_talk_to_the_server(hil, server, args, code, expected) -> None:
    result = subprocess.run(
        [*hil.CLI, *args, "--connect", server.endpoint, "--bench", server.bench],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == code, result.stderr
    assert expected in result.stdout
    if args[0] == "watch":
        assert len(result.stdout.splitlines()) == 3


# --- helpers -------------------------------------------------------------------------------------


def _collect(subscriber, into: list) -> bool:
    """Move every received sample's DataValue into ``into``; True if there is at least one."""
    while (sample := subscriber.try_recv()) is not None:
        into.append(decode(sample.payload))
    return bool(into)


def _await_subscription(hil, session: zenoh.Session, bench: str) -> None:
    """Wait until the server sees this session's subscriptions: a tag sample arrives on a new one."""
    probe = session.declare_subscriber(tag_key("diag/ctrl/cycle_count", bench=bench), zenoh.handlers.RingChannel(4))
    try:
        assert hil.wait_until(lambda: probe.try_recv() is not None)
    finally:
        probe.undeclare()


def _next_event(hil, events, path: str) -> dict:
    """The first rejection event about ``path``."""
    found: list[dict] = []

    def arrived() -> bool:
        while (sample := events.try_recv()) is not None:
            event = json.loads(sample.payload.to_bytes())
            if event["path"] == path:
                found.append(event)
        return bool(found)

    assert hil.wait_until(arrived), f"no write_rejected event for {path}"
    return found[0]


def _value(hil, session: zenoh.Session, bench: str, path: str) -> object:
    """The tag's value as read (None if it has none or is no tag)."""
    return hil.read(session, bench, path).value


def test_each_cycle_frame_carries_exactly_the_ctrl_datavalues_and_the_helm_order_of_its_cycle(hil, server, session) -> None:
    frames = session.declare_subscriber(frame_key("ctrl", bench=server.bench), zenoh.handlers.FifoChannel(64))
    tags = session.declare_subscriber(tag_pattern("ctrl/**", bench=server.bench), zenoh.handlers.FifoChannel(4096))
    helm = session.declare_subscriber(tag_key("op/rudder", bench=server.bench), zenoh.handlers.FifoChannel(64))
    framed = [p for p in default_catalogue() if p.startswith("ctrl/") or p == "op/rudder"]  # the plant's commands
    by_seq: dict[int, dict] = {}
    matched: list[int] = []

    def five_frames() -> bool:
        while (sample := frames.try_recv()) is not None:
            frame = decode_frame(sample.payload)
            assert list(frame) == framed
            assert len({dv.seq for dv in frame.values()}) == 1  # one cycle's values
            by_seq[next(iter(frame.values())).seq] = frame
        return len(by_seq) >= 5

    def tags_of_four_frames() -> bool:
        five_frames()  # frames go on arriving: the first may have come before the tag subscription was routed
        while (sample := tags.try_recv() or helm.try_recv()) is not None:
            dv = decode(sample.payload)
            if dv.seq in by_seq:
                assert by_seq[dv.seq][tag_path_from_key(sample.key_expr, bench=server.bench)] == dv
                matched.append(dv.seq)
        return len(matched) >= 4 * len(framed)

    try:
        assert hil.wait_until(five_frames), f"{len(by_seq)} frames"
        assert hil.wait_until(tags_of_four_frames), f"{len(matched)} tags matched"
    finally:
        frames.undeclare()
        tags.undeclare()
        helm.undeclare()


@pytest.mark.parametrize(
    ("args", "code", "said"),
    [
        (["tags", "lever"], 2, "error: no tag matches 'lever' (did you mean op/lever, ctrl/port/lever_ramped, "),
        (["watch", "nothing/here"], 2, "error: no tag matches 'nothing/here'; a pattern is a tag path"),
        (["read", "field/*/nothing"], 2, "error: no tag matches 'field/*/nothing'"),
        (["read", "op/levr"], 1, "no tag 'op/levr' on this bench"),
        (["tags", "op/*"], 0, "match 'op/*'; * is one chunk: 'op/**' also takes 3 more (op/tuning/delta_rpm, "),
        (["read", "op/*"], 0, "; * is one chunk: 'op/**' also takes 3 more"),
        (["watch", "field/*/pitch", "--count", "2"], 0, "watching 2 tags of 'field/*/pitch': field/port/pitch, field/stbd/pitch"),
    ],
)
def test_the_tools_say_what_a_pattern_matched_and_a_pattern_matching_nothing_is_an_error(
    hil, server, args: list[str], code: int, said: str
) -> None:
    result = subprocess.run(
        [*hil.CLI, *args, "--connect", server.endpoint, "--bench", server.bench], capture_output=True, text=True, timeout=30
    )
    assert result.returncode == code, result.stderr
    assert said in result.stderr and len(result.stderr.splitlines()) == 1, result.stderr
