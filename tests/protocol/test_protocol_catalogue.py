"""The tag catalogue: descriptors, the default table, lookup, wildcard matching, browse, check_write."""

from __future__ import annotations

import json
import math
import re

import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from pydantic import ValidationError
from support import ANY_SCALAR

from protocol.catalogue import (
    DISPLAY_DECIMALS,
    SIDES,
    Catalogue,
    TagDescriptor,
    check_value,
    check_write,
    checked_write,
    coerce_value,
    decode_browse,
    encode_browse,
    format_number,
    plain_bounds,
)
from protocol.tag_table import default_catalogue
from protocol.errors import CatalogueError, DecodeError, KeyLayoutError, UnknownTagError
from protocol.roles import ROLES
from protocol.status import StatusCode

CATALOGUE = default_catalogue()
UNITS = {"rpm", "%", "kn", "kN", "kN m", "kW", "P/D", "deg", "deg/s", "m", "s", "ms", "1"}


def _descriptor(**fields: object) -> TagDescriptor:
    base: dict[str, object] = {
        "path": "op/x",
        "data_type": "Double",
        "access": "operator",
        "unit": "%",
        "eu_range": (-1.0, 1.0),
        "description": "a test tag",
        "owner": "controller",
    }
    base.update(fields)
    return TagDescriptor(**base)  # type: ignore[arg-type]


# --- the default catalogue -----------------------------------------------------------


@pytest.mark.parametrize(
    ("prefix", "access", "owner"),
    [
        ("op/", "operator", "controller"),
        ("ctrl/", "none", "controller"),
        ("field/", "plant", "plant"),
        ("diag/plant/", "plant", "plant"),
        ("diag/ctrl/", "none", "controller"),
    ],
)
def test_default_catalogue_gives_each_area_its_writer_and_owner(prefix: str, access: str, owner: str) -> None:
    area = [d for d in CATALOGUE.values() if d.path.startswith(prefix)]
    assert area
    assert {(d.access, d.owner) for d in area} == {(access, owner)}


def test_default_catalogue_covers_only_the_five_areas() -> None:
    assert all(re.match(r"(op|ctrl|field|diag/plant|diag/ctrl)/", path) for path in CATALOGUE)


@pytest.mark.parametrize(
    "path",
    [
        "op/lever",
        "op/mode",
        "op/adaptive",
        "op/rudder",
        "op/tuning/delta_rpm",
        "op/tuning/n_th",
        "op/tuning/delta_phi",
        "ctrl/logic",
        "field/ship/speed",
        "field/ship/heading",
        "field/ship/yaw_rate",
        "field/ship/x",
        "field/ship/y",
        "field/ship/distance",
        "diag/plant/sim_time_s",
        "diag/plant/time_scale",
        "diag/ctrl/plant_alive",
        "diag/ctrl/write_rejects",
        "diag/ctrl/ship",
    ],
)
def test_default_catalogue_holds_the_ship_level_tags(path: str) -> None:
    assert path in CATALOGUE


@pytest.mark.parametrize(
    "leaf",
    [
        "ctrl/{}/logic",
        "ctrl/{}/engine_signal",
        "ctrl/{}/pitch_command",
        "ctrl/{}/shaft_speed_setpoint",
        "ctrl/{}/pitch_setpoint",
        "ctrl/{}/pitch_reduction",
        "ctrl/{}/selected_pid",
        "ctrl/{}/lever_ramped",
        "field/{}/shaft_speed",
        "field/{}/pitch",
        "field/{}/engine_speed",
        "field/{}/engine_torque",
        "field/{}/shaft_torque",
        "field/{}/thrust",
        "field/{}/engine_power",
        "field/{}/fuel_rack",
        "field/{}/governor_limit",
        "field/{}/overspeed_trip",
        "field/{}/rudder_angle",
    ],
)
def test_default_catalogue_holds_each_shaftline_tag_on_both_sides(leaf: str) -> None:
    port, stbd = (CATALOGUE[leaf.format(side)] for side in SIDES)
    assert (port.data_type, port.unit, port.eu_range) == (stbd.data_type, stbd.unit, stbd.eu_range)
    assert "port" in port.description and "stbd" in stbd.description


