"""The fault injector at the plant's field I/O, stepped with injected times (no zenoh, no clock)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from client_plant.faults import FaultInjector, FieldWrite
from protocol.faults import Fault, FaultRequest
from protocol.status import StatusCode

PATHS = ("field/port/shaft_speed", "field/stbd/shaft_speed", "field/ship/speed", "field/port/governor_limit")
VALUES = [100.0, 101.0, 12.0, False]


def _set(injector: FaultInjector, fault: Fault, values: list = VALUES) -> StatusCode:
    return injector.request(FaultRequest(action="set", fault=fault), values).status


def _values(batches: list[list[FieldWrite]]) -> dict[str, object]:
    (batch,) = batches
    return {PATHS[w.index]: (w.value, w.status) for w in batch}


def test_without_faults_every_value_goes_out_unchanged_and_good() -> None:
    out = _values(FaultInjector(PATHS).outputs(0.0, VALUES))
    assert out == {p: (v, None) for p, v in zip(PATHS, VALUES)}


def test_a_frozen_tag_keeps_the_value_it_had_when_frozen_until_cleared() -> None:
    injector = FaultInjector(PATHS)
    assert _set(injector, Fault(kind="freeze", target="field/port/shaft_speed")) is StatusCode.Good
    assert _values(injector.outputs(0.0, [150.0, 151.0, 13.0, False]))["field/port/shaft_speed"] == (100.0, None)
    injector.request(FaultRequest(action="clear", kind="freeze"), VALUES)
    assert _values(injector.outputs(0.1, [150.0, 151.0, 13.0, False]))["field/port/shaft_speed"] == (150.0, None)


def test_a_bias_adds_its_amount_and_a_bad_tag_goes_out_with_no_value_and_bad_sensor_failure() -> None:
    injector = FaultInjector(PATHS)
    _set(injector, Fault(kind="bias", target="field/stbd/shaft_speed", amount=-20.0))
    _set(injector, Fault(kind="bad", target="field/ship/speed"))
    out = _values(injector.outputs(0.0, VALUES))
    assert out["field/stbd/shaft_speed"] == (81.0, None)
    assert out["field/ship/speed"] == (None, StatusCode.BadSensorFailure)
    assert out["field/port/shaft_speed"] == (100.0, None)


def test_a_cut_side_writes_none_of_its_tags_and_takes_none_of_its_commands() -> None:
    injector = FaultInjector(PATHS)
    _set(injector, Fault(kind="cut", target="port"))
    assert set(_values(injector.outputs(0.0, VALUES))) == {"field/stbd/shaft_speed", "field/ship/speed"}
    assert injector.commands(0.0, "ctrl/port/engine_signal", "a") == []
    assert injector.commands(0.0, "ctrl/stbd/engine_signal", "b") == [("ctrl/stbd/engine_signal", "b")]
    assert injector.commands(0.0, "ctrl/logic", "c") == [("ctrl/logic", "c")]


def test_a_delay_holds_writes_and_commands_for_its_time_and_keeps_their_order() -> None:
    injector = FaultInjector(PATHS)
    _set(injector, Fault(kind="delay", amount=200.0))
    assert injector.outputs(0.0, VALUES) == []
    assert injector.outputs(0.1, [1.0, 2.0, 3.0, True]) == []
    (first,) = injector.outputs(0.25, VALUES)  # the batch of t = 0 is due at 0.2
    (second,) = injector.outputs(0.31, VALUES)  # the batch of t = 0.1 at 0.3
    assert [w.value for w in first] == VALUES and second[0].value == 1.0
    assert injector.commands(0.0, "ctrl/port/pitch_command", 1) == []
    assert injector.due_commands(0.19) == [] and injector.due_commands(0.2) == [("ctrl/port/pitch_command", 1)]


@pytest.mark.parametrize(
    ("fault", "status"),
    [
        (Fault(kind="bias", target="field/port/governor_limit", amount=1.0), StatusCode.BadTypeMismatch),
        (Fault(kind="freeze", target="field/port/nothing"), StatusCode.BadNodeIdUnknown),
    ],
)
def test_a_fault_the_plant_cannot_set_is_refused_and_changes_nothing(fault: Fault, status: StatusCode) -> None:
    injector = FaultInjector(PATHS)
    assert _set(injector, fault) is status
    assert injector.active == () and _values(injector.outputs(0.0, VALUES)) == {p: (v, None) for p, v in zip(PATHS, VALUES)}


def test_clear_takes_only_the_matching_faults_and_says_how_many() -> None:
    injector = FaultInjector(PATHS)
    _set(injector, Fault(kind="bad", target="field/ship/speed"))
    _set(injector, Fault(kind="bad", target="field/port/shaft_speed"))
    reply = injector.request(FaultRequest(action="clear", kind="bad", target="field/ship/speed"), VALUES)
    assert reply.message.startswith("cleared 1") and [f.target for f in reply.active] == ["field/port/shaft_speed"]


@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=30), st.floats(1.0, 500.0))
def test_delayed_batches_come_out_whole_in_order_and_no_earlier_than_the_delay(gaps: list[float], delay_ms: float) -> None:
    injector = FaultInjector(PATHS)
    _set(injector, Fault(kind="delay", amount=delay_ms))
    now, sent, got = 0.0, [], []
    for i, gap in enumerate(gaps):
        now += gap
        sent.append(now)
        for batch in injector.outputs(now, [float(i), 0.0, 0.0, False]):
            index = int(batch[0].value)  # type: ignore[arg-type]
            assert now >= sent[index] + delay_ms / 1000.0 - 1e-9
            got.append(index)
    assert got == list(range(len(got)))
