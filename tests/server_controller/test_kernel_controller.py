"""The compiled ship-controller kernel (``server_controller.kernel``) pinned to its numpy reference.

The reference is ``ShipController.step`` (both shaftlines, each a ``ShaftlineController`` with
its adaptive logics) and, for the logics alone, ``adaptive.LeverTrigger`` / ``SlamStart`` /
``CrashStop``. Both are fed identical levers, modes and measurements; outputs must agree to
rtol 1e-12 (discrete ones exactly) and the state rows must round-trip into a reference that
then continues exactly where the kernel stopped. Measurements come from a cheap closed loop
(``ToyShafts``: a first-order shaft, an integrating pitch, torques ~ n^2, noisy, the two sides
loaded differently) driven by the reference's own commands, and from a numpy coupled run of the
plant (``offline.manoeuvres.prepare``).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from offline.coupling import measure
from offline.manoeuvres import crash_stop, prepare, slam_start, steady_point
from offline.shipfile import load_ship
from server_controller import _kernel_blocks as kb
from server_controller import kernel as K
from server_controller.adaptive import (
    CrashStop,
    LeverTrigger,
    LeverTriggerParams,
    SlamStart,
)
from server_controller.config import AutomationConfig, set_by_dotted_name
from server_controller.shaftline import (
    ShaftlineOutputs,
    ShaftlineParams,
    ShaftMeasurements,
)
from server_controller.ship_controller import ShipController

SHIPS = Path(__file__).resolve().parents[2] / "ships"
DIESEL_SHIP = load_ship()
GT_SHIP = load_ship(SHIPS / "frigate_gt.toml")
DIESEL = DIESEL_SHIP.automation
GAS_TURBINE = GT_SHIP.automation
DT = DIESEL.cycle_time_s
RTOL = 1e-12
DISCRETE = ("selected", "idle_forced", "logic", "logic_phase")


def variant(config: AutomationConfig, *groups: dict[str, object]) -> AutomationConfig:
    """``config`` with the dotted-name parameters of ``groups`` set."""
    for values in groups:
        for key, value in values.items():
            config = set_by_dotted_name(config, key, value)
    return config


# Variants that reach every branch within a short run: a fast slam start that completes, a fast
# crash stop, derivative terms (the filters' exp), tracking gains, no feedforward, no window.
FAST_SLAM = {"slam_start.rpm_ramp_rpm_per_s": 30.0, "slam_start.ki": 8.0, "slam_start.kp": 0.2, "slam_start.kd": 0.002}
FAST_CRASH = {"crash_stop.threshold_rpm": 160.0, "crash_stop.ki": 3.0, "crash_stop.kp": 0.1, "crash_stop.kd": 0.001}
DERIVATIVE = {
    "speed_regulation.kd": 0.05,
    "engine_torque_protection.kd": 2e-7,
    "shaft_torque_protection.kd": 1e-8,
    "pitch_reduction.kd": 5e-8,
    "pitch_reduction.derivative_filter_s": 0.0,
}
BATCH: tuple[AutomationConfig, ...] = (
    DIESEL,
    GAS_TURBINE,
    DIESEL.model_copy(update={"adaptive": False}),
    variant(GAS_TURBINE, FAST_SLAM, FAST_CRASH, DERIVATIVE),
    variant(DIESEL, FAST_SLAM, FAST_CRASH, {"speed_regulation.feedforward": False, "slam_start.trigger_window_s": 0.0}),
    variant(
        DIESEL,
        FAST_CRASH,
        {
            "speed_regulation.tracking_gain_per_s": 3.0,
            "engine_torque_protection.tracking_gain_per_s": 50.0,
            "pitch_reduction.tracking_gain_per_s": 0.0,
            "combinator.transfer_rate_pitch_per_s": 1.0,
        },
    ),
)


# ----------------------------------------------------------------------- toy closed loop


class ToyShafts:
    """A plausible, cheap pair of shaftlines per ship for closing the loop around the controller.

    Shaft speed lags the governor's speed setpoint (tau 1.5 s at S > 0, a slow 6 s run-down at
    idle, so a crash stop spends a while above n_th), the pitch integrates the valve at 0.12 P/D
    per s, QS ~ n^2 (0.15 + |phi|) the port shaft loaded 12 % more (a turn: over QS_lim at full ahead), QE the shaft's
    share through the gear plus an acceleration term; measurements carry a little noise.
    """

    def __init__(self, configs: Sequence[AutomationConfig], lever: np.ndarray, mode: np.ndarray, seed: int) -> None:
        params = ShaftlineParams.from_configs(configs)
        self.gear = params.gear_ratio
        self.idle, self.rated = params.engine_idle_speed, params.engine_rated_speed
        self.qs_lim, self.qe_lim = params.shaft_torque_limit, params.engine_torque_limit
        n0, phi0 = steady_point(params, lever, mode)
        self.n = np.broadcast_to(n0, (len(configs), 2)).copy()
        self.phi = np.broadcast_to(phi0, (len(configs), 2)).copy()
        self.dn = np.zeros_like(self.n)
        self.load = np.array([[1.12, 0.95]])
        self.n_full = self.rated / self.gear
        self.rng = np.random.default_rng(seed)

    def measure(self) -> ShaftMeasurements:
        """What the controller reads now."""
        noise = lambda scale: scale * self.rng.standard_normal(self.n.shape)
        qs = 0.95 * self.qs_lim * self.load * (self.n / self.n_full) ** 2 * (0.15 + np.abs(self.phi)) / 1.55
        qe = (qs / self.gear) * (1.0 + 4.0 * self.dn / self.n_full)
        return ShaftMeasurements(
            shaft_speed=self.n + noise(0.002),
            pitch=self.phi + noise(0.002),
            engine_torque=qe * (1.0 + noise(0.01)),
            shaft_torque=qs * (1.0 + noise(0.01)),
            engine_speed=self.gear * self.n,
        )

    def advance(self, out: ShaftlineOutputs, dt: float) -> None:
        """Move the shafts and the pitch by one controller cycle under ``out``'s commands."""
        n_set = (self.idle + out.engine_signal * (self.rated - self.idle)) / self.gear
        tau = np.where(out.engine_signal > 0.0, 1.5, 6.0)
        self.dn = (n_set - self.n) / tau
        self.n = self.n + dt * self.dn
        self.phi = np.clip(self.phi + dt * 0.12 * out.pitch_command, -1.0, 1.45)


