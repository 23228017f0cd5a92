"""The ship controller (two shaftlines, a batch of variants) and its configuration."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from pydantic import ValidationError

import server_controller.adaptive
import server_controller.blocks
import server_controller.config
import server_controller.shaftline
import server_controller.ship_controller
from runtime.jit import COMPILED
from server_controller.adaptive import LOGIC_SLAM_START, LOGIC_STANDARD
from server_controller.config import (
    AutomationConfig,
    ParameterNameError,
    ParameterValueError,
    load_automation_config,
    parameter_count,
    set_by_dotted_name,
    tuning_parameter_names,
)
from server_controller.shaftline import ShaftMeasurements
from runtime.jit import list_get
from server_controller.ship_controller import MODELS, Resume, ShipController, make_controller

SHIP_AUTOMATION = Path(__file__).resolve().parents[2] / "ships" / "frigate.toml"
CONFIG = load_automation_config(SHIP_AUTOMATION)
DT = CONFIG.cycle_time_s
QS_LIM = CONFIG.limits.shaft_torque_limit_nm
QE_LIM = CONFIG.limits.engine_torque_limit_nm


def measurements(n, pitch, qe, qs) -> ShaftMeasurements:
    n = np.asarray(n, dtype=float)
    return ShaftMeasurements(
        shaft_speed=n,
        pitch=np.asarray(pitch, float),
        engine_torque=np.asarray(qe, float),
        shaft_torque=np.asarray(qs, float),
        engine_speed=5.75 * n,
    )


# -------------------------------------------------------------------- ship controller


def test_two_sides_loaded_differently_get_different_pitch_reductions():
    ship = ShipController.from_configs([CONFIG])
    ship.reset(100.0, engine_signal=1.0)
    # A tight turn: the port (inner) shaft is over its torque limit, starboard is not.
    n_full = CONFIG.combinator.cruising.shaft_speed_rpm[-1] / 60.0
    meas = measurements(
        [[n_full, n_full]], [[1.4, 1.4]], [[0.9 * QE_LIM, 0.8 * QE_LIM]], [[1.08 * QS_LIM, 0.85 * QS_LIM]]
    )
    for _ in range(40):
        out = ship.step(DT, [100.0], [0], meas)
    port, stbd = out.pitch_reduction[0]
    assert port > 0.0 and stbd == 0.0
    assert out.pitch_setpoint[0, 0] < out.pitch_setpoint[0, 1]
    assert_array_equal(out.selected, [[2, 0]])


def test_a_held_shaftline_keeps_its_state_while_the_other_goes_on_as_if_alone():
    held, free = ShipController.from_configs([CONFIG]), ShipController.from_configs([CONFIG])
    meas = measurements([[1.5, 1.5]], [[0.5, 0.5]], [[2e4, 2e4]], [[2e5, 2e5]])
    for _ in range(20):
        out = held.step(DT, [60.0], [0], meas, held=(True, False))
        ref = free.step(DT, [60.0], [0], meas)
    first = held.step(DT, [60.0], [0], meas, held=(True, False))
    # the held port side is still at its first cycle's step; starboard went on as the free one's did
    assert_allclose(first.lever_speed_ramped[0, 0], out.lever_speed_ramped[0, 0])
    assert out.lever_speed_ramped[0, 1] == ref.lever_speed_ramped[0, 1] > out.lever_speed_ramped[0, 0]
    assert out.engine_signal[0, 1] == ref.engine_signal[0, 1]


def test_ship_controller_repeats_the_lever_on_both_sides_and_returns_batch_by_side_arrays():
    ship = ShipController.from_configs([CONFIG, CONFIG, CONFIG])
    meas = measurements(np.full((3, 2), 2.0), np.zeros((3, 2)), np.full((3, 2), 1e4), np.full((3, 2), 1e5))
    out = ship.step(DT, [0.0, 50.0, -50.0], [0, 0, 1], meas)
    for name in ("engine_signal", "pitch_command", "shaft_speed_setpoint", "pitch_setpoint", "logic", "selected", "s1"):
        assert getattr(out, name).shape == (3, 2), name
    assert_array_equal(out.lever_pitch_ramped[:, 0], out.lever_pitch_ramped[:, 1])
    assert out.lever_pitch_ramped[1, 0] > 0.0 > out.lever_pitch_ramped[2, 0]
    assert 0.0 <= out.engine_signal.min() and out.engine_signal.max() <= 1.0
    assert -1.0 <= out.pitch_command.min() and out.pitch_command.max() <= 1.0


def test_batch_variants_use_their_own_delta_rpm():
    tight = set_by_dotted_name(CONFIG, "slam_start.delta_rpm", 2.0)
    loose = set_by_dotted_name(CONFIG, "slam_start.delta_rpm", 20.0)
    ship = ShipController.from_configs([tight, loose])
    ship.reset(0.0)
    n_lag = (CONFIG.combinator.cruising.shaft_speed_rpm[10] - 10.0) / 60.0  # 10 rpm below the ramp's start
    meas = measurements(np.full((2, 2), n_lag), np.zeros((2, 2)), np.full((2, 2), 1e4), np.full((2, 2), 1e5))
    for _ in range(20):
        out = ship.step(DT, [100.0, 100.0], [0, 0], meas)
    assert_array_equal(out.logic, np.full((2, 2), LOGIC_SLAM_START))
    assert np.all(out.pitch_reference[0] == 0.0)  # 10 rpm behind with a 2 rpm tolerance: frozen
    assert np.all(out.pitch_reference[1] > 0.0)  # within a 20 rpm tolerance: the pitch grows


def test_batch_variants_can_run_the_standard_and_the_adaptive_scheme_side_by_side():
    ship = ShipController.from_configs([set_by_dotted_name(CONFIG, "adaptive", False), CONFIG])
    ship.reset(0.0)
    meas = measurements(np.full((2, 2), 1.8), np.zeros((2, 2)), np.full((2, 2), 1e4), np.full((2, 2), 1e5))
    out = ship.step(DT, [100.0, 100.0], [0, 0], meas)
    assert_array_equal(out.logic, [[LOGIC_STANDARD] * 2, [LOGIC_SLAM_START] * 2])


def test_batch_must_share_one_cycle_time():
    with pytest.raises(ValueError, match="cycle time"):
        ShipController.from_configs([CONFIG, set_by_dotted_name(CONFIG, "cycle_time_s", 0.1)])


def test_ship_controller_cycle_time_comes_from_the_configuration():
    assert ShipController.from_configs([CONFIG]).cycle_time == CONFIG.cycle_time_s == 0.05


# ----------------------------------------------------------------------- configuration


def test_reference_ship_automation_section_is_valid_and_consistent_with_the_ship_data():
    sr = CONFIG.speed_regulation
    rated_shaft_rpm = sr.engine_rated_rpm / sr.gear_ratio
    for mode in (CONFIG.combinator.cruising, CONFIG.combinator.manoeuvring):
        assert_allclose(mode.shaft_speed_rpm[-1], rated_shaft_rpm, rtol=1e-3)  # full ahead = rated speed
        assert mode.pitch_ratio[-1] == 1.4  # the design pitch
        assert mode.pitch_ratio[10] == CONFIG.zero_thrust_pitch_ratio  # lever 0 is zero thrust
    assert_allclose(CONFIG.limits.engine_torque_limit_nm, 10e6 / (2 * np.pi * 1150 / 60), rtol=1e-4)
    mcr_on_the_shaft = CONFIG.limits.engine_torque_limit_nm * sr.gear_ratio
    assert 1.0 < CONFIG.limits.shaft_torque_limit_nm / mcr_on_the_shaft < 1.2


def test_set_by_dotted_name_returns_a_new_validated_config():
    new = set_by_dotted_name(CONFIG, "crash_stop.threshold_rpm", "150")
    assert new.crash_stop.threshold_rpm == 150.0
    assert CONFIG.crash_stop.threshold_rpm != 150.0
    item = set_by_dotted_name(CONFIG, "ramps.pitch_pct_per_s.7", 3.0)
    assert item.ramps.pitch_pct_per_s[7] == 3.0 and item.ramps.pitch_pct_per_s[6] == CONFIG.ramps.pitch_pct_per_s[6]


def test_set_by_dotted_name_rejects_an_unknown_name_and_names_it():
    with pytest.raises(ParameterNameError, match=r"slam_start\.delta_rmp") as info:
        set_by_dotted_name(CONFIG, "slam_start.delta_rmp", 5.0)
    assert "slam_start.delta_rpm" in str(info.value)  # the close match is suggested
    with pytest.raises(KeyError):
        set_by_dotted_name(CONFIG, "ramps.pitch_pct_per_s.20", 1.0)


@pytest.mark.parametrize(
    "key, value, reason",
    [
        ("slam_start.delta_rpm", -1.0, "must be above 0"),
        ("ramps.rpm_acceleration_pct_per_s", [1.0] * 9, "exactly 10"),
        ("ramps.pitch_pct_per_s.3", 0.0, "positive"),
        ("combinator.cruising.pitch_ratio.12", 2.0, "non-decreasing"),
        ("combinator.manoeuvring.shaft_speed_rpm.10", 60.0, "governor range"),
        ("limits.shaft_torque_limit_nm", "lots", "number"),
        ("adaptive", "perhaps", "not true or false"),
    ],
)
def test_set_by_dotted_name_rejects_a_bad_value_and_names_the_key(key, value, reason):
    with pytest.raises(ParameterValueError, match=reason) as info:
        set_by_dotted_name(CONFIG, key, value)
    assert key in str(info.value)
    assert isinstance(info.value, ValueError) and info.value.key == key


def test_every_listed_parameter_name_can_be_set():
    names = tuning_parameter_names(CONFIG)
    assert len(names) == len(set(names))
    for name in names:
        assert set_by_dotted_name(CONFIG, name, _get(CONFIG, name)) == CONFIG, name
    for must in (
        "slam_start.delta_rpm",
        "crash_stop.threshold_rpm",
        "zero_thrust_pitch_ratio",
        "pitch_reduction.delta_phi",
        "adaptive",
    ):
        assert must in names


def _get(config: AutomationConfig, dotted: str):
    node = config.model_dump()
    for part in dotted.split("."):
        node = node[int(part)] if isinstance(node, (list, tuple)) else node[part]
    return node


def test_config_rejects_unknown_keys_and_wrong_table_lengths():
    data = CONFIG.model_dump()
    data["speed_regulation"]["kq"] = 1.0
    with pytest.raises(ValidationError, match="kq"):
        AutomationConfig.model_validate(data)
    data = CONFIG.model_dump()
    data["combinator"]["cruising"]["shaft_speed_rpm"] = data["combinator"]["cruising"]["shaft_speed_rpm"][:20]
    with pytest.raises(ValidationError, match="exactly 21"):
        AutomationConfig.model_validate(data)


def test_parameter_count_follows_the_paper_structure():
    count = parameter_count(CONFIG)
    assert count.combinator_points == 2 * (21 + 21)  # two modes, n_c and phi_c tables
    assert count.ramp_slopes == 10 + 10 + 20
    assert count.pid_gains == 4 * 3  # Kp, Ki, Kd of S1, S2, S3 and the pitch reduction
    assert count.standard == count.combinator_points + count.ramp_slopes + count.pid_gains
    assert count.adaptive_primary == 2  # delta_rpm and n_th
    assert count.adaptive < count.standard
    assert_allclose(count.reduction, 1.0 - count.adaptive / count.standard)


@pytest.mark.parametrize(
    "module",
    [
        server_controller.blocks,
        server_controller.adaptive,
        server_controller.shaftline,
        server_controller.ship_controller,
        server_controller.config,
    ],
)
def test_public_modules_export_what_they_define(module):
    for name in module.__all__:
        assert hasattr(module, name), name
        assert getattr(module, name).__doc__ or not callable(getattr(module, name)), name


def test_live_tuning_changes_the_adaptive_parameters_and_keeps_the_state():
    from offline.shipfile import load_ship

    ctrl = ShipController.from_configs([load_ship().automation])
    ctrl.set_tuning(delta_rpm=3.0, threshold_rpm=110.0, delta_phi=0.05, adaptive=False)
    (p,) = ctrl.params
    np.testing.assert_allclose(p.slam_start.delta_speed, 3.0 / 60.0)
    np.testing.assert_allclose(p.crash_stop.threshold_speed, 110.0 / 60.0)
    np.testing.assert_allclose(p.pitch_reduction.delta_phi, 0.05)
    assert not p.adaptive
    ctrl.set_tuning(adaptive=True)
    assert ctrl.params[0].adaptive
    np.testing.assert_allclose(ctrl.params[0].slam_start.delta_speed, 3.0 / 60.0)
    # the parameters the kernels step with are those in force
    stepped = list_get(ctrl.kernel_data[1], 0)
    assert stepped.adaptive and stepped.crash_stop.threshold_speed == ctrl.params[0].crash_stop.threshold_speed
    assert stepped.slam_start.delta_speed == ctrl.params[0].slam_start.delta_speed


def _bits(params) -> list[bytes]:
    """Every leaf of a parameter NamedTuple as its bytes, in field order."""
    if isinstance(params, tuple):
        return [b for field in params for b in _bits(field)]
    return [np.asarray(params).tobytes()]


@pytest.mark.parametrize(("delta_rpm", "threshold_rpm"), [(23.0, 111.0), (31.0, 124.0), (46.0, 139.0)])
def test_live_tuning_to_the_configured_values_gives_the_built_parameters_bit_for_bit(delta_rpm, threshold_rpm):
    # rpm values whose x / 60 and x * (1 / 60) round apart: the live path must convert as the builder does
    assert delta_rpm / 60.0 != delta_rpm * (1.0 / 60.0) and threshold_rpm / 60.0 != threshold_rpm * (1.0 / 60.0)
    tuned = set_by_dotted_name(CONFIG, "slam_start.delta_rpm", delta_rpm)
    tuned = set_by_dotted_name(tuned, "crash_stop.threshold_rpm", threshold_rpm)
    ctrl = ShipController.from_configs([CONFIG])
    ctrl.set_tuning(
        delta_rpm=delta_rpm, threshold_rpm=threshold_rpm, delta_phi=tuned.pitch_reduction.delta_phi, adaptive=tuned.adaptive
    )
    assert _bits(ctrl.params[0]) == _bits(server_controller.shaftline.shaftline_params(tuned))


def test_live_tuning_takes_effect_on_the_next_cycle_without_a_restart():
    ctrl = ShipController.from_configs([CONFIG])
    ctrl.reset(100.0, engine_signal=1.0)
    n_th = CONFIG.crash_stop.threshold_rpm / 60.0
    fast = measurements([[1.1 * n_th] * 2], [[1.4, 1.4]], [[0.3 * QE_LIM] * 2], [[0.3 * QS_LIM] * 2])
    assert np.all(ctrl.step(DT, [-100.0], [0], fast).idle_forced)  # n > n_th: the engine idles
    # n_th raised past the shaft by more than the idle switch's hysteresis band: released at once
    ctrl.set_tuning(threshold_rpm=1.1 * CONFIG.crash_stop.threshold_rpm + CONFIG.crash_stop.idle_band_rpm + 5.0)
    assert not np.any(ctrl.step(DT, [-100.0], [0], fast).idle_forced)  # now n < n_th - band


def test_make_controller_refuses_an_unknown_model_and_one_the_process_was_not_started_for():
    with pytest.raises(ValueError, match="unknown controller model 'fast'"):
        make_controller("fast", CONFIG)  # type: ignore[arg-type]
    other = MODELS[1] if COMPILED else MODELS[0]
    with pytest.raises(ValueError, match="HIL_BENCH_PURE"):
        make_controller(other, CONFIG)  # type: ignore[arg-type]


# -------------------------------------------------------------------- warm restart in a crash stop


def _crash_stop_under_way(ship: ShipController, meas: ShaftMeasurements) -> server_controller.shaftline.ShaftlineOutputs:
    """From full ahead, the lever to -100 % and 40 cycles of the crash stop's phase 1 under ``meas``."""
    ship.reset(100.0, engine_signal=0.9)
    for _ in range(5):
        ship.step(DT, [100.0], [0], meas)
    for _ in range(40):
        out = ship.step(DT, [-100.0], [0], meas)
    return out


