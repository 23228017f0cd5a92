"""The propeller table at every pitch: the measured sets where they are, the blade-element extension elsewhere, and its checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from client_plant._propeller_build import (
    BETA_NODES,
    SECTION_SET,
    TABLE_SETS,
    SetExtension,
    _Section,
    blade_element_coefficients,
    coefficient_table,
    fourier_open_water,
    induced_velocity,
    monotone_cubic,
    pitch_angle_of,
    post_stall,
    set_pitch_angles,
    table_rows,
    theta_nodes,
)
from client_plant._propeller_data import B4_70_PD05, B4_70_PD06, B4_70_PD10, B4_70_PD14
from client_plant.propeller import _kt_factor, b_series_kt_kq

BETA = -math.pi + np.arange(BETA_NODES + 1) * (2.0 * math.pi / BETA_NODES)
BOLLARD = np.zeros(1)


@pytest.fixture(scope="module")
def table() -> np.ndarray:
    """The reference frigate's table: blade built at P/D 1.4, hub from -1.0 to 1.4."""
    return coefficient_table(1.4, -1.0, 1.4)


def _set(data) -> np.ndarray:
    return np.stack(fourier_open_water(BETA, data), axis=-1)


# --------------------------------------------------------------- induced velocity


@settings(max_examples=200, deadline=None)
@given(ct=st.floats(0.0, 3.0), va=st.floats(0.0, 1.0), sign=st.sampled_from([1.0, -1.0]))
def test_induced_velocity_balances_momentum_when_the_thrust_goes_with_the_flow(ct, va, sign):
    u = float(induced_velocity(sign * ct, sign * va))
    assert u * abs(sign * va + u) == pytest.approx(sign * ct / 4.0, abs=1e-12)
    assert u == 0.0 or math.copysign(1.0, u) == sign


@settings(max_examples=200, deadline=None)
@given(ct=st.floats(1e-6, 5.0), more=st.floats(1e-6, 1.0), va=st.floats(1e-3, 1.0))
def test_induced_velocity_against_the_flow_grows_with_the_thrust(ct, more, va):
    u, u_more = induced_velocity(np.array([-ct, -ct - more]), va)  # a braking disc: thrust astern, flow ahead
    assert u_more < u < 0.0


def test_induced_velocity_against_the_flow_has_the_light_loading_and_the_bollard_limits():
    va = 0.4
    assert float(induced_velocity(-1e-6, va)) == pytest.approx(-1e-6 / (4.0 * va), rel=1e-4)
    for ct in (-0.3, 0.3):  # as Va -> 0 from the braking side: the bollard state of either sign
        assert float(induced_velocity(ct, -np.sign(ct) * 1e-9)) == pytest.approx(float(induced_velocity(ct, 0.0)), abs=1e-6)
    assert float(induced_velocity(-0.3, 0.0)) == pytest.approx(-np.sqrt(0.3 / 4.0))


# ------------------------------------------------------------------- the section


def test_the_stalled_section_meets_the_state_before_stall_and_the_measured_stalled_state_with_its_drag_largest_normal_to_the_flow():
    a_s, a_e = math.radians(11.0), math.radians(115.0)
    before, stalled = 0.24 + 0.04j, -0.28 + 0.71j
    ends = post_stall(np.array([a_s, a_e]), a_s, before, a_e, stalled)
    assert ends[0] == pytest.approx(before, abs=1e-12) and ends[1] == pytest.approx(stalled, abs=1e-12)
    alpha = np.radians(np.arange(12.0, 115.0, 0.5))
    c = post_stall(alpha, a_s, before, a_e, stalled)
    assert abs(math.degrees(alpha[np.argmax(c.imag)]) - 90.0) < 5.0
    assert c.real[np.argmin(np.abs(alpha - math.pi / 4))] > 0.4 * c.imag.max()  # a stalled plate's lift, about CD_max / 2 at 45 deg


