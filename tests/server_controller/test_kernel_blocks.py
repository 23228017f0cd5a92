"""The compiled block kernels (server_controller._kernel_blocks) against the numpy blocks they mirror.

Every kernel runs on one shaftline side at a time, on a state row whose block starts at an offset
with sentinel slots around it; the reference block runs on the (B, 2) arrays of the ship
controller, B = 2 ships (ships/frigate.toml, diesel, and ships/frigate_gt.toml, gas turbine) with
the parameters of ``ShaftlineParams.from_configs``. Results agree to rtol 1e-12 (discrete outputs
exactly); the only looser tolerance is an absolute one of 1e-12 times the terms' size on the PID's
filtered derivative, whose coefficient exp(-dt/T_f) comes from numpy's vectorised exp in the
reference and libm's in the kernel (they differ by an ulp for a few % of arguments), which after a
cancellation can be a large relative error on a tiny value.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.testing import assert_allclose, assert_array_equal

import server_controller._kernel_blocks as kb
from offline.shipfile import load_ship
from server_controller.blocks import (
    LEVER_POINTS_PCT,
    PID,
    Combinator,
    IncrementalPID,
    IncrementalPIDParams,
    MinSelect,
    PIDParams,
    PitchReduction,
    PitchServo,
    Ramp,
    RampParams,
    lookup_table,
    move_toward,
    nondecreasing_table_inverse,
)
from server_controller.shaftline import ShaftlineParams

SHIPS_DIR = Path(__file__).resolve().parents[2] / "ships"
SHIPS = [load_ship(SHIPS_DIR / "frigate.toml"), load_ship(SHIPS_DIR / "frigate_gt.toml")]
PARAMS = ShaftlineParams.from_configs([s.automation for s in SHIPS])
B, SIDES = len(SHIPS), 2
SHAPE = (B, SIDES)
DT = PARAMS.cycle_time
PAD = 3  # slots before and after a block in the kernel's state row: the block starts at k = PAD
SENTINEL = -7.77e77  # the pad slots hold this; a kernel writing outside its slots changes it
RTOL = 1e-12
FEW = settings(max_examples=60, deadline=None)

RAMPS = {"speed": PARAMS.ramp_speed, "pitch": PARAMS.ramp_pitch}
GOVERNOR_PIDS = {
    "speed": PARAMS.speed_pid,
    "engine_torque": PARAMS.engine_torque_pid,
    "shaft_torque": PARAMS.shaft_torque_pid,
}
# Measurement scale of each governor PID: shaft speed (rev/s) or torque (N m).
PID_SCALE = {"speed": 4.0, "engine_torque": 2e5, "shaft_torque": 1.5e6}
INCREMENTAL_PIDS = {"slam_start": PARAMS.slam_start.pid, "crash_stop": PARAMS.crash_stop.pid}


def grid(lo: float, hi: float, **kw: object) -> st.SearchStrategy[np.ndarray]:
    """(B, 2) float arrays with elements in [lo, hi]."""
    return arrays(np.float64, SHAPE, elements=st.floats(lo, hi, **kw))  # type: ignore[arg-type]


def flags() -> st.SearchStrategy[np.ndarray]:
    """(B, 2) bool arrays."""
    return arrays(np.bool_, SHAPE)


def levers() -> st.SearchStrategy[np.ndarray]:
    """(B, 2) levers (%) beyond the end stops too, often exactly on a telegraph step."""
    element = st.one_of(st.floats(-130.0, 130.0), st.sampled_from([float(v) for v in LEVER_POINTS_PCT]))
    return arrays(np.float64, SHAPE, elements=element)


def rows(block: np.ndarray) -> np.ndarray:
    """Kernel state rows (B, 2, PAD + size + PAD) holding ``block`` (B, 2, size) between sentinels."""
    x = np.full(block.shape[:-1] + (block.shape[-1] + 2 * PAD,), SENTINEL)
    x[..., PAD : PAD + block.shape[-1]] = block
    return x


def slots(x: np.ndarray) -> np.ndarray:
    """The block's slots of kernel state rows, the sentinels checked untouched."""
    assert np.all(x[..., :PAD] == SENTINEL) and np.all(x[..., x.shape[-1] - PAD :] == SENTINEL)
    return x[..., PAD : x.shape[-1] - PAD]


def per_side(kernel: Callable[..., object], *args: np.ndarray) -> np.ndarray:
    """``kernel(b, i, *args[b, i])`` over ships and sides, results stacked as (B, 2, ...)."""
    out = [[np.asarray(kernel(b, i, *(np.asarray(a)[b, i] for a in args)), dtype=np.float64) for i in range(SIDES)]
           for b in range(B)]
    return np.array(out)


def assert_states_equal(a: np.ndarray, b: np.ndarray) -> None:
    """Exactly equal states (NaN where NaN)."""
    assert_array_equal(a, b, strict=True)


# ------------------------------------------------------------------------- parameter records


def test_records_hold_one_value_per_ship_and_both_modes_tables():
    comb = kb.pack_combinator(PARAMS.combinator)
    assert comb.shape == (B,)
    for b, ship in enumerate(SHIPS):
        c = ship.automation.combinator
        assert_array_equal(comb[b]["pitch"], [c.cruising.pitch_ratio, c.manoeuvring.pitch_ratio])
        assert_array_equal(comb[b]["shaft_speed"], PARAMS.combinator.shaft_speed[b, 0])
    ramp = kb.pack_ramp(PARAMS.ramp_speed)
    assert_array_equal(ramp["edges"], np.broadcast_to(LEVER_POINTS_PCT, (B, 21)))
    assert_array_equal(ramp["up"], PARAMS.ramp_speed.up[:, 0])
    pid = kb.pack_pid(PARAMS.engine_torque_pid)
    assert_array_equal(pid["kp"], PARAMS.engine_torque_pid.kp[:, 0])
    assert pid["kp"][0] != pid["kp"][1]  # the two ships' S2 gains differ
    assert_array_equal(pid["u_max"], [1.0, 1.0])  # a scalar parameter, broadcast over the batch
    red = kb.pack_pitch_reduction(PARAMS.pitch_reduction)
    assert_array_equal(red["shaft_torque_limit"], PARAMS.pitch_reduction.shaft_torque_limit[:, 0])
    inc = kb.pack_incremental_pid(PARAMS.crash_stop.pid)
    assert_array_equal(inc["direction"], [-1.0, -1.0])
    servo = kb.pack_pitch_servo(PARAMS.pitch_servo)
    assert_array_equal(servo["dead_band"], PARAMS.pitch_servo.dead_band[:, 0])