def meas_row(m: ShaftMeasurements) -> np.ndarray:
    """Measurement rows (B, MEAS_SIZE) of the kernel from the reference's (B, 2) measurements."""
    names = ("shaft_speed", "pitch", "engine_torque", "shaft_torque", "engine_speed")
    offsets = (K.M_SHAFT_SPEED, K.M_PITCH, K.M_ENGINE_TORQUE, K.M_SHAFT_TORQUE, K.M_ENGINE_SPEED)
    b = np.shape(m.shaft_speed)[0]
    row = np.empty((b, K.MEAS_SIZE))
    for name, k in zip(names, offsets, strict=True):
        row[:, k : k + 2] = np.broadcast_to(np.asarray(getattr(m, name), dtype=np.float64), (b, 2))
    return row


def program(segments: Sequence[tuple[int, float, float]], batch: int) -> tuple[np.ndarray, np.ndarray]:
    """Lever and mode (T, B) from (cycles, lever %, mode) segments, the same for every ship."""
    lever = np.concatenate([np.full(c, lv) for c, lv, _ in segments])
    mode = np.concatenate([np.full(c, md) for c, _, md in segments])
    return np.repeat(lever[:, None], batch, 1), np.repeat(mode[:, None], batch, 1)


def closed_loop(
    ctrl: ShipController, plant: ToyShafts, lever: np.ndarray, mode: np.ndarray
) -> tuple[np.ndarray, list[ShaftlineOutputs]]:
    """Run the reference around the toy shafts; the measurements it read (T, B, 10) and its outputs."""
    rows, outs = np.empty(lever.shape + (K.MEAS_SIZE,)), []
    for t in range(lever.shape[0]):
        m = plant.measure()
        rows[t] = meas_row(m)
        out = ctrl.step(DT, lever[t], mode[t], m)
        outs.append(out)
        plant.advance(out, DT)
    return rows, outs


def run_kernel(
    x: np.ndarray, p: np.ndarray, lever: np.ndarray, mode: np.ndarray, meas: np.ndarray
) -> ShaftlineOutputs:
    """Advance the state rows ``x`` in place over the recorded inputs; the outputs as (T, B, 2) fields."""
    out = np.full(lever.shape + (K.OUT_SIZE,), np.nan)
    K.controller_steps(DT, lever, mode, meas, x, p, out)
    return K.unpack_outputs(out)


def assert_same_outputs(got: ShaftlineOutputs, want: Sequence[ShaftlineOutputs] | ShaftlineOutputs) -> None:
    """Kernel outputs equal the reference's: continuous to RTOL, discrete codes exactly, dtypes alike."""
    for name in K.OUTPUT_FIELDS:
        g = getattr(got, name)
        w = np.stack([getattr(o, name) for o in want]) if isinstance(want, Sequence) else getattr(want, name)
        assert g.dtype == w.dtype, name
        if name in DISCRETE:
            assert_array_equal(g, w, err_msg=name)
        else:
            assert_allclose(g, w, rtol=RTOL, atol=0.0, err_msg=name)


def assert_same_state(x: np.ndarray, ctrl: ShipController) -> None:
    """The kernel's state rows equal the reference controller's state (NaN where it has no history yet)."""
    assert_allclose(x, K.pack_state(ctrl), rtol=RTOL, atol=0.0, equal_nan=True)


