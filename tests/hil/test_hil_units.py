"""The bench's pure pieces, without zenoh: write verdicts, address space, conversions at the edge, rest state."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from client_plant._runner_io import FieldMap, apply_command, idle_inputs
from client_plant.plant import OUT_SIZE, PlantInputs, PlantParams, commands_of, outputs_of, plant_params, plants_step
from client_plant.runner import load_plant_config, rest_state
from hil_bench.tools import format_table, parse_value
from runtime.errors import UserError
from runtime.jit import ship_list
from protocol.tag_table import default_catalogue
from protocol.datavalue import DataValue, decode, encode_write_request
from protocol.frame import encode_write_batch
from protocol.roles import decode_identity, encode_identity
from protocol.status import StatusCode
from server_controller._server_control import MEASUREMENT_PATHS, ControlTask, measurements_from_tags
from server_controller._server_space import AddressSpace, group_of
from server_controller._server_writes import judge_batch, judge_write
from server_controller.tag_server import LIVE_READ_ONLY, load_automation

CATALOGUE = default_catalogue()
PLANT = encode_identity("plant", "test")


@pytest.fixture(scope="module")
def params() -> PlantParams:
    return plant_params(load_plant_config(None))


def judge(path_or_key: str, value: object = 1.0, attachment: bytes | None = None, payload: bytes | None = None):
    key = path_or_key if path_or_key.startswith("hil/") else f"hil/bench/write/{path_or_key}"
    body = payload if payload is not None else encode_write_request(value)  # type: ignore[arg-type]
    return judge_write(
        CATALOGUE,
        "bench",
        key,
        body,
        attachment,
        identity=functools.lru_cache(8)(decode_identity),
        read_only=LIVE_READ_ONLY,
    )


# --- write verdicts ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("path", "value", "attachment", "status"),
    [
        ("op/lever", 50.0, None, StatusCode.Good),
        ("op/lever", 50.0, PLANT, StatusCode.BadUserAccessDenied),  # the plant needs none of op/*
        ("field/ship/speed", 3.0, PLANT, StatusCode.Good),
        ("op/nope", 1.0, None, StatusCode.BadNodeIdUnknown),
        ("ctrl/port/engine_signal", 10.0, None, StatusCode.BadNotWritable),
        ("ctrl/port/engine_signal", 10.0, PLANT, StatusCode.BadNotWritable),
        ("diag/ctrl/overruns", 1, PLANT, StatusCode.BadNotWritable),
        ("field/ship/speed", 3.0, None, StatusCode.BadUserAccessDenied),
        ("diag/plant/overruns", 3, None, StatusCode.BadUserAccessDenied),
        ("op/lever", True, None, StatusCode.BadTypeMismatch),
        ("op/lever", "50", None, StatusCode.BadTypeMismatch),
        ("op/mode", 0.5, None, StatusCode.BadTypeMismatch),
        ("op/lever", 100.5, None, StatusCode.BadOutOfRange),
        ("op/mode", 2, None, StatusCode.BadOutOfRange),
        ("op/tuning/delta_rpm", 5.0, None, StatusCode.Good),  # tuned live (module docstring)
        ("op/tuning/delta_rpm", 61.0, None, StatusCode.BadOutOfRange),
        ("op/adaptive", False, None, StatusCode.Good),
    ],
)
def test_a_write_gets_the_status_of_the_spec(path: str, value: object, attachment: bytes | None, status) -> None:
    verdict = judge(path, value, attachment)
    assert verdict.status is status
    assert verdict.accepted is (status is StatusCode.Good)
    assert (verdict.value is None) is (status is not StatusCode.Good)
    assert verdict.message or status is StatusCode.Good


def test_an_accepted_value_comes_in_the_tags_canonical_type() -> None:
    assert judge("op/mode", 1.0).value == 1 and type(judge("op/mode", 1.0).value) is int
    assert type(judge("op/lever", 50).value) is float


@pytest.mark.parametrize(
    ("key", "payload", "attachment", "status"),
    [
        ("hil/bench/write/op/*", b'{"value": 1}', None, StatusCode.BadNodeIdInvalid),
        ("hil/other/write/op/lever", b'{"value": 1}', None, StatusCode.BadNodeIdInvalid),
        ("op/lever", b'{"value": 1', None, StatusCode.BadDecodingError),
        ("op/lever", b'{"val": 1}', None, StatusCode.BadDecodingError),
        ("op/lever", b'{"value": 1}', b'{"role": "captain"}', StatusCode.BadIdentityTokenInvalid),
        ("op/lever", b'{"value": 1e400}', None, StatusCode.BadOutOfRange),
    ],
)
def test_malformed_writes_are_refused_without_raising(key: str, payload: bytes, attachment, status) -> None:
    assert judge(key, payload=payload, attachment=attachment).status is status


def test_an_unknown_tag_is_reported_before_a_bad_payload() -> None:
    assert judge("op/nope", payload=b"not json").status is StatusCode.BadNodeIdUnknown


def test_the_known_key_shortcut_gives_the_same_verdicts() -> None:
    known = {f"hil/bench/write/{p}": p for p in CATALOGUE}
    for path, value, attachment in (("op/lever", 5.0, None), ("field/ship/speed", 1.0, None), ("op/x", 1, None)):
        key = f"hil/bench/write/{path}"
        slow = judge(key, value, attachment)
        fast = judge_write(
            CATALOGUE, "bench", key, encode_write_request(value), attachment, identity=decode_identity, known_keys=known
        )
        assert (fast.status, fast.value, fast.path) == (slow.status, slow.value, slow.path)


WRITE_CASES = [  # one entry a tag: a batch is a JSON object, a repeated key keeps its last entry
    ("op/lever", 50.0),
    ("field/ship/speed", 3.0),
    ("op/nope", 1.0),
    ("ctrl/port/engine_signal", 10.0),
    ("op/mode", True),
    ("op/rudder", 100.5),
    ("field/port/shaft_speed", 1.0),
    ("op/tuning/delta_rpm", 5.0),
]


@pytest.mark.parametrize("attachment", [PLANT, None])
def test_each_entry_of_a_write_batch_gets_the_verdict_of_the_same_single_write(attachment) -> None:
    cases = WRITE_CASES
    batch = encode_write_batch([(path, encode_write_request(value)) for path, value in cases])  # type: ignore[arg-type]
    identity = functools.lru_cache(8)(decode_identity)
    verdicts = judge_batch(CATALOGUE, "hil/bench/writes", batch, attachment, identity=identity, read_only=LIVE_READ_ONLY)
    singles = [judge(path, value, attachment) for path, value in cases]
    assert [(v.path, v.status, v.value) for v in verdicts] == [(v.path, v.status, v.value) for v in singles]
    assert any(v.accepted for v in verdicts) and any(not v.accepted for v in verdicts)


@pytest.mark.parametrize(
    ("payload", "attachment", "status"),
    [
        (b'{"op/lever": {"value": 1}', None, StatusCode.BadDecodingError),
        (b'[{"value": 1}]', None, StatusCode.BadDecodingError),
        (b'{"op/lever": {"val": 1}}', None, StatusCode.BadDecodingError),
        (b'{"op/lever": {"value": 1}}', b'{"role": "captain"}', StatusCode.BadIdentityTokenInvalid),
        (b"{" + b" " * 70_000 + b"}", None, StatusCode.BadEncodingLimitsExceeded),
        (None, None, StatusCode.BadDecodingError),
    ],
)
def test_a_malformed_write_batch_is_refused_whole_with_one_verdict(payload, attachment, status) -> None:
    verdicts = judge_batch(CATALOGUE, "hil/bench/writes", payload, attachment, identity=decode_identity)
    assert [(v.path, v.status, v.accepted) for v in verdicts] == [(None, status, False)]


def test_a_batch_entry_whose_key_is_no_tag_is_unknown_and_the_others_still_count() -> None:
    batch = b'{"op/*": {"value": 1}, "": {"value": 1}, "op/lever": {"value": 20.0}}'
    verdicts = judge_batch(CATALOGUE, "hil/bench/writes", batch, None, identity=decode_identity)
    assert [v.status for v in verdicts] == [StatusCode.BadNodeIdUnknown] * 2 + [StatusCode.Good]
    assert verdicts[-1].value == 20.0


# --- address space -------------------------------------------------------------------------

QUALITY_GOOD = dict.fromkeys(("op", "ctrl", "field", "diag/plant", "diag/ctrl"), StatusCode.Good)


def published(space: AddressSpace, quality=QUALITY_GOOD) -> dict[str, DataValue]:
    return {path: decode(payload) for path, payload in space.publish(quality)}


def test_every_tag_is_published_once_per_cycle_with_its_seq_advancing() -> None:
    space = AddressSpace(CATALOGUE, {"op/lever": 0.0}, 10.0)
    first, second = published(space), published(space)
    assert sorted(first) == sorted(CATALOGUE)
    assert {dv.seq for dv in first.values()} == {1} and {dv.seq for dv in second.values()} == {2}


def test_ctrl_tags_are_published_first_then_the_rest_in_catalogue_order() -> None:
    order = list(published(AddressSpace(CATALOGUE, {}, 10.0)))
    ctrl = [p for p in CATALOGUE if p.startswith("ctrl/")]
    assert order == ctrl + [p for p in CATALOGUE if not p.startswith("ctrl/")]


def test_publishing_one_group_advances_only_its_tags() -> None:
    space = AddressSpace(CATALOGUE, {"op/lever": 0.0}, 10.0)
    ctrl = {path: decode(payload) for path, payload in space.publish(QUALITY_GOOD, groups=("ctrl",))}
    assert set(ctrl) == {p for p in CATALOGUE if p.startswith("ctrl/")}
    rest = published(space)
    assert {dv.seq for p, dv in rest.items() if p.startswith("ctrl/")} == {2}
    assert {dv.seq for p, dv in rest.items() if not p.startswith("ctrl/")} == {1}


def test_a_tag_without_a_value_is_waiting_for_initial_data_whatever_its_group() -> None:
    dv = published(AddressSpace(CATALOGUE, {}, 10.0))["field/port/shaft_speed"]
    assert (dv.value, dv.status) == (None, StatusCode.BadWaitingForInitialData)


def test_an_absent_source_leaves_the_last_value_uncertain() -> None:
    space = AddressSpace(CATALOGUE, {}, 10.0)
    space.set("field/port/shaft_speed", 96.0, source_ts=11.0, server_ts=12.0)
    dv = published(space, {**QUALITY_GOOD, "field": StatusCode.UncertainLastUsableValue})["field/port/shaft_speed"]
    assert (dv.value, dv.status, dv.source_ts, dv.server_ts) == (96.0, StatusCode.UncertainLastUsableValue, 11.0, 12.0)


def test_a_bad_group_quality_nulls_the_value() -> None:
    space = AddressSpace(CATALOGUE, {}, 10.0)
    space.set("ctrl/logic", 1, 11.0, 11.0)
    dv = published(space, {**QUALITY_GOOD, "ctrl": StatusCode.BadWaitingForInitialData})["ctrl/logic"]
    assert dv.value is None


def test_a_non_finite_result_is_published_as_an_internal_error_not_raised() -> None:
    space = AddressSpace(CATALOGUE, {}, 10.0)
    space.set("ctrl/port/engine_signal", math.nan, 11.0, 11.0)
    assert published(space)["ctrl/port/engine_signal"].status is StatusCode.BadInternalError


@pytest.mark.parametrize(
    ("path", "group"),
    [
        ("op/tuning/n_th", "op"),
        ("ctrl/port/logic", "ctrl"),
        ("diag/plant/overruns", "diag/plant"),
        ("diag/ctrl/x", "diag/ctrl"),
    ],
)
def test_tags_fall_in_their_group(path: str, group: str) -> None:
    assert group_of(path) == group


# --- the edge: plant outputs -> field tags -> controller measurements ----------------------


def plant_outputs(params: PlantParams, n_rpm: float = 150.0, pitch: float = 1.2, u: float = 8.0):
    """One compiled step (the plant's own) from a state under way: its output row, and as arrays (B = 1)."""
    state = rest_state(params)._replace(
        nu=(u, 0.3, 0.01), eta=(120.0, -40.0, -0.2), n=(n_rpm / 60.0, n_rpm / 60.0), pitch_ratio=(pitch, pitch - 0.1)
    )
    rows = np.zeros((1, OUT_SIZE))
    plants_step(params.step, ship_list([state]), commands_of(IDLE, 1), ship_list([params]), rows)
    return rows[0], outputs_of(rows)


IDLE = PlantInputs((0.0, 0.0), (0.0, 0.0), 0.0)  # one ship's idle commands, as floats


def test_field_tags_carry_the_plant_outputs_in_engineering_units(params: PlantParams) -> None:
    row, out = plant_outputs(params)
    fields = FieldMap.from_catalogue(CATALOGUE)
    values = dict(zip(fields.paths, fields.values(row)[1], strict=True))
    assert set(values) == {p for p in CATALOGUE if p.startswith("field/")}
    assert_allclose(values["field/port/shaft_speed"], 150.0)
    assert_allclose(values["field/stbd/pitch"], 1.1)
    assert_allclose(values["field/port/engine_torque"], out.engine_torque[0, 0] / 1e3)  # at the flange, kN m
    assert_allclose(values["field/stbd/thrust"], out.thrust[0, 1] / 1e3)
    assert_allclose(values["field/ship/speed"], 8.0 * 3600.0 / 1852.0)
    assert_allclose(values["field/ship/heading"], 360.0 - math.degrees(0.2))  # wrapped into [0, 360)
    assert_allclose(values["field/ship/yaw_rate"], math.degrees(0.01))
    assert_allclose(values["field/ship/distance"], 120.0)  # along the initial heading 0
    assert type(values["field/port/governor_limit"]) is bool


def test_the_controller_reads_back_exactly_what_the_plant_measured(params: PlantParams) -> None:
    """Plant -> field tags (EU) -> ShaftMeasurements (SI): the offline coupling's numbers, both sides."""
    row, out = plant_outputs(params)
    fields = FieldMap.from_catalogue(CATALOGUE)
    values = dict(zip(fields.paths, fields.values(row)[1], strict=True))
    meas = measurements_from_tags(values.get)
    assert meas is not None
    assert_allclose(meas.shaft_speed, out.shaft_speed, rtol=1e-12)
    assert_allclose(meas.pitch, out.pitch_ratio, rtol=1e-12)
    assert_allclose(meas.engine_torque, out.engine_torque, rtol=1e-12)
    assert_allclose(meas.shaft_torque, out.shaft_torque, rtol=1e-12)
    assert_allclose(meas.engine_speed, out.engine_speed, rtol=1e-12)


def test_no_measurements_until_every_measured_tag_has_a_value() -> None:
    values = dict.fromkeys(MEASUREMENT_PATHS, 1.0)
    assert measurements_from_tags(values.get) is not None
    values.pop("field/stbd/engine_speed")
    assert measurements_from_tags(values.get) is None


@settings(max_examples=50, deadline=None)
@given(u=st.floats(-50.0, 50.0), n=st.floats(-600.0, 600.0))
def test_field_values_never_leave_their_eu_range(params: PlantParams, u: float, n: float) -> None:
    row, _ = plant_outputs(params, n_rpm=n, u=u)
    fields = FieldMap.from_catalogue(CATALOGUE)
    for path, value in zip(fields.paths, fields.values(row)[1], strict=True):
        low, high = CATALOGUE[path].eu_range or (-math.inf, math.inf)
        if not isinstance(value, bool):
            assert low <= value <= high, path


def test_commands_in_percent_become_the_plants_fractions_without_changing_the_inputs() -> None:
    inputs = idle_inputs()
    now = 1.0e9
    signal = DataValue(value=40.0, status=StatusCode.Good, source_ts=now, server_ts=now, seq=1)
    valve = DataValue(value=-50.0, status=StatusCode.Good, source_ts=now, server_ts=now, seq=1)
    helm = DataValue(value=10.0, status=StatusCode.Good, source_ts=now, server_ts=now, seq=1)
    new = apply_command(apply_command(inputs, "ctrl/stbd/engine_signal", signal), "ctrl/port/pitch_command", valve)
    new = apply_command(new, "op/rudder", helm)
    assert_allclose(new.engine_signal, [[0.0, 0.4]])
    assert_allclose(new.pitch_command, [[-0.5, 0.0]])
    assert_allclose(new.rudder_order, [math.radians(10.0)])
    assert_allclose(inputs.engine_signal, 0.0) and np.all(inputs.pitch_command == 0.0)


def test_a_bad_or_foreign_command_is_ignored_and_the_last_one_held() -> None:
    inputs = apply_command(
        idle_inputs(),
        "ctrl/port/engine_signal",
        DataValue(value=30.0, status=StatusCode.Good, source_ts=1.0, server_ts=1.0, seq=1),
    )
    waiting = DataValue(value=None, status=StatusCode.BadWaitingForInitialData, source_ts=1.0, server_ts=1.0, seq=2)
    logic = DataValue(value=1, status=StatusCode.Good, source_ts=1.0, server_ts=1.0, seq=2)
    assert apply_command(inputs, "ctrl/port/engine_signal", waiting) is inputs
    assert apply_command(inputs, "ctrl/port/logic", logic) is inputs


def test_the_ctrl_tags_of_a_cycle_are_in_engineering_units_and_in_range() -> None:
    task = ControlTask(load_automation(None))
    values = dict.fromkeys(MEASUREMENT_PATHS, 0.0) | {"field/port/shaft_speed": 90.0, "field/stbd/shaft_speed": 90.0}
    meas = measurements_from_tags(values.get)
    assert meas is not None
    ctrl = dict(task.step(100.0, 0, meas))
    assert set(ctrl) == {p for p in CATALOGUE if p.startswith("ctrl/")}
    for path, value in ctrl.items():
        low, high = CATALOGUE[path].eu_range or (-math.inf, math.inf)
        assert low <= value <= high, path
        assert type(value) in (int, float), path
    assert ctrl["ctrl/logic"] == max(ctrl["ctrl/port/logic"], ctrl["ctrl/stbd/logic"])


# --- the plant's start state -----------------------------------------------------------------


def test_the_plant_starts_at_rest_at_idle_and_stays_there_without_commands(params: PlantParams) -> None:
    states, ships = ship_list([rest_state(params)]), ship_list([params])
    rows, idle = np.zeros((1, OUT_SIZE)), commands_of(IDLE, 1)
    idle_rpm = params.prime_mover.governor.idle_speed / params.shaftline.gear_ratio * 60.0
    for _ in range(500):  # 5 s
        plants_step(params.step, states, idle, ships, rows)
    out = outputs_of(rows)
    assert_allclose(np.array(out.shaft_speed) * 60.0, idle_rpm, rtol=1e-3)
    assert abs(out.nu[0, 0]) < 1e-3  # m/s: zero thrust, the ship does not move
    assert_allclose(out.thrust, 0.0, atol=50.0)  # N, against ~500 kN at full power


# --- the command line's pieces -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "path", "value"),
    [
        ("50", "op/lever", 50),
        ("-12.5", "op/lever", -12.5),
        ("true", "op/adaptive", True),
        ("manoeuvring", "op/mode", 1),
        ('"x"', "op/lever", "x"),
        ("abc", "op/lever", "abc"),
    ],
)
def test_command_line_values_parse_as_json_or_enumeration_names(text: str, path: str, value: object) -> None:
    parsed = parse_value(text, CATALOGUE.get(path))
    assert parsed == value and type(parsed) is type(value)


