"""Behaviour of the standard control blocks, each alone, against exact references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from server_controller.blocks import (
    LEVER_POINTS_PCT,
    CombinatorState,
    IncrementalPIDParams,
    IncrementalPIDState,
    MinSelectParams,
    PIDParams,
    PitchReductionParams,
    PitchServoParams,
    RampState,
    combinator_align,
    combinator_params,
    combinator_step,
    incremental_pid_step,
    lookup_table,
    min_select_reset,
    min_select_step,
    nondecreasing_table_inverse,
    pid_commit,
    pid_evaluate,
    pid_reset,
    pid_step,
    pitch_channel,
    pitch_reduction_step,
    pitch_servo_law,
    ramp_params,
    ramp_step,
    rpm_channel,
)
from support import Stepped

DT = 0.05


def ramp(params, start: float = 0.0) -> Stepped:
    """A ramp at ``start``."""
    return Stepped(ramp_step, RampState(start), params)


def run_ramp(r: Stepped, target: float, seconds: float, dt: float = DT) -> np.ndarray:
    """Outputs of the ramp after each cycle for ``seconds``."""
    return np.array([r(dt, target) for _ in range(round(seconds / dt))])


# ------------------------------------------------------------------------------ Ramp

TWO_RANGES = ramp_params([0.0, 10.0, 20.0], [1.0, 2.0], [3.0, 4.0])


def test_ramp_rises_at_the_up_slope_of_the_range_holding_the_output():
    y = run_ramp(ramp(TWO_RANGES), 20.0, 20.0)
    t = DT * np.arange(1, y.size + 1)
    expected = np.where(t <= 10.0, t, np.minimum(10.0 + 2.0 * (t - 10.0), 20.0))
    assert_allclose(y, expected, atol=1e-9)


def test_ramp_falls_at_the_down_slope_and_uses_the_range_below_at_an_edge():
    y = run_ramp(ramp(TWO_RANGES, 20.0), 0.0, 6.0)
    t = DT * np.arange(1, y.size + 1)
    # 20 -> 10 at 4/s (2.5 s), then 10 -> 0 at 3/s: at the edge 10 the falling output is in [0, 10].
    expected = np.where(t <= 2.5, 20.0 - 4.0 * t, np.maximum(10.0 - 3.0 * (t - 2.5), 0.0))
    assert_allclose(y, expected, atol=1e-9)


def test_ramp_step_crossing_an_edge_continues_with_the_next_slope_for_the_rest_of_dt():
    # 2 s at 1/s to reach the edge, then 1 s at 2/s: independent of the cycle time.
    assert_allclose(ramp(TWO_RANGES, 8.0)(3.0, 20.0), 12.0)


def test_ramp_lands_exactly_on_its_target_and_holds():
    y = run_ramp(ramp(TWO_RANGES), 7.3, 10.0)
    assert y[-1] == 7.3
    assert np.all(y[-20:] == 7.3)


def test_rpm_channel_accelerates_away_from_zero_and_decelerates_toward_it_on_both_sides():
    acc = np.arange(1.0, 11.0)  # slope k for |lever| in [10 k, 10 k + 10]
    dec = 2.0 * acc
    prm = rpm_channel(acc, dec)
    t_accelerate, t_decelerate = np.sum(10.0 / acc), np.sum(10.0 / dec)
    for end in (100.0, -100.0):
        assert_allclose(ramp(prm)(t_accelerate, end), end, atol=1e-9)
        assert abs(ramp(prm)(0.999 * t_accelerate, end)) < 100.0
        assert_allclose(ramp(prm, end)(t_decelerate, 0.0), 0.0, atol=1e-9)
        assert abs(ramp(prm, end)(0.999 * t_decelerate, 0.0)) > 0.0


def test_pitch_channel_has_one_slope_per_signed_interval_in_both_directions():
    slopes = np.arange(1.0, 21.0)
    prm = pitch_channel(slopes)
    r = ramp(prm, -100.0)
    assert_allclose(r(np.sum(10.0 / slopes), 100.0), 100.0, atol=1e-9)
    assert_allclose(r(np.sum(10.0 / slopes), -100.0), -100.0, atol=1e-9)
    assert_allclose(ramp(prm, -100.0)(1.0, 100.0), -99.0)  # first interval: 1 %/s
    r = ramp(prm, 100.0)
    assert_allclose(r(0.25, -100.0), 95.0)  # last interval: 20 %/s
    assert_allclose(r(0.5, -100.0), 85.25)  # 0.25 s at 20 %/s, then 0.25 s at 19 %/s


@pytest.mark.parametrize(
    "edges, up, down, what",
    [
        ([0.0, 10.0], [0.0], [1.0], "up slopes must be 1 positive"),
        ([0.0, 10.0], [1.0], [float("nan")], "down slopes must be 1 positive"),
        ([0.0, 10.0], [1.0, 2.0], [1.0], "up slopes must be 1 positive"),
        ([10.0, 0.0], [1.0], [1.0], "strictly increasing"),
    ],
)
def test_ramp_params_reject_what_the_exact_stepping_cannot_use(edges, up, down, what):
    with pytest.raises(ValueError, match=what):
        ramp_params(edges, up, down)


@settings(max_examples=50, deadline=None)
@given(
    start=st.floats(-100, 100),
    target=st.floats(-100, 100),
    dt=st.floats(0.001, 2.0),
    slopes=st.lists(st.floats(0.1, 50.0), min_size=20, max_size=20),
)
def test_ramp_never_overshoots_and_never_exceeds_its_fastest_slope(start, target, dt, slopes):
    y = ramp(pitch_channel(slopes), start)(dt, target)
    assert min(start, target) <= y <= max(start, target)
    assert abs(y - start) <= max(slopes) * dt * (1 + 1e-12) + 1e-12


# ------------------------------------------------------------------------ Combinator

CRUISE_N = np.linspace(2.5, 3.3, 21)
CRUISE_PHI = np.linspace(-0.9, 1.4, 21)
MANOEUVRE_N = np.full(21, 1.5)
MANOEUVRE_PHI = np.clip(np.linspace(-1.8, 2.8, 21), -0.9, 1.4)


def combinator(rate_n: float = 0.1, rate_phi: float = 0.05, mode: float = 0.0) -> Stepped:
    """A combinator in ``mode``, offsets zero."""
    prm = combinator_params(np.stack([CRUISE_N, MANOEUVRE_N]), np.stack([CRUISE_PHI, MANOEUVRE_PHI]), rate_n, rate_phi)
    return Stepped(combinator_step, CombinatorState(mode, 0.0, 0.0), prm)


def test_combinator_gives_the_table_values_exactly_at_the_lever_steps():
    for lever, n_c, phi_c in zip(LEVER_POINTS_PCT, CRUISE_N, CRUISE_PHI, strict=True):
        assert combinator()(DT, lever, lever, 0.0) == (n_c, phi_c)


@pytest.mark.parametrize("shape", [(21,), (2, 20), (3, 21)])
def test_combinator_params_reject_tables_not_one_row_per_mode_and_a_value_per_lever_step(shape):
    with pytest.raises(ValueError, match=r"combinator tables must be \(2, 21\)"):
        combinator_params(np.zeros(shape), np.zeros(shape), 0.1, 0.05)


def test_ramp_params_hold_the_edges_and_each_ranges_slopes_in_one_table():
    assert_allclose(TWO_RANGES.table, [[0.0, 10.0, 20.0], [1.0, 2.0, 0.0], [3.0, 4.0, 0.0]])


@given(st.floats(-100, 100))
def test_combinator_interpolates_linearly_between_lever_steps(lever):
    assert_allclose(lookup_table(lever, MANOEUVRE_PHI), np.interp(lever, LEVER_POINTS_PCT, MANOEUVRE_PHI), atol=1e-12)


def test_lookup_table_is_nan_at_a_nan_lever():
    assert math.isnan(lookup_table(math.nan, CRUISE_N))


def test_lever_points_are_the_telegraph_steps_and_cannot_be_written():
    # compiled lookup_table holds them as constants: a write would change only the uncompiled results
    assert LEVER_POINTS_PCT.tolist() == [-100.0 + 10.0 * j for j in range(21)]
    assert not LEVER_POINTS_PCT.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        LEVER_POINTS_PCT[10] = 1.0


def test_combinator_mode_change_is_bumpless_and_ramps_to_the_new_table():
    rate_n, rate_phi = 0.1, 0.05
    comb = combinator(rate_n, rate_phi)
    lever = 20.0
    n0, phi0 = comb(DT, lever, lever, 0.0)
    jump_n = lookup_table(lever, MANOEUVRE_N) - n0
    jump_phi = lookup_table(lever, MANOEUVRE_PHI) - phi0
    out = np.array([comb(DT, lever, lever, 1.0) for _ in range(400)])
    t = DT * np.arange(1, 401)
    assert_allclose(out[:, 0], n0 + np.sign(jump_n) * np.minimum(rate_n * t, abs(jump_n)), atol=1e-12)
    assert_allclose(out[:, 1], phi0 + np.sign(jump_phi) * np.minimum(rate_phi * t, abs(jump_phi)), atol=1e-12)
    assert out[-1, 0] == lookup_table(lever, MANOEUVRE_N)  # settled on the new table exactly


def test_combinator_mode_change_follows_a_moving_lever_without_a_jump():
    comb = combinator()
    comb(DT, 30.0, 30.0, 0.0)
    n_before, phi_before = comb(DT, 30.0, 30.0, 0.0)
    n_after, phi_after = comb(DT, 30.5, 30.5, 1.0)
    # The lever moved half a percent: the old table's change over it, and one cycle of the
    # transfer ramp toward the new table, nothing more.
    for after, before, old, new, rate in (
        (n_after, n_before, CRUISE_N, MANOEUVRE_N, 0.1),
        (phi_after, phi_before, CRUISE_PHI, MANOEUVRE_PHI, 0.05),
    ):
        toward_new = np.sign(lookup_table(30.5, new) - lookup_table(30.5, old))
        expected = lookup_table(30.5, old) - lookup_table(30.0, old) + toward_new * rate * DT
        assert_allclose(after - before, expected, atol=1e-12)


def test_a_pitch_hand_back_in_the_cycle_of_a_mode_change_keeps_the_shaft_speed_setpoint_continuous():
    """A crash stop hands back the pitch alone; the mode may change in that very cycle."""
    rate_n = 0.1
    comb = combinator(rate_n, 0.05)
    lever = 60.0
    n_before, _ = comb(DT, lever, lever, 0.0)
    assert lookup_table(lever, MANOEUVRE_N) != n_before  # the two tables differ here
    phi_target = 0.4
    comb.state = combinator_align(comb.state, 1.0, lever, lever, math.nan, phi_target, False, True, comb.params)
    n_after, phi_after = comb(DT, lever, lever, 1.0)
    # one cycle of the transfer ramp from the old table, not a jump to the new one
    toward_new = np.sign(lookup_table(lever, MANOEUVRE_N) - n_before)
    assert_allclose(n_after - n_before, toward_new * rate_n * DT, atol=1e-12)
    assert abs(phi_after - phi_target) <= 0.05 * DT + 1e-12  # the pitch taken over where the logic left it


def test_aligning_neither_channel_changes_nothing():
    comb = combinator()
    comb(DT, 40.0, 40.0, 0.0)
    assert combinator_align(comb.state, 1.0, 40.0, 40.0, 9.0, 9.0, False, False, comb.params) == comb.state


def test_table_inverse_gives_the_lever_of_a_pitch_and_the_nearest_one_where_the_table_is_flat():
    flat_top = np.concatenate([np.linspace(-0.9, 1.4, 15), np.full(6, 1.4)])  # flat from +40 %
    for lever in (-100.0, -55.0, 12.5, 37.0):
        assert_allclose(nondecreasing_table_inverse(lookup_table(lever, flat_top), flat_top, 0.0), lever, atol=1e-9)
    for hint, expected in ((100.0, 100.0), (70.0, 70.0), (0.0, 40.0)):
        assert_allclose(nondecreasing_table_inverse(1.4, flat_top, hint), expected)
    assert nondecreasing_table_inverse(-5.0, flat_top, 0.0) == -100.0
    assert nondecreasing_table_inverse(5.0, flat_top, 0.0) == 100.0


# ------------------------------------------------------------------------------- PID


def pid(**gains: float) -> Stepped:
    """A PID at zero integral."""
    return Stepped(pid_step, pid_reset(0.0), PIDParams(**gains))


@pytest.mark.parametrize("kp, ki, e", [(0.5, 0.25, 0.2), (2.0, 0.0, -1.0), (0.0, 3.0, 0.7)])
def test_pid_step_response_is_kp_e_plus_ki_e_t(kp, ki, e):
    p = pid(kp=kp, ki=ki)
    u = np.array([p(DT, e, 0.0).u for _ in range(100)])
    t = DT * np.arange(100)
    assert_allclose(u, kp * e + ki * e * t, rtol=1e-12, atol=1e-12)


def test_pid_derivative_of_a_measurement_ramp_is_the_filtered_analytic_response():
    kd, tf, c = 2.0, 0.3, 1.5
    p = pid(kp=0.0, kd=kd, t_filter=tf)
    t = DT * np.arange(60)
    d = np.array([p(DT, 0.0, c * tk).d for tk in t])
    assert_allclose(d, -kd * c * (1.0 - np.exp(-t / tf)), rtol=1e-12, atol=1e-12)


def test_pid_derivative_acts_on_the_measurement_so_a_setpoint_step_gives_no_kick():
    p = pid(kp=1.0, kd=10.0, t_filter=0.0)
    p(DT, 0.0, 0.3)
    out = p(DT, 5.0, 0.3)
    assert out.d == 0.0
    assert_allclose(out.u, 1.0 * (5.0 - 0.3))


def test_pid_without_derivative_gain_decays_a_derivative_left_over_as_its_filter_says():
    p = pid(kp=0.0, kd=0.0, t_filter=0.2)
    p.state = p.state._replace(d=1.0, y_prev=0.0)
    assert_allclose(p(DT, 0.0, 0.0).d, math.exp(-DT / 0.2))


def test_pid_components_add_up_to_its_output():
    p = pid(kp=0.7, ki=0.4, kd=0.2, t_filter=0.1, u_min=-1.0, u_max=1.0)
    for k in range(30):
        out = p(DT, math.sin(0.3 * k), 0.1 * k)
        assert_allclose(out.p + out.i + out.d, out.u)
        assert_allclose(out.output, np.clip(out.u, -1.0, 1.0))


def test_pid_integral_does_not_grow_while_the_output_is_clipped():
    kp, ki, e = 1.0, 2.0, 1.0
    p = pid(kp=kp, ki=ki, kaw=1.0 / DT, u_min=0.0, u_max=1.5)
    integrals, clipped = [], []
    for _ in range(200):
        out = p(DT, e, 0.0)
        integrals.append(p.state.i)
        clipped.append(out.u > out.output)
    first = clipped.index(True)
    assert all(clipped[first:])
    # From the first clipped cycle on, the integral sits at its back-calculation value.
    assert_allclose(np.diff(integrals[first:]), 0.0, atol=1e-12)
    assert_allclose(integrals[-1], 1.5 - kp * e + ki * e * DT)

    windup = pid(kp=kp, ki=ki, kaw=0.0, u_min=0.0, u_max=1.5)
    for _ in range(200):
        windup(DT, e, 0.0)
    assert windup.state.i > 10.0 * integrals[-1]


def test_pid_with_anti_windup_leaves_saturation_as_soon_as_the_error_reverses():
    p = pid(kp=1.0, ki=2.0, kaw=10.0, u_min=0.0, u_max=1.5)
    for _ in range(400):
        p(DT, 1.0, 0.0)
    assert p(DT, -0.2, 0.0).output < 1.5


def test_pid_tracks_an_externally_applied_output():
    prm = PIDParams(kp=0.5, ki=0.5, kaw=5.0)
    state = pid_reset(0.0)
    for _ in range(200):
        state = pid_commit(DT, state, pid_evaluate(DT, state, 0.0, 0.0, prm), 0.42, prm)
    assert_allclose(pid_evaluate(DT, state, 0.0, 0.0, prm).u, 0.42, rtol=1e-9)


# ------------------------------------------------------------------------- MinSelect


def governor(tracking: bool = True) -> Stepped:
    """S1, S2, S3 with kaw = Ki / Kp (external reset feedback), or no tracking at all, S in [0, 1]."""
    gains = ((0.5, 0.25), (0.5, 1.0), (0.5, 1.0))
    pids = [PIDParams(kp=kp, ki=ki, kaw=ki / kp if tracking else 0.0, u_min=0.0, u_max=1.0) for kp, ki in gains]
    return Stepped(min_select_step, min_select_reset(0.0, 0.0, 0.0, 0.0), MinSelectParams(*pids, 0.0, 1.0))


def run_override(sel: Stepped, seconds_limited: float, seconds_free: float):
    """S2 limits a torque proportional to S for a while, then the load disappears and S1 takes over."""
    s, history = 0.5, []
    for k in range(round((seconds_limited + seconds_free) / DT)):
        limited = k * DT < seconds_limited
        torque = 2.0 * s if limited else 0.0  # torque rises with the governor signal
        out = sel(DT, (1.0, 1.0, 10.0), (0.6, torque, 0.0), (0.0, 0.0, 0.0), False, 0.0)  # e1 = 0.4: S1 wants more
        s = out.output
        history.append((out.output, out.selected, pid_evaluate(DT, sel.state.s1, 1.0, 0.6, sel.params.s1).u))
    return np.array(history)


def test_min_select_picks_the_smallest_signal_and_reports_which():
    out = governor()(DT, (1.0, 1.0, 1.0), (0.8, 0.9, 1.5), (0.0, 0.0, 0.0), False, 0.0)
    assert_allclose(out.output, min(0.5 * 0.2, 0.5 * 0.1, 0.0))
    assert out.selected == 2.0


def test_min_select_unselected_pid_tracks_the_selected_output_and_takes_over_bumplessly():
    history = run_override(governor(), 30.0, 5.0)
    s, selected, u1 = history[:, 0], history[:, 1], history[:, 2]
    limited = slice(round(10.0 / DT), round(30.0 / DT))
    assert np.all(selected[limited] == 1)
    assert_allclose(s[limited], 0.5, atol=1e-3)  # S2 holds torque = 2 S at its limit 1
    # While S2 wins, S1 stays within its proportional band above S, Kp e1 = 0.2, settling on it.
    band = u1[limited] - s[limited]
    assert np.all((band >= 0.0) & (band <= 0.5 * 0.4 + 1e-9))
    assert_allclose(band[-1], 0.5 * 0.4, atol=1e-3)
    takeover = round(30.0 / DT)
    assert selected[takeover + 1] == 0
    # S1 takes over from where S was, by no more than its proportional band.
    assert np.max(np.abs(np.diff(s[takeover - 2 : takeover + 5]))) <= 0.5 * 0.4 + 1e-9


def test_min_select_without_tracking_winds_the_losing_pid_up():
    u1 = run_override(governor(tracking=False), 30.0, 0.0)[:, 2]
    assert u1[-1] > 3.0  # Kp e1 + Ki e1 t, far beyond S = 1: the bump the tracking avoids


def test_min_select_forced_value_replaces_the_minimum_and_is_tracked():
    sel = governor()
    for _ in range(200):
        out = sel(DT, (1.0, 1.0, 1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), True, 0.0)
    assert out.output == 0.0 and out.forced == 1.0
    released = sel(DT, (1.0, 1.0, 1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), False, 0.0)
    assert_allclose(released.output, 0.0, atol=1e-6)  # S1 restarts from the forced value


def test_min_select_reset_starts_bumplessly_at_the_given_signal():
    sel = governor()
    sel.state = min_select_reset(0.6, 0.2, 0.0, 0.0)
    assert_allclose(sel(DT, (1.0, 5.0, 5.0), (1.0, 0.0, 0.0), (0.2, 0.0, 0.0), False, 0.0).output, 0.6)


# -------------------------------------------------------------------- PitchReduction

QS_LIM = 500e3


def reduction(delta_phi: float = 0.14, kp: float = 1e-6, ki: float = 1e-6, kaw: float | None = None) -> Stepped:
    """The block with kaw = Ki / Kp unless given, phi_r = 0."""
    prm = PitchReductionParams(kp, ki, 0.0, 0.0, ki / kp if kaw is None else kaw, delta_phi, QS_LIM)
    return Stepped(pitch_reduction_step, pid_reset(0.0), prm)


def test_pitch_reduction_grows_under_over_torque_and_decays_to_zero_after():
    red = reduction()
    over = np.array([red(DT, 1.05 * QS_LIM).output for _ in range(40)])
    assert np.all(np.diff(over) > 0.0)
    assert_allclose(over[0], 1e-6 * 0.05 * QS_LIM)  # the proportional part at once
    under = np.array([red(DT, 0.9 * QS_LIM).output for _ in range(400)])
    assert under[-1] == 0.0
    assert np.all(np.diff(under) <= 0.0)


def test_pitch_reduction_never_acts_while_the_torque_rises_to_its_limit():
    red = reduction()
    assert_allclose([red(DT, qs).output for qs in np.linspace(0.0, QS_LIM, 200)], 0.0, atol=1e-15)


def test_pitch_reduction_with_fast_tracking_acts_before_the_limit():
    # Why kaw = Ki / Kp: a faster back-calculation stores -Kp e in the integral while clipped
    # at zero and releases it as the torque rises, cutting pitch below QS_lim.
    red = reduction(kaw=5.0)
    assert [red(DT, qs).output for qs in np.linspace(0.0, QS_LIM, 200)][-1] > 0.01


def test_pitch_reduction_saturates_at_delta_phi_and_recovers_at_once():
    red = reduction(delta_phi=0.1, kp=1e-5, ki=1e-5)
    for _ in range(400):
        out = red(DT, 2.0 * QS_LIM)
    assert out.output == 0.1
    assert red(DT, 0.95 * QS_LIM).output < 0.1


@settings(max_examples=60, deadline=None)
@given(
    torques=st.lists(st.floats(0.0, 3.0 * QS_LIM), min_size=1, max_size=60),
    delta_phi=st.floats(0.01, 0.5),
    kp=st.floats(1e-9, 1e-4),
    ki=st.floats(0.0, 1e-4),
    kaw=st.floats(0.0, 100.0),
)
def test_pitch_reduction_stays_within_zero_and_delta_phi_for_any_torque(torques, delta_phi, kp, ki, kaw):
    red = reduction(delta_phi, kp, ki, kaw)
    for qs in torques:
        assert 0.0 <= red(DT, qs).output <= delta_phi


# ------------------------------------------------------------------------ PitchServo


@pytest.mark.parametrize(
    "error, u", [(0.0, 0.0), (0.009, 0.0), (-0.01, 0.0), (0.03, 0.2), (-0.05, -0.4), (0.5, 1.0), (-2.0, -1.0)]
)
def test_pitch_servo_is_shut_in_the_dead_band_proportional_outside_and_saturates(error, u):
    assert_allclose(pitch_servo_law(1.0 + error, 1.0, PitchServoParams(gain=10.0, dead_band=0.01)), u, atol=1e-12)


def test_pitch_servo_passes_a_failed_pitch_sensor_on_as_nan():
    assert math.isnan(pitch_servo_law(1.0, math.nan, PitchServoParams(gain=10.0, dead_band=0.01)))


# -------------------------------------------------------------------- IncrementalPID


def incremental(kp: float, ki: float, direction: float) -> Stepped:
    """An incremental PID at its reset."""
    return Stepped(incremental_pid_step, IncrementalPIDState(0.0, 0.0, 0.0), IncrementalPIDParams(kp, ki, 0.0, direction))


def test_incremental_pid_holds_at_zero_input_and_never_moves_against_its_direction():
    inc = incremental(2.0, 0.5, 1.0)
    u = [inc(DT, e, 0.0, 10.0, True) for e in (0.2, 0.2, 0.0, 0.0, 0.3, 0.0)]
    assert_allclose(u[0], 2.0 * 0.2 + 0.5 * DT * 0.2)
    assert_allclose(u[1], u[0] + 0.5 * DT * 0.2)
    assert u[2] == u[1] and u[3] == u[1]  # the proportional part is not given back: frozen
    assert u[4] > u[3] and u[5] == u[4]


def test_incremental_pid_output_is_capped():
    inc = incremental(0.0, 1.0, -1.0)
    u = [inc(DT, -1.0, -0.3, 0.0, True) for _ in range(100)]
    assert u[-1] == -0.3 and min(u) >= -0.3


def test_incremental_pid_holds_its_state_where_it_does_not_run():
    inc = incremental(2.0, 0.5, 1.0)
    inc(DT, 0.2, 0.0, 10.0, True)
    before = inc.state
    assert inc(DT, 5.0, 0.0, 10.0, False) == before.u
    assert inc.state == before
