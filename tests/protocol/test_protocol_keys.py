"""The key layout: builders, parsers, bench id and tag path validation."""

from __future__ import annotations

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from protocol.errors import KeyLayoutError
from protocol.keys import (
    MAX_TAG_PATH_LENGTH,
    ParsedKey,
    alive_key,
    alive_pattern,
    browse_key,
    event_key,
    event_pattern,
    frame_key,
    parse_key,
    tag_key,
    tag_path_from_key,
    tag_pattern,
    validate_bench_id,
    validate_pattern,
    validate_tag_path,
    write_key,
    write_path_from_key,
    write_pattern,
)

chunks = st.from_regex(r"[A-Za-z0-9_.-]{1,12}", fullmatch=True)
tag_paths = st.lists(chunks, min_size=1, max_size=6).map("/".join)
bench_ids = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,20}", fullmatch=True)


def test_builders_follow_the_design_layout() -> None:
    assert tag_key("field/port/shaft_speed") == "hil/bench/tag/field/port/shaft_speed"
    assert write_key("op/lever", bench="rig2") == "hil/rig2/write/op/lever"
    assert browse_key() == "hil/bench/browse"
    assert event_key("write_rejected") == "hil/bench/event/write_rejected"
    assert alive_key("plant") == "hil/bench/alive/plant"
    assert tag_pattern() == "hil/bench/tag/**"
    assert write_pattern("op/*") == "hil/bench/write/op/*"
    assert event_pattern() == "hil/bench/event/**"
    assert alive_pattern() == "hil/bench/alive/*"
    assert frame_key("ctrl", bench="rig2") == "hil/rig2/frame/ctrl"


@given(bench_ids, tag_paths)
def test_tag_and_write_keys_parse_back_to_their_path(bench: str, path: str) -> None:
    assert parse_key(tag_key(path, bench=bench)) == ParsedKey(bench, "tag", path)
    assert tag_path_from_key(zenoh.KeyExpr(tag_key(path, bench=bench)), bench=bench) == path
    assert write_path_from_key(write_key(path, bench=bench), bench=bench) == path


@given(bench_ids, tag_paths)
def test_every_built_key_is_a_valid_zenoh_key_expression(bench: str, path: str) -> None:
    for key in (tag_key(path, bench=bench), write_key(path, bench=bench), browse_key(bench=bench)):
        assert str(zenoh.KeyExpr(key)) == key


def test_parse_key_reads_browse_event_and_alive_keys() -> None:
    assert parse_key("hil/bench/browse") == ParsedKey("bench", "browse", "")
    assert parse_key("hil/b1/event/alarm/port") == ParsedKey("b1", "event", "alarm/port")
    assert parse_key("hil/b1/alive/controller") == ParsedKey("b1", "alive", "controller")
    assert parse_key("hil/b1/frame/ctrl") == ParsedKey("b1", "frame", "ctrl")


@pytest.mark.parametrize(
    "key",
    [
        "hil/bench",
        "other/bench/tag/op/lever",
        "hil/bench/unknown/op/lever",
        "hil/bench/tag",
        "hil/bench/browse/extra",
        "hil/be*nch/tag/op/lever",
        "hil/bench/tag/op/*",
        "hil/bench/tag/op//lever",
    ],
)
def test_parse_key_refuses_keys_outside_the_layout(key: str) -> None:
    with pytest.raises(KeyLayoutError):
        parse_key(key)


def test_path_from_key_refuses_another_kind_or_bench() -> None:
    with pytest.raises(KeyLayoutError, match="tag key of bench 'bench'"):
        tag_path_from_key("hil/bench/write/op/lever")
    with pytest.raises(KeyLayoutError):
        write_path_from_key("hil/other/write/op/lever")


@pytest.mark.parametrize(
    "bench", ["", "a/b", "be*nch", "**", "$*", "a$b", "a#b", "a?b", "@admin", "a b", "-x", "x" * 65, None]
)
def test_bench_id_refuses_what_could_break_a_key(bench: object) -> None:
    with pytest.raises(KeyLayoutError, match="invalid bench id"):
        validate_bench_id(bench)  # type: ignore[arg-type]
    with pytest.raises(KeyLayoutError):
        tag_key("op/lever", bench=bench)  # type: ignore[arg-type]


@given(bench_ids)
def test_bench_id_accepts_clean_chunks(bench: str) -> None:
    assert validate_bench_id(bench) == bench


@pytest.mark.parametrize(
    "path",
    [
        "",
        "/op/lever",
        "op/lever/",
        "op//lever",
        "op/*",
        "op/**",
        "op/lev*",
        "op/$*",
        "op/le ver",
        "op/lever?x=1",
        "op#1",
        "é/x",
        "x" * (MAX_TAG_PATH_LENGTH + 1),
        "/".join(["a"] * 17),
    ],
)
def test_tag_path_refuses_wildcards_bad_chars_and_excess(path: str) -> None:
    with pytest.raises(KeyLayoutError):
        validate_tag_path(path)
    with pytest.raises(KeyLayoutError):
        write_key(path)


def test_tag_path_accepts_the_longest_allowed_path() -> None:
    path = "/".join(["a" * 11] * 16)[:MAX_TAG_PATH_LENGTH].rstrip("/")
    assert validate_tag_path(path) == path


@pytest.mark.parametrize(
    ("pattern", "canonical"),
    [("**", "**"), ("field/*/thrust", "field/*/thrust"), ("**/*", "*/**"), ("**/**/x", "**/x")],
)
def test_patterns_take_zenoh_wildcards_in_canonical_form(pattern: str, canonical: str) -> None:
    assert validate_pattern(pattern) == canonical


@pytest.mark.parametrize("pattern", ["field/sha*", "field/$*", "", "a//b", "a/***"])
def test_patterns_refuse_partial_wildcards_and_empty_chunks(pattern: str) -> None:
    with pytest.raises(KeyLayoutError):
        validate_pattern(pattern)


@pytest.mark.parametrize("role", ["", "a/b", "*", "pl ant"])
def test_alive_key_takes_one_clean_chunk(role: str) -> None:
    with pytest.raises(KeyLayoutError):
        alive_key(role)
