"""Behaviour of the four-quadrant CPP propeller model (client_plant.propeller)."""

from __future__ import annotations

import tomllib
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from pydantic import ValidationError

from client_plant import propeller as propeller_module
from client_plant._propeller_build import coefficient_table, theta_nodes
from client_plant._propeller_data import B4_70_PD10, B4_70_PD14, FOUR_QUADRANT_SETS
from client_plant.propeller import (
    PropellerConfig,
    PropellerParams,
    b_series_kt_kq,
    fourier_open_water,
    kt_kq,
    open_water,
    open_water_curves,
    pitch_angle,
    pitch_ratio_from_angle,
    propeller_params,
    thrust_torque,
    thrust_torque_at,
    zero_thrust_pitch_ratio,
)

RHO = 1025.0  # sea water (kg/m3), reference ship
DEG = np.pi / 180.0
SHIP_FILE = Path(__file__).resolve().parents[2] / "ships" / "frigate.toml"

# The reference ship's propeller (B4-70, D 4.2 m, design P/D 1.4, hub -1.0 to 1.4).
REFERENCE = dict(
    blades=4,
    area_ratio=0.70,
    diameter=4.2,
    design_pitch_ratio=1.4,
    pitch_ratio_min=-1.0,
    pitch_ratio_max=1.4,
)
# A blade built at P/D 1.0 on the same hub.
PD10 = dict(REFERENCE, design_pitch_ratio=1.0)


def config(**overrides: object) -> PropellerConfig:
    """The reference propeller with some fields changed."""
    return PropellerConfig(**{**REFERENCE, **overrides})


@cache
def params(design: float = 1.4) -> PropellerParams:
    """Parameters of one propeller, design P/D 1.4 (reference) or 1.0."""
    return propeller_params(config(**(REFERENCE if design == 1.4 else PD10)))


def thrust_torque_curves(
    n: object, va: object, pitch_ratio: object, prop: PropellerParams, rho: float
) -> tuple[np.ndarray, np.ndarray]:
    """``thrust_torque`` over arrays of n, Va and P/D broadcast together: (T, Q)."""
    n_, va_, pr_ = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (n, va, pitch_ratio)))
    points = zip(n_.ravel(), va_.ravel(), pr_.ravel())
    out = np.array([thrust_torque(float(a), float(b), float(c), prop, rho) for a, b, c in points])
    out = out.reshape(n_.shape + (2,))
    return out[..., 0], out[..., 1]


