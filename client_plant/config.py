"""The plant's section of a ship file, `[plant]`, validated as one pydantic model."""

from __future__ import annotations

import math
from pathlib import Path

from pydantic import Field, ValidationError, model_validator

from runtime.errors import UserError, describe_validation_error
from runtime.section import Section
from ships import ShipFileError, read_ship_data

from client_plant.hull import HullConfig
from client_plant.pitch_mechanism import PitchMechanismConfig
from client_plant.prime_mover import PrimeMoverConfig
from client_plant.propeller import PropellerConfig
from client_plant.rudder import RudderConfig
from client_plant.shaftline import ShaftlineConfig

__all__ = ["PlantConfig", "SteeringGearConfig", "load_plant_config"]


class SteeringGearConfig(Section):
    """Steering gear: the rudder follows the helm order at a limited rate."""

    max_angle: float = Field(gt=0, lt=math.radians(46), description="rudder angle stop (rad)")
    rate: float = Field(gt=0, description="rudder turning rate (rad/s)")


class PlantConfig(Section):
    """Everything the plant needs: hull, rudders, and per shaftline propeller, shaft, hub, prime mover."""

    step: float = Field(default=0.01, gt=0, le=0.05, description="fixed plant step (s)")
    hull: HullConfig
    rudder: RudderConfig
    steering_gear: SteeringGearConfig
    propeller: PropellerConfig
    shaftline: ShaftlineConfig
    pitch_mechanism: PitchMechanismConfig
    prime_mover: PrimeMoverConfig

    @model_validator(mode="after")
    def _check_shared_numbers(self) -> PlantConfig:
        if not math.isclose(self.hull.propeller_diameter, self.propeller.diameter, rel_tol=1e-9):
            raise ValueError(
                f"hull.propeller_diameter ({self.hull.propeller_diameter} m) differs from "
                f"propeller.diameter ({self.propeller.diameter} m)"
            )
        return self


def load_plant_config(ship: Path | None, step_s: float | None = None) -> PlantConfig:
    """The ``[plant]`` section of a ship file, with the step overridden if given.

    Raises:
        UserError: the file is missing, not TOML, or its section is invalid (one line).
    """
    try:
        path, data = read_ship_data(ship)
    except ShipFileError as error:
        raise UserError(str(error)) from None
    section = data.get("plant")
    if not isinstance(section, dict):
        raise UserError(f"ship file {path}: missing section [plant]")
    if step_s is not None:
        section = {**section, "step": step_s}
    try:
        return PlantConfig.model_validate(section)
    except ValidationError as error:
        raise UserError(f"ship file {path}: {describe_validation_error(error, 'plant')}") from None