def test_a_parameter_whose_sides_differ_is_refused():
    prm = PIDParams.of(kp=np.array([[1.0, 2.0]]))
    with pytest.raises(ValueError, match="sides of a ship differ"):
        kb.pack_pid(prm)
    assert kb.pack_pid(PIDParams.of(kp=np.array([[3.0, 3.0]])))["kp"][0] == 3.0


# ---------------------------------------------------------------------------- table helpers

SHIP_TABLES = [
    PARAMS.combinator.pitch[b, 0, m] for b in range(B) for m in range(2)
] + [PARAMS.combinator.shaft_speed[b, 0, m] for b in range(B) for m in range(2)]


@st.composite
def nondecreasing_tables(draw: st.DrawFn) -> np.ndarray:
    """21-point non-decreasing tables, with flat stretches (zero rises) likely."""
    rises = draw(arrays(np.float64, 20, elements=st.one_of(st.just(0.0), st.floats(0.0, 0.5))))
    return draw(st.floats(-2.0, 0.0)) + np.concatenate([[0.0], np.cumsum(rises)])


@FEW
@given(lever=st.one_of(st.floats(-150.0, 150.0), st.sampled_from([float(v) for v in LEVER_POINTS_PCT])),
       j=st.integers(0, len(SHIP_TABLES) - 1))
def test_lookup_table_matches_the_reference_on_the_ship_tables(lever, j):
    table = SHIP_TABLES[j]
    assert kb.lookup_table(lever, table) == lookup_table(lever, table)


# Hints: beyond, at and near the end stops, on and between the telegraph steps.
HINTS = np.concatenate([[-130.0, -100.0, -99.5, -95.0, 95.0, 99.5, 100.0, 130.0], np.arange(-90.0, 91.0, 5.0)])


def inverse_values(table: np.ndarray, frac: float) -> np.ndarray:
    """Every node of ``table``, a point at ``frac`` within every segment, values beyond both ends."""
    inside = table[:-1] + frac * (table[1:] - table[:-1])
    return np.concatenate([table, inside, [table[0] - 0.5, table[-1] + 0.5]])


@pytest.mark.parametrize("j", range(2 * B))
def test_table_inverse_matches_the_reference_on_the_ship_pitch_tables(j):
    table = SHIP_TABLES[j]
    values = inverse_values(table, 0.37)
    expected = nondecreasing_table_inverse(values[:, None], table, HINTS[None, :])
    lever = np.array([[kb.nondecreasing_table_inverse(v, table, h) for h in HINTS] for v in values])
    assert_allclose(lever, expected, rtol=RTOL, atol=0.0)


@FEW
@given(table=nondecreasing_tables(), frac=st.floats(0.0, 1.0), hint=st.floats(-130.0, 130.0))
def test_table_inverse_matches_the_reference_on_any_nondecreasing_table(table, frac, hint):
    values = inverse_values(table, frac)
    hints = np.append(HINTS, hint)
    with np.errstate(over="ignore"):  # a subnormal rise overflows (v - y0) / rise to inf, clipped to 1: both do
        expected = nondecreasing_table_inverse(values[:, None], table, hints[None, :])
    lever = np.array([[kb.nondecreasing_table_inverse(v, table, h) for h in hints] for v in values])
    assert_allclose(lever, expected, rtol=RTOL, atol=0.0)


def test_lookup_table_gives_nan_at_a_nan_lever_where_the_reference_raises():
    table = SHIP_TABLES[0]
    assert np.isnan(kb.lookup_table(np.nan, table))
    with pytest.raises(IndexError), np.errstate(invalid="ignore"):
        lookup_table(np.nan, table)


@FEW
@given(value=st.floats(-1e3, 1e3), target=st.floats(-1e3, 1e3), step=st.floats(0.0, 1e3))
def test_move_toward_matches_the_reference(value, target, step):
    assert kb.move_toward(value, target, step) == move_toward(value, target, step)


def test_mode_code_is_manoeuvring_from_one_half():
    assert [kb.mode_code(m) for m in (-1.0, 0.0, 0.49, 0.5, 1.0, 3.0)] == [0, 0, 0, 1, 1, 1]


# -------------------------------------------------------------------------------------- Ramp


def ramp_kernel_step(records: np.ndarray, x: np.ndarray, dt: float, target: np.ndarray) -> np.ndarray:
    """One kernel step of every side; returns the outputs (B, 2)."""
    return per_side(lambda b, i, t: kb.ramp_step(dt, x[b, i], PAD, records[b], t), target)


def compare_ramp(prm: RampParams, start: np.ndarray, targets: list[np.ndarray], dts: list[float]) -> None:
    """Kernel and reference ramps from ``start`` through ``targets``: equal after every step."""
    ramp = Ramp(prm, SHAPE)
    ramp.reset(0.0)
    ramp._y = start.copy()
    records, x = kb.pack_ramp(prm, B), rows(kb.pack_ramp_state(ramp))
    y_ref = [ramp.step(dt, target) for target, dt in zip(targets, dts, strict=True)]
    y = [ramp_kernel_step(records, x, dt, target) for target, dt in zip(targets, dts, strict=True)]
    assert_allclose(np.array(y), np.array(y_ref), rtol=RTOL, atol=0.0)  # every step (step, B, 2)
    assert_states_equal(slots(x), kb.pack_ramp_state(ramp))


@FEW
@given(channel=st.sampled_from(sorted(RAMPS)), start=levers(), target=levers(),
       dt=st.one_of(st.just(DT), st.floats(1e-4, 60.0)))
