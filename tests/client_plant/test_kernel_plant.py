"""The compiled plant kernel (client_plant.kernel) against its numpy reference, model by model and whole.

Single evaluations agree to rtol 1e-12, most of them to the bit: where no transcendental
function is involved the kernel is pinned with exact equality. Where one is (exp, tanh, tan,
arctan, arctan2, arcsin), numpy's SIMD versions and libm's differ in the last bit for a few %
of arguments; a difference of terms that nearly cancel then carries that ulp of the larger
term, so the absolute tolerance is 1e-12 of the largest term's scale, named at each test.
"""

from __future__ import annotations

from dataclasses import fields, replace
from functools import cache
from pathlib import Path

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from client_plant import kernel as K
from client_plant import pitch_mechanism as pitch_ref
from client_plant import plant as P
from client_plant import prime_mover as pm
from client_plant import propeller as prop_ref
from client_plant import rudder as rudder_ref
from client_plant import shaftline as shaft_ref
from client_plant import ship_motion as motion_ref
from client_plant.hull import hull_forces, propeller_wake_fraction, resistance
from offline import coupling
from offline.shipfile import load_ship

SHIPS = Path(__file__).resolve().parents[2] / "ships"
KINDS = ("diesel", "gas_turbine")
RTOL = 1e-12
EXAMPLES = settings(max_examples=60, deadline=None)

finite = {"allow_nan": False, "allow_infinity": False}


def floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Finite floats in [lo, hi]."""
    return st.floats(lo, hi, **finite)


@cache
def plant_config(kind: str, variant: str = "") -> object:
    """The plant section of ships/frigate.toml (diesel) or ships/frigate_gt.toml (gas turbine).

    variant "pd1.0": the same ship with the P/D 1.0 blade and its own section table.
    """
    cfg = load_ship(SHIPS / ("frigate.toml" if kind == "diesel" else "frigate_gt.toml")).plant
    if variant == "pd1.0":
        blade = cfg.propeller.model_copy(update={"design_pitch_ratio": 1.0, "four_quadrant_set": "b4-70_pd1.0"})
        cfg = cfg.model_copy(update={"propeller": blade})
    return cfg


@cache
def reference(kind: str) -> P.PlantParams:
    """Reference parameters of one ship (B = 1)."""
    return P.PlantParams.from_configs([plant_config(kind)])


@cache
def packed(kind: str) -> np.ndarray:
    """Kernel records of one ship, shape (1,)."""
    return K.pack_params(reference(kind))


def record(kind: str, name: str | None = None) -> np.void:
    """The ship's record, or one of its sub-records (hull, rudder, propeller, ...)."""
    rec = packed(kind)[0]
    return rec if name is None else rec[name]


def col(*values: float) -> np.ndarray:
    """A (1, k) row: one ship, k sides or components."""
    return np.array([values], dtype=float)


def close(kernel: object, ref: object, scale: object = 0.0, rtol: float = RTOL) -> None:
    """|kernel - ref| <= rtol (|ref| + scale) elementwise: rtol of the value, and of ``scale`` near zero.

    ``scale`` (scalar or broadcastable array) is the magnitude of the terms a value is made of,
    so a value passing through zero is held to rtol of its terms rather than of itself.
    """
    k, r = np.asarray(kernel, dtype=float), np.asarray(ref, dtype=float)
    excess = np.abs(k - r) / (np.abs(r) + np.asarray(scale, dtype=float) + 1e-300)
    worst = np.unravel_index(np.argmax(excess), excess.shape) if excess.ndim else ()
    assert excess.max(initial=0.0) <= rtol, (
        f"kernel {k[worst]!r} vs reference {r[worst]!r} at {worst}: {excess[worst]:.3g} > {rtol:g} relative"
    )


# ----------------------------------------------------------------------------------------------
# Propeller
# ----------------------------------------------------------------------------------------------