MODEL = "compiled" if COMPILED else "numpy"  # as this process imported the models


def test_a_warm_restart_takes_a_crash_stop_under_way_up_again_from_its_pitch_setpoint() -> None:
    from server_controller.adaptive import LOGIC_CRASH_STOP

    model = MODEL

    n_th = CONFIG.crash_stop.threshold_rpm / 60.0
    fast = measurements([[1.2 * n_th, 1.2 * n_th]], [[1.0, 1.0]], [[0.3 * QE_LIM] * 2], [[0.3 * QS_LIM] * 2])
    slow = measurements([[0.8 * n_th, 0.8 * n_th]], [[0.9, 0.9]], [[0.3 * QE_LIM] * 2], [[0.3 * QS_LIM] * 2])
    original = make_controller(model, CONFIG)  # type: ignore[arg-type]
    held = _crash_stop_under_way(original, fast)
    assert_array_equal(held.logic, [[LOGIC_CRASH_STOP] * 2])
    restarted, standard = make_controller(model, CONFIG), make_controller(model, CONFIG)  # type: ignore[arg-type]
    restarted.reset([-100.0], [0], held.engine_signal, Resume(crash_stop_pitch=held.pitch_setpoint))
    standard.reset([-100.0], [0], held.engine_signal)
    a, b, c = (x.step(DT, [-100.0], [0], fast) for x in (original, restarted, standard))
    assert_array_equal(b.logic, a.logic)  # the crash stop goes on ...
    assert_allclose(b.pitch_setpoint, a.pitch_setpoint, rtol=0, atol=1e-12)  # ... its pitch frozen where it was (n > n_th)
    assert_array_equal(b.engine_signal, a.engine_signal)  # the engine at idle, as the logic orders
    assert_array_equal(c.logic, [[LOGIC_STANDARD] * 2])  # without it, the standard scheme
    assert np.all(c.pitch_setpoint < held.pitch_setpoint - 0.1)  # which reverses the pitch at once
    for _ in range(60):  # n below n_th: the pitch may come down, on both alike
        a, b = original.step(DT, [-100.0], [0], slow), restarted.step(DT, [-100.0], [0], slow)
        assert_array_equal(b.logic, a.logic)
        assert_allclose(b.pitch_setpoint, a.pitch_setpoint, rtol=0, atol=0.02)
    assert np.all(b.pitch_setpoint < held.pitch_setpoint - 0.05)


