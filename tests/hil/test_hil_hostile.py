"""Hostile input against a real tag server: random bytes, wrong JSON, NaN, huge values, odd keys, bursts.

The server must answer every acknowledged write with a StatusCode, change nothing on a
rejected one, keep cycling, and keep its read and browse services working.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator

import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.tag_table import default_catalogue
from protocol.datavalue import decode, decode_write_reply, encode_write_request
from protocol.keys import browse_key, tag_key, write_key, writes_key
from protocol.status import StatusCode

CATALOGUE = default_catalogue()
OPERATOR_TAGS = [p for p, d in CATALOGUE.items() if d.access == "operator"]
OTHER_TAGS = ["field/ship/speed", "ctrl/logic", "diag/ctrl/cycle_count", "op/nothing", "x"]
MB10 = 10 * 1024 * 1024


@pytest.fixture(scope="module")
def server(hil, tmp_path_factory) -> Iterator:
    """A controller at time scale 1 with no plant, for the whole module."""
    with hil.running_bench(tmp_path_factory.mktemp("hostile"), with_plant=False) as bench:
        yield bench


@pytest.fixture(scope="module")
def session(hil, server) -> Iterator[zenoh.Session]:
    with hil.operator_session(server.endpoint) as s:
        assert hil.wait_for_server(s, server.bench)
        yield s


def _values() -> st.SearchStrategy[object]:
    """Values of every JSON type, and the numbers that break naive code."""
    scalars = st.one_of(
        st.none(),
        st.booleans(),
        st.integers(min_value=-(10**30), max_value=10**30),
        st.floats(allow_nan=False, allow_infinity=False),
        st.text(max_size=30),
    )
    return st.recursive(scalars, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=6)


PAYLOADS = st.one_of(
    st.binary(max_size=300),
    st.binary(min_size=1, max_size=50).map(lambda b: b"\xff\xfe" + b),  # never valid UTF-8
    _values().map(lambda v: json.dumps(v).encode()),  # JSON of the wrong shape
    _values().map(lambda v: json.dumps({"value": v}).encode()),  # the right shape, any value
    st.sampled_from(
        [
            b"",
            b'{"value": NaN}',
            b'{"value": Infinity}',
            b'{"value": -Infinity}',
            b'{"value": 1e999}',
            b'{"value": ' + b"9" * 500 + b"}",
            b'{"value": 10, "value": 20}',
            b'{"value": 10, "extra": 1}',
            b'{"value": "50"}',
            b'{"value": [50]}',
            b'{"value": {"value": 50}}',
            b"{" * 10_000,
            b'"value"',
        ]
    ),
)


def _read(hil, session: zenoh.Session, bench: str, path: str) -> object:
    return hil.read(session, bench, path).value


def _ack(session: zenoh.Session, key: str, payload: bytes) -> StatusCode:
    """The StatusCode of an acknowledged write (there must be exactly one reply that says one)."""
    replies = list(session.get(key, payload=payload, timeout=5.0))
    assert len(replies) == 1, f"{len(replies)} replies to a write to {key}"
    sample = replies[0].ok if replies[0].ok is not None else replies[0].err
    return decode_write_reply(sample.payload).status  # type: ignore[union-attr]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(OPERATOR_TAGS + OTHER_TAGS), payload=PAYLOADS)
def test_every_hostile_acknowledged_write_gets_a_status_and_a_rejected_one_changes_nothing(
    hil, server, session, path: str, payload: bytes
) -> None:
    readable = path in CATALOGUE and not path.startswith("diag/ctrl/")  # the server's counters move by themselves
    before = _read(hil, session, server.bench, path) if readable else None
    status = _ack(session, write_key(path, bench=server.bench), payload)
    session.put(write_key(path, bench=server.bench), payload)  # the same as a cyclic write: no reply
    if status is StatusCode.Good:
        descriptor = CATALOGUE[path]
        assert descriptor.access == "operator"
        after = _read(hil, session, server.bench, path)
        low, high = descriptor.eu_range or (-math.inf, math.inf)
        assert not isinstance(after, float) or (math.isfinite(after) and low <= after <= high)
    elif readable:
        # the cyclic put of the same payload is rejected too; nothing may have changed
        assert _read(hil, session, server.bench, path) == before


def test_ten_megabyte_and_empty_payloads_are_refused_with_a_status(hil, server, session) -> None:
    key = write_key("op/lever", bench=server.bench)
    before = _read(hil, session, server.bench, "op/lever")
    for payload in (b"x" * MB10, b'{"value": ' + b"1" * MB10 + b"}", b""):
        assert _ack(session, key, payload) is not StatusCode.Good
        session.put(key, payload)
    assert _read(hil, session, server.bench, "op/lever") == before


@pytest.mark.parametrize(
    "suffix",
    ["write/**", "write/op/*", "write/op/**", "write/" + "/".join(["a" * 60] * 100), "write/op/lever/extra"],
)
def test_wildcard_and_overlong_write_keys_get_a_bad_status(hil, server, session, suffix: str) -> None:
    key = f"hil/{server.bench}/{suffix}"
    replies = list(session.get(key, payload=encode_write_request(10.0), timeout=5.0))
    assert replies, f"no reply to a write to {key}"
    for reply in replies:
        sample = reply.ok if reply.ok is not None else reply.err
        assert decode_write_reply(sample.payload).status is not StatusCode.Good  # type: ignore[union-attr]
    assert _read(hil, session, server.bench, "diag/ctrl/cycle_count") is not None


@pytest.mark.parametrize("payload", [b"\xff\xfe garbage", b"x" * MB10, b'{"value": NaN}'])
def test_read_and_browse_ignore_garbage_payloads_and_answer(hil, server, session, payload: bytes) -> None:
    tags = [r.ok for r in session.get(tag_key("op/lever", bench=server.bench), payload=payload, timeout=5.0)]
    assert len(tags) == 1 and tags[0] is not None and decode(tags[0].payload).status is StatusCode.Good
    browse = [r.ok for r in session.get(browse_key(bench=server.bench), payload=payload, timeout=5.0)]
    assert len(browse) == 1 and browse[0] is not None


def test_a_burst_of_ten_thousand_hostile_writes_does_not_stall_the_cycle(hil, server, session) -> None:
    bench = server.bench
    start = _read(hil, session, bench, "diag/ctrl/cycle_count")
    overruns = _read(hil, session, bench, "diag/ctrl/overruns")
    before = _read(hil, session, bench, "op/lever")
    publisher = hil.matched_publisher(session, write_key("op/lever", bench=bench))
    try:
        for i in range(10_000):
            publisher.put([b'{"value": NaN}', b"\xff", b'{"value": "x"}', b'{"value": 1000}'][i % 4])
    finally:
        publisher.undeclare()
    assert hil.wait_until(lambda: _read(hil, session, bench, "diag/ctrl/cycle_count") >= start + 20)  # type: ignore[operator]
    late = _read(hil, session, bench, "diag/ctrl/overruns") - overruns  # type: ignore[operator]
    print(f"\n10,000 hostile writes: {late} overruns")
    assert late <= 3  # a shared 2-core machine may delay a cycle or two; a stalled server would show many
    assert _read(hil, session, bench, "op/lever") == before


BATCHES = st.one_of(
    PAYLOADS,
    st.dictionaries(st.sampled_from(OPERATOR_TAGS + OTHER_TAGS) | st.text(max_size=30), PAYLOADS.map(lambda b: b.decode("utf-8", "replace")), max_size=8).map(
        lambda d: json.dumps({k: json.loads(v) if _is_json(v) else v for k, v in d.items()}).encode()
    ),
)


def _is_json(text: str) -> bool:
    try:
        json.loads(text)
    except ValueError:
        return False
    return True


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(payload=BATCHES)
def test_a_hostile_write_batch_changes_no_tag_outside_its_rights_or_range(hil, server, session, payload: bytes) -> None:
    bench = server.bench
    cycles = _read(hil, session, bench, "diag/ctrl/cycle_count")
    before = {p: _read(hil, session, bench, p) for p in ("field/ship/speed", "ctrl/logic")}
    session.put(writes_key(bench=bench), payload)  # an operator's session: no field/* right, whatever it says
    assert hil.wait_until(lambda: _read(hil, session, bench, "diag/ctrl/cycle_count") >= cycles + 2)  # type: ignore[operator]
    assert {p: _read(hil, session, bench, p) for p in before} == before
    for path in OPERATOR_TAGS:
        value, descriptor = _read(hil, session, bench, path), CATALOGUE[path]
        low, high = descriptor.eu_range or (-math.inf, math.inf)
        assert not isinstance(value, float) or (math.isfinite(value) and low <= value <= high)
