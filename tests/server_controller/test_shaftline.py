"""Behaviour of one shaftline's controller, composed of the blocks, on the reference ship's tuning."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from server_controller.adaptive import LOGIC_CRASH_STOP, LOGIC_SLAM_START, LOGIC_STANDARD
from server_controller.blocks import lookup_table
from server_controller.config import AutomationConfig, load_automation_config, set_by_dotted_name
from server_controller.shaftline import ShaftlineOutputs, ShaftMeasurements, shaftline_params, shaftline_reset, shaftline_step
from support import Stepped

SHIP_AUTOMATION = Path(__file__).resolve().parents[2] / "ships" / "frigate.toml"
CONFIG = load_automation_config(SHIP_AUTOMATION)
DT = CONFIG.cycle_time_s
RPM = 1.0 / 60.0
CRUISE = CONFIG.combinator.cruising
QE_LIM = CONFIG.limits.engine_torque_limit_nm
QS_LIM = CONFIG.limits.shaft_torque_limit_nm
N_TH = CONFIG.crash_stop.threshold_rpm * RPM


class Shaftline(Stepped):
    """One shaftline's controller carried from cycle to cycle: ``ctl(dt, lever, mode, meas)``."""

    def __init__(self, config: AutomationConfig) -> None:
        super().__init__(shaftline_step, None, shaftline_params(config))
        self.reset()

    # Levers and modes as floats, as the ship's controller passes them from its rows: an integer
    # mode would compile the step anew for its type (13 s on an empty cache) and test that one.

    def __call__(self, dt: float, lever: float, mode: float, meas: ShaftMeasurements) -> ShaftlineOutputs:
        """One cycle: the step's outputs."""
        return super().__call__(dt, float(lever), float(mode), meas)

    def reset(self, lever: float = 0.0, mode: float = 0.0, engine_signal: float = math.nan) -> None:
        """A steady start (``shaftline_reset``), no logic to resume."""
        self.state = shaftline_reset(float(lever), float(mode), engine_signal, math.nan, math.nan, self.params)


def controller(config: AutomationConfig = CONFIG) -> Shaftline:
    return Shaftline(config)


def field(n: float, pitch: float, qe: float = 0.5 * QE_LIM, qs: float = 0.5 * QS_LIM) -> ShaftMeasurements:
    gear = CONFIG.speed_regulation.gear_ratio
    n, pitch, qe, qs = float(n), float(pitch), float(qe), float(qs)  # the product's types (see Shaftline)
    return ShaftMeasurements(shaft_speed=n, pitch=pitch, engine_torque=qe, shaft_torque=qs, engine_speed=n * gear)


def table_n(lever: float) -> float:
    return float(lookup_table(lever, np.asarray(CRUISE.shaft_speed_rpm))) * RPM


def table_phi(lever: float) -> float:
    return float(lookup_table(lever, np.asarray(CRUISE.pitch_ratio)))


def follow(ctl: Shaftline, lever: float, seconds: float, n: float | None = None) -> list[ShaftlineOutputs]:
    """Run with an ideal plant: the pitch follows its setpoint, the shaft its setpoint (or is held at n)."""
    outs: list[ShaftlineOutputs] = []
    pitch, speed = ctl.state.phi_ref, ctl.state.n_sp
    for _ in range(round(seconds / DT)):
        out = ctl(DT, lever, 0, field(speed if n is None else n, pitch))
        pitch, speed = float(out.pitch_setpoint), float(out.shaft_speed_setpoint)
        outs.append(out)
    return outs


def test_steady_standard_logic_holds_the_table_setpoints_and_the_feedforward_signal():
    ctl = controller()
    ctl.reset(50.0)
    out = ctl(DT, 50.0, 0, field(table_n(50.0), table_phi(50.0)))
    assert out.logic == LOGIC_STANDARD and out.selected == 0
    assert_allclose(out.shaft_speed_setpoint, table_n(50.0))
    assert_allclose(out.pitch_setpoint, table_phi(50.0))
    sr = CONFIG.speed_regulation
    s_ff = (table_n(50.0) * sr.gear_ratio - sr.engine_idle_rpm * RPM) / (
        (sr.engine_rated_rpm - sr.engine_idle_rpm) * RPM
    )
    assert_allclose(out.engine_signal, s_ff, rtol=1e-12)
    assert out.pitch_command == 0.0 and out.pitch_reduction == 0.0