def test_a_crash_stop_taken_up_again_hands_back_if_the_lever_has_left_full_astern() -> None:
    n_th = CONFIG.crash_stop.threshold_rpm / 60.0
    fast = measurements([[1.2 * n_th, 1.2 * n_th]], [[1.0, 1.0]], [[0.3 * QE_LIM] * 2], [[0.3 * QS_LIM] * 2])
    from server_controller.adaptive import LOGIC_CRASH_STOP

    resume = Resume(crash_stop_pitch=np.array([[0.9, np.nan]]))  # port taken up again, starboard not
    ship = ShipController.from_configs([CONFIG])
    ship.reset([-100.0], [0], 0.2, resume)
    assert_array_equal(ship.step(DT, [-100.0], [0], fast).logic, [[LOGIC_CRASH_STOP, LOGIC_STANDARD]])  # the lever still there
    ship.reset([0.0], [0], 0.2, resume)
    out = ship.step(DT, [0.0], [0], fast)
    assert_array_equal(out.logic, [[LOGIC_STANDARD] * 2])


def test_a_warm_restart_takes_a_slam_start_under_way_up_again_from_its_speed_ramp() -> None:
    model = MODEL

    n_max = CONFIG.combinator.cruising.shaft_speed_rpm[-1] / 60.0
    meas = measurements([[0.5 * n_max] * 2], [[0.6, 0.6]], [[0.5 * QE_LIM] * 2], [[0.4 * QS_LIM] * 2])
    original = make_controller(model, CONFIG)  # type: ignore[arg-type]
    original.reset([30.0], [0], 0.3)
    for _ in range(5):
        original.step(DT, [30.0], [0], meas)
    for _ in range(40):
        held = original.step(DT, [100.0], [0], meas)
    assert_array_equal(held.logic, [[LOGIC_SLAM_START] * 2])
    assert np.all(held.shaft_speed_setpoint < 0.95 * n_max)  # n_bar still on its ramp
    restarted, standard = make_controller(model, CONFIG), make_controller(model, CONFIG)  # type: ignore[arg-type]
    restarted.reset([100.0], [0], held.engine_signal, Resume(slam_start_speed=held.shaft_speed_setpoint))
    standard.reset([100.0], [0], held.engine_signal)
    for k in range(20):
        a, b = original.step(DT, [100.0], [0], meas), restarted.step(DT, [100.0], [0], meas)
        assert_array_equal(b.logic, a.logic)  # the slam start goes on ...
        assert_allclose(b.shaft_speed_setpoint, a.shaft_speed_setpoint, rtol=1e-12, err_msg=f"cycle {k}")  # ... n_bar on its ramp
    c = standard.step(DT, [100.0], [0], meas)
    assert_array_equal(c.logic, [[LOGIC_STANDARD] * 2])  # without it, the standard scheme
    assert np.all(c.shaft_speed_setpoint > held.shaft_speed_setpoint + 0.05 * n_max)  # its setpoint at full speed at once
