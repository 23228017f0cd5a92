"""The plant's step and its field values in one compiled call, for the real-time compiled stepper.

``field_values`` mirrors ``client_plant._runner_io.FieldMap.values`` on the kernel's output row:
the same conversions to engineering units, in the same order, clipped to the same EU ranges,
with the same operations (tests pin the two to the bit). In a loop that sleeps 10 ms between
steps, numpy's per-call overhead is paid with cold caches: the reference conversion (ten numpy
calls on arrays of two) took 190 us a step there, where this one call takes a few (measured on
the 2-core bench machine, ``benchmarks/README.md``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from client_plant._runner_io import FIELD_FLAGS, FIELD_NUMERIC, KNOT, RPM
from client_plant.kernel import (
    O_ENGINE_POWER,
    O_ENGINE_SPEED,
    O_ENGINE_TORQUE,
    O_ETA,
    O_FUEL_RACK,
    O_GOVERNOR_LIMIT,
    O_NU,
    O_PITCH_RATIO,
    O_RUDDER_ANGLE,
    O_SHAFT_SPEED,
    O_SHAFT_TORQUE,
    O_THRUST,
    O_TIME,
    O_TRIPPED,
    plant_step_of,
)

__all__ = ["FIELD_SIZE", "field_values", "plant_step_fields"]

FIELD_SIZE = FIELD_NUMERIC + FIELD_FLAGS
"""Slots of a field-value row: the numeric tags, then the flags as 0.0 / 1.0, in ``FieldMap.paths`` order."""

_TO_DEGREES = 180.0 / np.pi  # numpy's degrees: x * (180 / pi)
_KILO = 1e-3  # k per unit, as the reference multiplies


@numba.njit(cache=True, error_model="numpy")
def _clip_eu(a, low, high):
    """``np.clip`` of a float as numpy does it: NaN passes, and a signed zero at an end takes the end's sign."""
    a = a if math.isnan(a) or a > low else low
    return a if math.isnan(a) or a < high else high


@numba.njit(cache=True, error_model="numpy")
def field_values(row, low, high, cos_heading, sin_heading, values):
    """``FieldMap.values`` of one output row into ``values`` (FIELD_SIZE); returns the row's time (s)."""
    k = 0
    for first, scale in (
        (O_SHAFT_SPEED, RPM),
        (O_PITCH_RATIO, 1.0),
        (O_ENGINE_SPEED, RPM),
        (O_ENGINE_TORQUE, _KILO),
        (O_SHAFT_TORQUE, _KILO),
        (O_THRUST, _KILO),
        (O_ENGINE_POWER, _KILO),
        (O_FUEL_RACK, 100.0),
        (O_RUDDER_ANGLE, _TO_DEGREES),
    ):
        for i in range(2):
            values[k] = row[first + i] * scale  # x 1.0 for the pitch is exact
            k += 1
    u, r = row[O_NU], row[O_NU + 2]
    x, y, psi = row[O_ETA], row[O_ETA + 1], row[O_ETA + 2]
    values[k] = u / KNOT
    values[k + 1] = math.degrees(psi) % 360.0
    values[k + 2] = math.degrees(r)
    values[k + 3] = x
    values[k + 4] = y
    values[k + 5] = x * cos_heading + y * sin_heading
    for j in range(FIELD_NUMERIC):
        values[j] = _clip_eu(values[j], low[j], high[j])
    for i in range(2):
        values[FIELD_NUMERIC + i] = 1.0 if row[O_GOVERNOR_LIMIT + i] > 0.5 else 0.0
        values[FIELD_NUMERIC + 2 + i] = 1.0 if row[O_TRIPPED + i] > 0.5 else 0.0
    return row[O_TIME]


@numba.njit(cache=True, error_model="numpy")
def plant_step_fields(
    dt, x, engine_signal_port, engine_signal_stbd, pitch_command_port, pitch_command_stbd, rudder_order,
    records, ship, out, low, high, cos_heading, sin_heading, values,
):
    """``plant_step_of``, then ``field_values`` of the step's outputs; returns their time (s)."""
    plant_step_of(
        dt, x, engine_signal_port, engine_signal_stbd, pitch_command_port, pitch_command_stbd, rudder_order,
        records, ship, out,
    )
    return field_values(out, low, high, cos_heading, sin_heading, values)