def test_default_catalogue_uses_the_design_units_and_ranges() -> None:
    assert CATALOGUE["op/lever"].eu_range == (-100.0, 100.0) and CATALOGUE["op/lever"].unit == "%"
    assert CATALOGUE["field/ship/speed"].unit == "kn"
    assert CATALOGUE["field/port/engine_torque"].unit == "kN m"
    assert {d.unit for d in CATALOGUE.values()} <= UNITS
    assert all(d.eu_range is not None for d in CATALOGUE.values() if d.data_type == "Double")


def test_default_enumerations_name_their_values() -> None:
    assert CATALOGUE["op/mode"].enum_strings == ("cruising", "manoeuvring")
    assert CATALOGUE["ctrl/logic"].enum_strings == ("standard", "slam_start", "crash_stop")
    assert CATALOGUE["ctrl/stbd/selected_pid"].enum_strings == ("S1", "S2", "S3")
    assert CATALOGUE["ctrl/stbd/selected_pid"].eu_range == (0.0, 2.0)


# --- descriptors and the collection --------------------------------------------------


@pytest.mark.parametrize(
    "fields",
    [
        {"eu_range": (1.0, 1.0)},
        {"eu_range": (2.0, 1.0)},
        {"eu_range": (0.0, math.inf)},
        {"data_type": "Boolean"},
        {"data_type": "Float"},
        {"access": "everyone"},
        {"owner": "operator"},
        {"path": "op/*"},
        {"path": "op//x"},
        {"enum_strings": ("a", "b")},
        {"data_type": "Int32", "eu_range": (0.0, 5.0), "enum_strings": ("a", "b")},
        {"description": ""},
        {"colour": "red"},
    ],
)
def test_descriptor_refuses_inconsistent_fields(fields: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        _descriptor(**fields)


def test_descriptor_is_frozen() -> None:
    with pytest.raises(ValidationError):
        CATALOGUE["op/lever"].unit = "rpm"  # type: ignore[misc]


def test_catalogue_refuses_duplicate_paths() -> None:
    with pytest.raises(CatalogueError, match="duplicate"):
        Catalogue([_descriptor(), _descriptor()])


def test_catalogue_lookup_by_path() -> None:
    assert CATALOGUE["op/lever"].path == "op/lever"
    assert CATALOGUE.get("op/nothing") is None
    assert CATALOGUE.get("op/lever") is CATALOGUE["op/lever"]
    assert CATALOGUE.get(["op/lever"]) is None  # type: ignore[arg-type]  # unhashable: no tag, as Mapping.get says
    assert CATALOGUE.get("op/nothing", CATALOGUE["op/lever"]) is CATALOGUE["op/lever"]
    assert "op/nothing" not in CATALOGUE
    with pytest.raises(UnknownTagError) as caught:
        CATALOGUE["op/nothing"]
    assert isinstance(caught.value, KeyError)
    assert "op/nothing" in str(caught.value)


def test_catalogue_is_immutable_and_keeps_table_order() -> None:
    with pytest.raises(TypeError):
        CATALOGUE["op/lever"] = _descriptor()  # type: ignore[index]
    paths = list(CATALOGUE)
    assert paths[0] == "op/lever"
    assert paths.index("ctrl/port/logic") < paths.index("ctrl/stbd/logic") < paths.index("field/port/shaft_speed")
    assert list(default_catalogue()) == paths


@pytest.mark.parametrize(
    ("pattern", "expected"),
    [
        ("field/*/thrust", ["field/port/thrust", "field/stbd/thrust"]),
        ("op/tuning/*", ["op/tuning/delta_rpm", "op/tuning/n_th", "op/tuning/delta_phi"]),
        ("ctrl/*", ["ctrl/logic"]),  # '*' is exactly one chunk
        ("diag/**/overruns", ["diag/plant/overruns", "diag/ctrl/overruns"]),
        ("op/lever", ["op/lever"]),
        ("field/port", []),
    ],
)
def test_match_follows_zenoh_wildcards(pattern: str, expected: list[str]) -> None:
    assert [d.path for d in CATALOGUE.match(pattern)] == expected


def test_double_star_matches_everything_and_whole_subtrees() -> None:
    assert len(CATALOGUE.match("**")) == len(CATALOGUE)
    assert len(CATALOGUE.match("field/**")) == 11 * 2 + 6


def _reference_match(pattern: list[str], path: list[str]) -> bool:
    """A plain reading of zenoh's wildcards: '*' one chunk, '**' zero or more."""
    if not pattern:
        return not path
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_reference_match(rest, path[i:]) for i in range(len(path) + 1))
    return bool(path) and head in ("*", path[0]) and _reference_match(rest, path[1:])


