"""The base of every ship-file section: unknown keys rejected, immutable, finite numbers of physical size.

A ship file is input from a user: a NaN, an infinity or a 1e300 in it would pass a field's own
bounds (``gt=0`` admits them) and surface later as an IndexError, an overflow or a run of NaN
torques. Every number of a section, alone or in a list, must be finite and within
``MAX_MAGNITUDE``: the largest physical quantity of a ship in SI units is the oil's bulk modulus
(about 1.4e9 Pa), and no gain of a controller in SI units comes near 1e12 either.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, model_validator

__all__ = ["MAX_MAGNITUDE", "Section"]

MAX_MAGNITUDE = 1e12
"""Largest magnitude of any number in a ship file (SI units)."""


def _numbers(value: Any) -> list[float]:
    """The floats in a field's value: the value itself, or the items of a list or tuple of them."""
    if isinstance(value, float):
        return [value]
    if isinstance(value, (list, tuple)):
        return [v for v in value if isinstance(v, float)]
    return []


class Section(BaseModel):
    """A ship-file section: unknown keys rejected, immutable, every number finite and within MAX_MAGNITUDE."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="after")
    def _physical_size(self) -> Section:
        """No number beyond MAX_MAGNITUDE (NaN and infinity are refused by allow_inf_nan)."""
        for name in type(self).model_fields:
            for x in _numbers(getattr(self, name)):
                if abs(x) > MAX_MAGNITUDE:
                    raise ValueError(f"{name} = {x:g} lies beyond any physical value of a ship (|x| <= {MAX_MAGNITUDE:g})")
        return self

    def floats_for(self, params: Any) -> dict[str, float]:
        """This section's fields that the NamedTuple type ``params`` has too, as floats: what a builder copies as it is."""
        return {name: float(getattr(self, name)) for name in params._fields if name in type(self).model_fields}
