"""Behaviour of the 3-DOF ship motion (client_plant.ship_motion): balance, coasting, turning, symmetry."""

from __future__ import annotations

import math
import tomllib
from functools import cache
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from client_plant.hull import HullConfig, HullParams, hull_forces, hull_params, resistance
from client_plant.rudder import RudderConfig, RudderParams, rudder_params
from client_plant.ship_motion import (
    advance_speeds,
    coriolis_force,
    coriolis_matrix,
    kinematics,
    mass_matrix,
    propeller_forces,
    rhs,
    rhs_at,
    rudders_force,
    ship_forces,
)

KNOT = 1852.0 / 3600.0  # m/s
DEG = math.pi / 180.0
LPP = 128.0  # m, reference ship
SHIP_FILE = Path(__file__).resolve().parents[2] / "ships" / "frigate.toml"
N_FULL = 3.33  # rev/s, the reference ship's shaft speed at full power
MIRROR = np.array([1.0, -1.0, -1.0])  # (u, v, r) or (x, y, psi) mirrored about the centreline


@cache
def fragment() -> dict:
    """The [plant] sections of the reference ship's hull fragment."""
    with SHIP_FILE.open("rb") as f:
        return tomllib.load(f)["plant"]


@cache
def ship() -> tuple[HullParams, RudderParams]:
    """Hull and rudders of the reference ship."""
    return hull_params(HullConfig(**fragment()["hull"])), rudder_params(RudderConfig(**fragment()["rudder"]))


def stand_in_thrust(n: float, hull: HullParams) -> float:
    """Test stand-in for the propeller model: T = k n|n| per side, k set for 27 kn at 3.33 rev/s."""
    k = resistance(27.0 * KNOT, hull) / (2.0 * (1.0 - hull.thrust_deduction) * N_FULL**2)
    return k * n * abs(n)


def rates(state: np.ndarray, thrust: tuple[float, float], delta: tuple[float, float]) -> np.ndarray:
    """(u', v', r', x', y', psi') at state (u, v, r, x, y, psi) as an array."""
    hull, rudder = ship()
    u, v, r, _, _, psi = state
    return np.array(rhs(u, v, r, psi, thrust[0], thrust[1], delta[0], delta[1], hull, rudder))


def heun_step(state: np.ndarray, thrust: tuple[float, float], delta: tuple[float, float], dt: float) -> np.ndarray:
    """One explicit second-order (Heun) step of the motion (u, v, r, x, y, psi), inputs held over the step."""
    k1 = rates(state, thrust, delta)
    k2 = rates(state + dt * k1, thrust, delta)
    return state + 0.5 * dt * (k1 + k2)


@cache
def turning_circle(side: float) -> np.ndarray:
    """A turn at 35 deg (side +1 starboard, -1 port) from 27 kn, rudder laid at 2.32 deg/s, n held.

    2.32 deg/s is the SOLAS steering-gear rate (35 deg one side to 30 deg the other in 28 s).
    Returns the states (u, v, r, x, y, psi) after each step, shape (500, 6).
    """
    hull, _ = ship()
    state = np.array([27.0 * KNOT, 0.0, 0.0, 0.0, 0.0, 0.0])
    thrust = stand_in_thrust(N_FULL, hull)
    dt, steps = 1.0, 500  # Heun at 1 s: the tactical diameter within 0.1 % of a 0.5 s run
    states = []
    for i in range(steps):
        delta = side * min(35.0 * DEG, 2.32 * DEG * i * dt)
        state = heun_step(state, (thrust, thrust), (delta, delta), dt)
        states.append(state)
    return np.array(states)


def test_mass_matrix_is_symmetric_positive_definite_with_added_mass() -> None:
    hull, _ = ship()
    m = mass_matrix(hull)
    assert m.shape == (3, 3)
    assert_allclose(m, m.T, rtol=0, atol=0)
    assert np.all(np.linalg.eigvalsh(m) > 0)
    assert m[0, 0] > hull.mass and m[1, 1] > hull.mass and m[2, 2] > hull.inertia_z


