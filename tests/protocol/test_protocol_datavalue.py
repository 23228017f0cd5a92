"""DataValue, write request and write reply: the wire JSON, round trips and strict decoding."""

from __future__ import annotations

import json
import math

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from protocol.datavalue import (
    MAX_PAYLOAD_BYTES,
    DataValue,
    Scalar,
    WriteReply,
    WriteRequest,
    decode,
    decode_write_reply,
    decode_write_request,
    encode,
    encode_fields,
    encode_write_reply,
    encode_write_request,
)
from protocol.errors import DecodeError, EncodeError, ProtocolError
from protocol.status import StatusCode, is_bad

GOOD = b'{"value":1.5,"status":"Good","source_ts":1700000000.25,"server_ts":1700000000.5,"seq":7}'

finite_values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(),
)
timestamps = st.floats(min_value=0.0, max_value=4.0e9, allow_nan=False, allow_infinity=False)


@st.composite
def data_values(draw: st.DrawFn) -> DataValue:
    """Any valid DataValue: finite scalars, unicode strings, every status, null when Bad."""
    status = draw(st.sampled_from(list(StatusCode)))
    value = None if is_bad(status) else draw(finite_values)
    return DataValue(
        value=value,
        status=status,
        source_ts=draw(timestamps),
        server_ts=draw(timestamps),
        seq=draw(st.integers(min_value=0, max_value=2**63 - 1)),
    )


def _payload(**fields: object) -> bytes:
    """A DataValue payload with some fields replaced (stdlib JSON, for hand-made cases)."""
    base: dict[str, object] = json.loads(GOOD)
    base.update(fields)
    return json.dumps(base).encode()


@given(data_values())
def test_datavalue_round_trips_through_json(dv: DataValue) -> None:
    decoded = decode(encode(dv))
    assert decoded == dv
    assert type(decoded.value) is type(dv.value)
    assert decoded.status is dv.status


@given(data_values())
def test_encoded_datavalue_is_standard_json_with_the_design_keys(dv: DataValue) -> None:
    def no_constants(token: str) -> object:
        raise AssertionError(f"non-JSON token {token}")

    obj = json.loads(encode(dv).decode("utf-8"), parse_constant=no_constants)
    assert list(obj) == ["value", "status", "source_ts", "server_ts", "seq"]
    assert obj["status"] == dv.status.name


@given(data_values())
def test_encoding_the_fields_gives_the_bytes_of_encoding_the_model(dv: DataValue) -> None:
    assert encode_fields(dv.value, dv.status, dv.source_ts, dv.server_ts, dv.seq) == encode(dv)


any_fields = st.tuples(
    st.one_of(finite_values, st.floats(), st.lists(st.integers(), max_size=2), st.just(b"x")),
    st.one_of(st.sampled_from(list(StatusCode)), st.just("Good"), st.just(0)),
    st.one_of(timestamps, st.floats(), st.integers(-5, 5), st.just(True), st.just("1")),
    st.one_of(timestamps, st.floats()),
    st.one_of(st.integers(min_value=-3, max_value=2**64), st.just(1.0), st.just(False)),
)


@given(any_fields)
def test_encoding_the_fields_refuses_exactly_what_the_model_refuses(fields: tuple) -> None:
    value, status, source_ts, server_ts, seq = fields
    try:
        expected = encode(
            DataValue.model_validate(
                {"value": value, "status": status, "source_ts": source_ts, "server_ts": server_ts, "seq": seq}
            )
        )
    except ValidationError:
        if type(status) is StatusCode:  # the fields' encoder takes the server's own StatusCode members only
            with pytest.raises(EncodeError):
                encode_fields(value, status, source_ts, server_ts, seq)
        return
    if type(status) is StatusCode:
        assert encode_fields(value, status, source_ts, server_ts, seq) == expected
    else:
        with pytest.raises(EncodeError, match="StatusCode"):
            encode_fields(value, status, source_ts, server_ts, seq)


@given(st.text())
def test_unicode_strings_survive_the_round_trip(text: str) -> None:
    dv = DataValue(value=text, source_ts=1.0, server_ts=2.0, seq=0)
    assert decode(encode(dv)).value == text


