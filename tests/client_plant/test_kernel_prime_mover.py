"""Compiled prime-mover kernel against its numpy reference: single steps, trajectories, packing."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

import client_plant._kernel_prime_mover as kpm
import client_plant.prime_mover as pm
from offline.shipfile import load_ship

SHIPS = Path(__file__).resolve().parents[2] / "ships"
DIESEL = load_ship(SHIPS / "frigate.toml").plant.prime_mover
GT = load_ship(SHIPS / "frigate_gt.toml").plant.prime_mover
CONFIGS = {"diesel": [DIESEL], "gas_turbine": [GT], "mixed": [DIESEL, GT]}

# Output fields the kernel returns, in its tuple order.
OUT_FIELDS = ("torque", "power", "fuel", "fuel_flow", "at_torque_limit", "overspeed_cutoff", "tripped")
FLAGS = ("at_torque_limit", "overspeed_cutoff", "tripped")
STATE_FIELDS = ("integrator", "fuel", "boost", "gas_generator_speed", "cutoff", "tripped")
RTOL = 1e-12
# Absolute floor where a value crosses zero (diesel QE = Q_MCR (f gain - friction), the integrator):
# 1e-9 of the rating, far above the ulps of exp / pow and far below anything physical.
ATOL = 1e-9


def params(batch: str) -> pm.PrimeMoverParams:
    assert batch == "mixed" or CONFIGS[batch][0].kind == batch
    return pm.PrimeMoverParams.from_configs(CONFIGS[batch])


# The drivers below are compiled afresh each session, not cached: numba's cache does not see
# changes in functions of another file, so a cached driver would keep testing an old kernel.
@numba.njit
def _step_batch(dt, x, signal, n_engine, rec, out):
    """Both sides of every ship, the way the plant kernel calls the step (blocks side-major)."""
    for b in range(x.shape[0]):
        for i in range(2):
            r = kpm.prime_mover_step(dt, x[b], i * kpm.PM_STATE_SIZE, signal[b, i], n_engine[b, i], rec[b])
            for j in range(7):
                out[b, i, j] = r[j]


@numba.njit
def _brake_batch(x, n_engine, rec, out):
    for b in range(x.shape[0]):
        for i in range(2):
            out[b, i] = kpm.brake_torque(x[b], i * kpm.PM_STATE_SIZE, n_engine[b, i], rec[b])


def kernel_step(dt, x, signal, n_engine, rec):
    """Kernel step of a batch: new state rows and the outputs as a dict of (B, 2) arrays."""
    x = x.copy()
    out = np.full((x.shape[0], 2, 7), np.nan)
    _step_batch(dt, x, np.asarray(signal, float), np.asarray(n_engine, float), rec, out)
    return x, {name: out[:, :, j] for j, name in enumerate(OUT_FIELDS)}


def scales(p: pm.PrimeMoverParams) -> dict[str, np.ndarray]:
    """Per-field absolute tolerances, (B, 1): ATOL of each field's rating."""
    flow = np.where(p.is_gas_turbine > 0.5, p.gas_turbine.fuel_flow_rated, p.diesel.fuel_flow_rated)
    return {"torque": ATOL * p.rated_torque, "power": ATOL * p.rated_power, "fuel_flow": ATOL * flow}


def assert_outputs_equal(got: dict, ref: pm.PrimeMoverOutputs, p: pm.PrimeMoverParams, where: str = "") -> None:
    atol = scales(p)
    for name in OUT_FIELDS:
        want = getattr(ref, name)
        if name in FLAGS:
            assert_array_equal(got[name], want, err_msg=f"{name} {where}")
        else:
            tol = atol.get(name, ATOL)
            close = (np.abs(got[name] - want) <= tol + RTOL * np.abs(want)) | (np.isnan(got[name]) & np.isnan(want))
            assert np.all(close), (name, where, got[name], want)


