"""The real-time plant's steppers: the compiled kernel steps one ship as the numpy reference does."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from client_plant._runner_io import FieldMap
from client_plant.plant import PlantInputs, PlantParams
from client_plant.runner import rest_state
from client_plant.stepper import MODELS, CompiledStepper, ReferenceStepper, make_stepper
from offline.shipfile import load_ship
from protocol.tag_table import default_catalogue

SHIPS = Path(__file__).resolve().parents[2] / "ships"


def _inputs(k: int) -> PlantInputs:
    """A slam start, then the lever thrown astern and the helm put over: every part of the model moves."""
    ahead = k < 1500
    return PlantInputs(
        engine_signal=np.array([[1.0, 0.9]]) if ahead else np.array([[0.0, 0.05]]),
        pitch_command=np.array([[1.0, 0.8]]) if ahead else np.array([[-1.0, -0.7]]),
        rudder_order=np.array([0.0 if k < 800 else 0.35]),
    )


@pytest.mark.parametrize("ship_file", ["frigate.toml", "frigate_gt.toml"])
def test_the_compiled_stepper_follows_the_numpy_one_step_for_step(ship_file: str) -> None:
    params = PlantParams.from_configs([load_ship(SHIPS / ship_file).plant])
    start = rest_state(params)
    fast, slow = CompiledStepper(params, start), ReferenceStepper(params, start)
    for k in range(3000):
        a, b = fast.step(_inputs(k)), slow.step(_inputs(k))
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert x.shape == y.shape and x.dtype == y.dtype, f.name
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9 * max(float(np.max(np.abs(y))), 1.0), err_msg=f.name)
    assert abs(float(a.nu[0, 0])) > 1.0  # the ship did get under way
    np.testing.assert_allclose(fast.state.n, slow.state.n, rtol=1e-9)


def test_a_stepper_is_made_by_its_name_and_an_unknown_name_is_refused() -> None:
    params = PlantParams.from_configs([load_ship().plant])
    assert [type(make_stepper(m, params, rest_state(params))).__name__ for m in MODELS] == [
        "CompiledStepper",
        "ReferenceStepper",
    ]
    with pytest.raises(ValueError, match="unknown plant model 'fortran'"):
        make_stepper("fortran", params, rest_state(params))  # type: ignore[arg-type]


def test_the_compiled_stepper_steps_one_ship() -> None:
    ship = load_ship()
    params = PlantParams.from_configs([ship.plant, ship.plant])
    with pytest.raises(ValueError, match="one ship"):
        CompiledStepper(params, rest_state(params))


@pytest.mark.parametrize("model", MODELS)
def test_a_steps_field_values_are_the_field_maps_of_its_outputs(model: str) -> None:
    params = PlantParams.from_configs([load_ship().plant])
    start = rest_state(params)
    field_map = FieldMap.from_catalogue(default_catalogue(), initial_heading=0.3)
    fused, plain = make_stepper(model, params, start), make_stepper(model, params, start)  # type: ignore[arg-type]
    for k in range(0, 3000, 7):  # the inputs of every seventh step of the manoeuvre, each held a step
        time, values = fused.step_fields(_inputs(k), field_map)
        out = plain.step(_inputs(k))
        assert time == float(out.time[0])
        assert values == field_map.values(out)
    assert values[field_map.paths.index("field/port/shaft_speed")] > 30.0  # the shafts turn (rpm)
