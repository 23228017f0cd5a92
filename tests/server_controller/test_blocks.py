"""Behaviour of the standard control blocks, each alone, against exact references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from server_controller.blocks import (
    LEVER_POINTS_PCT,
    PID,
    Combinator,
    CombinatorParams,
    IncrementalPID,
    IncrementalPIDParams,
    MinSelect,
    PIDParams,
    PitchReduction,
    PitchReductionParams,
    PitchServo,
    PitchServoParams,
    Ramp,
    RampParams,
    lookup_table,
    nondecreasing_table_inverse,
)

DT = 0.05


def run_ramp(ramp: Ramp, target: float, seconds: float, dt: float = DT) -> np.ndarray:
    """Outputs of the ramp after each cycle for ``seconds``."""
    return np.array([ramp.step(dt, target) for _ in range(round(seconds / dt))])


# ------------------------------------------------------------------------------ Ramp

TWO_RANGES = RampParams(edges=np.array([0.0, 10.0, 20.0]), up=np.array([1.0, 2.0]), down=np.array([3.0, 4.0]))


def test_ramp_rises_at_the_up_slope_of_the_range_holding_the_output():
    ramp = Ramp(TWO_RANGES)
    y = run_ramp(ramp, 20.0, 20.0)
    t = DT * np.arange(1, y.size + 1)
    expected = np.where(t <= 10.0, t, np.minimum(10.0 + 2.0 * (t - 10.0), 20.0))
    assert_allclose(y, expected, atol=1e-9)


def test_ramp_falls_at_the_down_slope_and_uses_the_range_below_at_an_edge():
    ramp = Ramp(TWO_RANGES)
    ramp.reset(20.0)
    y = run_ramp(ramp, 0.0, 6.0)
    t = DT * np.arange(1, y.size + 1)
    # 20 -> 10 at 4/s (2.5 s), then 10 -> 0 at 3/s: at the edge 10 the falling output is in [0, 10].
    expected = np.where(t <= 2.5, 20.0 - 4.0 * t, np.maximum(10.0 - 3.0 * (t - 2.5), 0.0))
    assert_allclose(y, expected, atol=1e-9)


def test_ramp_step_crossing_an_edge_continues_with_the_next_slope_for_the_rest_of_dt():
    ramp = Ramp(TWO_RANGES)
    ramp.reset(8.0)
    # 2 s at 1/s to reach the edge, then 1 s at 2/s: independent of the cycle time.
    assert_allclose(ramp.step(3.0, 20.0), 12.0)


def test_ramp_lands_exactly_on_its_target_and_holds():
    ramp = Ramp(TWO_RANGES)
    y = run_ramp(ramp, 7.3, 10.0)
    assert y[-1] == 7.3
    assert np.all(y[-20:] == 7.3)


def test_rpm_channel_accelerates_away_from_zero_and_decelerates_toward_it_on_both_sides():
    acc = np.arange(1.0, 11.0)  # slope k for |lever| in [10 k, 10 k + 10]
    dec = 2.0 * acc
    prm = RampParams.rpm_channel(acc, dec)
    t_accelerate, t_decelerate = np.sum(10.0 / acc), np.sum(10.0 / dec)
    for end in (100.0, -100.0):
        ramp = Ramp(prm)
        assert_allclose(ramp.step(t_accelerate, end), end, atol=1e-9)
        ramp = Ramp(prm)
        assert abs(ramp.step(0.999 * t_accelerate, end)) < 100.0
        ramp = Ramp(prm)
        ramp.reset(end)
        assert_allclose(ramp.step(t_decelerate, 0.0), 0.0, atol=1e-9)
        ramp = Ramp(prm)
        ramp.reset(end)
        assert abs(ramp.step(0.999 * t_decelerate, 0.0)) > 0.0


def test_pitch_channel_has_one_slope_per_signed_interval_in_both_directions():
    slopes = np.arange(1.0, 21.0)
    prm = RampParams.pitch_channel(slopes)
    ramp = Ramp(prm)
    ramp.reset(-100.0)
    assert_allclose(ramp.step(np.sum(10.0 / slopes), 100.0), 100.0, atol=1e-9)
    assert_allclose(ramp.step(np.sum(10.0 / slopes), -100.0), -100.0, atol=1e-9)
    ramp.reset(-100.0)
    assert_allclose(ramp.step(1.0, 100.0), -99.0)  # first interval: 1 %/s
    ramp.reset(100.0)
    assert_allclose(ramp.step(0.25, -100.0), 95.0)  # last interval: 20 %/s
    assert_allclose(ramp.step(0.5, -100.0), 85.25)  # 0.25 s at 20 %/s, then 0.25 s at 19 %/s


def test_ramp_slopes_per_batch_element_broadcast_over_sides():
    prm = RampParams(edges=np.array([0.0, 100.0]), up=np.array([[[1.0]], [[4.0]]]), down=np.array([[[1.0]], [[4.0]]]))
    ramp = Ramp(prm, (2, 2))
    assert_allclose(ramp.step(1.0, 50.0), [[1.0, 1.0], [4.0, 4.0]])


def test_ramp_rejects_slopes_that_are_not_positive():
    with pytest.raises(ValueError, match="positive"):
        RampParams(edges=np.array([0.0, 10.0]), up=np.array([0.0]), down=np.array([1.0]))


@settings(max_examples=50, deadline=None)
@given(
    start=st.floats(-100, 100),
    target=st.floats(-100, 100),
    dt=st.floats(0.001, 2.0),
    slopes=st.lists(st.floats(0.1, 50.0), min_size=20, max_size=20),
)
def test_ramp_never_overshoots_and_never_exceeds_its_fastest_slope(start, target, dt, slopes):
    ramp = Ramp(RampParams.pitch_channel(slopes))
    ramp.reset(start)
    y = ramp.step(dt, target)
    assert min(start, target) <= y <= max(start, target)
    assert abs(y - start) <= max(slopes) * dt * (1 + 1e-12) + 1e-12


# ------------------------------------------------------------------------ Combinator

CRUISE_N = np.linspace(2.5, 3.3, 21)
CRUISE_PHI = np.linspace(-0.9, 1.4, 21)
MANOEUVRE_N = np.full(21, 1.5)
MANOEUVRE_PHI = np.clip(np.linspace(-1.8, 2.8, 21), -0.9, 1.4)


def combinator_params(rate_n: float = 0.1, rate_phi: float = 0.05) -> CombinatorParams:
    return CombinatorParams(
        shaft_speed=np.stack([CRUISE_N, MANOEUVRE_N]),
        pitch=np.stack([CRUISE_PHI, MANOEUVRE_PHI]),
        transfer_rate_speed=np.asarray(rate_n),
        transfer_rate_pitch=np.asarray(rate_phi),
    )


def test_combinator_gives_the_table_values_exactly_at_the_lever_steps():
    comb = Combinator(combinator_params(), (21,))
    n, phi = comb.step(DT, LEVER_POINTS_PCT, LEVER_POINTS_PCT, np.zeros(21))
    assert_array_equal(n, CRUISE_N)
    assert_array_equal(phi, CRUISE_PHI)


@given(st.floats(-100, 100))
def test_combinator_interpolates_linearly_between_lever_steps(lever):
    assert_allclose(lookup_table(lever, MANOEUVRE_PHI), np.interp(lever, LEVER_POINTS_PCT, MANOEUVRE_PHI), atol=1e-12)


def test_combinator_mode_change_is_bumpless_and_ramps_to_the_new_table():
    rate_n, rate_phi = 0.1, 0.05
    comb = Combinator(combinator_params(rate_n, rate_phi))
    lever = 20.0
    n0, phi0 = comb.step(DT, lever, lever, 0)
    jump_n = lookup_table(lever, MANOEUVRE_N) - n0
    jump_phi = lookup_table(lever, MANOEUVRE_PHI) - phi0
    out = np.array([comb.step(DT, lever, lever, 1) for _ in range(400)])
    t = DT * np.arange(1, 401)
    expected_n = n0 + np.sign(jump_n) * np.minimum(rate_n * t, abs(jump_n))
    expected_phi = phi0 + np.sign(jump_phi) * np.minimum(rate_phi * t, abs(jump_phi))
    assert_allclose(out[:, 0], expected_n, atol=1e-12)
    assert_allclose(out[:, 1], expected_phi, atol=1e-12)
    assert out[-1, 0] == lookup_table(lever, MANOEUVRE_N)  # settled on the new table exactly


def test_combinator_mode_change_follows_a_moving_lever_without_a_jump():
    comb = Combinator(combinator_params())
    comb.step(DT, 30.0, 30.0, 0)
    n_before, phi_before = comb.step(DT, 30.0, 30.0, 0)
    n_after, phi_after = comb.step(DT, 30.5, 30.5, 1)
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
    comb = Combinator(combinator_params(rate_n, 0.05))
    lever = 60.0
    n_before, _ = comb.step(DT, lever, lever, 0)
    assert lookup_table(lever, MANOEUVRE_N) != n_before  # the two tables differ here
    phi_target = 0.4
    comb.align(1, lever, lever, np.nan, phi_target, False, True)
    n_after, phi_after = comb.step(DT, lever, lever, 1)
    # one cycle of the transfer ramp from the old table, not a jump to the new one
    toward_new = np.sign(lookup_table(lever, MANOEUVRE_N) - n_before)
    assert_allclose(n_after - n_before, toward_new * rate_n * DT, atol=1e-12)
    assert abs(phi_after - phi_target) <= 0.05 * DT + 1e-12  # the pitch taken over where the logic left it


def test_combinator_tables_differ_per_batch_element():
    prm = combinator_params()
    batch = CombinatorParams(
        shaft_speed=np.stack([prm.shaft_speed, 2.0 * prm.shaft_speed])[:, None],
        pitch=np.stack([prm.pitch, prm.pitch])[:, None],
        transfer_rate_speed=prm.transfer_rate_speed,
        transfer_rate_pitch=prm.transfer_rate_pitch,
    )
    comb = Combinator(batch, (2, 2))
    n, _ = comb.step(DT, 100.0, 100.0, np.zeros((2, 2)))
    assert_allclose(n, [[3.3, 3.3], [6.6, 6.6]])


def test_table_inverse_gives_the_lever_of_a_pitch_and_the_nearest_one_where_the_table_is_flat():
    flat_top = np.concatenate([np.linspace(-0.9, 1.4, 15), np.full(6, 1.4)])  # flat from +40 %
    levers = np.array([-100.0, -55.0, 12.5, 37.0])
    phi = lookup_table(levers, flat_top)
    assert_allclose(nondecreasing_table_inverse(phi, flat_top, 0.0), levers, atol=1e-9)
    assert_allclose(nondecreasing_table_inverse(1.4, flat_top, np.array([100.0, 70.0, 0.0])), [100.0, 70.0, 40.0])
    assert_allclose(nondecreasing_table_inverse(np.array([-5.0, 5.0]), flat_top, 0.0), [-100.0, 100.0])


# ------------------------------------------------------------------------------- PID


@pytest.mark.parametrize("kp, ki, e", [(0.5, 0.25, 0.2), (2.0, 0.0, -1.0), (0.0, 3.0, 0.7)])
def test_pid_step_response_is_kp_e_plus_ki_e_t(kp, ki, e):
    pid = PID(PIDParams.of(kp=kp, ki=ki))
    u = np.array([pid.step(DT, e, 0.0).u for _ in range(100)])
    t = DT * np.arange(100)
    assert_allclose(u, kp * e + ki * e * t, rtol=1e-12, atol=1e-12)


def test_pid_derivative_of_a_measurement_ramp_is_the_filtered_analytic_response():
    kd, tf, c = 2.0, 0.3, 1.5
    pid = PID(PIDParams.of(kp=0.0, kd=kd, t_filter=tf))
    t = DT * np.arange(60)
    d = np.array([pid.step(DT, 0.0, c * tk).d for tk in t])
    assert_allclose(d, -kd * c * (1.0 - np.exp(-t / tf)), rtol=1e-12, atol=1e-12)


def test_pid_derivative_acts_on_the_measurement_so_a_setpoint_step_gives_no_kick():
    pid = PID(PIDParams.of(kp=1.0, kd=10.0, t_filter=0.0))
    pid.step(DT, 0.0, 0.3)
    out = pid.step(DT, 5.0, 0.3)
    assert out.d == 0.0
    assert_allclose(out.u, 1.0 * (5.0 - 0.3))


def test_pid_components_add_up_to_its_output():
    pid = PID(PIDParams.of(kp=0.7, ki=0.4, kd=0.2, t_filter=0.1, u_min=-1.0, u_max=1.0))
    for k in range(30):
        out = pid.step(DT, np.sin(0.3 * k), 0.1 * k)
        assert_allclose(out.p + out.i + out.d, out.u)
        assert_allclose(out.output, np.clip(out.u, -1.0, 1.0))


def test_pid_integral_does_not_grow_while_the_output_is_clipped():
    kp, ki, e = 1.0, 2.0, 1.0
    pid = PID(PIDParams.of(kp=kp, ki=ki, kaw=1.0 / DT, u_min=0.0, u_max=1.5))
    integrals, clipped = [], []
    for _ in range(200):
        out = pid.step(DT, e, 0.0)
        integrals.append(pid.integral)
        clipped.append(out.u > out.output)
    first = clipped.index(True)
    assert all(clipped[first:])
    # From the first clipped cycle on, the integral sits at its back-calculation value.
    assert_allclose(np.diff(integrals[first:]), 0.0, atol=1e-12)
    assert_allclose(integrals[-1], 1.5 - kp * e + ki * e * DT)

    windup = PID(PIDParams.of(kp=kp, ki=ki, kaw=0.0, u_min=0.0, u_max=1.5))
    for _ in range(200):
        windup.step(DT, e, 0.0)
    assert windup.integral > 10.0 * integrals[-1]


def test_pid_with_anti_windup_leaves_saturation_as_soon_as_the_error_reverses():
    pid = PID(PIDParams.of(kp=1.0, ki=2.0, kaw=10.0, u_min=0.0, u_max=1.5))
    for _ in range(400):
        pid.step(DT, 1.0, 0.0)
    out = [pid.step(DT, -0.2, 0.0).output for _ in range(3)]
    assert out[0] < 1.5


def test_pid_tracks_an_externally_applied_output():
    pid = PID(PIDParams.of(kp=0.5, ki=0.5, kaw=5.0))
    for _ in range(200):
        pid.step(DT, 0.0, 0.0, applied=0.42)
    assert_allclose(pid.evaluate(DT, 0.0, 0.0).u, 0.42, rtol=1e-9)


# ------------------------------------------------------------------------- MinSelect


def governor_pids(tracking: bool = True) -> tuple[PID, PID, PID]:
    """S1, S2, S3 with kaw = Ki / Kp (external reset feedback), or no tracking at all."""
    gains = ((0.5, 0.25), (0.5, 1.0), (0.5, 1.0))
    return tuple(
        PID(PIDParams.of(kp=kp, ki=ki, kaw=ki / kp if tracking else 0.0, u_min=0.0, u_max=1.0)) for kp, ki in gains
    )


def run_override(sel: MinSelect, seconds_limited: float, seconds_free: float):
    """S2 limits a torque proportional to S for a while, then the load disappears and S1 takes over."""
    s, history = 0.5, []
    for k in range(round((seconds_limited + seconds_free) / DT)):
        limited = k * DT < seconds_limited
        torque = 2.0 * s if limited else 0.0  # torque rises with the governor signal
        out = sel.step(DT, (1.0, 1.0, 10.0), (0.6, torque, 0.0))  # e1 = 0.4: S1 wants more
        s = out.output
        history.append((out.output, out.selected, sel.pids[0].evaluate(DT, 1.0, 0.6).u))
    return history


def test_min_select_picks_the_smallest_signal_and_reports_which():
    sel = MinSelect(governor_pids())
    out = sel.step(DT, (1.0, 1.0, 1.0), (0.8, 0.9, 1.5))
    assert_allclose(out.output, min(0.5 * 0.2, 0.5 * 0.1, 0.0))
    assert out.selected == 2


def test_min_select_unselected_pid_tracks_the_selected_output_and_takes_over_bumplessly():
    history = run_override(MinSelect(governor_pids()), 30.0, 5.0)
    s = np.array([h[0] for h in history])
    selected = np.array([h[1] for h in history])
    u1 = np.array([h[2] for h in history])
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
    history = run_override(MinSelect(governor_pids(tracking=False)), 30.0, 0.0)
    u1 = np.array([h[2] for h in history])
    assert u1[-1] > 3.0  # Kp e1 + Ki e1 t, far beyond S = 1: the bump the tracking avoids


def test_min_select_forced_value_replaces_the_minimum_and_is_tracked():
    sel = MinSelect(governor_pids())
    for _ in range(200):
        out = sel.step(DT, (1.0, 1.0, 1.0), (1.0, 0.0, 0.0), force=True, forced_value=0.0)
    assert out.output == 0.0 and out.forced
    released = sel.step(DT, (1.0, 1.0, 1.0), (1.0, 0.0, 0.0))
    assert_allclose(released.output, 0.0, atol=1e-6)  # S1 restarts from the forced value


# -------------------------------------------------------------------- PitchReduction

QS_LIM = 500e3


def reduction(delta_phi: float = 0.14, kp: float = 1e-6, ki: float = 1e-6, kaw: float | None = None) -> PitchReduction:
    """The block with kaw = Ki / Kp unless given."""
    return PitchReduction(
        PitchReductionParams(
            kp=np.asarray(kp),
            ki=np.asarray(ki),
            kd=np.asarray(0.0),
            t_filter=np.asarray(0.0),
            kaw=np.asarray(ki / kp if kaw is None else kaw),
            delta_phi=np.asarray(delta_phi),
            shaft_torque_limit=np.asarray(QS_LIM),
        )
    )


def test_pitch_reduction_grows_under_over_torque_and_decays_to_zero_after():
    red = reduction()
    over = np.array([red.step(DT, 1.05 * QS_LIM).output for _ in range(40)])
    assert np.all(np.diff(over) > 0.0)
    assert_allclose(over[0], 1e-6 * 0.05 * QS_LIM)  # the proportional part at once
    under = np.array([red.step(DT, 0.9 * QS_LIM).output for _ in range(400)])
    assert under[-1] == 0.0
    assert np.all(np.diff(under) <= 0.0)


def test_pitch_reduction_never_acts_while_the_torque_rises_to_its_limit():
    red = reduction()
    out = [red.step(DT, qs).output for qs in np.linspace(0.0, QS_LIM, 200)]
    assert_allclose(out, 0.0, atol=1e-15)


def test_pitch_reduction_with_fast_tracking_acts_before_the_limit():
    # Why kaw = Ki / Kp: a faster back-calculation stores -Kp e in the integral while clipped
    # at zero and releases it as the torque rises, cutting pitch below QS_lim.
    red = reduction(kaw=5.0)
    out = [red.step(DT, qs).output for qs in np.linspace(0.0, QS_LIM, 200)]
    assert out[-1] > 0.01


def test_pitch_reduction_saturates_at_delta_phi_and_recovers_at_once():
    red = reduction(delta_phi=0.1, kp=1e-5, ki=1e-5)
    for _ in range(400):
        out = red.step(DT, 2.0 * QS_LIM)
    assert out.output == 0.1
    assert red.step(DT, 0.95 * QS_LIM).output < 0.1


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
        phi_r = red.step(DT, qs).output
        assert 0.0 <= phi_r <= delta_phi


# ------------------------------------------------------------------------ PitchServo


def test_pitch_servo_is_shut_in_the_dead_band_proportional_outside_and_saturates():
    servo = PitchServo(PitchServoParams(gain=np.asarray(10.0), dead_band=np.asarray(0.01)))
    errors = np.array([0.0, 0.009, -0.01, 0.03, -0.05, 0.5, -2.0])
    u = servo.step(DT, 1.0 + errors, 1.0)
    assert_allclose(u, [0.0, 0.0, 0.0, 0.2, -0.4, 1.0, -1.0], atol=1e-12)


# -------------------------------------------------------------------- IncrementalPID


def test_incremental_pid_holds_at_zero_input_and_never_moves_against_its_direction():
    inc = IncrementalPID(IncrementalPIDParams(np.asarray(2.0), np.asarray(0.5), np.asarray(0.0), np.asarray(1.0)))
    u = [inc.step(DT, e, 0.0, 10.0) for e in (0.2, 0.2, 0.0, 0.0, 0.3, 0.0)]
    assert_allclose(u[0], 2.0 * 0.2 + 0.5 * DT * 0.2)
    assert_allclose(u[1], u[0] + 0.5 * DT * 0.2)
    assert u[2] == u[1] and u[3] == u[1]  # the proportional part is not given back: frozen
    assert u[4] > u[3] and u[5] == u[4]


def test_incremental_pid_output_is_capped():
    inc = IncrementalPID(IncrementalPIDParams(np.asarray(0.0), np.asarray(1.0), np.asarray(0.0), np.asarray(-1.0)))
    u = [inc.step(DT, -1.0, -0.3, 0.0) for _ in range(100)]
    assert u[-1] == -0.3 and min(u) >= -0.3