def assert_states_equal(x: np.ndarray, ref: pm.PrimeMoverState, where: str = "") -> None:
    got = kpm.unpack_prime_mover_state(x)
    for name in STATE_FIELDS:
        if name in ("cutoff", "tripped"):
            assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=f"{name} {where}")
        else:
            assert_allclose(getattr(got, name), getattr(ref, name), rtol=RTOL, atol=ATOL, err_msg=f"{name} {where}")


# --- hypothesis draws: wide ranges plus the model's breakpoints ---------------------------------------


def _specials(p: pm.PrimeMoverParams, b: int) -> dict[str, float]:
    """The breakpoints of ship b's model, by tag."""
    gov, d, g = p.governor, p.diesel, p.gas_turbine
    r = float(gov.rated_speed[b, 0])
    k = float(g.stall_torque_ratio[b, 0])
    return {
        # engine speeds (rev/s)
        "n_zero": 0.0,
        "n_standstill": 1e-9 * r,  # the power line's standstill threshold
        "n_min_firing": float(d.min_firing_speed[b, 0]),
        "n_idle": float(gov.idle_speed[b, 0]),
        "n_knee": float(d.torque_limit_knee_speed[b, 0] * d.rated_speed[b, 0]),
        "n_rated": r,
        "n_release": float(gov.release_speed[b, 0]) * r,
        "n_cutoff": float(gov.cutoff_speed[b, 0]) * r,
        "n_trip": float(gov.trip_speed[b, 0]) * r,
        "n_beyond_trip": 1.3 * r,
        "n_runaway": k / (k - 1.0) * float(g.rated_speed[b, 0]),  # GT PT line through zero
        "n_reverse": -0.3 * r,
        # fuel and N_gg (-)
        "f_zero": 0.0,
        "f_flameout": float(g.flameout_fuel[b, 0] * g.idle_fuel[b, 0]),
        "f_idle": float(g.idle_fuel[b, 0]),
        "f_max": float(gov.fuel_max[b, 0]),
        "x_zero": 0.0,
        "x_self": float(g.ngg_self_sustaining[b, 0]),
        "x_idle": float(g.ngg_idle[b, 0]),
        "x_max": float(g.ngg_max[b, 0]),
    }


def _mixed(lo: float, hi: float, tags: list[str]) -> st.SearchStrategy:
    return st.one_of(st.floats(lo, hi, allow_nan=False), st.sampled_from(tags))


SIDE = st.fixed_dictionaries(
    {
        "integrator": _mixed(-1.0, 2.0, ["f_zero", "f_idle", "f_max"]),
        "fuel": _mixed(-0.2, 1.4, ["f_zero", "f_flameout", "f_idle", "f_max"]),
        "boost": _mixed(-0.1, 1.4, ["f_zero", "f_max"]),
        "gas_generator_speed": _mixed(-0.1, 1.1, ["x_zero", "x_self", "x_idle", "x_max"]),
        "cutoff": st.sampled_from([0.0, 1.0]),
        "tripped": st.sampled_from([0.0, 1.0]),
        "signal": st.one_of(st.floats(-0.5, 1.5, allow_nan=False), st.sampled_from([0.0, 1.0])),
        # engine speed as a fraction of rated, or one of the breakpoints
        "speed": _mixed(
            -0.6,
            2.5,
            [t for t in _specials(params("mixed"), 0) if t.startswith("n_")],
        ),
    }
)
DT = st.sampled_from([1e-3, 0.01, 0.05, 0.2])


def build(p: pm.PrimeMoverParams, sides: list[dict]) -> tuple[pm.PrimeMoverState, np.ndarray, np.ndarray]:
    """Reference state, signal and engine speed (B, 2) from 2 B drawn sides (ship-major)."""
    batch = p.is_gas_turbine.shape[0]
    arrays = {key: np.zeros((batch, 2)) for key in sides[0]}
    for j, side in enumerate(sides):
        b, i = divmod(j, 2)
        tags = _specials(p, b)
        for key, value in side.items():
            value = tags[value] if isinstance(value, str) else value
            if key == "speed" and not isinstance(side[key], str):
                value *= float(p.rated_speed[b, 0])
            arrays[key][b, i] = value
    signal, speed = arrays.pop("signal"), arrays.pop("speed")
    return pm.PrimeMoverState(**arrays), signal, speed


