"""Behaviour of the slam-start and crash-stop logics, each alone: triggers, freezing, hand-back."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from server_controller.adaptive import (
    LOGIC_CRASH_STOP,
    LOGIC_NAMES,
    LOGIC_SLAM_START,
    LOGIC_STANDARD,
    CrashStopParams,
    LeverTriggerParams,
    SlamStartParams,
    crash_stop_reset,
    crash_stop_resume,
    crash_stop_step,
    lever_trigger_reset,
    lever_trigger_step,
    logic_names,
    slam_start_reset,
    slam_start_resume,
    slam_start_step,
)
from server_controller.blocks import IncrementalPIDParams
from support import Stepped

DT = 0.05
PHI_0 = -0.07
PHI_DESIGN = 1.4
PHI_ASTERN = -0.9
N_MAX = 200.0 / 60.0  # rev/s
DELTA_N = 10.0 / 60.0  # delta_rpm = 10 rpm
RAMP = 1.0 / 60.0  # n_bar slope, 1 rpm/s
KI_SLAM = 0.5
N_TH = 140.0 / 60.0  # n_th = 140 rpm
KI_CRASH = 0.3


def trigger(direction: float, threshold: float, window: float = 0.0, start: float = 0.0) -> Stepped:
    """A lever trigger whose lever history starts at ``start`` (%)."""
    return Stepped(lever_trigger_step, lever_trigger_reset(start), LeverTriggerParams(direction, threshold, window))


def fires(trig: Stepped, levers: list[float]) -> list[bool]:
    return [bool(trig(DT, lever)) for lever in levers]


def slam_start(window: float = 0.0, kp: float = 0.0, start: float = 0.0) -> Stepped:
    prm = SlamStartParams(
        trigger=LeverTriggerParams(1.0, 70.0, window),
        zero_thrust_pitch=PHI_0,
        delta_speed=DELTA_N,
        ramp_rate=RAMP,
        pid=IncrementalPIDParams(kp, KI_SLAM, 0.0, 1.0),
    )
    return Stepped(slam_start_step, slam_start_reset(start), prm)


def crash_stop(window: float = 0.0, start: float = 100.0, idle_band: float = 0.0) -> Stepped:
    prm = CrashStopParams(
        trigger=LeverTriggerParams(-1.0, 20.0, window),
        zero_thrust_pitch=PHI_0,
        threshold_speed=N_TH,
        pid=IncrementalPIDParams(0.0, KI_CRASH, 0.0, -1.0),
        idle_band=idle_band,
    )
    return Stepped(crash_stop_step, crash_stop_reset(start), prm)


def slam_step(
    ss: Stepped, lever: float = 100.0, n: float = 0.0, pitch: float = 0.0, n_sp: float = 110.0 / 60.0, enabled: bool = True
):
    """One cycle; by default the shaft is far below its ramp, so the pitch is frozen."""
    return ss(DT, lever, n, pitch, n_sp, N_MAX, PHI_DESIGN, enabled)


def crash_step(
    cs: Stepped, lever: float = -100.0, n: float = 3.0, pitch: float = 1.0, phi_sp: float = 1.4, settled: bool = False,
    enabled: bool = True,
):
    """One cycle; by default the shaft is above n_th, so the pitch is frozen and the engine idles."""
    return cs(DT, lever, n, pitch, phi_sp, PHI_ASTERN, settled, enabled)


# ------------------------------------------------------------------------- triggers


@pytest.mark.parametrize("start, expected", [(69.99, True), (70.0, False), (-100.0, True), (0.0, True), (85.0, False)])
def test_slam_start_triggers_only_from_strictly_below_70_percent(start, expected):
    assert fires(trigger(1.0, 70.0, start=start), [100.0]) == [expected]


@pytest.mark.parametrize("start, expected", [(20.01, True), (20.0, False), (100.0, True), (0.0, False), (-50.0, False)])
def test_crash_stop_triggers_only_from_strictly_above_20_percent(start, expected):
    assert fires(trigger(-1.0, 20.0, start=start), [-100.0]) == [expected]


@pytest.mark.parametrize("direction, threshold, start, stop", [(1.0, 70.0, 0.0, 99.99), (-1.0, 20.0, 90.0, -99.99)])
def test_trigger_needs_the_lever_at_the_end_stop(direction, threshold, start, stop):
    assert fires(trigger(direction, threshold, start=start), [stop, stop]) == [False, False]


def test_trigger_fires_once_on_arrival_and_not_while_the_lever_is_held():
    trig = trigger(1.0, 70.0)
    assert fires(trig, [0.0, 100.0, 100.0, 100.0]) == [False, True, False, False]


def test_trigger_window_defines_suddenly():
    through_80 = [60.0, 80.0, 100.0]  # the last sample below 70 % is two cycles before arrival
    assert fires(trigger(1.0, 70.0, window=0.0), through_80) == [False, False, False]
    assert fires(trigger(1.0, 70.0, window=2 * DT), through_80) == [False, False, True]
    slow = [60.0] + [75.0] * 40 + [100.0]  # 2 s above the threshold before arriving
    assert fires(trigger(1.0, 70.0, window=1.0), slow)[-1] is False


def test_logic_codes_have_names():
    assert [LOGIC_NAMES[c] for c in (LOGIC_STANDARD, LOGIC_SLAM_START, LOGIC_CRASH_STOP)] == [
        "standard",
        "slam_start",
        "crash_stop",
    ]
    assert_array_equal(
        logic_names(np.array([[0, 2], [1, 0]])), [["standard", "crash_stop"], ["slam_start", "standard"]]
    )
    assert LOGIC_NAMES[LOGIC_CRASH_STOP] == "crash_stop"


# ------------------------------------------------------------------------ slam start


def test_slam_start_follows_the_combinator_while_astern_then_takes_over_at_phi_0():
    ss = slam_start(start=-100.0)
    first = slam_step(ss, pitch=-0.5)
    assert first.triggered and first.active and first.phase == 1
    assert slam_step(ss, pitch=PHI_0 - 1e-9).phase == 1
    out = slam_step(ss, pitch=PHI_0, n_sp=1.9)  # phi >= phi_0: the adaptive pitch law
    assert out.phase == 2
    assert_allclose(out.n_bar, 1.9 + RAMP * DT)  # the ramp starts at the setpoint in force
    assert_allclose(out.pitch_setpoint, PHI_0)  # from the pitch at that moment


def test_slam_start_freezes_the_pitch_while_the_speed_is_beyond_its_tolerance():
    ss = slam_start()
    out = slam_step(ss, pitch=0.3)
    for _ in range(100):
        # n_bar - n - delta_rpm > 0: the shaft lags its ramp by more than the tolerance.
        frozen = slam_step(ss, n=out.n_bar - DELTA_N - 0.05, pitch=0.3)
        assert frozen.pitch_setpoint == 0.3 and frozen.error == 0.0
    assert_allclose(frozen.n_bar, 110.0 / 60.0 + 101 * RAMP * DT)


def test_slam_start_freezes_the_pitch_exactly_at_the_boundary_of_eq_8():
    ss = slam_start()
    slam_step(ss, pitch=0.3)
    n_bar_next = slam_step(ss, n=0.0, pitch=0.3, n_sp=0.0)  # probe the next n_bar
    ss = slam_start()
    first = slam_step(ss, pitch=0.3)
    out = slam_step(ss, n=first.n_bar + RAMP * DT - DELTA_N, pitch=0.3)
    assert out.pitch_setpoint == 0.3
    assert n_bar_next.n_bar == pytest.approx(out.n_bar)


def test_slam_start_grows_the_pitch_by_the_integral_of_the_speed_tolerance_error():
    ss = slam_start()
    out = slam_step(ss, pitch=0.3)
    margins = np.linspace(0.01, 0.1, 50)  # n - (n_bar - delta_rpm) > 0: within tolerance
    n_bar = out.n_bar
    for margin in margins:
        n_bar = n_bar + RAMP * DT
        out = slam_step(ss, n=n_bar - DELTA_N + margin, pitch=0.3)
    assert_allclose(out.pitch_setpoint, 0.3 + KI_SLAM * DT * margins.sum(), rtol=1e-9)


def test_slam_start_pitch_never_goes_back_when_the_error_returns_to_zero():
    ss = slam_start(kp=2.0)
    out = slam_step(ss, pitch=0.3)
    rising = slam_step(ss, n=out.n_bar + 0.1, pitch=0.3)
    held = slam_step(ss, n=0.0, pitch=0.3)
    assert rising.pitch_setpoint > 0.3
    assert held.pitch_setpoint == rising.pitch_setpoint


def test_slam_start_caps_the_pitch_at_design_and_hands_back_when_complete():
    ss = slam_start()
    outs = [slam_step(ss, n=N_MAX + 1.0, pitch=0.3) for _ in range(round(200.0 / DT))]
    setpoints = np.array([o.pitch_setpoint for o in outs])
    assert setpoints.max() == PHI_DESIGN
    done = [o.handed_back for o in outs].index(True)
    assert outs[done - 1].n_bar == N_MAX and outs[done - 1].pitch_setpoint == PHI_DESIGN
    assert outs[done].released and not outs[done].active
    # n_bar from 110 to 200 rpm at 1 rpm/s: 90 s.
    assert done * DT == pytest.approx(90.0, abs=2 * DT)
    assert not any(o.active for o in outs[done:])


def test_slam_start_hands_back_at_once_when_the_lever_leaves_full_ahead():
    ss = slam_start()
    slam_step(ss, pitch=0.3)
    out = slam_step(ss, lever=99.0, pitch=0.3)
    assert out.handed_back and out.released and not out.active and out.phase == 0


def test_slam_start_does_nothing_when_the_adaptive_logics_are_disabled():
    ss = slam_start()
    out = slam_step(ss, n=1.8, pitch=0.3, n_sp=1.8, enabled=False)
    assert not out.triggered and not out.active


# ------------------------------------------------------------------------ crash stop


def test_crash_stop_starts_from_the_pitch_in_force_and_idles_the_engine_above_n_th():
    cs = crash_stop()
    out = crash_step(cs, n=N_TH + 0.5, phi_sp=1.37)
    assert out.triggered and out.active and out.phase == 1
    assert out.idle
    assert out.pitch_setpoint == 1.37


def test_crash_stop_freezes_the_pitch_while_the_shaft_is_above_the_threshold():
    cs = crash_stop()
    crash_step(cs, n=3.3)
    for n in np.linspace(3.3, N_TH + 1e-6, 100):
        out = crash_step(cs, n=n)
        assert out.pitch_setpoint == 1.4 and out.idle


def test_crash_stop_decreases_the_pitch_by_the_integral_below_the_threshold_and_lets_the_governor_run():
    cs = crash_stop()
    crash_step(cs, n=3.3)
    below = np.linspace(0.01, 0.3, 40)
    for margin in below:
        out = crash_step(cs, n=N_TH - margin)
        assert not out.idle
    assert_allclose(out.pitch_setpoint, 1.4 - KI_CRASH * DT * below.sum(), rtol=1e-9)
    at = crash_step(cs, n=N_TH)  # n = n_th: neither idle nor pitch change
    assert not at.idle and at.pitch_setpoint == out.pitch_setpoint


BAND = 5.0 / 60.0  # an idle band of 5 rpm


def test_crash_stop_idle_switch_with_a_band_releases_only_below_n_th_minus_the_band():
    cs = crash_stop(idle_band=BAND)
    assert crash_step(cs, n=N_TH + 0.1).idle  # the trigger's cycle, above n_th
    for n in np.linspace(N_TH, N_TH - BAND, 50):  # down through the band: still idling
        assert crash_step(cs, n=n).idle
    assert not crash_step(cs, n=N_TH - BAND - 1e-6).idle
    assert not crash_step(cs, n=N_TH - 1e-6).idle  # back up within the band: regulating
    assert not crash_step(cs, n=N_TH).idle
    assert crash_step(cs, n=N_TH + 1e-6).idle  # over n_th again: idling


def test_crash_stop_idle_band_leaves_the_pitch_law_as_the_paper_has_it():
    banded, bare = crash_stop(idle_band=BAND), crash_stop()
    speeds = [3.3, *np.linspace(N_TH, N_TH - 0.3, 40)]
    for n in speeds:
        a, b = crash_step(banded, n=n), crash_step(bare, n=n)
        assert a.pitch_setpoint == b.pitch_setpoint and a.error == b.error


@settings(max_examples=60, deadline=None)
@given(
    band=st.floats(0.0, 0.5),
    speeds=st.lists(st.floats(N_TH - 0.7, N_TH + 0.7), min_size=2, max_size=60),
)
def test_crash_stop_idle_switch_engages_only_above_n_th_and_releases_only_below_the_band(band, speeds):
    cs = crash_stop(idle_band=band)
    idle = False
    for n in speeds:  # the pitch stays ahead of phi_0: phase 1 throughout
        out = crash_step(cs, n=n, pitch=1.0)
        assert out.phase == 1
        now = bool(out.idle)
        if now and not idle:
            assert n > N_TH
        if idle and not now:
            assert n < N_TH - band
        if n > N_TH:
            assert now
        idle = now


def test_crash_stop_pitch_setpoint_never_goes_below_full_astern():
    cs = crash_stop()
    outs = [crash_step(cs, n=0.0) for _ in range(2000)]
    assert min(o.pitch_setpoint for o in outs) == PHI_ASTERN


def test_crash_stop_returns_the_pitch_to_the_combinator_below_phi_0_and_hands_back_when_settled():
    cs = crash_stop()
    crash_step(cs, pitch=0.2)
    astern = crash_step(cs, pitch=PHI_0 - 1e-9, n=N_TH + 1.0)
    assert astern.phase == 2 and astern.released and astern.active
    assert not astern.idle  # the engine accelerates under speed regulation
    assert crash_step(cs, pitch=-0.5).active
    done = crash_step(cs, pitch=-0.9, settled=True)
    assert done.handed_back and not done.active and not done.released


def test_crash_stop_hands_back_when_the_lever_leaves_full_astern():
    cs = crash_stop()
    crash_step(cs)
    out = crash_step(cs, lever=-90.0)
    assert out.handed_back and out.released and not out.active


def test_crash_stop_does_not_trigger_from_a_slow_lever_or_when_disabled():
    cs = crash_stop(window=1.0)
    for lever in np.linspace(100.0, -90.0, 100):  # 5 s of lever travel
        crash_step(cs, lever=lever)
    assert not crash_step(cs, lever=-100.0).triggered
    cs = crash_stop()
    assert not crash_step(cs, enabled=False).active


# ------------------------------------------------------------------------ warm restart


def test_a_resumed_slam_start_enters_phase_2_at_once_from_the_measured_pitch():
    ss = slam_start(start=100.0)
    ss.state = slam_start_resume(ss.state)
    out = slam_step(ss, pitch=0.6, n_sp=2.5)
    assert out.active and out.phase == 2 and not out.triggered
    assert_allclose(out.n_bar, 2.5 + RAMP * DT)
    assert out.pitch_setpoint == 0.6


def test_a_resumed_crash_stop_goes_on_from_the_retained_pitch_setpoint():
    cs = crash_stop(start=-100.0)
    cs.state = crash_stop_resume(cs.state, 0.8)
    out = crash_step(cs, n=N_TH + 0.5, pitch=0.9, phi_sp=1.4)
    assert out.active and out.phase == 1 and out.idle and not out.triggered
    assert out.pitch_setpoint == 0.8


def test_a_resumed_logic_hands_back_at_once_where_the_lever_has_left_its_end_stop():
    ss = slam_start(start=50.0)
    ss.state = slam_start_resume(ss.state)
    assert slam_step(ss, lever=50.0, pitch=0.6).handed_back
    cs = crash_stop(start=-50.0)
    cs.state = crash_stop_resume(cs.state, 0.8)
    assert crash_step(cs, lever=-50.0).handed_back
