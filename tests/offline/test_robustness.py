"""Monte Carlo of a ship in service: the draws, the plant variants they make, and the KPI percentiles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from pydantic import ValidationError

from client_plant import prime_mover as pm
from client_plant.hull import holtrop_form, holtrop_resistance
from client_plant.plant import plant_params
from offline.robustness import (
    MonteCarloRanges,
    Perturbation,
    kpi_percentiles,
    perturbed_plant,
    sample_perturbations,
)
from offline.shipfile import load_ship

SPEEDS = np.array([2.0, 5.0, 8.0, 11.0, 14.0])  # m/s, from slow ahead to full speed


@pytest.fixture(scope="module")
def plant():
    return load_ship().plant


@given(n=st.integers(1, 40), seed=st.integers(0, 2**32 - 1))
@settings(max_examples=25, deadline=None)
def test_the_same_seed_draws_the_same_ships_within_the_ranges(n, seed):
    ranges = MonteCarloRanges()
    a, b = sample_perturbations(n, ranges, seed), sample_perturbations(n, ranges, seed)
    assert a == b
    for p in a:
        assert ranges.fouling[0] <= p.fouling <= ranges.fouling[1]
        assert ranges.displacement[0] <= p.displacement <= ranges.displacement[1]
        assert ranges.engine_health[0] <= p.engine_health <= ranges.engine_health[1]


def test_another_seed_draws_other_ships():
    assert sample_perturbations(5, seed=1) != sample_perturbations(5, seed=2)


def test_the_nominal_perturbation_leaves_the_plant_as_designed(plant):
    assert perturbed_plant(plant, Perturbation()) == plant


@pytest.mark.parametrize("f", [0.1, 0.35, 1.0])
def test_fouling_raises_the_hull_friction_by_its_fraction_and_nothing_else(plant, f):
    fouled = perturbed_plant(plant, Perturbation(fouling=f)).hull
    clean = holtrop_resistance(SPEEDS, plant.hull)
    dirty = holtrop_resistance(SPEEDS, fouled)
    assert_allclose(dirty.total - clean.total, f * clean.frictional, rtol=1e-9)
    assert_allclose(dirty.wave, clean.wave)
    assert_allclose(dirty.frictional, clean.frictional)


@pytest.mark.parametrize("d", [0.95, 1.05])
def test_displacement_scales_the_mass_and_the_draught(plant, d):
    variant = perturbed_plant(plant, Perturbation(displacement=d))
    base, heavy = (plant_params(p).hull.mass for p in (plant, variant))
    assert_allclose(heavy / base, d, rtol=1e-12)
    assert_allclose(variant.hull.draught, d * plant.hull.draught)
    assert holtrop_form(variant.hull).wetted_surface != holtrop_form(plant.hull).wetted_surface


@pytest.mark.parametrize("h", [0.9, 0.97])
def test_engine_health_lowers_the_engines_torque_limit_by_its_factor(plant, h):
    worn = perturbed_plant(plant, Perturbation(engine_health=h))
    base, weak = (plant_params(p).prime_mover for p in (plant, worn))
    for n in (0.8 * base.rated_speed, 1.0 * base.rated_speed):  # the knee of the torque curve and above
        assert_allclose(pm.envelope(n, weak) / pm.envelope(n, base), h, rtol=1e-12)


@pytest.mark.parametrize(
    "field, bad", [("fouling", (0.2, 0.1)), ("displacement", (0.2, 1.0)), ("engine_health", (0.9, math.inf))]
)
def test_ranges_must_be_ordered_and_representable(field, bad):
    with pytest.raises(ValidationError):
        MonteCarloRanges(**{field: bad})


def test_the_monte_carlo_needs_a_sample():
    with pytest.raises(ValueError):
        sample_perturbations(0)


samples = st.lists(st.one_of(st.floats(-1e6, 1e6, allow_nan=False), st.just(math.nan)), min_size=1, max_size=60)


@given(values=samples)
@settings(max_examples=80, deadline=None)
def test_percentiles_are_ordered_members_of_the_samples_with_not_reached_ranked_last(values):
    p = kpi_percentiles([{"kpi": v, "ended_by": "steady", "feasible": True} for v in values])
    assert set(p) == {"kpi"}  # text and flags are not KPIs to rank
    lo, mid, hi = p["kpi"][5.0], p["kpi"][50.0], p["kpi"][95.0]
    assert lo <= mid <= hi
    ranked = [math.inf if math.isnan(v) else v for v in values]
    assert {lo, mid, hi} <= set(ranked)
    nan_share = sum(math.isnan(v) for v in values) / len(values)
    if nan_share > 0.05:
        assert hi == math.inf
    if nan_share == 0.0:
        assert math.isfinite(hi)


def test_percentiles_of_a_known_sample():
    p = kpi_percentiles([{"t": float(v)} for v in range(1, 101)])["t"]
    assert (p[5.0], p[50.0], p[95.0]) == (5.0, 50.0, 95.0)
