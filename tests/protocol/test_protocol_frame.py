"""The cycle frame and the plant frame: a group's DataValues in one message, spliced byte for byte and decoded strictly."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st
from support import ANY_SCALAR

from protocol.datavalue import MAX_PAYLOAD_BYTES, DataValue, decode, encode
from protocol.errors import DecodeError, EncodeError
from protocol.datavalue import encode_write_request
from protocol.frame import (
    PLANT_FRAME,
    CycleRepeats,
    decode_frame,
    decode_write_batch,
    decode_write_values,
    encode_frame,
    encode_write_batch,
    encode_write_values,
    is_plant_path,
    split_frame,
)
from protocol.status import StatusCode

chunks = st.from_regex(r"[A-Za-z0-9_.-]{1,12}", fullmatch=True)
paths = st.lists(chunks, min_size=1, max_size=4).map("/".join)
values = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(2**63), max_value=2**63), st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=40)
)


def _dv(value: object, seq: int = 3) -> DataValue:
    status = StatusCode.BadWaitingForInitialData if value is None else StatusCode.Good
    return DataValue(value=value, status=status, source_ts=1.7e9, server_ts=1.7e9 + 0.5, seq=seq)


@given(st.dictionaries(paths, values, min_size=1, max_size=20))
def test_a_frame_decodes_to_the_datavalues_spliced_into_it(items: dict[str, object]) -> None:
    dvs = {path: _dv(value, seq=i) for i, (path, value) in enumerate(items.items())}
    frame = encode_frame([(path, encode(dv)) for path, dv in dvs.items()])
    assert decode_frame(frame) == dvs
    assert list(decode_frame(frame)) == list(dvs)  # the publication order is kept


def test_a_frame_carries_each_datavalue_byte_for_byte() -> None:
    payload = encode(_dv(42.5))
    frame = encode_frame([("ctrl/port/engine_signal", payload)])
    assert frame == b'{"ctrl/port/engine_signal":' + payload + b"}"
    assert json.loads(frame) == {"ctrl/port/engine_signal": json.loads(payload)}


@pytest.mark.parametrize(
    ("payload", "why"),
    [
        (b"[]", "object"),
        (b'{"ctrl/a": 1}', "ctrl/a"),
        (b'{"ctrl/a": {"value": 1, "status": "Good"}}', "source_ts"),
        (b'{"ctrl/*": {"value": 1, "status": "Good", "source_ts": 1.0, "server_ts": 1.0, "seq": 1}}', "ctrl/*"),
        (b'{"ctrl/a": {"value": 1, "status": "Nope", "source_ts": 1.0, "server_ts": 1.0, "seq": 1}}', "Nope"),
        (b"\xff\xfe", "invalid"),
    ],
)
def test_a_malformed_frame_is_refused_with_the_reason(payload: bytes, why: str) -> None:
    with pytest.raises(DecodeError, match="invalid frame") as error:
        decode_frame(payload)
    assert why in str(error.value) or why == "invalid"


def test_an_oversized_frame_is_refused_before_parsing() -> None:
    with pytest.raises(DecodeError) as error:
        decode_frame(b"{" + b" " * MAX_PAYLOAD_BYTES + b"}")
    assert error.value.status is StatusCode.BadEncodingLimitsExceeded


@given(st.dictionaries(paths, st.one_of(st.none(), st.booleans(), st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=20)), max_size=40))
def test_a_write_batch_decodes_to_its_requests_in_order(items: dict[str, object]) -> None:
    batch = decode_write_batch(encode_write_batch([(path, encode_write_request(v)) for path, v in items.items()]))  # type: ignore[arg-type]
    assert [(path, request.value) for path, request in batch.items()] == list(items.items())


@pytest.mark.parametrize("payload", [b"[]", b'{"a": 1}', b'{"a": {"value": NaN}}', b'{"a": {"value": [1]}}', b"\xff"])
def test_a_malformed_write_batch_is_refused(payload: bytes) -> None:
    with pytest.raises(DecodeError, match="invalid write batch"):
        decode_write_batch(payload)
    with pytest.raises(DecodeError, match="invalid write batch"):
        decode_write_values(payload)


# JSON a writer may put, right or wrong: plain entries (the plant's), statuses, unknown fields,
# values no write takes (arrays, objects, integers beyond 64 bits), entries that are no object
_entries = st.one_of(
    st.fixed_dictionaries({"value": ANY_SCALAR}),
    st.fixed_dictionaries({"value": ANY_SCALAR, "status": st.one_of(st.sampled_from([c.name for c in StatusCode]), st.text(max_size=6))}),
    st.fixed_dictionaries({"status": st.sampled_from(["Good", "BadSensorFailure"])}),
    st.dictionaries(st.sampled_from(["value", "status", "extra"]), ANY_SCALAR, max_size=3),
    st.lists(ANY_SCALAR, max_size=2),
    ANY_SCALAR,
    st.fixed_dictionaries({"value": st.lists(ANY_SCALAR, max_size=2)}),
)


def _decoded(decode, payload: bytes) -> object:
    try:
        return decode(payload, max_entries=6)
    except DecodeError as error:
        return ("refused", error.status, str(error))


@given(st.dictionaries(paths, _entries, max_size=8))
def test_a_batch_s_writes_are_its_requests_whatever_it_holds(batch: dict[str, object]) -> None:
    payload = json.dumps(batch).replace("Infinity", "1e999").encode()  # a huge number is how JSON says it
    requests, writes = _decoded(decode_write_batch, payload), _decoded(decode_write_values, payload)
    if isinstance(requests, dict):
        assert writes == [(path, request.value, request.status) for path, request in requests.items()]
    else:
        assert writes == requests  # refused alike, for the same reason


_writes = st.lists(
    st.tuples(
        st.text(min_size=1, max_size=40),
        st.one_of(
            st.none(), st.booleans(), st.integers(-(2**63), 2**64 - 1), st.floats(allow_nan=False, allow_infinity=False), st.text()
        ),
        st.one_of(st.none(), st.sampled_from(list(StatusCode))),
    ),
    max_size=40,
    unique_by=lambda write: write[0],
)


def _one_by_one(items: list[tuple[object, ...]]) -> bytes:
    """The batch of the writes encoded one at a time, as the plant did before."""
    return encode_write_batch([(path, encode_write_request(value, status)) for path, value, status in items])  # type: ignore[arg-type]


@given(_writes)
def test_a_batch_encoded_in_one_pass_is_the_batch_of_its_writes_encoded_one_by_one(items) -> None:
    try:
        expected = _one_by_one(items)
    except EncodeError:  # a Bad status with a value: refused either way
        with pytest.raises(EncodeError):
            encode_write_values(items)
        return
    assert encode_write_values(items) == expected
    assert list(decode_write_batch(expected)) == [path for path, _, _ in items]


@pytest.mark.parametrize(
    ("items", "message"),
    [
        ([("field/port/thrust", float("nan"), None)], "finite"),
        ([("field/port/thrust", 1.0, StatusCode.BadSensorFailure)], "null value"),
        ([("field/port/thrust", 1.0, None), ("field/port/thrust", 2.0, None)], "each tag once"),
        ([("field/port/thrust", [1.0], None)], "JSON scalar"),
    ],
)
def test_a_one_pass_batch_refuses_what_a_write_refuses_and_a_tag_named_twice(items, message: str) -> None:
    with pytest.raises(EncodeError, match=message):
        encode_write_values(items)


# ------------------------------------------------------------------ the plant frame


@given(st.dictionaries(paths, values, min_size=1, max_size=20))
def test_a_frame_splits_into_its_entries_byte_for_byte(items: dict[str, object]) -> None:
    entries = [(path, encode(_dv(value, seq=i))) for i, (path, value) in enumerate(items.items())]
    assert split_frame(encode_frame(entries)) == entries


@pytest.mark.parametrize(
    "frame",
    [
        b'{ "field/ship/speed" : {"seq": 3, "value": 1.5, "status": "Good", "source_ts": 1.0, "server_ts": 2.0} }',
        b'{"field/ship/speed":{"value":1.5e0,"status":"Good","source_ts":1,"server_ts":2,"seq":3}}',
    ],
    ids=["spaces and another key order", "other number forms"],
)
def test_a_valid_frame_in_another_form_splits_into_its_datavalues(frame: bytes) -> None:
    dv = DataValue(value=1.5, source_ts=1.0, server_ts=2.0, seq=3)
    assert [(path, decode(payload)) for path, payload in split_frame(frame)] == [("field/ship/speed", dv)]


@pytest.mark.parametrize(
    "frame",
    [b"", b"{", b'{"a//b":{"value":1,"status":"Good","source_ts":1.0,"server_ts":2.0,"seq":1}}', b"[1]", b'{"a": 1}'],
    ids=["empty", "cut", "an empty chunk", "not an object", "not a DataValue"],
)
def test_what_is_no_frame_does_not_split(frame: bytes) -> None:
    with pytest.raises(DecodeError):
        split_frame(frame)


def test_the_plant_frame_carries_the_plant_s_field_and_diagnostic_tags_alone() -> None:
    assert PLANT_FRAME == "plant"
    assert [is_plant_path(p) for p in ("field/ship/speed", "diag/plant/step_count", "diag/ctrl/overruns", "ctrl/logic", "op/lever")] == [
        True, True, False, False, False,
    ]  # fmt: skip


def _at(t: float, status: StatusCode = StatusCode.Good) -> DataValue:
    return DataValue(value=None if status is not StatusCode.Good else 1.0, status=status, source_ts=t, server_ts=t, seq=1)


def test_a_cycle_sample_repeats_a_framed_value_when_it_is_older_or_the_same() -> None:
    repeats = CycleRepeats()
    assert not repeats.is_repeat("field/ship/speed", _at(10.0))  # no frame yet: the cycle's value is news
    repeats.framed("field/ship/speed", _at(10.02))
    repeats.framed("field/ship/speed", _at(10.01))  # an older frame after a newer one changes nothing
    assert repeats.is_repeat("field/ship/speed", _at(10.01))  # the cycle took an older step
    assert repeats.is_repeat("field/ship/speed", _at(10.02))  # the cycle republishes the newest step
    assert not repeats.is_repeat("field/ship/speed", _at(10.02, StatusCode.UncertainLastUsableValue))  # the plant lost
    assert not repeats.is_repeat("field/ship/speed", _at(10.03))  # a value no frame brought
    assert not repeats.is_repeat("field/ship/heading", _at(10.0))  # another tag
