"""The cycle frame: a group's DataValues in one message, spliced byte for byte and decoded strictly."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.datavalue import MAX_PAYLOAD_BYTES, DataValue, encode
from protocol.errors import DecodeError, EncodeError
from protocol.datavalue import encode_write_request
from protocol.frame import decode_frame, decode_write_batch, encode_frame, encode_write_batch, encode_write_values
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