@EXAMPLES
@given(alpha=floats(-20.0, 20.0), kind=st.sampled_from(KINDS))
def test_section_lookup_is_the_reference_periodic_table_to_the_bit(alpha, kind):
    cl, cd = prop_ref.section_lift_drag(col(alpha), reference(kind).propeller)
    assert_array_equal(K.section(alpha, record(kind, "propeller")), (cl[0, 0], cd[0, 0]))


@EXAMPLES
@given(kind=st.sampled_from(KINDS), beta=floats(-7.0, 7.0), pitch_ratio=floats(-1.2, 1.6))
def test_open_water_coefficients_match_reference_over_the_whole_circle(kind, beta, pitch_ratio):
    ct, cq = prop_ref.open_water(col(beta), col(pitch_ratio), reference(kind).propeller)
    # CT*, CQ* are O(1): 1e-12 absolute where they pass through zero
    close(K.open_water(beta, pitch_ratio, record(kind, "propeller")), (ct[0, 0], cq[0, 0]), 1.0)


@EXAMPLES
@given(kind=st.sampled_from(KINDS), n=floats(-4.5, 4.5), va=floats(-12.0, 16.0), pitch_ratio=floats(-1.2, 1.6))
def test_thrust_and_torque_match_reference_in_all_four_quadrants(kind, n, va, pitch_ratio):
    p = reference(kind)
    thrust, torque = prop_ref.thrust_torque(col(n), col(va), col(pitch_ratio), p.propeller, p.rho)
    t_k, q_k = K.thrust_torque(n, va, pitch_ratio, record(kind, "propeller"), record(kind)["rho"])
    d = p.propeller.diameter[0, 0]
    force = 0.5 * p.rho[0, 0] * p.propeller.disc_area[0, 0] * (va**2 + (0.7 * np.pi * n * d) ** 2)
    close(t_k, thrust[0, 0], force)  # scale: 0.5 rho A0 Vr^2, the force of CT* = 1
    close(q_k, torque[0, 0], force * d)


def test_each_ship_of_a_batch_reads_its_own_section_table():
    p = P.PlantParams.from_configs([plant_config("diesel"), plant_config("diesel", "pd1.0")])
    rec = K.pack_params(p)
    assert p.propeller.section_tables.shape[0] == 2
    for b in range(2):
        assert_array_equal(rec["propeller"]["section_table"][b], p.propeller.section_tables[p.propeller.table_index[b, 0]])
    n, va, pr = np.full((2, 1), 2.5), np.full((2, 1), 6.0), np.full((2, 1), 0.8)
    thrust, _ = prop_ref.thrust_torque(n, va, pr, p.propeller, p.rho)
    kernel = [K.thrust_torque(2.5, 6.0, 0.8, rec[b]["propeller"], rec[b]["rho"])[0] for b in range(2)]
    close(kernel, thrust[:, 0], 1e6)
    assert abs(kernel[0] - kernel[1]) > 1e3  # the two blades differ, so the test can tell them apart


# ----------------------------------------------------------------------------------------------
# Hull and ship motion
# ----------------------------------------------------------------------------------------------

velocities = {"u": floats(-12.0, 20.0), "v": floats(-4.0, 4.0), "r": floats(-0.06, 0.06)}


@EXAMPLES
@given(kind=st.sampled_from(KINDS), u=floats(-25.0, 25.0))
def test_resistance_is_the_reference_table_lookup_to_the_bit(kind, u):
    hull = reference(kind).hull
    assert K.resistance(u, record(kind, "hull")) == resistance(np.array([u]), hull)[0]


@EXAMPLES
@given(kind=st.sampled_from(KINDS), **velocities)
def test_hull_forces_match_reference_to_the_bit(kind, u, v, r):
    forces = hull_forces(col(u, v, r), reference(kind).hull)[0]
    assert_array_equal(K.hull_forces(u, v, r, record(kind, "hull")), forces)


