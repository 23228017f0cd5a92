"""The real-time plant's stepper: one ship a step, its field values converted in the same call."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from client_plant import plant as P
from client_plant._runner_io import FIELD_NUMERIC, FieldMap
from client_plant.runner import rest_state
from client_plant.stepper import MODELS, PlantStepper, make_stepper
from offline.shipfile import load_ship
from protocol.tag_table import default_catalogue
from runtime.jit import COMPILED

SHIPS = Path(__file__).resolve().parents[2] / "ships"
MODEL = "compiled" if COMPILED else "numpy"  # as this process imported the models


def _inputs(k: int) -> P.PlantInputs:
    """A slam start, then the lever thrown astern and the helm put over: every part of the model moves."""
    ahead = k < 1500
    return P.PlantInputs(
        engine_signal=np.array([[1.0, 0.9]]) if ahead else np.array([[0.0, 0.05]]),
        pitch_command=np.array([[1.0, 0.8]]) if ahead else np.array([[-1.0, -0.7]]),
        rudder_order=np.array([0.0 if k < 800 else 0.35]),
    )


@pytest.mark.parametrize("ship_file", ["frigate.toml", "frigate_gt.toml"])
def test_the_stepper_steps_its_ship_as_the_plant_steps_it(ship_file: str) -> None:
    params = P.plant_params(load_ship(SHIPS / ship_file).plant)
    start = rest_state(params)
    stepper, batch = PlantStepper(params, start), P.Plant([params], [start])
    for k in range(3000):
        a, b = stepper.step(_inputs(k)), batch.step(_inputs(k))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert stepper.state == batch.states[0]
    assert abs(float(a.nu[0, 0])) > 1.0  # the ship did get under way


def test_a_stepper_is_made_by_its_name_and_an_unknown_or_foreign_name_is_refused() -> None:
    params = P.plant_params(load_ship().plant)
    assert isinstance(make_stepper(MODEL, params, rest_state(params)), PlantStepper)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown plant model 'fortran'"):
        make_stepper("fortran", params, rest_state(params))  # type: ignore[arg-type]
    other = next(m for m in MODELS if m != MODEL)
    with pytest.raises(ValueError, match="HIL_BENCH_PURE"):
        make_stepper(other, params, rest_state(params))  # type: ignore[arg-type]


def test_a_steps_field_values_are_the_field_maps_of_its_outputs() -> None:
    params = P.plant_params(load_ship().plant)
    start = rest_state(params)
    field_map = FieldMap.from_catalogue(default_catalogue(), initial_heading=0.3)
    fused, plain = PlantStepper(params, start), PlantStepper(params, start)
    for k in range(0, 3000, 7):  # the inputs of every seventh step of the manoeuvre, each held a step
        time, values = fused.step_fields(_inputs(k), field_map)
        plain.step(_inputs(k))
        assert (time, values) == field_map.values(plain._rows[0])
    assert values[field_map.paths.index("field/port/shaft_speed")] > 30.0  # the shafts turn (rpm)
    out = plain.step(_inputs(0))
    row = plain._rows[0]
    t, converted = field_map.values(row)
    assert t == float(out.time[0])
    assert converted[field_map.paths.index("field/port/shaft_speed")] == pytest.approx(60.0 * float(out.shaft_speed[0, 0]))
    psi = float(out.eta[0, 2])
    assert converted[field_map.paths.index("field/ship/heading")] == pytest.approx(math.degrees(psi) % 360.0)


def test_every_field_value_is_clipped_to_its_tags_range() -> None:
    field_map = FieldMap.from_catalogue(default_catalogue())
    wild = np.full(P.OUT_SIZE, 1e12)
    _, values = field_map.values(wild)
    for value, high in zip(values[:FIELD_NUMERIC], field_map.high):
        assert value <= high
    _, values = field_map.values(-wild)
    for value, low in zip(values[:FIELD_NUMERIC], field_map.low):
        assert value >= low


def test_a_row_of_the_wrong_size_is_refused() -> None:
    with pytest.raises(ValueError, match="slots"):
        FieldMap.from_catalogue(default_catalogue()).values(np.zeros(3))