def start(configs: Sequence[AutomationConfig], lever0: float, mode0: int, signal: float | None = None):
    """A reference controller reset at a lever and mode, its packed params and state rows."""
    ctrl = ShipController.from_configs(configs)
    b = len(configs)
    ctrl.reset(np.full(b, lever0), np.full(b, mode0), signal)
    return ctrl, K.pack_params(ctrl.params), K.pack_state(ctrl)


# ------------------------------------------------------------------------- trajectories

# Slam start from astern, lever pulled back to 50 % mid-manoeuvre and thrown up again, a mode
# change under way, a slam start to completion, then a crash stop with a reversal to full ahead
# in its phase 1, another crash stop through phase 2 to its hand-back, a mode change astern.
MANOEUVRES = [
    (10, -100.0, 0),
    (300, 100.0, 0),
    (40, 50.0, 0),
    (200, 100.0, 0),
    (100, 100.0, 1),
    (400, 100.0, 0),
    (120, -100.0, 0),
    (60, 100.0, 0),
    (600, -100.0, 0),
    (100, -100.0, 1),
    (60, -30.0, 1),
    (80, 69.0, 1),
    (120, 100.0, 1),
]


@pytest.fixture(scope="module")
def manoeuvre_run():
    """The reference around the toy shafts over ``MANOEUVRES`` for the whole ``BATCH``."""
    lever, mode = program(MANOEUVRES, len(BATCH))
    ctrl, p, x0 = start(BATCH, -100.0, 0)
    plant = ToyShafts(BATCH, lever[0], mode[0], seed=1)
    meas, outs = closed_loop(ctrl, plant, lever, mode)
    return ctrl, plant, p, x0, lever, mode, meas, outs


def test_manoeuvres_reach_every_logic_phase_and_governor_branch(manoeuvre_run):
    """The trajectory the kernel is checked on exercises what it must: else the comparison proves little."""
    *_, lever, _, _, outs = manoeuvre_run
    logic = np.stack([o.logic for o in outs])
    phase = np.stack([o.logic_phase for o in outs])
    selected = np.stack([o.selected for o in outs])
    for code, ph in ((1, 1), (1, 2), (2, 1), (2, 2)):
        assert np.any((logic == code) & (phase == ph)), (code, ph)
    assert not np.any(logic[:, 2] != 0), "adaptive off must stay standard"
    assert set(np.unique(selected)) == {0, 1, 2}
    assert np.any(np.stack([o.idle_forced for o in outs]))
    assert np.any(np.stack([o.pitch_reduction for o in outs]) > 0.0)
    # The slam start of the fast variants completes (n_bar at n_max, pitch at design) and hands back.
    fast, held = logic[:, 3, 0], (lever[:-1, 3] == 100.0) & (lever[1:, 3] == 100.0)
    assert np.any((fast[:-1] == 1) & (fast[1:] == 0) & held)


def test_controller_step_follows_the_reference_over_manoeuvres(manoeuvre_run):
    ctrl, _, p, x0, lever, mode, meas, outs = manoeuvre_run
    x = x0.copy()
    assert_same_outputs(run_kernel(x, p, lever, mode, meas), outs)
    assert_same_state(x, ctrl)


def test_reference_continues_exactly_from_the_unpacked_kernel_state(manoeuvre_run):
    ctrl, plant, p, x0, lever, mode, meas, _ = manoeuvre_run
    ctrl, plant = copy.deepcopy(ctrl), copy.deepcopy(plant)  # the fixture is shared
    x = x0.copy()
    run_kernel(x, p, lever, mode, meas)
    fresh = ShipController.from_configs(BATCH)
    K.unpack_state(x, fresh)
    assert_array_equal(K.pack_state(fresh), x)
    more_lever, more_mode = program([(60, 100.0, 0), (80, -100.0, 0), (60, 0.0, 1)], len(BATCH))
    rows, want = closed_loop(ctrl, plant, more_lever, more_mode)
    got = []
    for t in range(more_lever.shape[0]):
        m = ShaftMeasurements(*(rows[t, :, k : k + 2] for k in range(0, K.MEAS_SIZE, 2)))
        got.append(fresh.step(DT, more_lever[t], more_mode[t], m))
    assert_same_outputs(K.unpack_outputs(np.stack([_rows_of(o) for o in got])), want)
    assert_same_outputs(run_kernel(x, p, more_lever, more_mode, rows), want)


def _rows_of(out: ShaftlineOutputs) -> np.ndarray:
    """Output rows (B, OUT_SIZE) of a reference output (to compare through one helper)."""
    return np.concatenate([np.asarray(getattr(out, name), dtype=np.float64) for name in K.OUTPUT_FIELDS], axis=-1)