def test_ramp_step_matches_the_reference_also_across_many_ranges_in_one_step(channel, start, target, dt):
    compare_ramp(RAMPS[channel], start, [target], [dt])


@FEW
@given(up=arrays(np.float64, (B, 1, 20), elements=st.floats(0.1, 80.0)),
       down=arrays(np.float64, (B, 1, 20), elements=st.floats(0.1, 80.0)),
       start=levers(), target=levers(), dt=st.floats(1e-3, 20.0))
def test_ramp_step_matches_the_reference_with_any_slopes(up, down, start, target, dt):
    compare_ramp(RampParams(edges=LEVER_POINTS_PCT, up=up, down=down), start, [target], [dt])


@pytest.mark.parametrize("channel", sorted(RAMPS))
def test_ramp_follows_the_reference_over_a_long_lever_sequence(channel):
    rng = np.random.default_rng(1)
    target, targets, dts = np.zeros(SHAPE), [], []
    for _ in range(3000):
        jump = rng.random(SHAPE) < 0.01
        target = np.where(jump, rng.choice(LEVER_POINTS_PCT, SHAPE) + np.where(rng.random(SHAPE) < 0.3,
                                                                               rng.uniform(-5, 5, SHAPE), 0.0), target)
        targets.append(np.clip(target, -100.0, 100.0))
        dts.append(DT if rng.random() < 0.9 else float(rng.uniform(0.01, 3.0)))
    compare_ramp(RAMPS[channel], np.zeros(SHAPE), targets, dts)


@FEW
@given(start=levers(), value=levers(), where=flags())
def test_ramp_seed_reset_and_output_match_the_reference(start, value, where):
    ramp = Ramp(PARAMS.ramp_pitch, SHAPE)
    ramp._y = start.copy()
    x = rows(kb.pack_ramp_state(ramp))
    ramp.seed(value, where)
    per_side(lambda b, i, v, w: kb.ramp_seed(x[b, i], PAD, v, w), value, where)
    assert_states_equal(slots(x), kb.pack_ramp_state(ramp))
    assert_array_equal(per_side(lambda b, i: kb.ramp_output(x[b, i], PAD)), ramp.output)
    ramp.reset(value[0, 0])
    per_side(lambda b, i: kb.ramp_reset(x[b, i], PAD, value[0, 0]))
    assert_states_equal(slots(x), kb.pack_ramp_state(ramp))


# -------------------------------------------------------------------------------- Combinator

COMB = kb.pack_combinator(PARAMS.combinator)
MODES = st.sampled_from([0.0, 1.0, 0.49, 0.5, 2.0, -1.0])


def combinator(mode: np.ndarray, o_n: np.ndarray, o_phi: np.ndarray) -> Combinator:
    """The reference combinator in the given state."""
    comb = Combinator(PARAMS.combinator, SHAPE)
    comb._mode, comb._o_n, comb._o_phi = mode.astype(np.int64), o_n.copy(), o_phi.copy()
    return comb