def test_lever_movement_reaches_the_tables_through_the_ramps():
    ctl = controller()
    outs = follow(ctl, 30.0, 2.0)
    # Pitch channel: 2.5 %/s within +-40 %; rpm channel: 10 %/s below 40 %.
    assert_allclose(outs[-1].lever_pitch_ramped, 5.0, atol=1e-9)
    assert_allclose(outs[-1].lever_speed_ramped, 20.0, atol=1e-9)
    assert_allclose(outs[-1].combinator_pitch, table_phi(5.0))
    assert_allclose(outs[-1].shaft_speed_setpoint, table_n(20.0))


def test_slam_start_ramps_the_shaft_speed_setpoint_and_freezes_the_pitch_while_the_shaft_lags():
    ctl = controller()
    ctl.reset(0.0)
    outs = [ctl(DT, 100.0, 0, field(n=0.5, pitch=0.0)) for _ in range(100)]
    assert all(o.logic == LOGIC_SLAM_START and o.logic_phase == 2 for o in outs)
    t = DT * np.arange(1, 101)
    rate = CONFIG.slam_start.rpm_ramp_rpm_per_s * RPM
    assert_allclose([o.shaft_speed_setpoint for o in outs], table_n(0.0) + rate * t, rtol=1e-12)
    assert all(o.pitch_reference == 0.0 for o in outs)  # n_bar - n - delta_rpm > 0: frozen
    assert all(o.combinator_pitch > 0.0 for o in outs[20:])  # while the combinator would move on


def test_slam_start_from_astern_follows_the_combinator_up_to_zero_thrust():
    ctl = controller()
    ctl.reset(-100.0)
    out = ctl(DT, 100.0, 0, field(n=table_n(-100.0), pitch=-0.5))
    assert out.logic == LOGIC_SLAM_START and out.logic_phase == 1
    assert out.pitch_reference == out.combinator_pitch


def test_slam_start_hand_back_when_the_lever_leaves_full_ahead_is_bumpless():
    ctl = controller()
    ctl.reset(0.0)
    outs = follow(ctl, 100.0, 20.0) + follow(ctl, 60.0, 5.0)
    assert outs[round(20.0 / DT) - 1].logic == LOGIC_SLAM_START
    assert outs[round(20.0 / DT)].logic == LOGIC_STANDARD
    n_sp = np.array([o.shaft_speed_setpoint for o in outs])
    phi = np.array([o.pitch_reference for o in outs])
    handback = round(20.0 / DT)
    jump_without = abs(table_n(60.0) - n_sp[handback - 1])
    assert jump_without > 0.05  # what a plain switch to the combinator would do (rev/s): 4.7 rpm
    assert np.max(np.abs(np.diff(n_sp[handback - 5 : handback + 20]))) < 0.01
    assert np.max(np.abs(np.diff(phi[handback - 5 : handback + 20]))) < 0.01


def test_slam_start_completes_and_hands_back_to_full_ahead_on_the_table():
    quick = set_by_dotted_name(CONFIG, "slam_start.rpm_ramp_rpm_per_s", 10.0)  # 9 s of ramp
    ctl = controller(set_by_dotted_name(quick, "slam_start.delta_rpm", 10.0))
    ctl.reset(0.0)
    outs = follow(ctl, 100.0, 20.0)  # the pitch needs (1.4 + 0.07) / (Ki delta_n) = 18 s at 10 rpm
    assert outs[-1].logic == LOGIC_STANDARD
    assert outs[-1].shaft_speed_setpoint == pytest.approx(table_n(100.0))
    assert outs[-1].pitch_setpoint == pytest.approx(table_phi(100.0))
    assert any(o.logic == LOGIC_SLAM_START for o in outs)


def test_crash_stop_idles_the_engine_and_holds_the_pitch_while_the_shaft_is_above_n_th():
    ctl = controller()
    ctl.reset(100.0, engine_signal=1.0)
    outs = [ctl(DT, -100.0, 0, field(n=N_TH + 0.3, pitch=1.4)) for _ in range(40)]
    assert all(o.logic == LOGIC_CRASH_STOP and o.idle_forced and o.engine_signal == 0.0 for o in outs)
    assert all(o.pitch_reference == table_phi(100.0) for o in outs)
    # Released only below n_th minus the idle switch's hysteresis band (the ship file's).
    band = CONFIG.crash_stop.idle_band_rpm / 60.0
    within = ctl(DT, -100.0, 0, field(n=N_TH - 0.5 * band, pitch=1.4))
    assert within.idle_forced and within.pitch_reference < table_phi(100.0)  # the pitch falls below n_th
    below = ctl(DT, -100.0, 0, field(n=N_TH - band - 0.05, pitch=1.4))
    assert not below.idle_forced and below.pitch_reference < table_phi(100.0)


