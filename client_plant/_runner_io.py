"""The plant's field I/O as tags: PlantOutputs to field/* values in engineering units, ctrl/* to PlantInputs.

Pure (no zenoh, no clock). Conversions at the edge (docs/models.md, catalogue units):

==============================  =====================================  ========================
tag                             from                                   conversion
==============================  =====================================  ========================
field/<side>/shaft_speed        PlantOutputs.shaft_speed (rev/s)       x 60 -> rpm
field/<side>/pitch              pitch_ratio (P/D)                      as is
field/<side>/engine_speed       engine_speed (rev/s at the engine)     x 60 -> rpm
field/<side>/engine_torque      engine_torque QE (N m at the engine)   / 1000 -> kN m
field/<side>/shaft_torque       shaft_torque QS (N m)                  / 1000 -> kN m
field/<side>/thrust             thrust T (N)                           / 1000 -> kN
field/<side>/engine_power       engine_power (W)                       / 1000 -> kW
field/<side>/fuel_rack          fuel_rack (0..1)                       x 100 -> %
field/<side>/rudder_angle       rudder_angle (rad)                     -> deg
field/<side>/governor_limit     governor_limit                         bool
field/<side>/overspeed_trip     tripped (the latched overspeed trip)   bool
field/ship/speed                nu u (m/s)                             / (1852/3600) -> kn
field/ship/heading              eta psi (rad)                          -> deg in [0, 360)
field/ship/yaw_rate             nu r (rad/s)                           -> deg/s
field/ship/x, field/ship/y      eta x, y (m)                           as is (x north, y east)
field/ship/distance             eta x, y (m)                           along the initial heading
==============================  =====================================  ========================

``field/<side>/engine_torque`` is the engine's brake torque at its output flange, what the
engine control reports and what the controller's S2 protection compares with QE_lim.

Every number is clipped to its tag's EU range before it is written (ours: a field
transmitter saturates at the ends of its range; a value outside it would be refused by the
server as BadOutOfRange and leave the tag stale).

Commands: ``ctrl/<side>/engine_signal`` (%) -> S = value / 100, ``ctrl/<side>/pitch_command``
(%) -> u_pitch = value / 100, ``op/rudder`` (deg, the helm order, which goes to the steering
gear directly) -> rad. A Bad DataValue changes nothing: the last good command is held. A
command is clipped to its tag's EU range (engine signal 0-100 %, pitch command +-100 %, helm
+-35 deg; a non-finite value never decodes, DataValue refuses it): whoever publishes on the
command keys, the plant is driven only within what the catalogue says may be commanded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Final

import numpy as np

from client_plant.plant import OUT_SIZE, PlantInputs, output_offset
from runtime.jit import kernel
from protocol.catalogue import SIDES, Catalogue
from protocol.datavalue import DataValue, Scalar
from protocol.status import is_bad
from protocol.tag_table import PLANT_COMMANDS, default_catalogue

__all__ = [
    "COMMAND_TAGS", "FIELD_NUMERIC", "FIELD_SIZE", "KNOT", "RPM", "FieldMap", "apply_command",
    "field_scalars", "field_values", "idle_inputs",
]

KNOT: Final = 1852.0 / 3600.0
"""m/s per knot."""
RPM: Final = 60.0
"""rpm per rev/s."""
# Each numeric per-side tag, in the order written: its name, the PlantOutputs field of its value, its scale to EU.
_SIDE_TAGS: Final = (
    ("shaft_speed", "shaft_speed", RPM), ("pitch", "pitch_ratio", 1.0), ("engine_speed", "engine_speed", RPM),
    ("engine_torque", "engine_torque", 1e-3), ("shaft_torque", "shaft_torque", 1e-3), ("thrust", "thrust", 1e-3),
    ("engine_power", "engine_power", 1e-3), ("fuel_rack", "fuel_rack", 100.0),
    ("rudder_angle", "rudder_angle", 180.0 / math.pi),
)  # fmt: skip
_NUMERIC_SIDE: Final = tuple(tag for tag, _, _ in _SIDE_TAGS)
_FLAG_SIDE: Final = ("governor_limit", "overspeed_trip")
_SHIP: Final = ("speed", "heading", "yaw_rate", "x", "y", "distance")

FIELD_NUMERIC: Final = 2 * len(_NUMERIC_SIDE) + len(_SHIP)
"""The numeric field tags, first in ``FieldMap.paths``."""
FIELD_SIZE: Final = FIELD_NUMERIC + 2 * len(_FLAG_SIDE)
"""Slots of a field-value row: the numeric tags, then the flags as 0.0 / 1.0, in ``FieldMap.paths`` order."""

# Each numeric per-side tag: the output row's slot of its port value and its scale to EU.
_SIDE_SCALES: Final = tuple((output_offset(name), scale) for _, name, scale in _SIDE_TAGS)
_NU, _ETA, _TIME = output_offset("nu"), output_offset("eta"), output_offset("time")
_GOVERNOR_LIMIT, _TRIPPED = output_offset("governor_limit"), output_offset("tripped")

COMMAND_TAGS: Final = (*PLANT_COMMANDS, "op/rudder")
"""The tags that command the plant: the controller's commands and the helm order."""
_COMMAND_RANGES: Final = {
    d.path: d.eu_range or (-math.inf, math.inf) for d in default_catalogue().values() if d.path in COMMAND_TAGS
}