def check_single_step(batch: str, dt: float, sides: list[dict]) -> None:
    p = params(batch)
    state, signal, speed = build(p, sides)
    ref_state, ref_out = pm.step(dt, state, signal, speed, p)
    x, out = kernel_step(dt, kpm.pack_prime_mover_state(state), signal, speed, kpm.pack_prime_mover(p))
    assert_outputs_equal(out, ref_out, p)
    assert_states_equal(x, ref_state)


# --- layout and packing -----------------------------------------------------------------------------


def test_state_offsets_follow_the_reference_state_fields_in_order():
    names = [f.name for f in fields(pm.PrimeMoverState)]
    assert names == list(STATE_FIELDS)
    offsets = [getattr(kpm, "PM_" + name.upper()) for name in names]
    assert offsets == list(range(kpm.PM_STATE_SIZE)) == [0, 1, 2, 3, 4, 5]


def test_packed_params_hold_every_per_ship_field_of_the_reference():
    p = params("mixed")
    rec = kpm.pack_prime_mover(p)
    assert rec.shape == (2,) and rec.dtype == kpm.PRIME_MOVER_DTYPE == kpm.prime_mover_dtype()
    count = 0
    for group, values in [(None, p), ("governor", p.governor), ("diesel", p.diesel), ("gas_turbine", p.gas_turbine)]:
        for f in fields(values):
            value = getattr(values, f.name)
            if isinstance(value, np.ndarray):
                packed = rec[f.name] if group is None else rec[group][f.name]
                assert_array_equal(packed, value[:, 0], err_msg=f"{group}.{f.name}")
                count += 1
    decays = ("decay_step", "boost_decay", "valve_decay", "gg_decay", "gg_rundown_decay")
    assert count + len(decays) == sum(len(rec.dtype[name].names or (name,)) for name in rec.dtype.names)
    assert all(rec[name].tolist() == [0.0, 0.0] for name in decays)  # none without a step


def test_the_fixed_lags_factors_are_taken_once_for_the_plant_step_as_numpy_takes_them():
    p = params("mixed")
    rec = kpm.pack_prime_mover(p, 0.01)
    assert rec["decay_step"].tolist() == [0.01, 0.01]
    assert_array_equal(rec["boost_decay"], np.exp(-0.01 / p.diesel.boost_time_constant)[:, 0])
    assert_array_equal(rec["gg_rundown_decay"], np.exp(-0.01 / p.gas_turbine.gg_rundown_time_constant)[:, 0])
    assert 0.0 < rec["valve_decay"][1] < 1.0 and 0.0 < rec["gg_decay"][1] < 1.0


def test_mixed_batch_packs_each_ship_as_its_single_kind_batch():
    mixed = kpm.pack_prime_mover(params("mixed"))
    assert mixed[0].tobytes() == kpm.pack_prime_mover(params("diesel"))[0].tobytes()
    assert mixed[1].tobytes() == kpm.pack_prime_mover(params("gas_turbine"))[0].tobytes()
    assert list(mixed["is_gas_turbine"]) == [0.0, 1.0]


@settings(max_examples=50, deadline=None)
@given(st.lists(SIDE, min_size=4, max_size=4))
def test_state_pack_and_unpack_round_trip_exactly(sides):
    state, _, _ = build(params("mixed"), sides)
    x = kpm.pack_prime_mover_state(state)
    assert x.shape == (2, 2 * kpm.PM_STATE_SIZE)
    for b in range(2):
        for i in range(2):
            for slot, name in enumerate(STATE_FIELDS):
                assert x[b, i * kpm.PM_STATE_SIZE + slot] == getattr(state, name)[b, i]
    back = kpm.unpack_prime_mover_state(x)
    for name in STATE_FIELDS:
        assert_array_equal(getattr(back, name), getattr(state, name))
        assert getattr(back, name).shape == (2, 2) and getattr(back, name).dtype == np.float64
    assert_array_equal(kpm.pack_prime_mover_state(back), x)