@settings(max_examples=100, deadline=None)
@given(
    st.floats(min_value=-8.0, max_value=16.0),
    st.floats(min_value=-4.0, max_value=4.0),
    st.floats(min_value=-0.1, max_value=0.1),
)
def test_coriolis_matrix_is_skew_symmetric_and_does_no_work(u: float, v: float, r: float) -> None:
    hull, _ = ship()
    nu = np.array([u, v, r])
    c = coriolis_matrix(u, v, r, hull)
    assert_allclose(c, -c.T, rtol=0, atol=0)
    scale = np.abs(c).max() * float(np.abs(nu).sum()) ** 2
    assert abs(float(nu @ c @ nu)) <= 1e-12 * max(scale, 1.0)
    # the force the motion equations take is that matrix times nu, and does no work either
    force = np.array(coriolis_force(u, v, r, hull))
    assert_allclose(force, c @ nu, rtol=1e-12, atol=1e-12 * max(scale, 1.0))
    assert abs(float(force @ nu)) <= 1e-12 * max(scale, 1.0)


@settings(max_examples=50, deadline=None)
@given(
    st.floats(min_value=-8.0, max_value=16.0),
    st.floats(min_value=-4.0, max_value=4.0),
    st.floats(min_value=-0.1, max_value=0.1),
    st.floats(min_value=-0.6, max_value=0.6),
)
def test_rhs_solves_m_nu_dot_plus_c_nu_equals_tau(u: float, v: float, r: float, d: float) -> None:
    hull, rudder = ship()
    nu = np.array([u, v, r])
    t_port, t_stbd = 4e5, 3e5
    got = rhs(u, v, r, 0.0, t_port, t_stbd, d, d, hull, rudder)
    va_port, va_stbd = advance_speeds(u, v, r, hull)
    tau = np.array(ship_forces(u, v, r, va_port, va_stbd, t_port, t_stbd, d, d, hull, rudder))
    expected = np.linalg.solve(mass_matrix(hull), tau - coriolis_matrix(u, v, r, hull) @ nu)
    assert_allclose(got[:3], expected, rtol=1e-9, atol=1e-12)
    # rhs_at with the same advance speeds is the same evaluation
    at = rhs_at(u, v, r, 0.0, va_port, va_stbd, t_port, t_stbd, d, d, hull, rudder)
    assert at == got


def test_ship_forces_are_the_hull_propeller_and_rudder_forces() -> None:
    hull, rudder = ship()
    u, v, r = 9.0, -0.4, 0.01
    va_port, va_stbd = advance_speeds(u, v, r, hull)
    parts = [
        hull_forces(u, v, r, hull),
        propeller_forces(4e5, 3e5, hull),
        rudders_force(v, r, va_port, va_stbd, 4e5, 3e5, 0.2, 0.25, hull, rudder),
    ]
    total = ship_forces(u, v, r, va_port, va_stbd, 4e5, 3e5, 0.2, 0.25, hull, rudder)
    assert_allclose(total, np.sum(parts, axis=0), rtol=1e-14)


def test_thrust_equal_to_resistance_over_one_minus_t_holds_the_speed() -> None:
    # The analytic balance: 2 T (1 - t) = R(u) gives u_dot = 0, ahead and astern.
    hull, rudder = ship()
    for speed in np.array([5.0, 15.0, 27.0, -6.0]) * KNOT:
        per_side = resistance(speed, hull) / (2.0 * (1.0 - hull.thrust_deduction))
        u_dot = rhs(speed, 0.0, 0.0, 0.0, per_side, per_side, 0.0, 0.0, hull, rudder)[0]
        assert_allclose(u_dot, 0.0, atol=1e-12)
        # and 10 % more thrust accelerates by 0.1 (1 - t) 2 T / (m - X_udot)
        t = 1.1 * per_side
        u_dot = rhs(speed, 0.0, 0.0, 0.0, t, t, 0.0, 0.0, hull, rudder)[0]
        assert_allclose(u_dot, 0.1 * resistance(speed, hull) / (hull.mass - hull.x_udot), rtol=1e-12)