def test_decode_reads_the_design_example() -> None:
    dv = decode(GOOD)
    assert dv == DataValue(value=1.5, status=StatusCode.Good, source_ts=1700000000.25, server_ts=1700000000.5, seq=7)


def test_bad_datavalue_with_a_value_is_refused() -> None:
    with pytest.raises(ValidationError, match="null value"):
        DataValue(value=3.0, status=StatusCode.BadSensorFailure, source_ts=0.0, server_ts=0.0, seq=0)
    with pytest.raises(DecodeError):
        decode(_payload(status="BadSensorFailure"))


def test_uncertain_datavalue_may_carry_a_value() -> None:
    dv = DataValue(value=3.0, status=StatusCode.UncertainLastUsableValue, source_ts=0.0, server_ts=0.0, seq=0)
    assert decode(encode(dv)).value == 3.0


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_datavalue_cannot_hold_a_non_finite_value(value: float) -> None:
    with pytest.raises(ValidationError):
        DataValue(value=value, source_ts=0.0, server_ts=0.0, seq=0)


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_encode_never_emits_a_non_finite_value_even_unvalidated(value: float) -> None:
    forged = DataValue.model_construct(value=value, status=StatusCode.Good, source_ts=0.0, server_ts=0.0, seq=0)
    with pytest.raises(EncodeError):
        encode(forged)


def test_python_side_accepts_codes_and_subclasses_but_stores_builtins() -> None:
    import numpy as np

    dv = DataValue(value=np.float64(2.5), status=0x40900000, source_ts=1, server_ts=2, seq=3)  # type: ignore[arg-type]
    assert type(dv.value) is float and dv.value == 2.5
    assert dv.status is StatusCode.UncertainLastUsableValue
    assert type(DataValue(value=StatusCode.Good, source_ts=0, server_ts=0, seq=0).value) is int


@pytest.mark.parametrize(
    ("payload", "why"),
    [
        (b'{"value":"\xff","status":"Good","source_ts":1,"server_ts":1,"seq":1}', "invalid UTF-8"),
        (b"\xef\xbb\xbf" + GOOD, "byte order mark"),
        (GOOD[:-1], "truncated"),
        (GOOD + b"x", "trailing garbage"),
        (b"[1, 2]", "not an object"),
        (b'"Good"', "a bare string"),
        (b"", "empty"),
        (_payload(value=[1, 2]), "list value"),
        (_payload(value={"a": 1}), "object value"),
        (_payload(extra=1), "unknown key"),
        (b'{"value":1,"status":"Good","source_ts":1,"server_ts":1}', "missing seq"),
        (_payload(status=0), "status as a number"),
        (_payload(status="good"), "status name in the wrong case"),
        (_payload(status="BadSomething"), "unknown status"),
        (_payload(seq=1.0), "float sequence number"),
        (_payload(seq=True), "boolean sequence number"),
        (_payload(seq=-1), "negative sequence number"),
        (_payload(source_ts="1700000000"), "timestamp as a string"),
        (_payload(server_ts=True), "timestamp as a boolean"),
        (_payload(source_ts=-1.0), "negative timestamp"),
        (b'{"value":NaN,"status":"Good","source_ts":1,"server_ts":1,"seq":1}', "NaN token"),
        (b'{"value":Infinity,"status":"Good","source_ts":1,"server_ts":1,"seq":1}', "Infinity token"),
        (b'{"value":-Infinity,"status":"Good","source_ts":1,"server_ts":1,"seq":1}', "-Infinity token"),
        (b'{"value":1,"status":"Good","source_ts":NaN,"server_ts":1,"seq":1}', "NaN timestamp"),
        (b'{"value":1e400,"status":"Good","source_ts":1,"server_ts":1,"seq":1}', "overflows to infinity"),
        (_payload(value=2**64), "integer beyond UInt64"),
        (
            b'{"value":' + b"[" * 10_000 + b"]" * 10_000 + b',"status":"Good","source_ts":1,"server_ts":1,"seq":1}',
            "deep nesting",
        ),
        (b'{"value":"\\ud800","status":"Good","source_ts":1,"server_ts":1,"seq":1}', "lone surrogate"),
    ],
)
def test_decode_refuses_what_is_not_a_datavalue(payload: bytes, why: str) -> None:
    with pytest.raises(DecodeError) as caught:
        decode(payload)
    assert caught.value.status is StatusCode.BadDecodingError, why
    assert isinstance(caught.value, ProtocolError)