@EXAMPLES
@given(kind=st.sampled_from(KINDS), **velocities)
def test_wake_fraction_and_advance_speeds_match_reference(kind, u, v, r):
    hull = reference(kind).hull
    close(K.propeller_wake_fraction(u, v, r, record(kind, "hull")), propeller_wake_fraction(col(u, v, r), hull)[0])
    va = motion_ref.advance_speeds(col(u, v, r), hull)[0]
    close(K.advance_speeds(u, v, r, record(kind, "hull")), va, abs(u) + abs(r) * hull.propeller_y[0])


@EXAMPLES
@given(kind=st.sampled_from(KINDS), t_port=floats(-9e5, 9e5), t_stbd=floats(-9e5, 9e5))
def test_propeller_forces_match_reference_to_the_bit(kind, t_port, t_stbd):
    forces = motion_ref.propeller_forces(col(t_port, t_stbd), reference(kind).hull)[0]
    assert_array_equal(K.propeller_forces(t_port, t_stbd, record(kind, "hull")), forces)


@EXAMPLES
@given(
    kind=st.sampled_from(KINDS),
    va=floats(-12.0, 16.0), thrust=floats(-9e5, 9e5), v=floats(-4.0, 4.0), r=floats(-0.06, 0.06),
    delta=floats(-0.75, 0.75), side=st.sampled_from([0, 1]),
)  # fmt: skip
def test_rudder_inflow_and_forces_match_reference_on_each_side(kind, va, thrust, v, r, delta, side):
    p = reference(kind)
    hull, rud = p.hull, p.rudder
    rho, d = hull.water_density[0], hull.propeller_diameter[0]
    sides = [0.0, 0.0]
    sides[side] = va
    thrusts = [0.0, 0.0]
    thrusts[side] = thrust
    inflow = rudder_ref.rudder_inflow(col(*sides), col(*thrusts), col(v), col(r), rud, rho, d)
    u_r, v_r = K.rudder_inflow(va, thrust, v, r, record(kind, "rudder"), rho, d)
    assert (u_r, v_r) == (inflow.u[0, side], inflow.v[0, side])  # sqrt only: to the bit
    angles = [0.0, 0.0]
    angles[side] = delta
    ref = rudder_ref.rudder_forces(col(*angles), inflow, rud, rho)
    each = K.rudder_forces(delta, u_r, v_r, side, record(kind, "rudder"), rho)
    scale = 0.5 * rho * rud.area[0, 0] * (u_r**2 + v_r**2) * 2.0  # dynamic pressure times |C_N| <= 2
    lever = abs(rud.x[0, 0]) + rud.hull_force_factor[0, 0] * abs(rud.hull_force_x[0, 0]) + rud.y[0, 0]
    close([each[0], each[1], each[3]], [ref.x[0, side], ref.y[0, side], ref.normal_force[0, side]], scale)
    close(each[2], ref.n[0, side], scale * lever)
    close(each[4], ref.attack_angle[0, side], 1.0)


@EXAMPLES
@given(kind=st.sampled_from(KINDS), alpha=floats(-3.2, 3.2))
def test_normal_force_coefficient_matches_reference_through_the_stall(kind, alpha):
    ref = rudder_ref.normal_force_coefficient(col(alpha), reference(kind).rudder)[0, 0]
    close(K.normal_force_coefficient(alpha, record(kind, "rudder")), ref, 1.0)


