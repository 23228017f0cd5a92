"""The fault contract: the command grammar, the request and reply models."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.faults import Fault, FaultCommandError, FaultReply, FaultRequest, decode_fault_reply, decode_fault_request, parse_fault_command
from protocol.errors import DecodeError
from protocol.status import StatusCode


@pytest.mark.parametrize(
    ("words", "expected"),
    [
        (["freeze", "field/port/shaft_speed"], FaultRequest(action="set", fault=Fault(kind="freeze", target="field/port/shaft_speed"))),
        (["bias", "field/port/pitch", "-0.1"], FaultRequest(action="set", fault=Fault(kind="bias", target="field/port/pitch", amount=-0.1))),
        (["bad", "field/ship/speed"], FaultRequest(action="set", fault=Fault(kind="bad", target="field/ship/speed"))),
        (["cut", "stbd"], FaultRequest(action="set", fault=Fault(kind="cut", target="stbd"))),
        (["delay", "250"], FaultRequest(action="set", fault=Fault(kind="delay", amount=250.0))),
        (["clear"], FaultRequest(action="clear")),
        (["clear", "bias", "field/port/pitch"], FaultRequest(action="clear", kind="bias", target="field/port/pitch")),
        (["list"], FaultRequest(action="list")),
    ],
)
def test_each_command_line_says_its_request(words: list[str], expected: FaultRequest) -> None:
    assert parse_fault_command(words) == expected


@pytest.mark.parametrize(
    ("words", "message"),
    [
        ([], "give a fault"),
        (["melt", "x"], "unknown fault"),
        (["bias", "field/port/pitch"], "usage: bias TAG X"),
        (["bias", "field/port/pitch", "nan"], "finite"),
        (["freeze", "op/lever"], "field/"),
        (["cut", "centre"], "port or stbd"),
        (["delay", "0"], "delay must be"),
        (["delay", "99999"], "delay must be"),
        (["clear", "everything"], "not a fault kind"),
    ],
)
def test_a_bad_command_line_says_what_was_expected(words: list[str], message: str) -> None:
    with pytest.raises(FaultCommandError, match=message):
        parse_fault_command(words)


@given(st.lists(st.text(max_size=20), max_size=4))
def test_any_command_line_gives_a_request_or_a_fault_command_error(words: list[str]) -> None:
    try:
        request = parse_fault_command(words)
    except FaultCommandError:
        return
    assert decode_fault_request(request.model_dump_json().encode()) == request


@pytest.mark.parametrize(
    "payload", [b"", b"\xff", b"{}", b'{"action": "set"}', b'{"action": "list", "kind": "bias"}', b"x" * 10_000]
)
def test_a_malformed_request_does_not_decode(payload: bytes) -> None:
    with pytest.raises(DecodeError):
        decode_fault_request(payload)


def test_a_reply_round_trips_with_its_active_faults() -> None:
    reply = FaultReply(status=StatusCode.Good, message="ok", active=(Fault(kind="cut", target="port"),))
    assert decode_fault_reply(reply.model_dump_json().encode()) == reply
    assert reply.active[0].describe() == "cut port"


@pytest.mark.parametrize(
    ("words", "said"),
    [(["cut", "middle"], "cut needs a side, port or stbd, got 'middle'"), (["bad", "op/lever"], "bad needs a field/* tag path")],
)
def test_a_refused_fault_command_is_said_in_our_words_not_pydantics(words: list[str], said: str) -> None:
    with pytest.raises(FaultCommandError) as raised:
        parse_fault_command(words)
    assert str(raised.value).startswith(said)  # not "payload: Value error, ..."