def test_controller_step_follows_a_numpy_coupled_run_of_both_ships():
    """Measurements of the real plant model (diesel and gas turbine), crash stop and slam start."""
    ships = [DIESEL_SHIP, GT_SHIP, DIESEL_SHIP, GT_SHIP]
    autos = [DIESEL, GAS_TURBINE, DIESEL, GAS_TURBINE.model_copy(update={"adaptive": False})]
    system, prog, _, _ = prepare(
        [s.plant for s in ships], autos, [crash_stop(), crash_stop(), slam_start(), slam_start(-100.0, mode=1)]
    )
    p, x = K.pack_params(system.controller.params), K.pack_state(system.controller)
    cycles = 240
    lever = np.repeat(prog.lever_pct[:, 0][None], cycles, 0)
    mode = np.repeat(prog.mode[None], cycles, 0)
    rows, outs = np.empty((cycles, len(ships), K.MEAS_SIZE)), []
    for t in range(cycles):
        rows[t] = meas_row(measure(system.state, system.params))
        out, _ = system.cycle(lever[t], mode[t], np.zeros(len(ships)))
        outs.append(out)
    assert_same_outputs(run_kernel(x, p, lever, mode, rows), outs)
    assert_same_state(x, system.controller)
    assert {1, 2} <= set(np.unique(np.stack([o.logic for o in outs])))


LEVERS = st.one_of(
    st.sampled_from([-100.0, 100.0, 0.0, 20.0, 20.5, 69.9, 70.0, -50.0, 100.0 - 5e-7, 130.0, -140.0]),
    st.floats(-110.0, 110.0),
)
SEGMENTS = st.lists(st.tuples(st.integers(1, 60), LEVERS, st.sampled_from([0.0, 1.0, 0.3, 0.5])), min_size=2, max_size=8)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    segments=SEGMENTS,
    lever0=st.sampled_from([0.0, 100.0, -100.0, 45.0]),
    mode0=st.sampled_from([0, 1]),
    seed=st.integers(0, 2**16),
    pick=st.lists(st.integers(0, len(BATCH) - 1), min_size=1, max_size=3),
)
def test_controller_step_follows_the_reference_over_drawn_lever_programs(segments, lever0, mode0, seed, pick):
    configs = [BATCH[i] for i in pick]
    lever, mode = program(segments, len(configs))
    ctrl, p, x = start(configs, lever0, mode0)
    meas, outs = closed_loop(ctrl, ToyShafts(configs, np.full(len(configs), lever0), np.full(len(configs), mode0), seed), lever, mode)
    assert_same_outputs(run_kernel(x, p, lever, mode, meas), outs)
    assert_same_state(x, ctrl)


# --------------------------------------------------------------- single steps, drawn states

@st.composite
def controller_states(draw: st.DrawFn, qe_lim: float, qs_lim: float, lever_pct: float = 0.0) -> np.ndarray:
    """A state row of one ship with every slot drawn over a wide range (flags and codes valid).

    The ramps sit at ``lever_pct`` (clipped) half of the time, so that the hand-back conditions
    (ramps at the lever, offsets zero) are met or missed by one slot at a time.
    """
    x = np.empty(K.CTRL_STATE_SIZE)
    lever = st.one_of(st.sampled_from([-100.0, 100.0, 0.0, 50.0]), st.floats(-100.0, 100.0))
    at_lever = st.one_of(st.just(float(np.clip(lever_pct, -100.0, 100.0))), lever)
    either_zero = lambda s: st.one_of(st.just(0.0), s)
    for i in range(2):
        x[K.S_RAMP_N + i] = draw(at_lever)
        x[K.S_RAMP_PHI + i] = draw(at_lever)
        kc = K.S_COMB + i * kb.COMBINATOR_STATE_SIZE
        x[kc + kb.COMBINATOR_MODE] = draw(st.sampled_from([0.0, 1.0]))
        x[kc + kb.COMBINATOR_O_N] = draw(either_zero(st.floats(-1.5, 1.5)))
        x[kc + kb.COMBINATOR_O_PHI] = draw(either_zero(st.floats(-1.0, 1.0)))
        for j, scale in enumerate((3.0, qe_lim, qs_lim)):
            kp = K.S_MIN_SELECT + i * kb.MIN_SELECT_STATE_SIZE + kb.MIN_SELECT_PID[j]
            x[kp + kb.PID_I] = draw(st.floats(-2.0, 2.0))
            x[kp + kb.PID_D] = draw(either_zero(st.floats(-0.5, 0.5)))
            x[kp + kb.PID_Y_PREV] = draw(st.one_of(st.just(np.nan), st.floats(0.0, 1.5 * scale)))
        kr = K.S_REDUCTION + i * kb.PITCH_REDUCTION_STATE_SIZE
        x[kr + kb.PID_I] = draw(st.floats(-0.3, 0.3))
        x[kr + kb.PID_D] = draw(either_zero(st.floats(-0.1, 0.1)))
        x[kr + kb.PID_Y_PREV] = draw(st.one_of(st.just(np.nan), st.floats(-1.5 * qs_lim, 0.0)))
        for k0, inc, sign, n_logic in (
            (K.S_SLAM + i * K.SLAM_STATE_SIZE, K.SLAM_INC, 1.0, 2),
            (K.S_CRASH + i * K.CRASH_STATE_SIZE, K.CRASH_DEC, -1.0, 1),
        ):
            x[k0 + K.TRIGGER_PREV] = draw(lever)
            x[k0 + K.TRIGGER_SINCE] = draw(st.one_of(st.just(np.inf), st.floats(0.0, 3.0)))
            x[k0 + inc + kb.INCREMENTAL_PID_U] = sign * draw(either_zero(st.floats(0.0, 2.5)))
            x[k0 + inc + kb.INCREMENTAL_PID_E1] = sign * draw(st.floats(0.0, 0.5))
            x[k0 + inc + kb.INCREMENTAL_PID_E2] = sign * draw(st.floats(0.0, 0.5))
            active = draw(st.booleans())
            x[k0 + (K.SLAM_ACTIVE if n_logic == 2 else K.CRASH_ACTIVE)] = float(active)
            x[k0 + (K.SLAM_PHASE if n_logic == 2 else K.CRASH_PHASE)] = draw(st.sampled_from([1.0, 2.0])) if active else 0.0
        ks = K.S_SLAM + i * K.SLAM_STATE_SIZE
        x[ks + K.SLAM_N_BAR] = draw(st.floats(0.5, 3.5))
        x[ks + K.SLAM_BASE] = draw(st.floats(-1.0, 1.5))
        x[K.S_CRASH + i * K.CRASH_STATE_SIZE + K.CRASH_BASE] = draw(st.floats(-1.0, 1.5))
        x[K.S_N_SP + i] = draw(st.floats(0.5, 3.5))
        x[K.S_PHI_REF + i] = draw(st.floats(-1.0, 1.5))
    return x