@EXAMPLES
@given(
    kind=st.sampled_from(KINDS),
    **velocities, psi=floats(-7.0, 7.0), t_port=floats(-9e5, 9e5), t_stbd=floats(-9e5, 9e5),
    delta_port=floats(-0.75, 0.75), delta_stbd=floats(-0.75, 0.75),
)  # fmt: skip
def test_motion_right_hand_side_matches_reference(kind, u, v, r, psi, t_port, t_stbd, delta_port, delta_stbd):
    hull, rud = reference(kind).hull, reference(kind).rudder
    nu_dot, eta_dot = motion_ref.rhs(col(u, v, r), col(0.0, 0.0, psi), col(t_port, t_stbd), col(delta_port, delta_stbd), hull, rud)
    kernel = K.rhs(u, v, r, psi, t_port, t_stbd, delta_port, delta_stbd, record(kind, "hull"), record(kind, "rudder"))
    # Scale of the accelerations: the largest force term over the mass (2e6 N is the order of the
    # hull's cross-flow and Coriolis terms in these ranges), times L for the yaw moment.
    forces = motion_ref.ship_forces(col(u, v, r), col(t_port, t_stbd), col(delta_port, delta_stbd), hull, rud)
    m = hull.mass[0]
    scale = max(np.abs(np.concatenate(forces, axis=-1)).max(), m * (abs(u) + abs(v)) * abs(r), 1.0) / m
    close(kernel[0], nu_dot[0, 0], scale)
    close(kernel[1], nu_dot[0, 1], scale)
    close(kernel[2], nu_dot[0, 2], scale / hull.length_pp[0])
    close(kernel[3:], eta_dot[0], abs(u) + abs(v))


# ----------------------------------------------------------------------------------------------
# Pitch mechanism, shaftline, steering gear
# ----------------------------------------------------------------------------------------------


@EXAMPLES
@given(
    kind=st.sampled_from(KINDS),
    u=floats(-1.5, 1.5), pitch_ratio=floats(-1.2, 1.6), n=floats(-4.5, 4.5), thrust=floats(-9e5, 9e5),
    dt=st.sampled_from([0.01, 0.05, 1.0]),
)  # fmt: skip
def test_pitch_rate_and_step_match_reference_with_negative_pitch_and_reversed_shafts(kind, u, pitch_ratio, n, thrust, dt):
    p = reference(kind).pitch
    theta = np.arctan(pitch_ratio / (0.7 * np.pi))
    rate = pitch_ref.pitch_rate(col(u), col(theta), col(n), col(thrust), p)
    theta_dot, load, stalled = K.pitch_rate(u, theta, n, thrust, record(kind, "pitch"))
    # p_load scale: the loads' largest term over the yoke's lever, in Pa
    omega2 = (2 * np.pi * n) ** 2
    terms = max(
        p.spindle_load_coefficient[0, 0] * p.diameter[0, 0] * abs(thrust) / p.blades[0, 0],
        p.centrifugal_twist_coefficient[0, 0] * omega2,
        p.bearing_friction[0, 0] * p.blade_mass[0, 0] * p.blade_cg_radius[0, 0] * omega2,
    )
    load_scale = p.blades[0, 0] * terms / (p.yoke_area[0, 0] * p.crank_radius[0, 0])
    close(load, rate.load_pressure[0, 0], load_scale)
    rate_scale = (p.max_valve_flow[0, 0] * 2.0 + p.leakage[0, 0] * load_scale) / (p.yoke_area[0, 0] * p.crank_radius[0, 0])
    close(theta_dot, rate.theta_dot[0, 0], rate_scale)
    assert (stalled > 0.5) == bool(rate.stalled[0, 0]) or abs(rate.load_pressure[0, 0]) > 0.99 * p.supply_pressure[0, 0]
    new, _ = pitch_ref.step_pitch(dt, col(pitch_ratio), col(u), col(n), col(thrust), p)
    close(K.step_pitch(dt, pitch_ratio, u, n, thrust, record(kind, "pitch")), new[0, 0], 1.0)