def combinator_states() -> st.SearchStrategy[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(mode codes, o_n rev/s, o_phi P/D), (B, 2) each; offsets zero half the time."""
    offsets = st.one_of(st.just(np.zeros(SHAPE)), grid(-2.0, 2.0))
    return st.tuples(arrays(np.int64, SHAPE, elements=st.integers(0, 1)), offsets, offsets)


@FEW
@given(state=combinator_states(), lever_n=levers(), lever_phi=levers(),
       mode=arrays(np.float64, SHAPE, elements=MODES), dt=st.one_of(st.just(DT), st.floats(1e-3, 5.0)))
def test_combinator_step_matches_the_reference_with_and_without_a_mode_change(state, lever_n, lever_phi, mode, dt):
    comb = combinator(*state)
    x = rows(kb.pack_combinator_state(comb))
    n_ref, phi_ref = comb.step(dt, lever_n, lever_phi, mode)
    out = per_side(lambda b, i, ln, lp, m: kb.combinator_step(dt, x[b, i], PAD, COMB[b], ln, lp, m),
                   lever_n, lever_phi, mode)
    assert_allclose(out[..., 0], n_ref, rtol=RTOL, atol=0.0)
    assert_allclose(out[..., 1], phi_ref, rtol=RTOL, atol=0.0)
    assert_states_equal(slots(x), kb.pack_combinator_state(comb))


@FEW
@given(state=combinator_states(), lever_n=levers(), lever_phi=levers(),
       mode=arrays(np.float64, SHAPE, elements=MODES), n_target=grid(0.5, 3.5), phi_target=grid(-1.2, 1.6),
       where_n=flags(), where_phi=flags())
def test_combinator_align_matches_the_reference(state, lever_n, lever_phi, mode, n_target, phi_target, where_n,
                                                where_phi):
    comb = combinator(*state)
    x = rows(kb.pack_combinator_state(comb))
    comb.align(mode, lever_n, lever_phi, n_target, phi_target, where_n, where_phi)
    per_side(lambda b, i, *a: kb.combinator_align(x[b, i], PAD, COMB[b], *a),
             mode, lever_n, lever_phi, n_target, phi_target, where_n, where_phi)
    assert_states_equal(slots(x), kb.pack_combinator_state(comb))
    assert_array_equal(per_side(lambda b, i: kb.combinator_offsets(x[b, i], PAD)),
                       np.stack(comb.offsets, axis=-1))


@FEW
@given(lever_n=levers(), lever_phi=levers(), mode=arrays(np.float64, SHAPE, elements=MODES),
       phi=grid(-1.5, 1.8), on_node=flags(), hint=levers())
def test_combinator_lookup_lever_for_pitch_and_ends_match_the_reference(lever_n, lever_phi, mode, phi, on_node, hint):
    comb = Combinator(PARAMS.combinator, SHAPE)
    n_ref, phi_ref = comb.lookup(lever_n, lever_phi, mode)
    out = per_side(lambda b, i, ln, lp, m: kb.combinator_lookup(COMB[b], ln, lp, m), lever_n, lever_phi, mode)
    assert_array_equal(out[..., 0], n_ref)
    assert_array_equal(out[..., 1], phi_ref)
    # The pitch of the tables' own nodes too, where the tables are flat (the hand-back's case).
    phi = np.where(on_node, phi_ref, phi)
    lever_ref = comb.lever_for_pitch(phi, mode, hint)
    lever = per_side(lambda b, i, f, m, h: kb.combinator_lever_for_pitch(COMB[b], f, m, h), phi, mode, hint)
    assert_allclose(lever, lever_ref, rtol=RTOL, atol=0.0)
    for end in (-100.0, -0.0, 0.0, 100.0):  # 0 %: the ahead end, as in the reference
        ends = np.full(SHAPE, end)
        assert_array_equal(per_side(lambda b, i, m, e: kb.combinator_end_pitch(COMB[b], m, e), mode, ends),
                           PARAMS.combinator.end("pitch", mode, end))
        assert_array_equal(per_side(lambda b, i, m, e: kb.combinator_end_shaft_speed(COMB[b], m, e), mode, ends),
                           PARAMS.combinator.end("shaft_speed", mode, end))


def test_combinator_follows_the_reference_over_mode_changes_hand_backs_and_lever_walks():
    rng = np.random.default_rng(2)
    comb = Combinator(PARAMS.combinator, SHAPE)
    comb.reset(0)
    x = rows(kb.pack_combinator_state(comb))
    lever, mode = np.zeros(SHAPE), np.zeros(SHAPE)
    outs, refs = [], []
    for _ in range(3000):
        lever = np.clip(lever + rng.normal(0.0, 1.5, SHAPE), -100.0, 100.0)
        if rng.random() < 0.01:
            mode = np.where(rng.random(SHAPE) < 0.5, 1.0 - mode, mode)
        if rng.random() < 0.02:  # a hand-back: align to setpoints off the tables
            where_n, where_phi = rng.random(SHAPE) < 0.5, rng.random(SHAPE) < 0.7
            n_t, phi_t = rng.uniform(1.0, 3.0, SHAPE), rng.uniform(-1.0, 1.5, SHAPE)
            comb.align(mode, lever, lever, n_t, phi_t, where_n, where_phi)
            per_side(lambda b, i, *a: kb.combinator_align(x[b, i], PAD, COMB[b], *a),
                     mode, lever, lever, n_t, phi_t, where_n, where_phi)
        refs.append(np.stack(comb.step(DT, lever, lever, mode), axis=-1))
        outs.append(per_side(lambda b, i, lv, m: kb.combinator_step(DT, x[b, i], PAD, COMB[b], lv, lv, m), lever, mode))
    assert_allclose(np.array(outs), np.array(refs), rtol=RTOL, atol=0.0)
    assert_states_equal(slots(x), kb.pack_combinator_state(comb))
    comb.reset(1)
    per_side(lambda b, i: kb.combinator_reset(x[b, i], PAD, 1.0))
    assert_states_equal(slots(x), kb.pack_combinator_state(comb))


# --------------------------------------------------------------------------------------- PID


def pid_states(scale: float) -> st.SearchStrategy[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(I, D, y_prev), y_prev NaN (no history) somewhere likely."""
    y_prev = arrays(np.float64, SHAPE, elements=st.one_of(st.floats(-scale, scale), st.just(np.nan)))
    return st.tuples(grid(-3.0, 3.0), grid(-3.0, 3.0), y_prev)


def pid(prm: PIDParams, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> PID:
    """The reference PID in the given state."""
    ref = PID(prm, SHAPE)
    ref._i, ref._d, ref._y_prev = (a.copy() for a in state)
    return ref


PID_FIELDS = ("p", "i", "d", "u", "output", "error", "measurement")


def pid_tuple(ref: object) -> np.ndarray:
    """PIDOutputs as the kernel's tuples, (B, 2, 7)."""
    return np.stack([np.broadcast_to(getattr(ref, f), SHAPE) for f in PID_FIELDS], axis=-1)


def assert_pid_outputs(out: np.ndarray, ref: object, scale: float) -> None:
    """Kernel tuples (B, 2, 7) against PIDOutputs; ``scale`` bounds the derivative's terms (see module doc)."""
    for j, name in enumerate(PID_FIELDS):
        atol = 1e-12 * scale if name in ("d", "u", "output") else 0.0
        assert_allclose(out[..., j], getattr(ref, name), rtol=RTOL, atol=atol, err_msg=name)


def derivative_scale(prm: PIDParams, state: tuple[np.ndarray, ...], y: np.ndarray, dt: float) -> float:
    """The size of the derivative's terms a D and (1 - a) Kd dy / dt, for the tolerance of d."""
    dy = np.nan_to_num(np.abs(y - state[2]))
    return float(np.max(np.abs(state[1])) + np.max(np.abs(prm.kd)) * np.max(dy) / dt)


def pid_kernel_step(records: np.ndarray, x: np.ndarray, dt: float, r: np.ndarray, y: np.ndarray,
                    applied: np.ndarray | None) -> np.ndarray:
    """One kernel PID step of every side (B, 2, 7), with tracking where ``applied`` is given."""
    if applied is None:
        return per_side(lambda b, i, rr, yy: kb.pid_step(dt, x[b, i], PAD, records[b], rr, yy), r, y)
    return per_side(lambda b, i, rr, yy, a: kb.pid_step_tracking(dt, x[b, i], PAD, records[b], rr, yy, a),
                    r, y, applied)


@FEW
@given(which=st.sampled_from(sorted(GOVERNOR_PIDS)), data=st.data(), track=st.booleans(),
       dt=st.one_of(st.just(DT), st.floats(1e-3, 1.0)))
def test_pid_step_matches_the_reference_on_the_ship_governor_pids(which, data, track, dt):
    prm, scale = GOVERNOR_PIDS[which], PID_SCALE[which]
    state = data.draw(pid_states(scale))
    r, y = data.draw(grid(-scale, scale)), data.draw(grid(-scale, scale))
    applied = data.draw(grid(-2.0, 2.0)) if track else None
    ref = pid(prm, state)
    x = rows(kb.pack_pid_state(ref))
    out_ref = ref.step(dt, r, y, applied)
    out = pid_kernel_step(kb.pack_pid(prm, B), x, dt, r, y, applied)
    assert_pid_outputs(out, out_ref, 1.0 + derivative_scale(prm, state, y, dt))
    assert_allclose(slots(x), kb.pack_pid_state(ref), rtol=RTOL, atol=1e-12)


@st.composite
def pid_params(draw: st.DrawFn) -> PIDParams:
    """Any PID: filtered or not, with or without (also unbounded) tracking, any limits."""
    u_min = draw(st.floats(-2.0, 0.5))
    return PIDParams.of(
        kp=draw(st.floats(0.0, 10.0)),
        ki=draw(st.floats(0.0, 10.0)),
        kd=draw(st.floats(0.0, 5.0)),
        t_filter=draw(st.one_of(st.just(0.0), st.floats(0.01, 2.0))),
        kaw=draw(st.one_of(st.just(0.0), st.just(np.inf), st.floats(0.0, 100.0))),
        u_min=u_min,
        u_max=draw(st.one_of(st.just(np.inf), st.floats(u_min, 3.0))),
    )


@FEW
@given(prm=pid_params(), state=pid_states(3.0), r=grid(-3.0, 3.0), y=grid(-3.0, 3.0),
       applied=st.one_of(st.none(), grid(-3.0, 3.0)), dt=st.floats(1e-3, 1.0))
def test_pid_step_matches_the_reference_with_any_gains_filter_and_tracking(prm, state, r, y, applied, dt):
    ref = pid(prm, state)
    x = rows(kb.pack_pid_state(ref))
    out_ref = ref.step(dt, r, y, applied)
    out = pid_kernel_step(kb.pack_pid(prm, B), x, dt, r, y, applied)
    scale = 1.0 + derivative_scale(prm, state, y, dt)
    assert_pid_outputs(out, out_ref, scale)
    assert_allclose(slots(x), kb.pack_pid_state(ref), rtol=RTOL, atol=1e-12 * scale)


def test_pid_evaluate_leaves_the_state_and_reset_forgets_the_measurement():
    prm = PARAMS.speed_pid
    ref = pid(prm, (np.full(SHAPE, 0.3), np.full(SHAPE, 0.1), np.full(SHAPE, 2.0)))
    x = rows(kb.pack_pid_state(ref))
    before = x.copy()
    records = kb.pack_pid(prm)
    out = per_side(lambda b, i: kb.pid_evaluate(DT, x[b, i], PAD, records[b], 2.5, 2.2))
    assert_states_equal(x, before)
    assert_pid_outputs(out, ref.evaluate(DT, 2.5, 2.2), 1.0)
    ref.reset(0.7)
    per_side(lambda b, i: kb.pid_reset(x[b, i], PAD, 0.7))
    assert_states_equal(slots(x), kb.pack_pid_state(ref))
    assert np.all(np.isnan(slots(x)[..., kb.PID_Y_PREV]))
    assert_array_equal(per_side(lambda b, i: kb.pid_integral(x[b, i], PAD)), ref.integral)


@pytest.mark.parametrize("which", sorted(GOVERNOR_PIDS))
def test_pid_follows_the_reference_over_a_long_sequence_with_saturation_and_tracking(which):
    rng = np.random.default_rng(3)
    prm, scale = GOVERNOR_PIDS[which], PID_SCALE[which]
    ref = PID(prm, SHAPE)
    ref.reset(0.2)
    x, records = rows(kb.pack_pid_state(ref)), kb.pack_pid(prm)
    r = np.full(SHAPE, 0.5 * scale)
    y = np.zeros(SHAPE)
    outs, refs = [], []
    for step in range(2000):
        if rng.random() < 0.01:
            r = rng.uniform(0.0, scale, SHAPE)
        y = y + 0.02 * (r - y) + rng.normal(0.0, 0.01 * scale, SHAPE)
        applied = rng.uniform(0.0, 1.0, SHAPE) if step % 3 == 0 else None
        refs.append(pid_tuple(ref.step(DT, r, y, applied)))
        outs.append(pid_kernel_step(records, x, DT, r, y, applied))
    assert_array_equal(np.array(outs), np.array(refs))  # kd = 0 in the ship files: exact
    assert_states_equal(slots(x), kb.pack_pid_state(ref))


# --------------------------------------------------------------------------------- MinSelect

PID_RECORDS = [kb.pack_pid(GOVERNOR_PIDS[w]) for w in ("speed", "engine_torque", "shaft_torque")]
SCALES = [PID_SCALE[w] for w in ("speed", "engine_torque", "shaft_torque")]


def min_select() -> MinSelect:
    """The ship controller's governor: S1, S2, S3, S in [0, 1]."""
    return MinSelect(tuple(PID(GOVERNOR_PIDS[w], SHAPE) for w in ("speed", "engine_torque", "shaft_torque")))


def min_select_kernel_step(x: np.ndarray, dt: float, r: list[np.ndarray], y: list[np.ndarray],
                           ff: list[np.ndarray], force: np.ndarray, forced_value: np.ndarray) -> np.ndarray:
    """One kernel min-select step of every side: (B, 2, 6) = S, S1, S2, S3, selected, forced."""
    def one(b: int, i: int, *a: float) -> tuple[float, ...]:
        return kb.min_select_step(dt, x[b, i], PAD, *(rec[b] for rec in PID_RECORDS), 0.0, 1.0, *a)

    return per_side(one, *r, *y, *ff, force, forced_value)


def min_select_tuple(ref: object) -> np.ndarray:
    """MinSelectOutputs as the kernel's tuples, (B, 2, 6)."""
    return np.concatenate([ref.output[..., None], ref.candidates, ref.selected[..., None], ref.forced[..., None]],
                          axis=-1).astype(np.float64)


def assert_min_select(out: np.ndarray, ref: object) -> None:
    """Kernel outputs (B, 2, 6) against MinSelectOutputs: S and S_i to rtol, the discrete ones exactly."""
    assert_allclose(out[..., 0], ref.output, rtol=RTOL, atol=1e-12)
    assert_allclose(out[..., 1:4], ref.candidates, rtol=RTOL, atol=1e-12)
    assert_array_equal(out[..., 4].astype(np.int64), ref.selected)
    assert_array_equal(out[..., 5].astype(bool), ref.forced)


@FEW
@given(data=st.data(), force=flags(), forced_value=grid(0.0, 1.0), dt=st.one_of(st.just(DT), st.floats(1e-3, 1.0)))
def test_min_select_matches_the_reference_including_ties_and_forcing(data, force, forced_value, dt):
    sel = min_select()
    states = [data.draw(pid_states(s)) for s in SCALES]
    for p, s in zip(sel.pids, states, strict=True):
        p._i, p._d, p._y_prev = (a.copy() for a in s)
    x = rows(kb.pack_min_select_state(sel))
    r = [data.draw(grid(0.0, s)) for s in SCALES]
    # Zero errors and zero derivative history are likely: the S_i tie, argmin picks the first.
    y = [np.where(data.draw(flags()), rr, data.draw(grid(0.0, s))) for rr, s in zip(r, SCALES, strict=True)]
    ff = [data.draw(grid(-0.5, 1.5)), np.zeros(SHAPE), np.zeros(SHAPE)]
    ref = sel.step(dt, tuple(r), tuple(y), tuple(ff), force=force, forced_value=forced_value)
    out = min_select_kernel_step(x, dt, r, y, ff, force, forced_value)
    assert_min_select(out, ref)
    assert_allclose(slots(x), kb.pack_min_select_state(sel), rtol=RTOL, atol=1e-12)


def test_min_select_breaks_a_three_way_tie_as_argmin_does():
    sel = min_select()
    sel.reset(0.4, (np.zeros(SHAPE), 0.0, 0.0))
    x = rows(kb.pack_min_select_state(sel))
    per_side(lambda b, i: kb.min_select_reset(x[b, i], PAD, 0.4, 0.0, 0.0, 0.0))
    assert_states_equal(slots(x), kb.pack_min_select_state(sel))
    r = [np.full(SHAPE, v) for v in (2.0, 8e4, 5e5)]
    z, no = np.zeros(SHAPE), np.zeros(SHAPE, dtype=bool)
    ref = sel.step(DT, tuple(r), tuple(r), (z, 0.0, 0.0), force=no, forced_value=0.0)
    out = min_select_kernel_step(x, DT, r, r, [z, z, z], no, z)
    assert np.all(ref.candidates == 0.4) and np.all(ref.selected == 0)
    assert_min_select(out, ref)


def test_min_select_follows_the_reference_over_a_long_sequence_with_overrides_and_idle_forcing():
    rng = np.random.default_rng(4)
    sel = min_select()
    n_sp = np.full(SHAPE, 1.6)
    ff = PARAMS.speed_feedforward(n_sp) * np.ones(SHAPE)
    sel.reset(np.clip(ff, 0.0, 1.0), (ff, 0.0, 0.0))
    x = rows(kb.pack_min_select_state(sel))
    q_e, q_s = PARAMS.engine_torque_limit * np.ones(SHAPE), PARAMS.shaft_torque_limit * np.ones(SHAPE)
    s, force = np.zeros(SHAPE), np.zeros(SHAPE, dtype=bool)
    n = n_sp.copy()
    seen: set[int] = set()
    outs, refs = [], []
    for step in range(3000):
        if rng.random() < 0.01:
            n_sp = rng.uniform(1.0, 2.9, SHAPE)
        if rng.random() < 0.005:
            force = rng.random(SHAPE) < 0.5
        ff = PARAMS.speed_feedforward(n_sp) * np.ones(SHAPE)
        # A crude shaft: speed and torques follow S, loads that sometimes exceed the limits.
        n = n + 0.05 * (1.1 + 1.9 * s - n) + rng.normal(0.0, 0.01, SHAPE)
        load = rng.uniform(0.8, 1.25, SHAPE) if step % 200 == 0 else 1.0
        qe = load * (0.6 + 0.6 * s) * q_e
        qs = load * (0.55 + 0.6 * s) * q_s
        r = [n_sp, q_e, q_s]
        y = [n, qe, qs]
        ffs = [ff, np.zeros(SHAPE), np.zeros(SHAPE)]
        ref = sel.step(DT, tuple(r), tuple(y), tuple(ffs), force=force, forced_value=0.0)
        outs.append(min_select_kernel_step(x, DT, r, y, ffs, force, np.zeros(SHAPE)))
        refs.append(min_select_tuple(ref))
        s = ref.output
        seen.update(ref.selected.ravel().tolist())
    assert_array_equal(np.array(outs), np.array(refs))
    assert_states_equal(slots(x), kb.pack_min_select_state(sel))
    assert seen == {0, 1, 2}  # every PID won somewhere: the sequence exercised the override


# ---------------------------------------------------------------------------- PitchReduction

RED = kb.pack_pitch_reduction(PARAMS.pitch_reduction)


@FEW
@given(state=pid_states(2e6), qs=grid(-1e6, 2e6), dt=st.one_of(st.just(DT), st.floats(1e-3, 1.0)))
def test_pitch_reduction_matches_the_reference(state, qs, dt):
    red = PitchReduction(PARAMS.pitch_reduction, SHAPE)
    red._pid._i, red._pid._d, red._pid._y_prev = (a.copy() for a in state)
    x = rows(kb.pack_pitch_reduction_state(red))
    ref = red.step(dt, qs)
    out = per_side(lambda b, i, q: kb.pitch_reduction_step(dt, x[b, i], PAD, RED[b], q), qs)
    assert_pid_outputs(out, ref, 1.0)
    assert_allclose(slots(x), kb.pack_pitch_reduction_state(red), rtol=RTOL, atol=1e-12)


def test_pitch_reduction_follows_the_reference_through_over_torque_episodes():
    rng = np.random.default_rng(5)
    red = PitchReduction(PARAMS.pitch_reduction, SHAPE)
    red.reset()
    x = rows(kb.pack_pitch_reduction_state(red))
    lim = PARAMS.shaft_torque_limit * np.ones(SHAPE)
    level = 0.9 * lim
    outs, refs = [], []
    for _ in range(3000):
        if rng.random() < 0.01:
            level = rng.uniform(0.7, 1.2, SHAPE) * lim
        qs = level + rng.normal(0.0, 0.01, SHAPE) * lim
        refs.append(pid_tuple(red.step(DT, qs)))
        outs.append(per_side(lambda b, i, q: kb.pitch_reduction_step(DT, x[b, i], PAD, RED[b], q), qs))
    assert_array_equal(np.array(outs), np.array(refs))
    assert np.any(np.array(refs)[..., 4] > 0.0)  # phi_r acted
    assert_states_equal(slots(x), kb.pack_pitch_reduction_state(red))
    red.reset()
    per_side(lambda b, i: kb.pitch_reduction_reset(x[b, i], PAD))
    assert_states_equal(slots(x), kb.pack_pitch_reduction_state(red))


# -------------------------------------------------------------------------------- PitchServo

SERVO = kb.pack_pitch_servo(PARAMS.pitch_servo)


@FEW
@given(setpoint=grid(-2.0, 2.0), pitch=grid(-2.0, 2.0), near=flags(), offset=grid(-0.02, 0.02))
def test_pitch_servo_matches_the_reference_in_and_around_the_dead_band(setpoint, pitch, near, offset):
    pitch = np.where(near, setpoint + offset, pitch)
    ref = PitchServo(PARAMS.pitch_servo).step(DT, setpoint, pitch)
    empty = np.zeros(0)
    out = per_side(lambda b, i, s, f: kb.pitch_servo_step(DT, empty, 0, SERVO[b], s, f), setpoint, pitch)
    assert_array_equal(out, ref)


# ---------------------------------------------------------------------------- IncrementalPID


def incremental(prm: IncrementalPIDParams, state: tuple[np.ndarray, ...]) -> IncrementalPID:
    """The reference incremental PID in the given state."""
    ref = IncrementalPID(prm, SHAPE)
    ref._u, ref._e1, ref._e2 = (a.copy() for a in state)
    return ref


@st.composite
def incremental_params(draw: st.DrawFn) -> IncrementalPIDParams:
    """The slam-start or crash-stop PID of the ship files, or any gains and direction."""
    if draw(st.booleans()):
        return INCREMENTAL_PIDS[draw(st.sampled_from(sorted(INCREMENTAL_PIDS)))]
    g = [np.asarray(draw(st.floats(0.0, 5.0))) for _ in range(3)]
    return IncrementalPIDParams(*g, direction=np.asarray(draw(st.sampled_from([1.0, -1.0]))))


@FEW
@given(prm=incremental_params(), state=st.tuples(grid(-2.0, 2.0), grid(-1.0, 1.0), grid(-1.0, 1.0)),
       error=grid(-1.0, 1.0), lo=grid(-2.0, 0.5), hi=grid(-0.5, 2.0), run=flags(),
       dt=st.one_of(st.just(DT), st.floats(1e-3, 1.0)))
def test_incremental_pid_matches_the_reference_one_sided_clipped_and_held(prm, state, error, lo, hi, run, dt):
    ref = incremental(prm, state)
    x = rows(kb.pack_incremental_pid_state(ref))
    records = kb.pack_incremental_pid(prm, B)
    u_ref = ref.step(dt, error, lo, hi, run)
    u = per_side(lambda b, i, *a: kb.incremental_pid_step(dt, x[b, i], PAD, records[b], *a), error, lo, hi, run)
    assert_allclose(u, u_ref, rtol=RTOL, atol=0.0)
    assert_allclose(slots(x), kb.pack_incremental_pid_state(ref), rtol=RTOL, atol=0.0)
    where = run.copy()
    ref.reset(where)
    per_side(lambda b, i, w: kb.incremental_pid_reset(x[b, i], PAD, w), where)
    assert_states_equal(slots(x), kb.pack_incremental_pid_state(ref))
    assert_array_equal(per_side(lambda b, i: kb.incremental_pid_output(x[b, i], PAD)), ref.output)


@pytest.mark.parametrize("which", sorted(INCREMENTAL_PIDS))
def test_incremental_pid_follows_the_reference_over_a_long_sequence(which):
    rng = np.random.default_rng(6)
    prm = INCREMENTAL_PIDS[which]
    ref = IncrementalPID(prm, SHAPE)
    x, records = rows(kb.pack_incremental_pid_state(ref)), kb.pack_incremental_pid(prm)
    d = float(prm.direction[0, 0])
    lo, hi = (np.zeros(SHAPE), np.full(SHAPE, 0.8)) if d > 0 else (np.full(SHAPE, -1.5), np.zeros(SHAPE))
    outs, refs = [], []
    for step in range(3000):
        error = d * np.maximum(rng.normal(0.05, 0.1, SHAPE), 0.0)
        run = rng.random(SHAPE) < 0.95
        if step % 500 == 499:
            where = rng.random(SHAPE) < 0.5
            ref.reset(where)
            per_side(lambda b, i, w: kb.incremental_pid_reset(x[b, i], PAD, w), where)
        refs.append(ref.step(DT, error, lo, hi, run))
        outs.append(per_side(lambda b, i, *a: kb.incremental_pid_step(DT, x[b, i], PAD, records[b], *a),
                             error, lo, hi, run))
    assert_array_equal(np.array(outs), np.array(refs))
    assert np.any(np.array(refs) != 0.0)
    assert_states_equal(slots(x), kb.pack_incremental_pid_state(ref))


# ------------------------------------------------------------------------ state round trips


def random_blocks(rng: np.random.Generator) -> dict[str, object]:
    """Reference blocks of shape (B, 2) run a few random cycles, so no state is trivial."""
    blocks = {
        "ramp": Ramp(PARAMS.ramp_speed, SHAPE),
        "combinator": Combinator(PARAMS.combinator, SHAPE),
        "pid": PID(PARAMS.speed_pid, SHAPE),
        "min_select": min_select(),
        "pitch_reduction": PitchReduction(PARAMS.pitch_reduction, SHAPE),
        "incremental_pid": IncrementalPID(PARAMS.slam_start.pid, SHAPE),
    }
    for _ in range(5):
        blocks["ramp"].step(DT, rng.uniform(-100, 100, SHAPE))
        blocks["combinator"].step(DT, rng.uniform(-100, 100, SHAPE), rng.uniform(-100, 100, SHAPE),
                                  rng.integers(0, 2, SHAPE))
        blocks["pid"].step(DT, rng.uniform(0, 3, SHAPE), rng.uniform(0, 3, SHAPE))
        blocks["min_select"].step(DT, (2.0, 8e4, 5e5), (rng.uniform(0, 3, SHAPE), rng.uniform(0, 1e5, SHAPE),
                                                         rng.uniform(0, 7e5, SHAPE)))
        blocks["pitch_reduction"].step(DT, rng.uniform(5e5, 7e5, SHAPE))
        blocks["incremental_pid"].step(DT, rng.uniform(0, 1, SHAPE), 0.0, 1.0, rng.random(SHAPE) < 0.8)
    blocks["pid"]._y_prev[0, 1] = np.nan  # a side with no measurement history yet
    return blocks


PACKS = {
    "ramp": (kb.pack_ramp_state, kb.unpack_ramp_state, kb.RAMP_STATE_SIZE),
    "combinator": (kb.pack_combinator_state, kb.unpack_combinator_state, kb.COMBINATOR_STATE_SIZE),
    "pid": (kb.pack_pid_state, kb.unpack_pid_state, kb.PID_STATE_SIZE),
    "min_select": (kb.pack_min_select_state, kb.unpack_min_select_state, kb.MIN_SELECT_STATE_SIZE),
    "pitch_reduction": (kb.pack_pitch_reduction_state, kb.unpack_pitch_reduction_state,
                        kb.PITCH_REDUCTION_STATE_SIZE),
    "incremental_pid": (kb.pack_incremental_pid_state, kb.unpack_incremental_pid_state,
                        kb.INCREMENTAL_PID_STATE_SIZE),
}


@pytest.mark.parametrize("name", sorted(PACKS))
def test_state_pack_and_unpack_round_trip_exactly_through_a_fresh_reference_block(name):
    pack, unpack, size = PACKS[name]
    source = random_blocks(np.random.default_rng(7))[name]
    fresh = random_blocks(np.random.default_rng(8))[name]
    x = pack(source)
    assert x.shape == SHAPE + (size,) and x.dtype == np.float64
    unpack(x, fresh)
    assert_states_equal(pack(fresh), x)
    for attr, value in vars(source).items():
        if attr.startswith("_") and isinstance(value, np.ndarray):
            assert_array_equal(getattr(fresh, attr), value, strict=True)  # dtype (int64 mode) too


def test_reference_blocks_continue_exactly_where_the_kernels_stopped():
    rng = np.random.default_rng(9)
    ramp, comb = Ramp(PARAMS.ramp_pitch, SHAPE), Combinator(PARAMS.combinator, SHAPE)
    sel, red = min_select(), PitchReduction(PARAMS.pitch_reduction, SHAPE)
    sel.reset(0.5, (np.zeros(SHAPE), 0.0, 0.0))
    xr, xc = rows(kb.pack_ramp_state(ramp)), rows(kb.pack_combinator_state(comb))
    xs, xq = rows(kb.pack_min_select_state(sel)), rows(kb.pack_pitch_reduction_state(red))
    rp = kb.pack_ramp(PARAMS.ramp_pitch)
    z = np.zeros(SHAPE)
    for _ in range(50):  # kernels only
        lever = rng.uniform(-100, 100, SHAPE)
        per_side(lambda b, i, t: kb.ramp_step(DT, xr[b, i], PAD, rp[b], t), lever)
        per_side(lambda b, i, t: kb.combinator_step(DT, xc[b, i], PAD, COMB[b], t, t, 1.0), lever)
        min_select_kernel_step(xs, DT, [z + 2.0, z + 8e4, z + 5e5], [z + 1.9, z + 9e4, z + 6e5], [z, z, z],
                               np.zeros(SHAPE, dtype=bool), z)
        per_side(lambda b, i: kb.pitch_reduction_step(DT, xq[b, i], PAD, RED[b], 6.5e5))
    kb.unpack_ramp_state(slots(xr), ramp)
    kb.unpack_combinator_state(slots(xc), comb)
    kb.unpack_min_select_state(slots(xs), sel)
    kb.unpack_pitch_reduction_state(slots(xq), red)
    for _ in range(20):  # both, from the handed-over state
        lever = rng.uniform(-100, 100, SHAPE)
        assert_array_equal(per_side(lambda b, i, t: kb.ramp_step(DT, xr[b, i], PAD, rp[b], t), lever),
                           ramp.step(DT, lever))
        out = per_side(lambda b, i, t: kb.combinator_step(DT, xc[b, i], PAD, COMB[b], t, t, 1.0), lever)
        assert_array_equal(out, np.stack(comb.step(DT, lever, lever, 1), axis=-1))
        out = min_select_kernel_step(xs, DT, [z + 2.0, z + 8e4, z + 5e5], [z + 1.9, z + 9e4, z + 6e5], [z, z, z],
                                     np.zeros(SHAPE, dtype=bool), z)
        assert_min_select(out, sel.step(DT, (2.0, 8e4, 5e5), (1.9, 9e4, 6e5), (z, 0.0, 0.0)))
        out = per_side(lambda b, i: kb.pitch_reduction_step(DT, xq[b, i], PAD, RED[b], 6.5e5))
        assert_pid_outputs(out, red.step(DT, 6.5e5), 0.0)