@st.composite
def measurements(draw: st.DrawFn, qe_lim: float, qs_lim: float) -> np.ndarray:
    """One ship's measurement row, wide: reverse shaft speed, pitch past the hub stops, torques up to 2x the limits."""
    row = np.empty(K.MEAS_SIZE)
    for i in range(2):
        row[K.M_SHAFT_SPEED + i] = draw(st.floats(-0.5, 4.0))
        row[K.M_PITCH + i] = draw(st.one_of(st.sampled_from([-0.07, -0.0700001]), st.floats(-1.2, 1.6)))
        row[K.M_ENGINE_TORQUE + i] = draw(st.floats(-0.5 * qe_lim, 2.0 * qe_lim))
        row[K.M_SHAFT_TORQUE + i] = draw(st.floats(-0.5 * qs_lim, 2.0 * qs_lim))
        row[K.M_ENGINE_SPEED + i] = draw(st.floats(0.0, 150.0))
    return row


@pytest.mark.parametrize("config", [BATCH[0], BATCH[1], BATCH[3], BATCH[4]], ids=["diesel", "gas_turbine", "gt_fast", "no_ff"])
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_one_controller_step_from_a_drawn_state_equals_the_reference(config, data):
    qe_lim, qs_lim = config.limits.engine_torque_limit_nm, config.limits.shaft_torque_limit_nm
    lever = data.draw(st.one_of(st.sampled_from([-100.0, 100.0]), LEVERS))
    x = data.draw(controller_states(qe_lim, qs_lim, lever))[None]
    meas = data.draw(measurements(qe_lim, qs_lim))
    mode = data.draw(st.sampled_from([0.0, 1.0, 0.49, 0.5]))
    dt = data.draw(st.sampled_from([DT, 0.01, 0.2]))
    ctrl = ShipController.from_configs([config])
    K.unpack_state(x, ctrl)
    want = ctrl.step(dt, [lever], [mode], ShaftMeasurements(*(meas[None, k : k + 2] for k in range(0, K.MEAS_SIZE, 2))))
    out = np.full(K.OUT_SIZE, np.nan)
    K.controller_step(dt, lever, mode, meas, x[0], K.pack_params(ctrl.params)[0], out)
    assert_same_outputs(K.unpack_outputs(out[None]), want)
    assert_same_state(x, ctrl)


@pytest.mark.parametrize("o_n", [0.0, 1e-3])
@pytest.mark.parametrize("o_phi", [0.0, 1e-3])
@pytest.mark.parametrize("ramp_phi", [-100.0, -99.0])
def test_crash_stop_hands_back_in_phase_2_only_once_ramps_and_offsets_have_settled(o_n, o_phi, ramp_phi):
    """One slot off the settled chain keeps the crash stop in force, in the kernel as in the reference."""
    ctrl, p, x = start([DIESEL], -100.0, 0)
    for i in range(2):
        x[0, K.S_RAMP_PHI + i] = ramp_phi
        kc = K.S_COMB + i * kb.COMBINATOR_STATE_SIZE
        x[0, kc + kb.COMBINATOR_O_N], x[0, kc + kb.COMBINATOR_O_PHI] = o_n, o_phi
        kcs = K.S_CRASH + i * K.CRASH_STATE_SIZE
        x[0, kcs + K.CRASH_ACTIVE], x[0, kcs + K.CRASH_PHASE] = 1.0, 2.0
    K.unpack_state(x, ctrl)
    meas = np.array([2.0, 2.0, -0.8, -0.8, 4e4, 4e4, 3e5, 3e5, 13.0, 13.0])
    want = ctrl.step(DT, [-100.0], [0], ShaftMeasurements(*(meas[None, k : k + 2] for k in range(0, K.MEAS_SIZE, 2))))
    out = np.full(K.OUT_SIZE, np.nan)
    K.controller_step(DT, -100.0, 0.0, meas, x[0], p[0], out)
    assert_same_outputs(K.unpack_outputs(out[None]), want)
    assert_same_state(x, ctrl)
    settled = o_n == 0.0 and o_phi == 0.0 and ramp_phi == -100.0
    assert_array_equal(want.logic, [[0, 0]] if settled else [[2, 2]])