@EXAMPLES
@given(
    qe=floats(-3e5, 3e5), q_prop=floats(-8e5, 8e5), n=st.one_of(floats(-4.5, 4.5), floats(-0.05, 0.05)),
    kind=st.sampled_from(KINDS),
)  # fmt: skip
def test_shaft_torques_match_reference_through_shaft_reversal(qe, q_prop, n, kind):
    p = reference(kind)
    ref = shaft_ref.shaft_torques(col(qe), col(q_prop), col(n), p.inertia, p.shaftline)
    gear, friction, shaft, n_dot = K.shaft_torques(qe, q_prop, n, record(kind)["inertia"], record(kind, "shaftline"))
    assert gear == ref.gear[0, 0]
    sh = p.shaftline
    close(friction, ref.friction[0, 0], sh.friction_static[0, 0])
    scale = abs(gear) + abs(q_prop) + sh.friction_static[0, 0] + sh.friction_viscous[0, 0] * abs(n)
    close(n_dot, ref.n_dot[0, 0], scale / (2 * np.pi * p.inertia[0, 0]))
    close(shaft, ref.shaft[0, 0], scale)


@EXAMPLES
@given(kind=st.sampled_from(KINDS), delta=floats(-0.8, 0.8), order=floats(-1.0, 1.0), dt=st.sampled_from([0.01, 0.5, 5.0]))
def test_steering_gear_matches_reference_to_the_bit(kind, delta, order, dt):
    p = reference(kind)
    ref = P._steer(dt, col(delta, delta), np.array([order]), p)
    rec = record(kind)
    assert K.steer(dt, delta, order, rec["rudder_max"], rec["rudder_rate"]) == ref[0, 0]


# ----------------------------------------------------------------------------------------------
# The whole plant step and the measurement
# ----------------------------------------------------------------------------------------------


@st.composite
def plant_states(draw: st.DrawFn) -> P.PlantState:
    """Any state of one ship: ahead, astern, turning, shafts reversing, negative pitch, rudder over, latches set."""
    pair = lambda lo, hi: col(draw(floats(lo, hi)), draw(floats(lo, hi)))
    latch = lambda: col(draw(st.sampled_from([0.0, 1.0])), draw(st.sampled_from([0.0, 1.0])))
    engine = pm.PrimeMoverState(
        integrator=pair(-0.5, 1.5),
        fuel=pair(0.0, 1.2),
        boost=pair(0.0, 1.3),
        gas_generator_speed=pair(0.0, 1.05),
        cutoff=latch(),
        tripped=latch(),
    )
    return P.PlantState(
        nu=col(draw(floats(-8.0, 16.0)), draw(floats(-3.0, 3.0)), draw(floats(-0.05, 0.05))),
        eta=col(draw(floats(-5e3, 5e3)), draw(floats(-5e3, 5e3)), draw(floats(-7.0, 7.0))),
        # to 4 rev/s: engine overspeed (cut-off, trip) for both kinds; near 0: the shaft reversing
        # through the smoothed Coulomb friction (0.01 rev/s)
        n=col(*(draw(st.one_of(floats(-3.5, 4.0), floats(-0.03, 0.03))) for _ in range(2))),
        pitch_ratio=pair(-1.1, 1.5),
        rudder=pair(-0.7, 0.7),
        engine=engine,
        time=np.array([draw(floats(0.0, 1e3))]),
    )


@st.composite
def plant_inputs(draw: st.DrawFn) -> P.PlantInputs:
    """Any commands of one step: signals and valve commands a little beyond their ranges too."""
    return P.PlantInputs(
        engine_signal=col(draw(floats(-0.1, 1.1)), draw(floats(-0.1, 1.1))),
        pitch_command=col(draw(floats(-1.2, 1.2)), draw(floats(-1.2, 1.2))),
        rudder_order=np.array([draw(floats(-0.8, 0.8))]),
    )


def _output_rows(out: P.PlantOutputs) -> np.ndarray:
    """Reference outputs laid out as kernel output rows (..., B, OUT_SIZE)."""
    parts = []
    for f in fields(out):
        value = np.asarray(getattr(out, f.name), dtype=float)
        parts.append(value[..., None] if f.name == "time" else value)
    return np.concatenate(parts, axis=-1)