def test_decode_refuses_an_oversized_payload_as_a_limit() -> None:
    payload = _payload(value="x" * MAX_PAYLOAD_BYTES)
    with pytest.raises(DecodeError) as caught:
        decode(payload)
    assert caught.value.status is StatusCode.BadEncodingLimitsExceeded


def test_decode_refuses_text_instead_of_bytes() -> None:
    with pytest.raises(DecodeError):
        decode(GOOD.decode())  # type: ignore[arg-type]


def test_decode_reads_a_zenoh_payload_as_it_comes() -> None:
    assert decode(zenoh.ZBytes(GOOD)) == decode(GOOD)


def test_decode_accepts_memoryview_and_integer_timestamps() -> None:
    dv = decode(memoryview(_payload(source_ts=1700000000, server_ts=1700000001)))
    assert dv.source_ts == 1700000000.0 and type(dv.source_ts) is float


@given(finite_values)
def test_write_request_round_trips(value: Scalar | None) -> None:
    assert decode_write_request(encode_write_request(value)) == WriteRequest(value=value)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, [1.0], {"v": 1}, b"raw"])
def test_write_request_encoder_refuses_what_is_not_json(value: object) -> None:
    with pytest.raises(EncodeError):
        encode_write_request(value)  # type: ignore[arg-type]


def test_write_request_of_an_overflowing_number_reaches_the_range_check_as_infinity() -> None:
    assert decode_write_request(b'{"value": 1e400}').value == math.inf


@pytest.mark.parametrize(
    "payload",
    [
        b'{"value": NaN}',
        b'{"value": Infinity}',
        b"{}",
        b'{"value": 1, "role": "plant"}',
        b'{"value": [1]}',
        b"1",
        b"\xff",
    ],
)
def test_write_request_decoder_refuses_malformed_payloads(payload: bytes) -> None:
    with pytest.raises(DecodeError):
        decode_write_request(payload)


def test_write_request_may_carry_null_for_the_type_check_to_refuse() -> None:
    assert decode_write_request(b'{"value": null}').value is None


@given(st.sampled_from(list(StatusCode)), st.text(max_size=200))
def test_write_reply_round_trips(status: StatusCode, message: str) -> None:
    payload = encode_write_reply(status, message)
    assert json.loads(payload) == {"status": status.name, "message": message}
    assert decode_write_reply(payload) == WriteReply(status=status, message=message)


@pytest.mark.parametrize(
    "payload",
    [b'{"status": 2151415808, "message": ""}', b'{"status": "Nope", "message": ""}', b'{"message": "x"}', b"[]"],
)
def test_write_reply_decoder_refuses_malformed_replies(payload: bytes) -> None:
    with pytest.raises(DecodeError):
        decode_write_reply(payload)


def test_write_reply_message_defaults_to_empty() -> None:
    assert decode_write_reply(b'{"status": "Good"}') == WriteReply(status=StatusCode.Good)


def test_pydantics_refusals_are_said_in_plain_words() -> None:
    from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

    from protocol.errors import plain_reason

    class Model(BaseModel):
        model_config = ConfigDict(extra="forbid")
        scale: float = Field(gt=0.0, le=1000.0)
        count: int = 1

        @field_validator("count")
        @classmethod
        def _odd(cls, count: int) -> int:
            if count % 2 == 0:
                raise ValueError("count must be odd")
            return count

    def said(**data: object) -> list[str]:
        try:
            Model(**data)
        except ValidationError as error:
            return [plain_reason(detail) for detail in error.errors()]
        raise AssertionError("accepted")

    assert said(scale=0) == ["must be above 0"]
    assert said(scale=1e4) == ["must be at most 1000"]
    assert said(scale="x") == ["not a number"]
    assert said(scale=1, count=2) == ["count must be odd"]  # a validator's own words, not "Value error, ..."
    assert said(scale=1, extra=1) == ["not a known key"]
    assert said() == ["missing"]