def test_ship_without_thrust_coasts_to_rest_between_the_quadratic_drag_bounds() -> None:
    # With R = k(u) u^2 and k_lo <= k <= k_hi over the speeds met, the exact coasting speed lies
    # between u0 / (1 + k_hi u0 t / m11) and u0 / (1 + k_lo u0 t / m11), m11 = m - X_udot.
    hull, _ = ship()
    u0, dt, steps = 15.0 * KNOT, 5.0, 600  # explicit Euler; the surge time constant is >= 100 s
    state = np.array([u0, 0.0, 0.0, 0.0, 0.0, 0.0])
    speeds = [u0]
    for _ in range(steps):
        state = state + dt * rates(state, (0.0, 0.0), (0.0, 0.0))
        speeds.append(state[0])
    speeds = np.array(speeds)
    t = dt * steps
    grid = np.linspace(speeds[-1], u0, 200)
    k = np.array([resistance(u, hull) for u in grid]) / grid**2
    m11 = hull.mass - hull.x_udot
    lo, hi = u0 / (1 + k.max() * u0 * t / m11), u0 / (1 + k.min() * u0 * t / m11)
    assert np.all(np.diff(speeds) < 0) and speeds[-1] > 0
    assert lo * 0.99 < speeds[-1] < hi * 1.01
    assert speeds[-1] < 0.1 * u0
    assert_array_equal(state[[1, 2, 4, 5]], 0.0)  # v, r, y, psi


def test_symmetric_thrust_and_rudders_amidships_give_no_sway_or_yaw() -> None:
    for speed, thrust in [(0.0, 5e5), (4.0, 2e5), (14.0, -4e5), (-3.0, 3e5)]:
        state = np.array([speed, 0.0, 0.0, 0.0, 0.0, 0.0])
        for _ in range(50):
            state = heun_step(state, (thrust, thrust), (0.0, 0.0), 1.0)
        assert_array_equal(state[[1, 2, 4, 5]], 0.0)  # v, r, y, psi


def test_more_thrust_on_port_turns_the_ship_to_starboard() -> None:
    hull, rudder = ship()
    r_dot = rhs(5.0, 0.0, 0.0, 0.0, 4e5, 1e5, 0.0, 0.0, hull, rudder)[2]
    assert r_dot > 0
    share = 1 - hull.thrust_deduction
    assert_allclose(propeller_forces(4e5, 1e5, hull), [share * 5e5, 0.0, share * 3e5 * 4.5], rtol=1e-12)


def test_turning_circle_at_35_degrees_settles_with_a_plausible_tactical_diameter() -> None:
    states, dt = turning_circle(1.0), 1.0
    psi = np.abs(states[:, 5])
    i = int(np.argmax(psi >= math.pi))
    frac = (math.pi - psi[i - 1]) / (psi[i] - psi[i - 1])
    tactical = abs(states[i - 1, 4] + frac * (states[i, 4] - states[i - 1, 4])) / LPP
    # Reference ship: about 5.0 L_pp at 35 deg from 27 kn; 3-6 L is usual for frigates and
    # IMO's manoeuvring standard asks for less than 5 L tactical diameter for merchant ships.
    assert 3.0 < tactical < 6.0
    # steady: the last 100 s hold a constant yaw rate and speed; the circle closes
    tail = states[-100:, :3]
    assert np.ptp(tail[:, 2]) < 1e-3 * abs(tail[-1, 2])
    assert np.ptp(np.hypot(tail[:, 0], tail[:, 1])) < 1e-3 * np.hypot(*tail[-1, :2])
    diameter = 2.0 * np.hypot(*tail[-1, :2]) / abs(tail[-1, 2]) / LPP
    assert 0.8 * tactical < diameter < 1.1 * tactical
    # speed loss in the turn
    assert 0.4 * 27 * KNOT < np.hypot(*tail[-1, :2]) < 0.9 * 27 * KNOT
    assert i * dt < 200.0