# Groups of slots that share one scale for the absolute tolerance: the terms of a value that
# passes through zero are those of its group (e.g. sway and yaw rate come out of the same
# forces as surge, port torque of the same shaftline model as starboard).
_STATE_GROUPS = (
    slice(K.S_NU, K.S_NU + 3), slice(K.S_ETA, K.S_ETA + 2), slice(K.S_ETA + 2, K.S_ETA + 3),
    slice(K.S_N, K.S_N + 2), slice(K.S_PITCH_RATIO, K.S_PITCH_RATIO + 2), slice(K.S_RUDDER, K.S_RUDDER + 2),
    slice(K.S_ENGINE, K.S_TIME), slice(K.S_TIME, K.STATE_SIZE),
)  # fmt: skip
_OUTPUT_GROUPS = tuple(slice(first, first + size) for _, first, size in K._OUTPUT_LAYOUT if size == 2) + (
    slice(K.O_NU, K.O_NU + 3), slice(K.O_ETA, K.O_ETA + 2), slice(K.O_ETA + 2, K.O_ETA + 3), slice(K.O_TIME, K.O_TIME + 1),
)  # fmt: skip


def group_scale(rows: np.ndarray, groups: tuple[slice, ...]) -> np.ndarray:
    """Per slot, the largest magnitude over its group (and over all leading axes), at least 1."""
    scale = np.ones(rows.shape[-1])
    for g in groups:
        scale[g] = max(np.abs(rows[..., g]).max(), 1.0)
    return scale


@settings(max_examples=80, deadline=None)
@given(data=st.data(), kind=st.sampled_from(KINDS), dt=st.sampled_from([0.01, 0.05]))
def test_plant_step_matches_reference_from_any_state(data, kind, dt):
    state = data.draw(plant_states())
    inputs = data.draw(plant_inputs())
    p = reference(kind)
    new, out = P.step(dt, state, inputs, p)
    x = K.pack_state(state)[0]
    rows = np.empty(K.OUT_SIZE)
    s, c = inputs.engine_signal[0], inputs.pitch_command[0]
    K.plant_step(dt, x, s[0], s[1], c[0], c[1], inputs.rudder_order[0], record(kind), rows)
    expected = K.pack_state(new)[0]
    close(x, expected, group_scale(expected, _STATE_GROUPS))
    ref_rows = _output_rows(out)[0]
    close(rows, ref_rows, group_scale(ref_rows, _OUTPUT_GROUPS))
    assert_array_equal(x[K.S_ENGINE : K.S_TIME][[4, 5, 10, 11]], expected[K.S_ENGINE : K.S_TIME][[4, 5, 10, 11]])


@settings(max_examples=60, deadline=None)
@given(data=st.data(), kind=st.sampled_from(KINDS))
def test_measure_matches_coupling_measure_and_the_step_outputs(data, kind):
    state = data.draw(plant_states())
    p = reference(kind)
    ref = coupling.measure(state, p)
    meas = np.empty(K.MEAS_SIZE)
    x = K.pack_state(state)[0]
    before = x.copy()
    K.plant_measure(x, record(kind), meas)
    assert_array_equal(x, before)  # measuring does not move the state
    expected = np.concatenate([ref.shaft_speed, ref.pitch, ref.engine_torque, ref.shaft_torque, ref.engine_speed], axis=-1)[0]
    torque_scale = np.abs(expected[K.M_ENGINE_TORQUE : K.M_SHAFT_TORQUE + 2]).max() + 1e3
    close(meas, expected, torque_scale)
    rows = np.empty(K.OUT_SIZE)
    K.plant_step(p.step, x, 0.5, 0.5, 0.0, 0.0, 0.0, record(kind), rows)
    assert_array_equal(meas[K.M_ENGINE_TORQUE : K.M_ENGINE_TORQUE + 2], rows[K.O_ENGINE_TORQUE : K.O_ENGINE_TORQUE + 2])
    assert_array_equal(meas[K.M_SHAFT_TORQUE : K.M_SHAFT_TORQUE + 2], rows[K.O_SHAFT_TORQUE : K.O_SHAFT_TORQUE + 2])