def test_packing_the_initial_and_stopped_states_round_trips():
    p = params("mixed")
    for state in (
        pm.PrimeMoverState.initial(p, (2, 2), 0.8 * p.rated_speed, 0.5 * p.rated_torque),
        pm.PrimeMoverState.stopped(p, (2, 2)),
    ):
        back = kpm.unpack_prime_mover_state(kpm.pack_prime_mover_state(state))
        for name in STATE_FIELDS:
            assert_array_equal(getattr(back, name), getattr(state, name))


# --- single steps -----------------------------------------------------------------------------------


@pytest.mark.parametrize("batch", ["diesel", "gas_turbine"])
@settings(max_examples=100, deadline=None)
@given(dt=DT, sides=st.lists(SIDE, min_size=2, max_size=2))
def test_one_step_equals_the_reference_for_any_state_signal_and_speed(batch, dt, sides):
    check_single_step(batch, dt, sides)


@settings(max_examples=60, deadline=None)
@given(dt=DT, sides=st.lists(SIDE, min_size=4, max_size=4))
def test_one_step_of_a_mixed_batch_equals_the_reference_per_ship(dt, sides):
    check_single_step("mixed", dt, sides)


def test_a_nan_signal_or_speed_propagates_as_in_the_reference():
    """np.maximum / np.minimum pass a NaN on where Python's max / min would drop it: the kernel's
    limiters must show a bad input the way the reference does, not hide it."""
    p = params("mixed")
    state = pm.PrimeMoverState.initial(p, (2, 2), 0.8 * p.rated_speed, 0.5 * p.rated_torque)
    signal = np.array([[np.nan, 0.5], [np.nan, 0.5]])
    speed = 0.8 * p.rated_speed * np.array([[1.0, np.nan]])
    ref_state, ref_out = pm.step(0.01, state, signal, speed, p)
    x, out = kernel_step(0.01, kpm.pack_prime_mover_state(state), signal, speed, kpm.pack_prime_mover(p))
    assert np.isnan(ref_out.torque).any() and np.isnan(ref_state.fuel).all()  # the case is a real one
    assert_outputs_equal(out, ref_out, p)
    assert_states_equal(x, ref_state)


@settings(max_examples=60, deadline=None)
@given(sides=st.lists(SIDE, min_size=4, max_size=4))
def test_brake_torque_equals_the_reference(sides):
    p = params("mixed")
    state, _, speed = build(p, sides)
    got = np.full((2, 2), np.nan)
    _brake_batch(kpm.pack_prime_mover_state(state), speed, kpm.pack_prime_mover(p), got)
    want = pm.brake_torque(state, speed, p)
    assert_allclose(got, want, rtol=RTOL, atol=ATOL * p.rated_torque.max())


@pytest.mark.parametrize("batch", ["diesel", "gas_turbine", "mixed"])
def test_step_leaves_the_other_kinds_slow_state_untouched(batch):
    p = params(batch)
    batch_size = p.is_gas_turbine.shape[0]
    state = pm.PrimeMoverState.initial(p, (batch_size, 2), 0.7 * p.rated_speed, 0.4 * p.rated_torque)
    x0 = kpm.pack_prime_mover_state(state)
    x, _ = kernel_step(0.01, x0, np.full((batch_size, 2), 0.9), 0.7 * p.rated_speed + np.zeros((1, 2)),
                       kpm.pack_prime_mover(p))
    for b in range(batch_size):
        held = kpm.PM_BOOST if p.is_gas_turbine[b, 0] > 0.5 else kpm.PM_GAS_GENERATOR_SPEED
        assert_array_equal(x[b, held::kpm.PM_STATE_SIZE], x0[b, held::kpm.PM_STATE_SIZE])


# --- trajectories -----------------------------------------------------------------------------------