def test_in_a_turn_the_inner_propeller_sees_the_lower_advance_speed() -> None:
    hull, _ = ship()
    starboard_turn = advance_speeds(*turning_circle(1.0)[-1, :3], hull)
    port_turn = advance_speeds(*turning_circle(-1.0)[-1, :3], hull)
    # starboard turn: the starboard (inner) propeller; port turn: the port one
    assert starboard_turn[1] < starboard_turn[0] and port_turn[0] < port_turn[1]
    assert starboard_turn[0] - starboard_turn[1] > 0.1


def test_port_and_starboard_turns_are_mirror_images() -> None:
    starboard, port = turning_circle(1.0), turning_circle(-1.0)
    assert_allclose(port[:, 3:], starboard[:, 3:] * MIRROR, rtol=1e-9, atol=1e-6)
    assert_allclose(port[:, :3], starboard[:, :3] * MIRROR, rtol=1e-9, atol=1e-12)


def test_advance_speeds_apply_the_wake_ahead_and_none_astern() -> None:
    hull, _ = ship()
    w0 = hull.wake_fraction
    assert_allclose(advance_speeds(10.0, 0.0, 0.0, hull), 10.0 * (1 - w0), rtol=1e-12)
    assert_allclose(advance_speeds(-4.0, 0.0, 0.0, hull), -4.0, rtol=1e-12)
    # yawing: u_i = u - r y_i, the wake reduced by the yaw rate alone (beta = 0)
    w = w0 * math.exp(-4 * (57.0 * 0.05 / 6.0) ** 2)
    expected = [(6.0 + 0.05 * 4.5) * (1 - w), (6.0 - 0.05 * 4.5) * (1 - w)]
    assert_allclose(advance_speeds(6.0, 0.0, 0.05, hull), expected, rtol=1e-12)


def test_kinematics_turn_body_velocities_into_the_earth_frame() -> None:
    assert_allclose(kinematics(5.0, 1.0, 0.02, math.pi / 2), [-1.0, 5.0, 0.02], atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(
    st.floats(min_value=-8.0, max_value=16.0),
    st.floats(min_value=-4.0, max_value=4.0),
    st.floats(min_value=-0.1, max_value=0.1),
    st.floats(min_value=-math.pi, max_value=math.pi),
    st.tuples(st.floats(min_value=-1e6, max_value=1.2e6), st.floats(min_value=-1e6, max_value=1.2e6)),
    st.tuples(st.floats(min_value=-0.7, max_value=0.7), st.floats(min_value=-0.7, max_value=0.7)),
)
def test_rhs_is_finite_and_mirror_symmetric_over_the_speed_range(  # noqa: ANN001 - hypothesis draws
    u, v, r, psi, thrust, delta
) -> None:
    # Mirroring about the centreline: (v, r, delta, y, psi) change sign and port and
    # starboard swap; the accelerations mirror: (u_dot, -v_dot, -r_dot), (x_dot, -y_dot, -psi_dot).
    state = np.array([u, v, r, 10.0, 20.0, psi])
    got = rates(state, thrust, delta)
    mirrored = rates(state * np.tile(MIRROR, 2), thrust[::-1], (-delta[1], -delta[0]))
    assert np.all(np.isfinite(got))
    assert_allclose(mirrored, got * np.tile(MIRROR, 2), rtol=1e-9, atol=1e-12)


def test_rhs_of_a_nan_speed_is_nan_and_reads_nothing_outside_the_tables() -> None:
    hull, rudder = ship()
    got = rhs(math.nan, 0.0, 0.0, 0.0, 4e5, 4e5, 0.0, 0.0, hull, rudder)
    assert math.isnan(got[0])


def test_rhs_does_not_change_the_parameters() -> None:
    hull, rudder = ship()
    table = hull.resistance_k.copy()
    rudder_before = tuple(rudder)
    rhs(9.0, -0.4, 0.01, 0.3, 4e5, 3e5, 0.2, 0.2, hull, rudder)
    assert_array_equal(hull.resistance_k, table)
    assert tuple(rudder) == rudder_before
