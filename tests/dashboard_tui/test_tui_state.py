"""The panel's model: latest values, writes in flight and the lever reference, events, rates."""

from __future__ import annotations

import logging

from dashboard_tui.alarms import Level
from dashboard_tui.source import Batch, EventSample, PresenceChange, TagSample, WriteOutcome
from dashboard_tui.role_logs import RoleLogLine
from dashboard_tui.state import EVERY_SAMPLE_PATHS, START_SETTLE_MAX_S, START_SETTLE_S, PanelState, RateMeter
from dashboard_tui.trends import CHARTS
from protocol.tag_table import default_catalogue
from protocol.datavalue import DataValue, Scalar
from protocol.status import StatusCode
from runtime.role_log import RoleLine


def sample(path: str, value: Scalar | None, t: float = 100.0, status: StatusCode = StatusCode.Good) -> TagSample:
    """A tag sample received at ``t``."""
    return TagSample(path, DataValue(value=value, status=status, source_ts=t, server_ts=t, seq=0), t)


def test_the_latest_sample_of_each_tag_is_kept_with_its_count() -> None:
    state = PanelState()
    state.apply(Batch(tags=[sample("op/lever", 10.0, 1.0), sample("op/lever", 20.0, 2.0)]), 2.0)
    assert state.values["op/lever"] == 20.0
    assert state.tags["op/lever"].samples == 2 and state.tags["op/lever"].recv_time == 2.0


def test_the_lever_reference_is_the_last_order_in_flight_then_the_servers_value() -> None:
    state = PanelState()
    state.apply(Batch(tags=[sample("op/lever", 0.0)]), 0.0)
    state.request_write("op/lever", 10.0)
    state.request_write("op/lever", 20.0)
    assert state.lever_reference() == 20.0  # two quick presses: the second starts from the first
    state.apply(Batch(writes=[WriteOutcome("op/lever", 10.0, StatusCode.Good, "", 1.0)]), 1.0)
    assert state.lever_reference() == 20.0
    state.apply(Batch(writes=[WriteOutcome("op/lever", 20.0, StatusCode.BadTimeout, "no reply", 2.0)]), 2.0)
    assert state.lever_reference() == 0.0  # nothing in flight: what the server holds
    assert state.events[-1].level is Level.WARNING and "BadTimeout" in state.events[-1].text


def test_without_any_value_the_lever_reference_is_stop() -> None:
    assert PanelState().lever_reference() == 0.0


def test_only_good_samples_of_trended_tags_go_into_the_trends() -> None:
    state = PanelState()
    state.apply(
        Batch(
            tags=[
                sample("field/ship/speed", 12.0, 10.0),
                sample("field/ship/speed", 13.0, 10.1, StatusCode.UncertainLastUsableValue),
            ]
        ),
        10.1,
    )
    assert state.trends.series("field/ship/speed").latest() == 12.0
    assert state.values["field/ship/speed"] == 13.0  # the table still shows the newest


def test_a_server_rejection_of_our_own_write_is_not_shown_twice() -> None:
    state = PanelState()
    ours = EventSample("write_rejected", {"path": "op/lever", "status": "BadOutOfRange"}, "{}", 1.0, own=True)
    theirs = EventSample("write_rejected", {"path": "op/lever", "status": "BadOutOfRange"}, "{}", 1.0)
    state.apply(Batch(events=[ours, theirs]), 1.0)
    assert len(state.events) == 1


def test_presence_changes_are_noted_once_per_change() -> None:
    state = PanelState()
    changes = [
        PresenceChange("plant", True, 1.0),
        PresenceChange("plant", True, 1.1),
        PresenceChange("plant", False, 2.0),
    ]
    state.apply(Batch(presence=changes), 2.0)
    assert [e.text for e in state.events] == ["plant connected", "plant disconnected"]
    assert state.presence == {"plant": False}


def test_enumerations_are_named_from_the_catalogue_once_it_has_arrived() -> None:
    state = PanelState()
    state.apply(Batch(tags=[sample("op/mode", 1), sample("ctrl/logic", 2)]), 0.0)
    assert state.enum_name("op/mode") == "1"  # no catalogue, no fallback: the number
    assert state.logic() == "crash_stop"  # ctrl/logic has the paper's three names as fallback
    state.apply(Batch(catalogue=default_catalogue()), 0.0)
    assert state.enum_name("op/mode") == "manoeuvring"