pattern_chunks = st.sampled_from(
    ["*", "**", "op", "ctrl", "field", "diag", "port", "stbd", "ship", "thrust", "plant", "lever", "tuning"]
)


@given(st.lists(pattern_chunks, min_size=1, max_size=5))
def test_match_agrees_with_the_wildcard_definition(chunks: list[str]) -> None:
    pattern = "/".join(chunks)
    expected = [p for p in CATALOGUE if _reference_match(chunks, p.split("/"))]
    assert [d.path for d in CATALOGUE.match(pattern)] == expected


def test_match_refuses_invalid_patterns() -> None:
    with pytest.raises(KeyLayoutError):
        CATALOGUE.match("field/sha*")


# --- browse --------------------------------------------------------------------------


def test_browse_descriptor_has_the_design_fields() -> None:
    entries = json.loads(encode_browse(CATALOGUE))
    assert [e["path"] for e in entries] == list(CATALOGUE)
    for entry in entries:
        assert {"path", "data_type", "access", "unit", "eu_range", "description"} <= entry.keys()
    lever = entries[0]
    assert lever["eu_range"] == [-100.0, 100.0] and lever["access"] == "operator" and lever["data_type"] == "Double"
    assert next(e for e in entries if e["path"] == "op/adaptive")["eu_range"] is None


def test_browse_round_trips_to_an_equal_catalogue() -> None:
    decoded = decode_browse(encode_browse(CATALOGUE))
    assert list(decoded.items()) == list(CATALOGUE.items())


@pytest.mark.parametrize(
    "payload",
    [b"{}", b"[1]", b'[{"path": "op/x"}]', b"\xff", json.dumps([CATALOGUE["op/lever"].browse()] * 2).encode()],
)
def test_decode_browse_refuses_malformed_replies(payload: bytes) -> None:
    with pytest.raises(DecodeError):
        decode_browse(payload)