@pytest.mark.parametrize("data", TABLE_SETS, ids=lambda d: d.name)
def test_a_set_s_equivalent_section_is_continuous_over_the_whole_circle_of_attack_angles(data):
    # Past the bollard state the stalled section runs to the fourth quadrant's state at
    # theta + 90 deg, where the period closes: ending it anywhere else leaves a jump there (it
    # once ended at theta + 270 deg, and CL jumped by 0.33 at theta + 90; Viterna's lift alone
    # misses the set's there by up to 0.05).
    cl, cd = _Section(data, data.pitch_ratio).lift_drag(np.radians(np.arange(-360.0, 360.0, 0.05)))
    assert np.max(np.abs(np.diff(cl))) < 0.005 * np.ptp(cl) and np.max(np.abs(np.diff(cd))) < 0.005 * np.ptp(cd)


# ------------------------------------------------------------------- the table


def test_table_nodes_span_the_hub_at_most_one_degree_apart():
    nodes = theta_nodes(-1.0, 1.4)
    assert nodes[0] == pytest.approx(pitch_angle_of(-1.0)) and nodes[-1] == pytest.approx(pitch_angle_of(1.4))
    assert np.all(np.diff(nodes) <= math.radians(1.0) + 1e-12)


def test_table_is_the_measured_set_at_its_pitch_and_periodic_in_beta(table):
    assert_allclose(table[-1], _set(B4_70_PD14), atol=1e-12)  # the hub's full ahead is P/D 1.4
    assert_allclose(table[:, 0], table[:, -1], atol=0.0)
    assert np.all(np.isfinite(table))


def test_the_table_passes_through_every_set_of_it_and_turns_smoothly_between_them():
    at_sets = set_pitch_angles()
    table = coefficient_table(1.4, 0.5, 1.4)
    nodes = theta_nodes(0.5, 1.4)
    beta = -math.pi + np.arange(BETA_NODES + 1) * (2.0 * math.pi / BETA_NODES)
    for s, row in zip(TABLE_SETS, table_rows(beta, at_sets, 1.4)):
        assert_allclose(row, _set(s), atol=1e-12)
    # C1 through the sets: the bollard coefficients' slopes over pitch are the same on either side
    # of an inner set (straight lines between the sets would jump by up to a third there).
    bollard = np.zeros(1)
    for theta in at_sets[1:-1]:
        left, mid, right = table_rows(bollard, np.array([theta - 1e-6, theta, theta + 1e-6]), 1.4)[:, 0]
        assert_allclose((right - mid) / 1e-6, (mid - left) / 1e-6, rtol=1e-3)
    assert np.all(np.isfinite(table)) and table.shape[0] == len(nodes)


_RISING = st.lists(st.floats(0.01, 1.0), min_size=2, max_size=7).map(lambda h: np.cumsum([0.0, *h]))


@settings(max_examples=200, deadline=None)
@given(x=_RISING, data=st.data())
def test_the_monotone_cubic_meets_its_data_and_never_leaves_an_interval_s_bounds(x, data):
    y = np.array(data.draw(st.lists(st.floats(-10.0, 10.0), min_size=len(x), max_size=len(x))))
    assert_allclose(monotone_cubic(x, y, x), y, atol=1e-9)
    xi = np.linspace(x[0], x[-1], 97)
    yi = monotone_cubic(x, y, xi)
    k = np.clip(np.searchsorted(x, xi) - 1, 0, len(x) - 2)
    lo, hi = np.minimum(y[k], y[k + 1]), np.maximum(y[k], y[k + 1])
    assert np.all(yi >= lo - 1e-9) and np.all(yi <= hi + 1e-9)


def test_the_monotone_cubic_is_exact_on_a_straight_line_and_keeps_trailing_shapes():
    x = np.array([0.0, 0.3, 1.0, 1.2])
    y = np.stack([2.0 * x - 1.0, -x], axis=-1)[:, None, :]  # shape (4, 1, 2)
    xi = np.linspace(0.0, 1.2, 13)
    assert_allclose(monotone_cubic(x, y, xi), np.stack([2.0 * xi - 1.0, -xi], axis=-1)[:, None, :], atol=1e-12)


def test_the_table_holds_every_measured_b4_70_set_but_the_outlying_pd_0_6():
    assert [s.pitch_ratio for s in TABLE_SETS] == [0.5, 0.8, 1.0, 1.2, 1.4]
    assert B4_70_PD06 not in TABLE_SETS