# ----------------------------------------------------------------------------------------------
# A crash stop: 60 s, 6000 steps, three mixed variants in one batch, commands held
# ----------------------------------------------------------------------------------------------


@numba.njit  # not cached: a cache entry records this module's import name, which pytest's importlib mode sets
def _run(dt, x, commands, params, rows):
    """Steps every ship of the batch rows.shape[0] times with its held commands (signal, signal, pitch, pitch, rudder)."""
    for k in range(rows.shape[0]):
        for b in range(x.shape[0]):
            c = commands[b]
            K.plant_step(dt, x[b], c[0], c[1], c[2], c[3], c[4], params[b], rows[k, b])


@pytest.fixture(scope="module")
def crash_stop() -> tuple[P.PlantOutputs, np.ndarray, P.PlantState, np.ndarray]:
    """The reference and kernel runs of a crash stop from full ahead, 6000 steps."""
    configs = [plant_config("diesel"), plant_config("gas_turbine"), plant_config("diesel", "pd1.0")]
    p = P.PlantParams.from_configs(configs)
    full = p.prime_mover.rated_speed[:, 0] / p.shaftline.gear_ratio[:, 0]
    state = P.initial_state(p, full[:, None], 1.4)
    # Full astern pitch at once; the diesel keeps its rated setpoint (propeller unloads through
    # zero pitch and the governor catches the overspeed), the GT drops to idle, the third ship
    # goes to 60 % with the helm over: every state moves, both latches' thresholds are neared.
    commands = np.array([[1.0, 1.0, -1.0, -1.0, 0.0], [0.0, 0.0, -1.0, -1.0, 0.0], [0.6, 0.6, -1.0, -0.8, 0.35]])
    inputs = P.PlantInputs(commands[:, :2].copy(), commands[:, 2:4].copy(), commands[:, 4].copy())
    steps = 6000
    x = K.pack_state(state)
    rows = np.empty((steps, 3, K.OUT_SIZE))
    _run(p.step, x, commands, K.pack_params(p), rows)
    outs = []
    ref = state
    for _ in range(steps):
        ref, out = P.step(p.step, ref, inputs, p)
        outs.append(_output_rows(out))
    return ref, np.stack(outs), x, rows


def test_crash_stop_of_a_mixed_batch_follows_the_reference_for_60_s(crash_stop):
    ref_end, ref_rows, x, rows = crash_stop
    # Each step adds its libm ulps, and the shaft, governor and ship loops carry them on (they
    # stayed below 6e-15 of each signal's scale over the run when measured); the discrete states
    # (latches, trips) switch at the same steps, so the rows agree to 1e-12 of each signal's
    # largest value over the run.
    close(rows, ref_rows, group_scale(ref_rows, _OUTPUT_GROUPS))
    end = K.pack_state(ref_end)
    close(x, end, group_scale(end, _STATE_GROUPS))
    for flag in (K.O_GOVERNOR_LIMIT, K.O_OVERSPEED_CUTOFF, K.O_TRIPPED):
        assert_array_equal(rows[..., flag : flag + 2], ref_rows[..., flag : flag + 2])


def test_crash_stop_passes_the_overspeed_latches_and_reverses_the_shafts(crash_stop):
    _, _, _, rows = crash_stop
    out = K.unpack_outputs(rows)
    assert out.nu[0, :, 0].min() > 13.0  # full ahead at the start
    assert np.all(out.thrust[-1] < 0.0)  # astern thrust at the end
    # With the commands held and no automation the unloaded engines overspeed through zero
    # pitch: cut-off, then trip, and the astern pitch windmills the shafts into reverse.
    assert np.all(out.overspeed_cutoff.any(axis=0)) and np.all(out.tripped[-1])
    assert np.all(out.shaft_speed.min(axis=0) < 0.0)
    assert out.nu[-1, 2, 2] > 0.0 and np.all(out.nu[-1, :2, 2] == 0.0)  # only the third ship turns