# ------------------------------------------------------------------------ pack / unpack


@settings(max_examples=50, deadline=None)
@given(
    lever=st.lists(st.floats(-120.0, 120.0), min_size=3, max_size=3),
    mode=st.lists(st.sampled_from([0, 1]), min_size=3, max_size=3),
    signal=st.one_of(st.none(), st.floats(0.0, 1.0)),
)
def test_pack_state_of_a_reset_controller_round_trips_exactly(lever, mode, signal):
    configs = [BATCH[0], BATCH[1], BATCH[4]]
    ctrl = ShipController.from_configs(configs)
    ctrl.reset(np.array(lever), np.array(mode), signal)
    x = K.pack_state(ctrl)
    assert x.shape == (3, K.CTRL_STATE_SIZE) and x.dtype == np.float64
    clipped = np.clip(lever, -100.0, 100.0)
    assert_array_equal(x[:, K.S_RAMP_N : K.S_RAMP_N + 2], np.repeat(clipped[:, None], 2, 1))
    assert_array_equal(x[:, K.S_COMB + kb.COMBINATOR_MODE], mode)
    other = ShipController.from_configs(configs)
    K.unpack_state(x, other)
    assert_array_equal(K.pack_state(other), x)
    sl, ol = ctrl._shaftlines, other._shaftlines
    assert ol._slam._active.dtype == np.bool_ and ol._slam._phase.dtype == np.int64
    assert ol._comb._mode.dtype == np.int64
    assert_array_equal(ol._crash._trigger._since, sl._crash._trigger._since)


@settings(max_examples=50, deadline=None)
@given(x=controller_states(DIESEL.limits.engine_torque_limit_nm, DIESEL.limits.shaft_torque_limit_nm))
def test_unpack_then_pack_of_a_drawn_state_is_exact(x):
    ctrl = ShipController.from_configs([DIESEL])
    K.unpack_state(x[None], ctrl)
    assert_array_equal(K.pack_state(ctrl), x[None])


def test_state_layout_has_disjoint_blocks_covering_the_row():
    blocks = [
        (K.S_RAMP_N, 2 * kb.RAMP_STATE_SIZE),
        (K.S_RAMP_PHI, 2 * kb.RAMP_STATE_SIZE),
        (K.S_COMB, 2 * kb.COMBINATOR_STATE_SIZE),
        (K.S_MIN_SELECT, 2 * kb.MIN_SELECT_STATE_SIZE),
        (K.S_REDUCTION, 2 * kb.PITCH_REDUCTION_STATE_SIZE),
        (K.S_SLAM, 2 * K.SLAM_STATE_SIZE),
        (K.S_CRASH, 2 * K.CRASH_STATE_SIZE),
        (K.S_N_SP, 2),
        (K.S_PHI_REF, 2),
    ]
    slots = np.concatenate([np.arange(k, k + n) for k, n in blocks])
    assert_array_equal(np.sort(slots), np.arange(K.CTRL_STATE_SIZE))
    assert (K.M_SHAFT_SPEED, K.M_PITCH, K.M_ENGINE_TORQUE, K.M_SHAFT_TORQUE, K.M_ENGINE_SPEED, K.MEAS_SIZE) == (
        0, 2, 4, 6, 8, 10,
    )  # fmt: skip


def test_unpack_outputs_restores_shapes_and_dtypes():
    rows = np.arange(4 * 3 * K.OUT_SIZE, dtype=np.float64).reshape(4, 3, K.OUT_SIZE) % 3.0
    out = K.unpack_outputs(rows)
    for j, name in enumerate(K.OUTPUT_FIELDS):
        v = getattr(out, name)
        assert v.shape == (4, 3, 2), name
        assert v.dtype == {"selected": np.int64, "logic": np.int64, "logic_phase": np.int64, "idle_forced": np.bool_}.get(
            name, np.float64
        ), name
        assert_array_equal(v, rows[..., 2 * j : 2 * j + 2].astype(v.dtype))


