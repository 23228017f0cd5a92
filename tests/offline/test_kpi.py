"""Engine trips as the KPIs report them: which side, when, and the speed that tripped it."""

from __future__ import annotations

import numpy as np
import pytest

from offline.kpi import EngineTrip, crash_stop_load_window, engine_trips

RATED = 19.0  # rev/s at the engine


def _record(trip_at: dict[int, int], n: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = 10.0 + 0.5 * np.arange(n)  # a record that starts at 10 s
    tripped = np.zeros((n, 2))
    speed = np.full((n, 2), RATED)
    for side, k in trip_at.items():
        tripped[k:, side] = 1.0
        speed[k - 1, side] = 1.16 * RATED  # the overspeed just before the latch
        speed[k:, side] = 0.5 * RATED  # then the engine coasts down
    return t, tripped, speed


def test_engine_trips_names_each_side_in_the_order_they_tripped_with_the_peak_speed():
    t, tripped, speed = _record({1: 3, 0: 6})
    assert engine_trips(t, tripped, speed, RATED) == (
        EngineTrip("starboard", 1.5, "overspeed", pytest.approx(116.0)),
        EngineTrip("port", 3.0, "overspeed", pytest.approx(116.0)),
    )


def test_engine_trips_is_empty_without_a_trip_or_with_a_latch_set_before_the_record():
    t, tripped, speed = _record({})
    assert engine_trips(t, tripped, speed, RATED) == ()
    tripped[:, 0] = 1.0  # latched from the first sample: not a trip of this run
    assert engine_trips(t, tripped, speed, RATED) == ()


def test_engine_trip_text_says_side_time_cause_and_speed():
    assert EngineTrip("port", 18.3, "overspeed", 115.04).text() == (
        "port engine tripped at 18.3 s: overspeed, 115 % of rated speed"
    )


def test_crash_stop_load_window_ends_at_rest_and_says_when_the_peaks_occur():
    t = np.arange(0.0, 10.0, 1.0) + 5.0
    u = np.array([5.0, 4.0, 3.0, 2.0, 1.0, 0.5, -0.1, -0.5, -1.0, -1.5])  # at rest in sample 6
    thrust = np.zeros((10, 2))
    thrust[3] = [-4e5, -3e5]  # the astern peak inside the window
    thrust[8] = [-9e5, -9e5]  # larger, but after rest: not a load of the stop
    torque = np.zeros((10, 2))
    torque[5, 1] = 5e4
    assert crash_stop_load_window(t, u, torque, thrust) == {
        "load_window_s": 6.0, "peak_thrust_at_s": 3.0, "peak_engine_torque_at_s": 5.0,
    }
