"""Alarms and events from tag transitions, server events and liveliness; the annunciator tiles."""

from __future__ import annotations

import pytest

from dashboard_tui.alarms import (
    HANDOVER_REPORT_INTERVAL_S,
    OVERRUN_REPORT_INTERVAL_S,
    WATCHED_PATHS,
    AlarmWatcher,
    Level,
    annunciators,
    event_from_presence,
    event_from_server,
)
from protocol.tag_table import default_catalogue
from protocol.datavalue import DataValue, Scalar
from protocol.status import StatusCode


def dv(value: Scalar | None, status: StatusCode = StatusCode.Good, seq: int = 0) -> DataValue:
    """A DataValue at a fixed time."""
    return DataValue(value=value, status=status, source_ts=1.0, server_ts=1.0, seq=seq)


def feed(watcher: AlarmWatcher, path: str, values: list[Scalar | None], t0: float = 0.0, dt: float = 0.05):
    """Every event raised by ``values`` of ``path``, one sample every ``dt`` seconds."""
    events = []
    for i, value in enumerate(values):
        events += watcher.observe(path, dv(value), t0 + i * dt)
    return events


def test_an_overspeed_trip_is_one_alarm_while_it_lasts_and_its_reset_is_noted() -> None:
    events = feed(AlarmWatcher(), "field/port/overspeed_trip", [False, True, True, True, False])
    assert [(e.level, e.source) for e in events] == [
        (Level.ALARM, "field/port/overspeed_trip"),
        (Level.INFO, "field/port/overspeed_trip"),
    ]
    assert "port" in events[0].text and "overspeed" in events[0].text


def test_a_governor_already_on_its_limit_when_first_seen_is_announced() -> None:
    events = feed(AlarmWatcher(), "field/stbd/governor_limit", [True])
    assert [e.level for e in events] == [Level.WARNING]


def test_the_torque_protections_winning_the_min_select_is_a_warning_rate_limited_per_shaftline() -> None:
    watcher = AlarmWatcher()
    flapping = [0, 2, 0, 2, 0, 2]  # S1 / S3 handing over every 50 ms
    events = feed(watcher, "ctrl/port/selected_pid", flapping)
    assert [(e.level, "S3" in e.text) for e in events] == [(Level.WARNING, True)]
    later = feed(watcher, "ctrl/port/selected_pid", [0], t0=HANDOVER_REPORT_INTERVAL_S + 1.0)
    assert [(e.level, "S1" in e.text) for e in later] == [(Level.INFO, True)]


def test_pitch_reduction_acting_and_ending_are_reported() -> None:
    events = feed(AlarmWatcher(), "ctrl/stbd/pitch_reduction", [0.0, 0.0005, 0.02, 0.05, 0.0])
    assert [e.level for e in events] == [Level.WARNING, Level.INFO]


def test_losing_the_plants_data_is_an_alarm_and_getting_it_back_is_noted() -> None:
    events = feed(AlarmWatcher(), "diag/ctrl/plant_alive", [True, False, False, True])
    assert [e.level for e in events] == [Level.ALARM, Level.INFO]


def test_overruns_at_start_are_a_baseline_and_new_ones_are_reported_at_most_every_interval() -> None:
    watcher = AlarmWatcher()
    assert feed(watcher, "diag/plant/overruns", [120]) == []
    first = feed(watcher, "diag/plant/overruns", [121, 125], t0=1.0)
    assert [e.text for e in first] == ["plant: 1 new overruns (121 in all)"]
    later = feed(watcher, "diag/plant/overruns", [130], t0=1.0 + OVERRUN_REPORT_INTERVAL_S)
    assert [e.text for e in later] == ["plant: 9 new overruns (130 in all)"]


def test_a_change_of_logic_is_noted_by_name() -> None:
    events = feed(AlarmWatcher(), "ctrl/logic", [0, 0, 1, 1, 2])
    assert [e.text for e in events] == ["logic standard -> slam_start", "logic slam_start -> crash_stop"]