def test_pack_params_holds_one_record_per_ship_with_the_reference_values():
    params = ShaftlineParams.from_configs(BATCH)
    p = K.pack_params(params)
    assert p.shape == (len(BATCH),)
    assert_array_equal(p["adaptive"], [c.adaptive for c in BATCH])
    assert_array_equal(p["feedforward"], [c.speed_regulation.feedforward for c in BATCH])
    assert_array_equal(p["gear_ratio"], params.gear_ratio[:, 0])
    assert_array_equal(p["cycle_time"], DT)
    assert_array_equal(p["slam_start"]["trigger"]["direction"], 1.0)
    assert_array_equal(p["crash_stop"]["pid"]["direction"], -1.0)
    assert_array_equal(p["crash_stop"]["threshold_speed"], params.crash_stop.threshold_speed[:, 0])
    assert_array_equal(p["combinator"]["pitch"], params.combinator.pitch[:, 0])
    assert_array_equal(p["ramp_speed"]["up"], params.ramp_speed.up[:, 0])
    assert_array_equal(p["speed_pid"]["u_min"], params.speed_pid.u_min[:, 0])
    one = K.pack_params(ShaftlineParams.from_config(GAS_TURBINE))
    assert one.shape == (1,) and one["engine_torque_limit"][0] == GAS_TURBINE.limits.engine_torque_limit_nm


def test_pack_params_refuses_sides_that_differ():
    params = ShaftlineParams.from_configs([DIESEL])
    lopsided = replace(params, gear_ratio=np.array([[6.6, 6.7]]))
    with pytest.raises(ValueError, match="gear_ratio"):
        K.pack_params(lopsided)


# --------------------------------------------------------------------- adaptive logics


def _adaptive_params(kind: str, window: float, ki: float, kp: float, kd: float, threshold: float):
    """A logic's reference params (shape (1, 1)) from the diesel's, with the drawn tuning."""
    main = "slam_start.delta_rpm" if kind == "slam_start" else "crash_stop.threshold_rpm"
    tuning = {f"{kind}.trigger_window_s": window, f"{kind}.ki": ki, f"{kind}.kp": kp, f"{kind}.kd": kd, main: threshold}
    cfg = variant(DIESEL, tuning)
    return getattr(ShaftlineParams.from_configs([cfg]), kind)


ADAPTIVE_STEPS = st.lists(
    st.tuples(
        LEVERS,
        st.one_of(st.none(), st.floats(0.5, 3.5)),  # n (rev/s); None: exactly at the crash stop's n_th
        st.one_of(st.sampled_from([-0.07, -0.0700001, 1.4]), st.floats(-1.0, 1.5)),  # phi (P/D)
        st.floats(0.5, 3.5),  # n_sp in force (rev/s)
        st.floats(-1.0, 1.5),  # phi_sp in force (P/D)
        st.booleans(),  # settled
        st.sampled_from([True, True, True, False]),  # enabled
    ),
    min_size=1,
    max_size=80,
)
TUNING = {
    "window": st.sampled_from([0.0, 0.05, 0.1, 1.0]),
    "ki": st.floats(0.0, 20.0),
    "kp": st.floats(0.0, 2.0),
    "kd": st.floats(0.0, 0.05),
}


@settings(max_examples=60, deadline=None)
@given(steps=ADAPTIVE_STEPS, start=LEVERS, threshold=st.floats(0.2, 40.0), ramp=st.floats(0.1, 60.0), **TUNING)
def test_slam_start_step_equals_the_reference(steps, start, threshold, ramp, window, ki, kp, kd):
    prm = _adaptive_params("slam_start", window, ki, kp, kd, threshold)
    prm = replace(prm, ramp_rate=np.full((1, 1), ramp / 60.0))
    ref = SlamStart(prm, (1, 1))
    ref.reset(np.clip(start, -100.0, 100.0))
    p = K.pack_slam_start(prm)[0]
    x = K.pack_slam_start_state(ref)[0, 0].copy()
    n_max, design = 174.2 / 60.0, 1.4
    for lever, n_drawn, phi, n_sp, _, _, on in steps:
        n = 2.0 if n_drawn is None else n_drawn
        want = ref.step(DT, np.clip(lever, -100.0, 100.0), n, phi, n_sp, n_max, design, on)
        got = K.slam_start_step(DT, x, 0, p, np.clip(lever, -100.0, 100.0), n, phi, n_sp, n_max, design, on)
        names = ("active", "phase", "n_bar", "pitch_setpoint", "error", "triggered", "handed_back", "released")
        for name, g in zip(names, got, strict=True):
            w = getattr(want, name)[0, 0]
            if name in ("n_bar", "pitch_setpoint", "error"):
                assert_allclose(g, w, rtol=RTOL, atol=0.0, err_msg=name)
            else:
                assert g == float(w), name
        assert_allclose(x, K.pack_slam_start_state(ref)[0, 0], rtol=RTOL, atol=0.0, equal_nan=True)