def test_trajectory_with_varying_signal_and_speed_equals_the_reference():
    """4000 steps of a mixed batch, both sides, the speed swept by the test through reverse,
    standstill, idle, rated, the cut-off band and past the trip (reset every 10 s)."""
    p = params("mixed")
    rec = kpm.pack_prime_mover(p)
    dt, steps = 0.01, 4000
    state = pm.PrimeMoverState.initial(p, (2, 2), p.governor.idle_speed + np.zeros((1, 2)))
    x = kpm.pack_prime_mover_state(state)
    phase = np.array([[0.0, 1.3], [0.6, 2.1]])
    trips = 0
    for j in range(steps):
        t = j * dt
        signal = 0.5 + 0.8 * np.sin(0.37 * t + phase) + 0.2 * np.sin(3.1 * t)  # beyond [0, 1] at times
        nu = 0.55 + 0.65 * np.sin(0.23 * t + 2 * phase) + 0.05 * np.sin(5.0 * t + phase)
        speed = nu * p.rated_speed
        if j % 1000 == 999:
            state = pm.reset_trip(state)
            x[:, kpm.PM_TRIPPED::kpm.PM_STATE_SIZE] = 0.0
        state, ref_out = pm.step(dt, state, signal, speed, p)
        x, out = kernel_step(dt, x, signal, speed, rec)
        assert_outputs_equal(out, ref_out, p, where=f"step {j}")
        assert_states_equal(x, state, where=f"step {j}")
        trips += int(ref_out.tripped.sum())
    assert trips > 0  # the sweep does reach the trip


def test_closed_loop_shaft_runs_equal_the_reference():
    """A stand-in shaft, 2 pi J dn/dt = QE - c Q_rated (n / n_rated)^2, each model driving its own
    shaft for 3000 steps through a run-up, a slam to zero signal and a load drop to overspeed."""
    p = params("mixed")
    rec = kpm.pack_prime_mover(p)
    dt, steps = 0.01, 3000
    inertia = np.array([[750.0], [52.0]])  # at engine speed, as in test_prime_mover.py
    n_ref = np.full((2, 2), 0.5) * p.rated_speed
    n_ker = n_ref.copy()
    state = pm.PrimeMoverState.initial(p, (2, 2), n_ref, 0.25 * 0.5**2 * p.rated_torque)
    x = kpm.pack_prime_mover_state(state)
    cut = 0
    for j in range(steps):
        t = j * dt
        signal = np.full((2, 2), 1.0 if t < 10.0 else (0.0 if t < 18.0 else 1.0))
        signal[:, 1] *= 0.8
        c = np.array([[1.0, 0.8]]) if t < 24.0 else np.array([[0.05, 0.05]])  # load drop: overspeed
        state, ref_out = pm.step(dt, state, signal, n_ref, p)
        x, out = kernel_step(dt, x, signal, n_ker, rec)
        assert_outputs_equal(out, ref_out, p, where=f"step {j}")
        assert_states_equal(x, state, where=f"step {j}")
        n_ref = n_ref + dt * (ref_out.torque - c * p.rated_torque * (n_ref / p.rated_speed) ** 2) / (2 * np.pi * inertia)
        n_ker = n_ker + dt * (out["torque"] - c * p.rated_torque * (n_ker / p.rated_speed) ** 2) / (2 * np.pi * inertia)
        assert_allclose(n_ker, n_ref, rtol=RTOL)
        cut += int(ref_out.overspeed_cutoff.sum() + ref_out.at_torque_limit.sum())
    assert cut > 0  # the limiters and the cut-off were exercised


# --- the module's own rules ---------------------------------------------------------------------------


def test_every_kernel_is_cached_without_fastmath_and_every_public_name_documented():
    for name in kpm.__all__:
        obj = getattr(kpm, name)
        if isinstance(obj, numba.core.registry.CPUDispatcher):
            assert not obj.targetoptions.get("fastmath"), name
            assert obj.__doc__ and "Kernel of" in obj.__doc__, name
        elif callable(obj):
            assert obj.__doc__, name
    for obj in vars(kpm).values():
        if isinstance(obj, numba.core.registry.CPUDispatcher):
            assert not obj.targetoptions.get("fastmath")
            assert obj._cache.__class__.__name__ != "NullCache", obj.__name__