def test_crash_stop_returns_to_the_combinator_below_phi_0_without_a_jump_and_hands_back_astern():
    quick = CONFIG
    for key, n in (("pitch_pct_per_s", 20), ("rpm_acceleration_pct_per_s", 10), ("rpm_deceleration_pct_per_s", 10)):
        quick = set_by_dotted_name(quick, f"ramps.{key}", [20.0] * n)  # the standard chain astern in 10 s
    ctl = controller(set_by_dotted_name(quick, "crash_stop.ki", 1.0))
    ctl.reset(100.0, engine_signal=1.0)
    outs = follow(ctl, -100.0, 20.0, n=N_TH - 0.5)
    phases = [(int(o.logic), int(o.logic_phase)) for o in outs]
    assert (LOGIC_CRASH_STOP, 1) in phases and (LOGIC_CRASH_STOP, 2) in phases
    assert phases[-1] == (LOGIC_STANDARD, 0)
    phi = np.array([o.pitch_reference for o in outs])
    assert np.max(np.abs(np.diff(phi))) < 0.03  # no jump: at most a cycle of the ramp or the PID
    assert outs[-1].pitch_setpoint == pytest.approx(table_phi(-100.0))
    assert outs[-1].shaft_speed_setpoint == pytest.approx(table_n(-100.0))


def test_standard_scheme_never_uses_the_adaptive_logics():
    ctl = controller(set_by_dotted_name(CONFIG, "adaptive", False))
    ctl.reset(100.0, engine_signal=1.0)
    outs = [ctl(DT, -100.0, 0, field(n=N_TH + 0.3, pitch=1.4)) for _ in range(40)]
    assert all(o.logic == LOGIC_STANDARD and not o.idle_forced for o in outs)
    assert outs[0].engine_signal > 0.0
    assert outs[-1].pitch_reference == outs[-1].combinator_pitch


def test_shaft_over_torque_reduces_pitch_and_engages_the_shaft_torque_protection():
    ctl = controller()
    ctl.reset(100.0, engine_signal=1.0)
    outs = [ctl(DT, 100.0, 0, field(n=table_n(100.0), pitch=1.4, qs=1.1 * QS_LIM)) for _ in range(20)]
    assert all(o.pitch_reduction > 0.0 for o in outs)
    assert_allclose(outs[-1].pitch_setpoint, outs[-1].pitch_reference - outs[-1].pitch_reduction)
    assert outs[-1].selected == 2
    assert outs[-1].pitch_reduction <= CONFIG.pitch_reduction.delta_phi


def test_engine_over_torque_selects_the_engine_torque_protection():
    ctl = controller()
    ctl.reset(100.0, engine_signal=1.0)
    out = [ctl(DT, 100.0, 0, field(n=table_n(100.0), pitch=1.4, qe=1.05 * QE_LIM)) for _ in range(5)][-1]
    assert out.selected == 1 and out.engine_signal < 1.0
    assert out.s2 < out.s1


def test_mode_change_moves_the_setpoints_to_the_other_table_at_the_transfer_rates():
    ctl = controller()
    ctl.reset(20.0, mode=0)
    before = ctl(DT, 20.0, 0, field(table_n(20.0), table_phi(20.0)))
    after = ctl(DT, 20.0, 1, field(table_n(20.0), table_phi(20.0)))
    rate = CONFIG.combinator.transfer_rate_pitch_per_s
    assert_allclose(abs(after.pitch_reference - before.pitch_reference), rate * DT, rtol=1e-9)
    later = [ctl(DT, 20.0, 1, field(table_n(20.0), table_phi(20.0))) for _ in range(round(6.0 / DT))][-1]
    manoeuvring = np.asarray(CONFIG.combinator.manoeuvring.pitch_ratio)
    assert later.pitch_reference == pytest.approx(float(lookup_table(20.0, manoeuvring)))


def test_a_refused_set_names_the_parameter_once_and_says_why_in_plain_words() -> None:
    with pytest.raises(ValueError) as raised:
        set_by_dotted_name(CONFIG, "speed_regulation.kp", "abc")
    assert str(raised.value) == "invalid value 'abc' for automation parameter 'speed_regulation.kp': not a number"
    with pytest.raises(ValueError) as raised:
        set_by_dotted_name(CONFIG, "speed_regulation.kp", -1.0)
    assert str(raised.value).endswith("'speed_regulation.kp': must be at least 0")