def zero_crossings_down(beta: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Angles (rad) where y falls through zero, linearly interpolated."""
    i = np.nonzero((y[:-1] > 0.0) & (y[1:] <= 0.0))[0]
    return beta[i] + y[i] * (beta[i + 1] - beta[i]) / (y[i] - y[i + 1])


# --- data transcription ---------------------------------------------------------------------


def test_fourier_sets_give_the_check_values_in_their_source_headers() -> None:
    # Header checks of the data files: P/D 1.0 CT*(0) = 0.2345, zero thrust near 25 deg;
    # P/D 1.4 CT*(0) = 0.312, CQ*(0) = 0.0671 (after its 0.01 / -0.001 scaling).
    ct10, _ = fourier_open_water(0.0, B4_70_PD10)
    ct14, cq14 = fourier_open_water(0.0, B4_70_PD14)
    assert_allclose(ct10, 0.2345, rtol=2e-3)
    assert_allclose([ct14, cq14], [0.312, 0.0671], rtol=2e-3)
    beta = np.linspace(0.0, 60.0 * DEG, 6001)
    (beta_0,) = zero_crossings_down(beta, fourier_open_water(beta, B4_70_PD10)[0])
    assert abs(beta_0 / DEG - 25.0) < 0.5


def test_b_series_polynomial_gives_the_check_values_in_the_data_header() -> None:
    # Header of the P/D 1.4 set: the polynomial at P/D 1.4 gives CT*(0) 0.329, CQ*(0) 0.0675.
    kt, kq = b_series_kt_kq(0.0, 1.4, 0.70, 4)
    factor = np.pi * 0.49 * np.pi**2 / 8.0
    assert_allclose([kt / factor, kq / factor], [0.329, 0.0675], rtol=2e-3)


def test_four_quadrant_sets_are_keyed_by_their_names() -> None:
    assert set(FOUR_QUADRANT_SETS) == {f"b4-70_pd{p}" for p in ("0.5", "0.6", "0.8", "1.0", "1.2", "1.4")}
    assert all(len({len(s.cos_thrust), len(s.sin_thrust), len(s.cos_torque), len(s.sin_torque)}) == 1
               for s in FOUR_QUADRANT_SETS.values())


@pytest.mark.parametrize("name", sorted(FOUR_QUADRANT_SETS))
def test_each_measured_set_is_the_screw_its_pitch_names(name: str) -> None:
    # The transcription's check: bollard thrust a little below the polynomial at the set's own
    # pitch (all six lie 1-6 % below), zero thrust 0.5-2 deg past the 0.7R pitch angle.
    s = FOUR_QUADRANT_SETS[name]
    factor = np.pi * 0.49 * np.pi**2 / 8.0
    ct0, _ = fourier_open_water(0.0, s)
    kt_poly, _ = b_series_kt_kq(0.0, s.pitch_ratio, 0.70, 4)
    assert 0.93 < float(ct0) * factor / float(kt_poly) < 1.0
    beta = np.radians(np.linspace(0.0, 60.0, 6001))
    zero = np.degrees(beta[np.argmax(fourier_open_water(beta, s)[0] < 0.0)])
    assert 0.4 < zero - np.degrees(np.arctan(s.pitch_ratio / (0.7 * np.pi))) < 2.0


# --- design pitch -----------------------------------------------------------------------------


@pytest.mark.parametrize("set_, pitch", [(s, s.pitch_ratio) for s in FOUR_QUADRANT_SETS.values() if s.pitch_ratio != 0.6])
def test_at_the_measured_pitches_the_model_is_the_measured_set_within_2_percent(set_, pitch) -> None:
    beta = np.linspace(-np.pi, np.pi, 7201)
    ct, cq = open_water_curves(beta, pitch, params())
    ct_ref, cq_ref = fourier_open_water(beta, set_)
    # 2 % of each curve's range over the circle: the table's 1 deg steps in beta and pitch
    assert np.max(np.abs(ct - ct_ref)) < 0.02 * np.ptp(ct_ref)
    assert np.max(np.abs(cq - cq_ref)) < 0.02 * np.ptp(cq_ref)
    bollard = np.argmin(np.abs(beta))
    assert ct[bollard] == pytest.approx(ct_ref[bollard], rel=0.02)
    assert cq[bollard] == pytest.approx(cq_ref[bollard], rel=0.02)


def test_the_lookup_gives_the_table_at_its_nodes() -> None:
    p = params()
    nodes = theta_nodes(-1.0, 1.4)
    beta = -np.pi + np.arange(361) * (2.0 * np.pi / 360)
    for i in (0, 17, len(nodes) - 1):
        for j in (0, 90, 180, 359):
            assert_allclose(open_water(beta[j], pitch_ratio_from_angle(nodes[i]), p), p.coefficients[i, j], atol=1e-12)


def test_first_quadrant_at_design_pitch_is_within_7_percent_of_b_series_up_to_full_power() -> None:
    # The measured P/D 1.4 set against the polynomial: KT 6.5 % low near J 0.2, 5.5 % high at J 1.1.
    J = np.linspace(0.0, 1.1, 23)
    kt_ref, kq_ref = b_series_kt_kq(J, 1.4, 0.70, 4)
    kt, kq = kt_kq(J, 1.4, params())
    assert_allclose(kt, kt_ref, rtol=0.07)
    assert_allclose(kq, kq_ref, rtol=0.05)


# --- signs, quadrants, pitch ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("n", "va", "sign_t", "sign_q"),
    [
        (3.0, 5.0, 1, 1),  # first quadrant, ahead running (beta 10 deg)
        (-3.0, 5.0, -1, -1),  # second: astern rotation, ship ahead (beta 170 deg)
        (-3.0, -5.0, -1, -1),  # third: astern rotation, ship astern (beta -170 deg)
        (3.0, -5.0, 1, 1),  # fourth: ahead rotation, ship astern (beta -10 deg)
        (3.0, 0.0, 1, 1),  # bollard ahead
        (-3.0, 0.0, -1, -1),  # bollard astern rotation
        (0.0, 5.0, -1, -1),  # locked shaft, ship ahead: drag aft, water drives the shaft
    ],
)
def test_thrust_and_torque_signs_in_each_quadrant_at_design_pitch(
    n: float, va: float, sign_t: int, sign_q: int
) -> None:
    T, Q = thrust_torque(n, va, 1.4, params(), RHO)
    assert np.sign(T) == sign_t and np.sign(Q) == sign_q


def test_full_astern_pitch_gives_astern_bollard_thrust_and_absorbs_torque() -> None:
    T, Q = thrust_torque(3.0, 0.0, -1.0, params(), RHO)
    assert T < 0.0 and Q > 0.0


def test_full_astern_pitch_in_a_crash_stop_state_pulls_astern() -> None:
    # Ship still ahead at 20 kn, shaft ahead at 150 rpm, pitch full astern.
    T, Q = thrust_torque(2.5, 10.0, -1.0, params(), RHO)
    assert T < 0.0 and Q > 0.0


def test_bollard_thrust_rises_with_pitch_over_the_hub_range() -> None:
    pitch = np.linspace(-1.0, 1.4, 241)
    T, _ = thrust_torque_curves(3.0, 0.0, pitch, params(), RHO)
    assert np.all(np.diff(T) > 0.0)


def test_thrust_at_design_pitch_is_kt_rho_n2_d4_in_newtons() -> None:
    # Dimensional check at design pitch: T = KT rho n^2 D^4, Q = KQ rho n^2 D^5 (J = 0 and 0.8).
    n, D = 200.0 / 60.0, 4.2
    kt, kq = kt_kq(np.array([0.0, 0.8]), 1.4, params())
    T, Q = thrust_torque_curves(n, np.array([0.0, 0.8]) * n * D, 1.4, params(), RHO)
    assert_allclose(T, kt * RHO * n**2 * D**4, rtol=1e-12)
    assert_allclose(Q, kq * RHO * n**2 * D**5, rtol=1e-12)


@pytest.mark.parametrize("beta_deg", [-10.0, 0.0, 10.0, 20.0, 30.0, 180.0])
def test_zero_thrust_pitch_gives_zero_thrust(beta_deg: float) -> None:
    beta = beta_deg * DEG
    phi_0 = zero_thrust_pitch_ratio(beta, params())
    ct, _ = open_water(beta, phi_0, params())
    assert_allclose(ct, 0.0, atol=1e-12)
    # and it is the only sign change over the hub's range
    ct_range, _ = open_water_curves(beta, np.linspace(-1.0, 1.4, 481), params())
    assert np.count_nonzero(np.diff(np.sign(ct_range))) == 1


def test_bollard_zero_thrust_pitch_is_slightly_negative() -> None:
    # A cambered section still lifts at zero geometric pitch, so zero thrust needs a little
    # negative pitch (and the B-series P/D 1.0 blade gives a value of the same kind).
    for design in (1.4, 1.0):
        phi_0 = zero_thrust_pitch_ratio(0.0, params(design))
        assert -0.2 < phi_0 < 0.0


def test_zero_thrust_pitch_is_nan_where_the_hub_cannot_reach_zero_thrust() -> None:
    # Ship far ahead of a slow shaft (beta 60 deg): even full ahead pitch windmills.
    assert np.isnan(zero_thrust_pitch_ratio(60.0 * DEG, params()))


# --- continuity, periodicity, finiteness ------------------------------------------------------

ANGLES = st.floats(-4.0 * np.pi, 4.0 * np.pi)
PITCHES = st.floats(-1.0, 1.4)
SMALL = st.floats(-1e-3, 1e-3)
# Bounds on the slopes, well above the model's own (about 2.3 per rad in beta, 0.7 per unit
# P/D for CT*): a jump anywhere would break them.
SLOPE_BETA, SLOPE_PITCH = 5.0, 2.0


@settings(max_examples=200, deadline=None)
@given(beta=ANGLES, pitch=PITCHES, d=SMALL)
def test_small_change_of_beta_gives_small_change_of_coefficients(
    beta: float, pitch: float, d: float
) -> None:
    a = np.array(open_water(beta, pitch, params()))
    b = np.array(open_water(beta + d, pitch, params()))
    assert np.all(np.abs(b - a) <= SLOPE_BETA * abs(d) + 1e-12)


@settings(max_examples=200, deadline=None)
@given(beta=ANGLES, pitch=PITCHES, d=SMALL)
def test_small_change_of_pitch_gives_small_change_of_coefficients(
    beta: float, pitch: float, d: float
) -> None:
    a = np.array(open_water(beta, pitch, params()))
    b = np.array(open_water(beta, pitch + d, params()))
    assert np.all(np.abs(b - a) <= SLOPE_PITCH * abs(d) + 1e-12)


@pytest.mark.parametrize("pitch", [-1.0, 0.0, 1.4])
def test_coefficients_are_continuous_across_plus_minus_180_degrees(pitch: float) -> None:
    eps = 1e-9
    below = open_water(np.pi - eps, pitch, params())
    assert_allclose(below, open_water(-np.pi + eps, pitch, params()), atol=1e-8)


@settings(max_examples=100, deadline=None)
@given(beta=ANGLES, pitch=PITCHES, turns=st.integers(-3, 3))
def test_coefficients_are_periodic_in_beta(beta: float, pitch: float, turns: int) -> None:
    shifted = open_water(beta + 2.0 * np.pi * turns, pitch, params())
    assert_allclose(shifted, open_water(beta, pitch, params()), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    n=st.floats(-5.0, 5.0) | st.just(0.0),
    va=st.floats(-20.0, 20.0) | st.just(0.0),
    pitch=PITCHES,
)
def test_thrust_and_torque_are_finite_and_match_the_coefficients(
    n: float, va: float, pitch: float
) -> None:
    T, Q = thrust_torque(n, va, pitch, params(), RHO)
    assert np.all(np.isfinite(T)) and np.all(np.isfinite(Q))
    D = 4.2
    v_t = 0.7 * np.pi * n * D
    beta = np.arctan2(va, v_t)
    ct, cq = open_water(beta, pitch, params())
    dyn = 0.5 * RHO * (va**2 + v_t**2) * np.pi * D**2 / 4.0
    assert_allclose(T, ct * dyn, rtol=1e-9, atol=1e-6)
    assert_allclose(Q, cq * dyn * D, rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("pitch", [1.4, -1.0])
def test_thrust_and_torque_vanish_at_rest(pitch: float) -> None:
    T, Q = thrust_torque(0.0, 0.0, pitch, params(), RHO)
    assert T == 0.0 and Q == 0.0


@pytest.mark.parametrize("va", [0.0, 3.0, -3.0])
def test_thrust_is_smooth_through_zero_shaft_speed(va: float) -> None:
    n = np.linspace(-0.05, 0.05, 2001)
    T, Q = thrust_torque_curves(n, va, 0.8, params(), RHO)
    for y in (T, Q):
        assert np.all(np.isfinite(y))
        # no jump: neighbouring samples differ by far less than the values themselves vary
        assert np.max(np.abs(np.diff(y))) < 1e-2 * (np.ptp(y) + 1.0)
    if va == 0.0:
        assert_allclose([T[1000], Q[1000]], 0.0, atol=0.0)


# --- parameters of one ship, pitch angle, NaN -----------------------------------------------


def test_parameters_are_one_ships_floats_and_its_own_table() -> None:
    p = propeller_params(config(diameter=3.9))
    assert isinstance(p, tuple) and not hasattr(p, "table_index")
    assert all(type(getattr(p, f)) is float for f in p._fields if f != "coefficients")
    assert p.diameter == 3.9 and p.blades == 4.0 and p.pitch_ratio_min == -1.0
    assert_allclose(p.disc_area, np.pi * 3.9**2 / 4.0, rtol=1e-15)
    table = p.coefficients
    assert table.shape == (len(theta_nodes(-1.0, 1.4)), 361, 2) and table.dtype == np.float64
    assert table.flags.c_contiguous
    assert_allclose(p.beta_step * (table.shape[1] - 1), 2.0 * np.pi, rtol=1e-15)
    assert np.all(table[:, -1] == table[:, 0])  # node N repeats node 0: exactly periodic
    assert_allclose(p.theta_min + p.theta_step * (table.shape[0] - 1), pitch_angle(1.4), rtol=1e-12)


def test_alike_blades_share_one_read_only_table() -> None:
    a, b, c = (propeller_params(cfg) for cfg in (config(), config(diameter=3.9), config(**PD10)))
    assert a.coefficients is b.coefficients  # the diameter does not matter
    assert c.coefficients is not a.coefficients
    assert not a.coefficients.flags.writeable
    with pytest.raises(ValueError):
        a.coefficients[0, 0, 0] = 0.0


def test_lookup_is_bilinear_within_each_cell_and_no_cell_jumps() -> None:
    # At a cell's centre, half a node in beta and in pitch, the lookup is the mean of the cell's corners.
    p = params()
    table = p.coefficients
    beta = -np.pi + (np.arange(360) + 0.5) * (2.0 * np.pi / 360)
    i = 20
    theta = p.theta_min + (i + 0.5) * p.theta_step
    mid = np.array([open_water(b, pitch_ratio_from_angle(theta), p) for b in beta])
    corners = 0.25 * (table[i, :-1] + table[i, 1:] + table[i + 1, :-1] + table[i + 1, 1:])
    assert_allclose(mid, corners, atol=1e-12)  # bilinear at the cell's centre: the mean of its corners
    span = np.ptp(table[..., 0])
    assert np.max(np.abs(np.diff(table[..., 0], axis=1))) < 0.05 * span  # no cell jumps


def test_variants_differ_only_where_their_parameters_do() -> None:
    # Same blade, other diameter: same coefficients, thrust and torque scaled as D^4 and D^5
    # at the same n and J (dimensional analysis of the open-water model).
    small = propeller_params(config(diameter=3.9))
    rng = np.random.default_rng(7)
    for n, J, pitch in zip(rng.uniform(-4.0, 4.0, 6), rng.uniform(-1.0, 1.5, 6), rng.uniform(-1.0, 1.4, 6)):
        T, Q = thrust_torque(n, J * n * 4.2, pitch, params(), RHO)
        T_s, Q_s = thrust_torque(n, J * n * 3.9, pitch, small, RHO)
        assert_allclose(T_s, T * (3.9 / 4.2) ** 4, rtol=1e-12)
        assert_allclose(Q_s, Q * (3.9 / 4.2) ** 5, rtol=1e-12)
    for p in (params(), small, params(1.0)):
        assert np.isfinite(zero_thrust_pitch_ratio(0.0, p))


@settings(max_examples=100, deadline=None)
@given(
    n=st.floats(-5.0, 5.0),
    va=st.floats(-20.0, 20.0),
    pitch=st.floats(-1.0, 1.4),
)
def test_thrust_torque_at_the_pitch_angle_is_thrust_torque(n: float, va: float, pitch: float) -> None:
    # The pitch step shares theta with the propeller: the same numbers either way.
    assert thrust_torque_at(n, va, pitch_angle(pitch), params(), RHO) == thrust_torque(n, va, pitch, params(), RHO)


def test_a_nan_input_gives_nan_out_never_a_read_outside_the_table() -> None:
    # A failed sensor: NaN propagates as numpy's would, in the compiled code as in the source.
    nan = float("nan")
    for beta in (nan, np.inf, -np.inf, 1e300):
        assert all(np.isnan(open_water(beta, 1.0, params())))
    assert all(np.isnan(open_water(0.3, nan, params())))
    assert all(np.isnan(thrust_torque(3.0, 5.0, nan, params(), RHO)))
    assert all(np.isnan(thrust_torque(nan, 5.0, 1.0, params(), RHO)))
    assert np.isnan(zero_thrust_pitch_ratio(nan, params()))


def test_vectorising_helpers_keep_their_inputs_shape_and_call_the_scalar_functions() -> None:
    beta = np.linspace(-np.pi, np.pi, 12).reshape(3, 4)
    ct, cq = open_water_curves(beta, np.array([[-1.0], [0.5], [1.4]]), params())
    assert ct.shape == cq.shape == (3, 4)
    assert ct[1, 2] == open_water(beta[1, 2], 0.5, params())[0]
    kt, _ = kt_kq(np.array([[0.0, 0.5]]), 1.4, params())  # as offline/model_report.py calls it
    assert kt.shape == (1, 2)
    beta_before = beta.copy()
    open_water_curves(beta, 1.0, params())
    assert_allclose(beta, beta_before, atol=0.0)  # inputs untouched


# --- off design --------------------------------------------------------------------------------


def test_astern_pitch_gives_less_bollard_thrust_than_ahead_pitch_at_equal_power() -> None:
    # At bollard, equal power P ~ CQ* n^3 gives a thrust ~ CT* / CQ*^(2/3).
    (ct_a, cq_a), (ct_h, cq_h) = open_water(0.0, -1.0, params()), open_water(0.0, 1.4, params())
    assert ct_a < 0.0 < cq_a
    assert (-ct_a / cq_a ** (2 / 3)) < (ct_h / cq_h ** (2 / 3))


def test_reduced_pitch_first_quadrant_thrust_is_within_10_percent_of_the_b_series() -> None:
    for pitch in (0.6, 0.8, 1.0):
        J = np.linspace(0.0, 0.85 * pitch, 8)
        kt, _ = kt_kq(J, pitch, params())
        kt_ref, _ = b_series_kt_kq(J, pitch, 0.70, 4)
        assert np.max(np.abs(kt - kt_ref)) < 0.10 * kt_ref[0], pitch


# --- pitch angle, configuration ---------------------------------------------------------------


@given(st.floats(-3.0, 3.0))
def test_pitch_ratio_from_angle_inverts_pitch_angle(pitch: float) -> None:
    assert_allclose(pitch_ratio_from_angle(pitch_angle(pitch)), pitch, atol=1e-12)


def test_pitch_angle_at_design_pitch() -> None:
    # theta = atan(1.4 / (0.7 pi)), about 32.5 deg at 0.7R
    assert_allclose(pitch_angle(1.4), np.arctan2(1.4, 0.7 * np.pi))
    assert 32.0 * DEG < pitch_angle(1.4) < 33.0 * DEG


@pytest.mark.parametrize(
    "overrides",
    [
        dict(blades=5),  # the sets are of a four-bladed blade
        dict(area_ratio=0.55),  # and of AE/A0 0.70
        dict(pitch_ratio_min=0.1),  # no astern pitch
        dict(pitch_ratio_max=1.3),  # full ahead below design pitch
        dict(pitch_ratio_max=1.5),  # above the highest measured set
        dict(four_quadrant_set="b4-70_pd1.4"),  # the one-set model's field, gone
        dict(colour="red"),  # unknown field
    ],
)
def test_config_rejects_inconsistent_propellers(overrides: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        config(**overrides)


def test_ship_fragment_is_a_valid_reference_propeller() -> None:
    section = tomllib.loads(SHIP_FILE.read_text())["plant"]["propeller"]
    assert PropellerConfig(**section) == config()


# ------------------------------------------- the table kept on disk (runtime.kernel_cache.stored_array)


def _fresh_params(monkeypatch: pytest.MonkeyPatch, cache: Path) -> object:
    """A propeller's parameters in a process that has built no table yet, with numba's cache at ``cache``."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    propeller_module._table.cache_clear()  # a process that has built none yet
    try:
        return propeller_params(config())
    finally:
        propeller_module._table.cache_clear()  # the tests after it build their tables afresh, not these


def test_a_table_left_on_disk_by_one_process_is_the_one_the_next_builds(monkeypatch, tmp_path) -> None:
    built = _fresh_params(monkeypatch, tmp_path).coefficients
    (stored,) = tmp_path.rglob("_propeller_build.*.table-*.npy")
    monkeypatch.setattr(propeller_module, "coefficient_table", lambda *_: pytest.fail("built again, not loaded"))
    loaded = _fresh_params(monkeypatch, tmp_path).coefficients
    assert np.array_equal(loaded, built) and not loaded.flags.writeable
    assert np.array_equal(np.load(stored), coefficient_table(1.4, -1.0, 1.4))
