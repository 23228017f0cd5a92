"""The communication watchdog: quality over time and the alarm changes, stepped with injected times."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.status import StatusCode
from runtime.watchdog import Watchdog, WatchdogChange, alarm_event


def test_no_data_yet_waits_without_an_alarm() -> None:
    dog = Watchdog(0.5, 3.0)
    assert dog.step(10.0, present=True, last_data=None) is None
    assert dog.status is StatusCode.BadWaitingForInitialData and not dog.alarm


def test_stale_data_raise_the_alarm_once_then_go_bad_and_fresh_data_clear_it() -> None:
    dog = Watchdog(0.5, 3.0)
    assert dog.step(0.1, True, 0.0) is None and dog.status is StatusCode.Good
    assert dog.step(0.6, True, 0.0) == WatchdogChange(True, StatusCode.UncertainLastUsableValue)
    assert dog.step(2.9, True, 0.0) is None and dog.status is StatusCode.UncertainLastUsableValue
    assert dog.step(3.1, True, 0.0) is None and dog.status is StatusCode.BadNoCommunication
    assert dog.step(3.2, True, 3.15) == WatchdogChange(False, StatusCode.Good)
    assert not dog.alarm


def test_a_partner_whose_token_goes_is_lost_at_once_even_with_recent_data() -> None:
    dog = Watchdog(0.5, 3.0)
    dog.step(1.0, True, 0.99)
    assert dog.step(1.01, False, 0.99) == WatchdogChange(True, StatusCode.UncertainLastUsableValue)


@pytest.mark.parametrize(("stale", "lost"), [(0.0, 1.0), (2.0, 1.0), (-1.0, 3.0)])
def test_timeouts_that_cannot_order_are_refused(stale: float, lost: float) -> None:
    with pytest.raises(ValueError, match="stale_after_s"):
        Watchdog(stale, lost)


@given(st.lists(st.tuples(st.floats(0.0, 0.2), st.booleans(), st.booleans()), max_size=60))
def test_alarm_changes_alternate_and_the_alarm_stands_exactly_while_data_are_not_good(steps) -> None:
    dog, now, last, changes = Watchdog(0.5, 3.0), 0.0, None, []
    for dt, present, arrives in steps:
        now += dt
        last = now if arrives else last
        change = dog.step(now, present, last)
        if change is not None:
            changes.append(change.active)
        assert dog.alarm == (last is not None and dog.status is not StatusCode.Good) or (last is None and not dog.alarm)
    assert all(a != b for a, b in zip(changes, changes[1:]))
    assert not changes or changes[0] is True


def test_the_alarm_event_is_the_documented_json() -> None:
    event = json.loads(alarm_event("plant_lost", WatchdogChange(True, StatusCode.BadNoCommunication), "lost", 5.0))
    assert event == {
        "kind": "alarm",
        "alarm": "plant_lost",
        "active": True,
        "status": "BadNoCommunication",
        "message": "lost",
        "time": 5.0,
    }