# --- check_write ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("path", "value", "role", "expected"),
    [
        ("op/lever", 50.0, "operator", StatusCode.Good),
        ("op/lever", -100, "plant", StatusCode.BadUserAccessDenied),
        ("op/lever", 100.0, "operator", StatusCode.Good),
        ("field/port/shaft_speed", 120.0, "plant", StatusCode.Good),
        ("diag/plant/step_count", 12, "plant", StatusCode.Good),
        ("op/mode", 1.0, "operator", StatusCode.Good),
        ("op/adaptive", True, "operator", StatusCode.Good),
        ("op/nothing", 1.0, "operator", StatusCode.BadNodeIdUnknown),
        ("ctrl/port/engine_signal", 10.0, "plant", StatusCode.BadNotWritable),
        ("diag/ctrl/overruns", 0, "operator", StatusCode.BadNotWritable),
        ("field/port/shaft_speed", 120.0, "operator", StatusCode.BadUserAccessDenied),
        ("diag/plant/overruns", 1, "operator", StatusCode.BadUserAccessDenied),
        ("op/lever", 10.0, "logger", StatusCode.BadUserAccessDenied),
        ("op/lever", 10.0, "controller", StatusCode.BadUserAccessDenied),
        ("op/lever", 10.0, "admin", StatusCode.BadUserAccessDenied),
        ("op/lever", True, "operator", StatusCode.BadTypeMismatch),
        ("op/lever", "50", "operator", StatusCode.BadTypeMismatch),
        ("op/lever", None, "operator", StatusCode.BadTypeMismatch),
        ("op/mode", 0.5, "operator", StatusCode.BadTypeMismatch),
        ("op/mode", False, "operator", StatusCode.BadTypeMismatch),
        ("op/adaptive", 1, "operator", StatusCode.BadTypeMismatch),
        ("op/adaptive", "true", "operator", StatusCode.BadTypeMismatch),
        ("field/port/governor_limit", 0.0, "plant", StatusCode.BadTypeMismatch),
        ("op/lever", 100.5, "operator", StatusCode.BadOutOfRange),
        ("op/lever", math.nan, "operator", StatusCode.BadOutOfRange),
        ("op/lever", math.inf, "operator", StatusCode.BadOutOfRange),
        ("op/lever", 10**400, "operator", StatusCode.BadOutOfRange),
        ("op/mode", 2, "operator", StatusCode.BadOutOfRange),
        ("op/mode", -math.inf, "operator", StatusCode.BadOutOfRange),
        ("diag/plant/step_count", -1, "plant", StatusCode.BadOutOfRange),
        ("diag/plant/step_count", 2**32, "plant", StatusCode.BadOutOfRange),
    ],
)
def test_check_write_answers_each_status(path: str, value: object, role: str, expected: StatusCode) -> None:
    assert check_write(CATALOGUE.get(path), value, role) is expected


def test_access_is_checked_before_the_value() -> None:
    assert check_write(CATALOGUE["field/port/thrust"], "garbage", "operator") is StatusCode.BadUserAccessDenied
    assert check_write(CATALOGUE["ctrl/logic"], "garbage", "plant") is StatusCode.BadNotWritable


def test_string_tags_take_only_strings() -> None:
    note = _descriptor(data_type="String", eu_range=None, unit="")
    assert check_value(note, "héllo") is StatusCode.Good
    assert check_value(note, 1) is StatusCode.BadTypeMismatch


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_double_write_is_good_exactly_inside_the_eu_range(value: float) -> None:
    status = check_write(CATALOGUE["op/rudder"], value, "operator")
    inside = math.isfinite(value) and -35.0 <= value <= 35.0
    assert status is (StatusCode.Good if inside else StatusCode.BadOutOfRange)


@given(st.integers(min_value=-(2**40), max_value=2**40))
def test_uint32_write_is_good_exactly_inside_the_type_range(value: int) -> None:
    status = check_write(CATALOGUE["diag/plant/overruns"], value, "plant")
    assert status is (StatusCode.Good if 0 <= value < 2**32 else StatusCode.BadOutOfRange)


json_like = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
    max_leaves=5,
)


@given(st.sampled_from(list(CATALOGUE.values())), json_like, st.sampled_from([*ROLES, "stranger"]))
def test_check_write_never_raises_and_good_values_coerce_cleanly(descriptor: TagDescriptor, value: object, role: str) -> None:
    status = check_write(descriptor, value, role)
    assert status in {
        StatusCode.Good,
        StatusCode.BadNotWritable,
        StatusCode.BadUserAccessDenied,
        StatusCode.BadTypeMismatch,
        StatusCode.BadOutOfRange,
    }
    if status is StatusCode.Good:
        assert check_value(descriptor, coerce_value(descriptor, value)) is StatusCode.Good