def test_bollard_thrust_rises_with_pitch_over_the_hub(table):
    bollard = table[:, BETA_NODES // 2, 0]  # beta = 0
    assert np.all(np.diff(bollard) > 0.0)


def test_below_its_pitch_a_set_s_departure_from_the_strips_goes_with_the_blade_s_bollard_thrust():
    beta = np.radians([-30.0, 0.0, 20.0, 50.0])  # ahead of the single turned section's share
    ext = SetExtension(B4_70_PD05, beta, 1.4, SECTION_SET)  # as the table extends below P/D 0.5
    thetas = np.linspace(0.02, 0.9 * ext.theta_set, 5)
    strips = np.stack(blade_element_coefficients(beta[None, :], thetas[:, None], 1.4, ext.section), axis=-1)
    loading = blade_element_coefficients(np.zeros(1), thetas, 1.4, ext.section)[0] / ext.bollard_thrust
    assert np.all((loading > 0.0) & (loading < 1.0)) and np.all(np.diff(loading) > 0.0)
    assert np.max(np.abs(ext.departure)) > 1e-3
    assert_allclose(ext.at(thetas) - strips, ext.departure[None] * loading[:, None, None], atol=1e-12)


def test_at_and_below_the_strips_zero_bollard_thrust_pitch_the_extension_is_the_strips_alone():
    ext = SetExtension(B4_70_PD05, BOLLARD, 0.5, SECTION_SET)  # the blade built at P/D 0.5
    assert abs(ext.departure[0, 0]) > 1e-3  # the set departs from the strips at its own pitch

    def strips(theta: float) -> float:
        return float(blade_element_coefficients(BOLLARD, theta, 0.5, ext.section)[0][0])

    lo, hi = -0.2, ext.theta_set
    for _ in range(50):  # the strips' zero-thrust pitch angle, by bisection
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if strips(mid) < 0.0 else (lo, mid)
    assert ext.at(np.array([hi]))[0, 0, 0] == pytest.approx(0.0, abs=1e-9)
    below = hi - 0.05
    assert ext.at(np.array([below]))[0, 0, 0] == pytest.approx(strips(below), abs=1e-12) and strips(below) < 0.0


# --------------------------------------------------------------- the checks


def test_the_extension_predicts_the_pd_1_0_set_from_the_pd_1_4_set_within_5_percent_at_bollard():
    # Leave one out, downward as the table extends: the P/D 1.0 blade from the 1.4 set alone.
    ct, cq = SetExtension(B4_70_PD14, BOLLARD, 1.0).at(np.array([pitch_angle_of(1.0)]))[0, 0]
    ct_set, cq_set = (float(v[0]) for v in fourier_open_water(BOLLARD, B4_70_PD10))
    assert ct == pytest.approx(ct_set, rel=0.05) and cq == pytest.approx(cq_set, rel=0.05)


@pytest.mark.parametrize("pitch, bound", [(0.6, 0.10), (0.8, 0.10)])
def test_first_quadrant_thrust_at_reduced_pitch_is_within_10_percent_of_the_b_series(pitch, bound):
    j = np.linspace(0.0, 0.85 * pitch, 8)
    beta = np.arctan2(j, 0.7 * math.pi)
    ct, cq = np.moveaxis(SetExtension(B4_70_PD10, beta, 1.4).at(np.array([pitch_angle_of(pitch)]))[0], -1, 0)
    kt, _ = b_series_kt_kq(j, pitch, 0.70, 4)
    assert np.max(np.abs(ct * _kt_factor(j) - kt)) < bound * kt[0]


def test_full_astern_gives_less_bollard_thrust_than_full_ahead_at_equal_power(table):
    # At bollard, equal power P ~ CQ* n^3 gives a thrust ~ CT* / CQ*^(2/3).
    astern, ahead = table[0, BETA_NODES // 2], table[-1, BETA_NODES // 2]
    assert astern[0] < 0.0 < astern[1]  # astern thrust, torque absorbed
    ratio = (-astern[0] / astern[1] ** (2 / 3)) / (ahead[0] / ahead[1] ** (2 / 3))
    assert 0.5 < ratio < 1.0