def test_the_browse_table_has_one_row_per_tag_with_type_access_unit_and_range() -> None:
    lines = format_table(CATALOGUE.match("op/*")).splitlines()
    assert lines[0].split() == ["PATH", "TYPE", "ACCESS", "UNIT", "RANGE"]
    assert len(lines) == 1 + 4
    assert lines[1].split() == ["op/lever", "Double", "operator", "%", "-100", "..", "100"]
    assert lines[2].split()[-1] == "cruising|manoeuvring"


def test_a_bad_ship_file_is_a_one_line_user_error(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\nstep = 0.5\n[automation]\ncycle_time_s = -1\n")
    with pytest.raises(UserError) as plant_error:
        load_plant_config(bad)
    with pytest.raises(UserError) as automation_error:
        load_automation(bad)
    for error in (plant_error, automation_error):
        assert "\n" not in str(error.value) and str(bad) in str(error.value)
    with pytest.raises(UserError, match="not found"):
        load_plant_config(tmp_path / "missing.toml")


@pytest.mark.parametrize("path, value, expected", [
    ("ctrl/port/engine_signal", 1e6, 1.0),  # a forged 1e6 % is the full signal, no more
    ("ctrl/port/engine_signal", -50.0, 0.0),
    ("ctrl/stbd/pitch_command", 100.0, 1.0),
    ("ctrl/stbd/pitch_command", -1e9, -1.0),
    ("op/rudder", 90.0, math.radians(35.0)),
])
def test_a_command_beyond_its_tags_range_is_clipped_to_it(path: str, value: float, expected: float) -> None:
    dv = DataValue(value=value, status=StatusCode.Good, source_ts=1.0, server_ts=1.0, seq=1)
    new = apply_command(idle_inputs(), path, dv)
    got = {"engine_signal": new.engine_signal, "pitch_command": new.pitch_command}.get(path.split("/")[-1], new.rudder_order)
    assert np.max(np.abs(got)) == pytest.approx(abs(expected))