# ----------------------------------------------------------------------------------------------
# Packing
# ----------------------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(data=st.data(), kind=st.sampled_from(KINDS))
def test_state_round_trip_is_exact(data, kind):
    state = data.draw(plant_states())
    back = K.unpack_state(K.pack_state(state))
    for f in fields(P.PlantState):
        if f.name == "engine":
            for g in fields(pm.PrimeMoverState):
                assert_array_equal(getattr(back.engine, g.name), getattr(state.engine, g.name))
        else:
            assert_array_equal(getattr(back, f.name), getattr(state, f.name))
            assert getattr(back, f.name).shape == getattr(state, f.name).shape


def test_batch_state_round_trip_is_exact_and_side_major():
    p = P.PlantParams.from_configs([plant_config("diesel"), plant_config("gas_turbine")])
    state = P.initial_state(p, np.array([[2.0], [1.5]]), 1.1)
    x = K.pack_state(state)
    assert x.shape == (2, K.STATE_SIZE)
    assert_array_equal(x[:, K.S_ENGINE + 1], state.engine.fuel[:, 0])
    assert_array_equal(x[:, K.S_ENGINE + K.PM_STATE_SIZE + 1], state.engine.fuel[:, 1])
    back = K.unpack_state(x)
    assert_array_equal(back.engine.gas_generator_speed, state.engine.gas_generator_speed)
    assert_array_equal(back.time, state.time)


def test_params_records_hold_the_reference_values_exactly():
    p = P.PlantParams.from_configs([plant_config("diesel"), plant_config("gas_turbine"), plant_config("diesel", "pd1.0")])
    rec = K.pack_params(p)
    assert rec.dtype == K.plant_dtype()
    for group in ("hull", "rudder", "shaftline", "pitch"):
        obj = getattr(p, group)
        for f in fields(obj):
            assert_array_equal(rec[group][f.name], np.asarray(getattr(obj, f.name)).reshape(rec[group][f.name].shape), err_msg=f.name)
    for name in ("blades", "diameter", "disc_area", "pitch_ratio_min", "pitch_ratio_max", "design_pitch_ratio"):
        assert_array_equal(rec["propeller"][name], getattr(p.propeller, name)[:, 0])
    assert_array_equal(rec["propeller"]["table_index"], p.propeller.table_index[:, 0])
    for name in ("inertia", "rho", "rudder_max", "rudder_rate"):
        assert_array_equal(rec[name], getattr(p, name)[:, 0])
    assert np.all(rec["step"] == p.step)
    assert_array_equal(rec["prime_mover"]["is_gas_turbine"], [0.0, 1.0, 0.0])
    assert_array_equal(rec["prime_mover"]["governor"]["rated_speed"], p.prime_mover.governor.rated_speed[:, 0])


def test_unpacked_outputs_have_the_reference_shapes_and_dtypes():
    p = reference("gas_turbine")
    state = P.initial_state(p, 2.0, 1.0)
    inputs = P.PlantInputs(np.full((1, 2), 0.6), np.zeros((1, 2)), np.zeros(1))
    _, ref = P.step(p.step, state, inputs, p)
    rows = _output_rows(ref)
    assert rows.shape == (1, K.OUT_SIZE)
    back = K.unpack_outputs(rows)
    stacked = K.unpack_outputs(np.stack([rows] * 4))
    for f in fields(P.PlantOutputs):
        want = np.asarray(getattr(ref, f.name))
        got = getattr(back, f.name)
        assert got.dtype == want.dtype and got.shape == want.shape, f.name
        assert_array_equal(got, want)
        assert getattr(stacked, f.name).shape == (4,) + want.shape
    assert back.governor_limit.dtype == np.bool_ and back.tripped.dtype == np.bool_
    tripped = replace(ref, tripped=np.array([[True, False]]))
    assert_array_equal(K.unpack_outputs(_output_rows(tripped)).tripped, [[True, False]])