def test_a_group_turning_uncertain_then_bad_then_good_is_reported_once_per_change() -> None:
    watcher = AlarmWatcher()
    levels = []
    for path, status in [
        ("field/ship/speed", StatusCode.Good),
        ("field/ship/x", StatusCode.Good),
        ("field/ship/speed", StatusCode.UncertainLastUsableValue),
        ("field/ship/x", StatusCode.UncertainLastUsableValue),  # the group was uncertain already
        ("field/ship/x", StatusCode.BadWaitingForInitialData),
        ("field/ship/x", StatusCode.Good),  # speed is still uncertain
        ("field/ship/speed", StatusCode.Good),
    ]:
        value = None if status.name.startswith("Bad") else 1.0
        levels += [e.level for e in watcher.observe(path, dv(value, status), 0.0)]
    assert levels == [Level.WARNING, Level.ALARM, Level.WARNING, Level.INFO]


def test_every_watched_tag_is_in_the_catalogue() -> None:
    catalogue = default_catalogue()
    assert WATCHED_PATHS <= set(catalogue)


def test_a_rejected_write_event_names_the_tag_the_status_and_the_writer() -> None:
    payload = {
        "kind": "write_rejected",
        "path": "op/tuning/delta_rpm",
        "status": "BadOutOfRange",
        "message": "99 is outside the range of op/tuning/delta_rpm",
        "writer": "operator",
        "client": "x",
        "time": 5.0,
    }
    event = event_from_server("write_rejected", payload, "", 6.0)
    assert event.level is Level.WARNING
    assert all(word in event.text for word in ("op/tuning/delta_rpm", "BadOutOfRange", "operator"))


@pytest.mark.parametrize(
    ("status", "level"),
    [
        ("BadTimeout", Level.ALARM),
        ("UncertainLastUsableValue", Level.WARNING),
        ("Good", Level.INFO),
        (None, Level.INFO),
    ],
)
def test_another_event_takes_the_level_of_its_status(status: str | None, level: Level) -> None:
    payload = {"kind": "watchdog", "message": "plant lost"} | ({"status": status} if status else {})
    assert event_from_server("watchdog", payload, "", 0.0).level is level


def test_an_event_that_is_not_a_json_object_is_shown_as_text() -> None:
    event = event_from_server("odd", None, "not json", 0.0)
    assert event.text == "not json" and event.level is Level.WARNING


@pytest.mark.parametrize(
    ("role", "level"), [("plant", Level.ALARM), ("controller", Level.ALARM), ("logger", Level.INFO)]
)
def test_losing_the_controller_or_the_plant_is_an_alarm(role: str, level: Level) -> None:
    assert event_from_presence(role, False, 0.0).level is level
    assert event_from_presence(role, True, 0.0).level is Level.INFO


def test_the_annunciators_light_for_the_conditions_in_force() -> None:
    values: dict[str, Scalar | None] = {
        "field/port/overspeed_trip": True,
        "field/stbd/overspeed_trip": False,
        "field/stbd/governor_limit": True,
        "ctrl/port/selected_pid": 1,
        "ctrl/stbd/pitch_reduction": 0.1,
        "diag/ctrl/plant_alive": True,
    }
    tiles = {t.label: t for t in annunciators(values, {"plant": True, "controller": True}, 3)}
    lit = {label for label, tile in tiles.items() if tile.active}
    assert lit == {"PORT OVERSPEED", "STBD GOV LIMIT", "PORT Q PROT", "STBD PITCH RED", "LOG DROPS"}
    assert tiles["PORT Q PROT"].detail == "S2"
    assert tiles["LOG DROPS"].detail == "3"


def test_without_a_controller_or_plant_their_tiles_are_lit() -> None:
    lit = {t.label for t in annunciators({}, {}) if t.active}
    assert lit == {"PLANT DATA", "CONTROLLER"}
