"""The compiled field conversion gives FieldMap.values of the same output row, to the bit."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from client_plant import kernel
from client_plant._kernel_fields import FIELD_SIZE, field_values
from client_plant._runner_io import FieldMap
from protocol.tag_table import default_catalogue

CATALOGUE = default_catalogue()

# Any double, NaN and the infinities included, and values around the EU ranges' ends.
rows = arrays(
    np.float64,
    kernel.OUT_SIZE,
    elements=st.one_of(st.floats(), st.floats(-2000.0, 2000.0), st.sampled_from([0.0, -0.0, 0.5, 1.0, 359.99])),
)


def _compiled(field_map: FieldMap, row: np.ndarray) -> tuple[float, list[object]]:
    """The compiled conversion of one row, as the compiled stepper hands it on."""
    values = np.zeros(FIELD_SIZE)
    low, high = np.ascontiguousarray(field_map.low), np.ascontiguousarray(field_map.high)
    heading = field_map.initial_heading
    time = field_values(row, low, high, math.cos(heading), math.sin(heading), values)
    listed = values.tolist()
    flags = len(field_map.paths) - len(field_map.low)
    return time, [*listed[:-flags], *(v > 0.5 for v in listed[-flags:])]


@settings(max_examples=300, deadline=None)
@given(row=rows, heading=st.floats(-7.0, 7.0))
def test_the_compiled_field_values_are_the_field_maps_to_the_bit(row: np.ndarray, heading: float) -> None:
    field_map = FieldMap.from_catalogue(CATALOGUE, initial_heading=heading)
    with np.errstate(over="ignore", invalid="ignore"):  # drawn rows reach overflow on purpose
        expected = field_map.values(kernel.unpack_outputs(row[None, :]))
    time, got = _compiled(field_map, row)
    assert len(got) == len(expected) == len(field_map.paths)
    for path, a, b in zip(field_map.paths, got, expected, strict=True):
        assert type(a) is type(b), path
        assert a == b or (math.isnan(a) and math.isnan(b)), f"{path}: {a!r} != {b!r}"
        if isinstance(a, float) and a == 0.0:
            assert math.copysign(1.0, a) == math.copysign(1.0, b), f"{path}: the sign of zero"
    assert time == row[kernel.O_TIME] or (math.isnan(time) and math.isnan(row[kernel.O_TIME]))


def test_every_field_value_is_clipped_to_its_tags_range() -> None:
    field_map = FieldMap.from_catalogue(CATALOGUE)
    for fill in (1.0e9, -1.0e9):
        _, got = _compiled(field_map, np.full(kernel.OUT_SIZE, fill))
        numeric = np.asarray(got[: len(field_map.low)])
        assert np.all((field_map.low <= numeric) & (numeric <= field_map.high))
        speed = field_map.paths.index("field/port/shaft_speed")
        assert numeric[speed] == (field_map.high if fill > 0 else field_map.low)[speed]