@dataclass(frozen=True)
class FieldMap:
    """The plant's field tags in the order written, their EU ranges, and the conversion of outputs."""

    paths: tuple[str, ...]  # numeric tags, then the boolean ones
    low: np.ndarray  # EU low of each numeric tag
    high: np.ndarray  # EU high of each numeric tag
    initial_heading: float  # psi_0 (rad): the head reach is measured along it

    @classmethod
    def from_catalogue(cls, catalogue: Catalogue, initial_heading: float = 0.0) -> FieldMap:
        """The field tags of ``catalogue``; the distance run is measured along ``initial_heading`` (rad).

        Raises:
            KeyError: a field tag this map needs is missing from the catalogue.
        """
        numeric = [f"field/{side}/{name}" for name in _NUMERIC_SIDE for side in SIDES]
        numeric += [f"field/ship/{name}" for name in _SHIP]
        flags = [f"field/{side}/{name}" for name in _FLAG_SIDE for side in SIDES]
        ranges = np.asarray([catalogue[path].eu_range or (-math.inf, math.inf) for path in numeric])
        return cls(tuple(numeric + flags), ranges[:, 0], ranges[:, 1], initial_heading)

    @cached_property
    def kernel_args(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """``field_values``' arguments of this map: low and high (C arrays: one compiled layout), the cosine and sine of the initial heading."""
        low, high = np.ascontiguousarray(self.low), np.ascontiguousarray(self.high)
        return low, high, math.cos(self.initial_heading), math.sin(self.initial_heading)

    def values(self, row: np.ndarray) -> tuple[float, list[Scalar]]:
        """The time (s) of an output row (OUT_SIZE) and its field tag values (EU, clipped to range), in ``paths`` order."""
        if row.shape != (OUT_SIZE,):
            raise ValueError(f"an output row has {OUT_SIZE} slots, got shape {row.shape}")
        values = np.empty(FIELD_SIZE)
        return field_values(row, *self.kernel_args, values), field_scalars(values)


def field_scalars(values: np.ndarray) -> list[Scalar]:
    """A field-value row (``field_values``) as the tags' values, in ``FieldMap.paths`` order: the numbers, then the flags as bools."""
    listed = values.tolist()
    return [*listed[:FIELD_NUMERIC], *(v > 0.5 for v in listed[FIELD_NUMERIC:])]


@kernel
def _clip_eu(a: float, low: float, high: float) -> float:
    """A value clipped to its tag's EU range; NaN passes, and a signed zero at an end takes the end's sign."""
    a = a if math.isnan(a) or a > low else low
    return a if math.isnan(a) or a < high else high


@kernel
def field_values(
    row: np.ndarray, low: np.ndarray, high: np.ndarray, cos_heading: float, sin_heading: float, values: np.ndarray
) -> float:
    """The field tags' values of one output row (EU, clipped to [low, high]) into ``values`` (FIELD_SIZE), flags 0.0/1.0; the row's time (s).

    The distance run is measured along the initial heading (its cosine and sine given).
    """
    k = 0
    for first, scale in _SIDE_SCALES:
        for i in range(2):
            values[k] = row[first + i] * scale
            k += 1
    u, r = row[_NU], row[_NU + 2]
    x, y, psi = row[_ETA], row[_ETA + 1], row[_ETA + 2]
    values[k] = u / KNOT
    values[k + 1] = math.degrees(psi) % 360.0
    values[k + 2] = math.degrees(r)
    values[k + 3] = x
    values[k + 4] = y
    values[k + 5] = x * cos_heading + y * sin_heading
    for j in range(FIELD_NUMERIC):
        values[j] = _clip_eu(values[j], low[j], high[j])
    for i in range(2):
        values[FIELD_NUMERIC + i] = 1.0 if row[_GOVERNOR_LIMIT + i] > 0.5 else 0.0
        values[FIELD_NUMERIC + 2 + i] = 1.0 if row[_TRIPPED + i] > 0.5 else 0.0
    return row[_TIME]


def idle_inputs() -> PlantInputs:
    """The commands before the controller's first: engines at idle (S = 0), pitch held, helm amidships."""
    return PlantInputs(engine_signal=np.zeros((1, 2)), pitch_command=np.zeros((1, 2)), rudder_order=np.zeros(1))


def apply_command(inputs: PlantInputs, path: str, dv: DataValue) -> PlantInputs:
    """The inputs with the command of tag ``path`` replaced by ``dv``'s value; unchanged if Bad or not a command.

    Never changes ``inputs`` in place.
    """
    if is_bad(dv.status) or not isinstance(dv.value, (int, float)) or isinstance(dv.value, bool):
        return inputs
    if path not in _COMMAND_RANGES:
        return inputs
    low, high = _COMMAND_RANGES[path]
    value = min(max(float(dv.value), low), high)
    if path == "op/rudder":
        return inputs._replace(rudder_order=np.full(1, math.radians(value)))
    _, side, name = path.split("/")  # one of PLANT_COMMANDS: ctrl/{side}/engine_signal or pitch_command
    updated = getattr(inputs, name).copy()
    updated[0, SIDES.index(side)] = value / 100.0
    return inputs._replace(**{name: updated})