@settings(max_examples=60, deadline=None)
@given(steps=ADAPTIVE_STEPS, start=LEVERS, threshold=st.floats(30.0, 200.0), **TUNING)
def test_crash_stop_step_equals_the_reference(steps, start, threshold, window, ki, kp, kd):
    prm = _adaptive_params("crash_stop", window, ki, kp, kd, threshold)
    ref = CrashStop(prm, (1, 1))
    ref.reset(np.clip(start, -100.0, 100.0))
    p = K.pack_crash_stop(prm)[0]
    x = K.pack_crash_stop_state(ref)[0, 0].copy()
    astern = -0.9
    for lever, n_drawn, phi, _, phi_sp, settled, on in steps:
        n = float(prm.threshold_speed[0, 0]) if n_drawn is None else n_drawn  # n = n_th: no idle, no decrement
        want = ref.step(DT, np.clip(lever, -100.0, 100.0), n, phi, phi_sp, astern, settled, on)
        got = K.crash_stop_step(DT, x, 0, p, np.clip(lever, -100.0, 100.0), n, phi, phi_sp, astern, settled, on)
        names = ("active", "phase", "pitch_setpoint", "idle", "error", "triggered", "handed_back", "released")
        for name, g in zip(names, got, strict=True):
            w = getattr(want, name)[0, 0]
            if name in ("pitch_setpoint", "error"):
                assert_allclose(g, w, rtol=RTOL, atol=0.0, err_msg=name)
            else:
                assert g == float(w), name
        assert_allclose(x, K.pack_crash_stop_state(ref)[0, 0], rtol=RTOL, atol=0.0, equal_nan=True)


@settings(max_examples=60, deadline=None)
@given(
    levers=st.lists(LEVERS, min_size=1, max_size=60),
    start=LEVERS,
    direction=st.sampled_from([1.0, -1.0]),
    threshold=st.floats(-99.0, 99.0),
    window=st.sampled_from([0.0, 0.05, 0.1, 0.5, 1.0]),
    dt=st.sampled_from([DT, 0.01, 0.1]),
)
def test_lever_trigger_step_equals_the_reference(levers, start, direction, threshold, window, dt):
    prm = LeverTriggerParams(np.full((1, 1), direction), np.full((1, 1), threshold), np.full((1, 1), window))
    ref = LeverTrigger(prm, (1, 1))
    ref.reset(np.clip(start, -100.0, 100.0))
    p = K.pack_lever_trigger(prm)[0]
    x = K.pack_lever_trigger_state(ref)[0, 0].copy()
    for lever in levers:
        lv = float(np.clip(lever, -100.0, 100.0))
        assert K.lever_trigger_at_stop(p, lv) == bool(ref.at_stop(lv)[0, 0])
        assert K.lever_trigger_step(dt, x, 0, p, lv) == bool(ref.step(dt, lv)[0, 0])
        assert_array_equal(x, K.pack_lever_trigger_state(ref)[0, 0])


@pytest.mark.parametrize("window", [1.0 - 1e-6, 1.0 - 2e-6])
def test_lever_trigger_window_bound_is_inclusive_as_in_the_reference(window):
    """Arrival exactly max(window, dt) + slack after the last sample below the threshold fires (<=, not <)."""
    prm = LeverTriggerParams(np.full((1, 1), 1.0), np.full((1, 1), 70.0), np.full((1, 1), window))
    ref = LeverTrigger(prm, (1, 1))
    p, x = K.pack_lever_trigger(prm)[0], K.pack_lever_trigger_state(ref)[0, 0].copy()
    fired = []
    for lever in (60.0, 80.0, 100.0):  # dt = 0.5 s: since = 1.0 s exactly at the arrival
        want = bool(ref.step(0.5, lever)[0, 0])
        assert K.lever_trigger_step(0.5, x, 0, p, lever) == want
        fired.append(want)
    assert fired == [False, False, window + 1e-6 >= 1.0]


def test_adaptive_state_round_trips_keep_the_reference_dtypes():
    prm = ShaftlineParams.from_configs([DIESEL, GAS_TURBINE])
    ss, cs = SlamStart(prm.slam_start, (2, 2)), CrashStop(prm.crash_stop, (2, 2))
    ss._active[0, 1], ss._phase[0, 1], ss._n_bar[0, 1], ss._base[0, 1] = True, 2, 2.5, 0.3
    cs._active[1, 0], cs._phase[1, 0], cs._base[1, 0] = True, 1, 1.2
    cs._trigger._since[1, 1] = 0.35
    for pack, unpack, obj, cls, p in (
        (K.pack_slam_start_state, K.unpack_slam_start_state, ss, SlamStart, prm.slam_start),
        (K.pack_crash_stop_state, K.unpack_crash_stop_state, cs, CrashStop, prm.crash_stop),
    ):
        x = pack(obj)
        other = cls(p, (2, 2))
        unpack(x, other)
        assert_array_equal(pack(other), x)
        assert other._active.dtype == np.bool_ and other._phase.dtype == np.int64
        assert_array_equal(other._active, obj._active)
        assert_array_equal(other._phase, obj._phase)
