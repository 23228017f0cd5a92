"""The server's judgement of a write batch: the batch judge, its checks worked out once per set of tags, gives judge_batch's verdicts."""

from __future__ import annotations

import functools
import json
import math

from hypothesis import given, settings
from hypothesis import strategies as st
from support import ANY_SCALAR

from protocol.roles import ROLES, WriterIdentity, decode_identity
from protocol.status import StatusCode
from protocol.tag_table import default_catalogue
from server_controller._server_writes import BatchJudge, judge_batch

CATALOGUE = default_catalogue()
PATHS = list(CATALOGUE)
PLANT_PATHS = [p for p in PATHS if p.startswith(("field/", "diag/plant/"))]
IDENTITY = functools.lru_cache(maxsize=8)(decode_identity)
READ_ONLY = frozenset({"op/mode", "field/ship/speed"})  # some tags refused live, of either writer

_ENTRY = st.one_of(
    st.builds(lambda v: {"value": v}, ANY_SCALAR),
    st.builds(lambda v, s: {"value": v, "status": s}, st.none(), st.sampled_from(["UncertainLastUsableValue", "BadSensorFailure"])),
    st.just({"value": 1.0, "extra": 1}),
)
_PATH = st.one_of(st.sampled_from(PATHS), st.sampled_from(PLANT_PATHS), st.just("field/no/such"))


def _attachment(role: str) -> bytes:
    return WriterIdentity(role=role, client="t").model_dump_json().encode()  # type: ignore[arg-type]


def _payload(entries: dict[str, dict[str, object]]) -> bytes:
    return json.dumps(entries, allow_nan=True).encode()


@settings(max_examples=300)
@given(st.dictionaries(_PATH, _ENTRY, max_size=12), st.sampled_from(sorted(ROLES)))
def test_the_batch_judge_gives_judge_batch_s_verdicts_on_any_batch_first_and_again(entries, role: str) -> None:
    judge = BatchJudge(CATALOGUE, identity=IDENTITY, read_only=READ_ONLY)
    payload, attachment = _payload(entries), _attachment(role)
    expected = judge_batch(CATALOGUE, "k", payload, attachment, identity=IDENTITY, read_only=READ_ONLY)
    assert judge("k", payload, attachment) == expected  # its checks worked out on this batch
    assert judge("k", payload, attachment) == expected  # and taken as worked out


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=len(PLANT_PATHS), max_size=len(PLANT_PATHS)))
def test_the_plant_s_every_step_with_any_numbers_is_judged_as_judge_batch_judges_it(values: list[float]) -> None:
    judge = BatchJudge(CATALOGUE, identity=IDENTITY)
    attachment = _attachment("plant")
    for step in range(3):  # the same tags each step, the values changing
        entries = {path: {"value": v + step if math.isfinite(v) else v} for path, v in zip(PLANT_PATHS, values)}
        payload = _payload(entries)
        assert judge("k", payload, attachment) == judge_batch(CATALOGUE, "k", payload, attachment, identity=IDENTITY)


def test_a_batch_refused_whole_is_refused_by_the_batch_judge_in_the_same_words() -> None:
    judge = BatchJudge(CATALOGUE, identity=IDENTITY)
    for payload, attachment in ((None, _attachment("plant")), (b"{]", _attachment("plant")), (b"{}", b"not an identity")):
        verdicts = judge("k", payload, attachment)
        assert verdicts == judge_batch(CATALOGUE, "k", payload, attachment, identity=IDENTITY)
        assert len(verdicts) == 1 and verdicts[0].path is None and verdicts[0].status is not StatusCode.Good


def test_a_writer_that_varies_its_batches_without_end_keeps_a_bounded_set_of_worked_out_checks() -> None:
    judge = BatchJudge(CATALOGUE, identity=IDENTITY)
    attachment = _attachment("plant")
    for k in range(500):  # each batch another pair of tags
        a, b = PLANT_PATHS[k % len(PLANT_PATHS)], PLANT_PATHS[(k * 7 + 1) % len(PLANT_PATHS)]
        judge("k", _payload({a: {"value": 1.0}, b: {"value": 2.0}}), attachment)
    assert 0 < judge.shapes <= 64