def test_coerce_value_gives_the_canonical_type() -> None:
    assert type(coerce_value(CATALOGUE["op/mode"], 1.0)) is int
    assert type(coerce_value(CATALOGUE["op/lever"], 50)) is float
    with pytest.raises(CatalogueError):
        coerce_value(CATALOGUE["op/lever"], 500.0)


@given(
    st.sampled_from(sorted(CATALOGUE)),
    st.one_of(st.none(), st.booleans(), st.integers(-(2**40), 2**40), st.floats(), st.text(max_size=5)),
    st.sampled_from(["operator", "plant", "controller", "nobody"]),
)
def test_the_one_pass_check_gives_check_writes_status_and_coerce_values_value(path: str, value: object, role: str) -> None:
    descriptor = CATALOGUE[path]
    status, canonical = checked_write(descriptor, value, role)
    assert status is check_write(descriptor, value, role)
    if status is StatusCode.Good:
        coerced = coerce_value(descriptor, value)
        assert canonical == coerced and type(canonical) is type(coerced)
    else:
        assert canonical is None


@pytest.mark.parametrize(
    ("value", "unit", "shown"),
    [
        (3.502e-05, "kn", "0.00"),  # a ship at rest, not 3.502e-05
        (96.00130921558804, "rpm", "96.0"),
        (-0.0001, "P/D", "0.000"),  # never -0.000
        (1.23456, "P/D", "1.235"),
        (0.2134, "ms", "0.213"),
        (12345.6, "kW", "12346"),
        (1.0, "1", "1"),
        (float("nan"), "kn", "nan"),
    ],
)
def test_a_number_is_shown_at_the_precision_of_its_unit(value: float, unit: str, shown: str) -> None:
    assert format_number(value, unit) == shown


def test_every_unit_of_a_number_in_the_catalogue_has_its_precision() -> None:
    numbers = {d.unit for d in default_catalogue().values() if d.data_type == "Double" and d.unit != "1"}
    assert numbers <= set(DISPLAY_DECIMALS)




def _ranged(data_type: str, ends: tuple[float, float] | None) -> TagDescriptor:
    """A tag of ``data_type`` over [low, low + span] (span at least 1), or over no EU range."""
    ranged = None if ends is None or data_type == "Boolean" else (ends[0], ends[0] + abs(ends[1]) + 1.0)
    return _descriptor(data_type=data_type, eu_range=ranged, unit="1" if data_type != "Double" else "%")


_DESCRIPTOR = st.one_of(
    st.sampled_from(list(default_catalogue().values())),
    st.builds(
        _ranged,
        st.sampled_from(["Double", "Int32", "UInt32", "Boolean"]),
        st.none() | st.tuples(st.floats(-1e10, 1e10), st.floats(-1e10, 1e10)),
    ),
)


@given(_DESCRIPTOR, ANY_SCALAR)
@example(_ranged("Double", None), math.inf)  # no EU range: still no infinity
@example(_ranged("Double", None), -math.inf)
@example(_ranged("Double", (0.0, 1.0)), math.nan)
@example(_ranged("UInt32", None), -1)  # the type's own range
@example(_ranged("Int32", None), 2**31)
@example(_ranged("UInt32", (0.0, 9.0)), 10)
def test_a_value_within_a_tag_s_plain_bounds_is_exactly_what_the_full_check_takes_as_it_stands(
    descriptor: TagDescriptor, value: object
) -> None:
    bounds = plain_bounds(descriptor)
    if bounds is None:  # a String: the full check alone
        assert descriptor.data_type == "String"
        return
    kind, low, high = bounds
    if type(value) is not kind:
        return  # not a plain value of the tag: the full check judges it
    status, canonical = checked_write(descriptor, value, "plant" if descriptor.access == "plant" else "operator")
    if descriptor.access == "none":
        return
    taken = status is StatusCode.Good and canonical == value and type(canonical) is kind
    assert (low <= value <= high) is taken, (descriptor.path, value, status)  # type: ignore[operator]
