"""Reading a ship file: TOML with a `plant` and an `automation` section, each validated by its package."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pydantic import ValidationError

from client_plant.config import PlantConfig
from runtime.errors import UserError, describe_validation_error
from server_controller.config import AutomationConfig
from ships import ShipFileError, read_ship_data

__all__ = ["ShipFile", "load_ship", "read_ship_toml"]


@dataclass(frozen=True)
class ShipFile:
    """A validated ship: its name, the plant's section and the automation's section."""

    path: Path
    name: str
    plant: PlantConfig
    automation: AutomationConfig


def read_ship_toml(path: Path | None) -> tuple[Path, dict]:
    """The raw data of a ship file, its `base` chain merged (the packaged ship when path is None)."""
    try:
        return read_ship_data(path)
    except ShipFileError as err:
        raise UserError(str(err)) from None


def load_ship(path: Path | None = None) -> ShipFile:
    """Read and validate a ship file; a mistake in it is a UserError naming the field."""
    path, data = read_ship_toml(path)
    unknown = sorted(set(data) - {"ship", "plant", "automation"})
    if unknown:
        raise UserError(f"ship file {path}: unknown section {unknown[0]!r} (expected ship, plant, automation)")
    for section in ("plant", "automation"):
        if section not in data:
            raise UserError(f"ship file {path}: missing section [{section}]")
    try:
        plant = PlantConfig.model_validate(data["plant"])
    except ValidationError as err:
        raise UserError(f"ship file {path}: {describe_validation_error(err, 'plant')}") from None
    try:
        automation = AutomationConfig.model_validate(data["automation"])
    except ValidationError as err:
        raise UserError(f"ship file {path}: {describe_validation_error(err, 'automation')}") from None
    name = str(data.get("ship", {}).get("name", path.stem))
    return ShipFile(path=path, name=name, plant=plant, automation=automation)