def test_the_sample_rate_counts_the_samples_left_out_of_a_drain_too() -> None:
    state = PanelState()
    state.apply(Batch(tags=[sample("op/lever", 0.0)], superseded=9), 0.0)
    state.apply(Batch(tags=[sample("op/lever", 0.0)], superseded=9), 1.0)
    assert state.samples_total == 20
    assert state.rate.rate() == 10.0


def test_a_rate_meter_averages_over_its_window() -> None:
    meter = RateMeter(window_s=2.0)
    for t in range(10):
        meter.add(float(t), 5)
    assert meter.rate() == 5.0
    assert RateMeter().rate() == 0.0


def test_every_trended_tag_is_decoded_at_every_sample() -> None:
    trended = {spec.path for chart in CHARTS for spec in chart.series}
    assert trended <= EVERY_SAMPLE_PATHS


def _role_line(role: str, text: str, t: float) -> RoleLogLine:
    return RoleLogLine(role, t, RoleLine(logging.INFO, text, t))


def test_a_start_holds_back_its_own_alarms_says_how_it_goes_and_then_watches_afresh() -> None:
    state = PanelState(starting=("controller", "plant"))
    state.apply_role_lines([_role_line("plant", "compiling the plant's kernels: first run only, about 20 s; cached after", 0.0)])
    state.apply_role_lines([_role_line("plant", "compiling the plant's kernels: 23 functions compiled in 10 s", 10.0)])
    waiting = StatusCode.BadWaitingForInitialData
    state.apply(
        Batch(
            tags=[sample("field/ship/speed", None, 12.0, waiting), sample("field/port/governor_limit", True, 12.0)],
            presence=[PresenceChange("controller", True, 12.0)],
        ),
        12.0,
    )
    assert state.starting and [e for e in state.events if e.level is not Level.INFO] == []
    line = state.start_line(12.0)
    assert "controller up" in line and "plant starting: compiling its kernels (first run only), 12 s, 23 functions" in line
    assert all("functions compiled" not in e.text for e in state.events)  # progress: in the header, not the list

    state.apply(Batch(presence=[PresenceChange("plant", True, 40.0)], tags=[sample("diag/ctrl/plant_alive", True, 40.0)]), 40.0)
    state.apply(Batch(tags=[sample("field/port/governor_limit", False, 41.0)]), 41.0)  # a transient of the first steps
    assert state.starting  # the plant's data flow, not yet for START_SETTLE_S
    state.apply(Batch(), 40.0 + START_SETTLE_S)
    assert not state.starting and state.start_line(42.0) == "" and state.events[-1].text == "controller and plant running"
    assert [e for e in state.events if e.level is not Level.INFO] == []  # nothing of the start's own raised
    state.apply(Batch(tags=[sample("field/ship/speed", None, 43.0, StatusCode.BadNoCommunication)]), 43.0)
    assert state.events[-1].level is Level.ALARM  # from now on, watched


def test_a_plant_that_never_feeds_the_controller_ends_the_start_and_its_alarms_show() -> None:
    state = PanelState(starting=("controller", "plant"))
    up = [PresenceChange("controller", True, 1.0), PresenceChange("plant", True, 1.0)]
    state.apply(Batch(presence=up, tags=[sample("diag/ctrl/plant_alive", False, 1.0)]), 1.0)
    state.apply(Batch(tags=[sample("field/ship/speed", None, 2.0, StatusCode.BadWaitingForInitialData)]), 1.0 + START_SETTLE_MAX_S)
    assert not state.starting
    state.apply(Batch(tags=[sample("field/ship/speed", None, 12.0, StatusCode.BadWaitingForInitialData)]), 12.0)
    assert any(e.level is Level.ALARM and "BadWaitingForInitialData" in e.text for e in state.events)


def test_a_panel_started_on_its_own_holds_nothing_back() -> None:
    state = PanelState()
    state.apply(Batch(tags=[sample("field/ship/speed", None, 1.0, StatusCode.BadWaitingForInitialData)]), 1.0)
    assert not state.starting and state.events[-1].level is Level.ALARM
