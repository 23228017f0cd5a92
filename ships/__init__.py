"""Ship files (TOML): one ship each, a `plant` section and an `automation` section.

A ship file may build on another: `base = "other.toml"` in its `[ship]` table (a path relative
to the file) takes every value of the base and overrides what the file itself sets, table by
table, so a variant states only what differs. Reading is the one thing this package does; each
role validates its own section.
"""

from __future__ import annotations

import hashlib
import json
import stat
import tomllib
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_SHIP",
    "InstalledShip",
    "ShipFileError",
    "default_ship_path",
    "find_ship",
    "installed_ships",
    "read_ship_data",
    "ship_identity",
]

DEFAULT_SHIP = "frigate.toml"
_IDENTITY_HEX = 16  # hex digits of the content hash kept: 64 bits, no two ship files will share them
GAS_TURBINE_SHIP = "frigate_gt.toml"
_MAX_BASE_DEPTH = 8  # a chain of bases longer than this is taken for a cycle
_MAX_FILE_BYTES = 1 << 20  # 1 MiB: the reference ship is 40 kB; a larger file is not a ship file


class ShipFileError(ValueError):
    """A ship file that cannot be read: missing, not TOML, or a broken `base` chain (one line)."""


def default_ship_path() -> Path:
    """Path of the packaged reference ship file."""
    return Path(str(files(__package__) / DEFAULT_SHIP))


@dataclass(frozen=True)
class InstalledShip:
    """A ship file installed with the bench."""

    name: str  # what --ship takes: the file's name without .toml
    path: Path
    title: str  # its [ship] name
    base: str | None  # the installed ship it builds on, if any


def installed_ships() -> list[InstalledShip]:
    """The ship files installed with the bench, by name (the reference frigate first)."""
    folder = default_ship_path().parent
    found = []
    for path in sorted(folder.glob("*.toml"), key=lambda p: (p.name != DEFAULT_SHIP, p.name)):
        try:
            ship = tomllib.loads(path.read_text(encoding="utf-8")).get("ship")
        except (OSError, ValueError):  # not ours to judge here: read_ship_data says what is wrong with it
            continue
        ship = ship if isinstance(ship, dict) else {}
        base = ship.get("base")
        title = ship.get("name")
        found.append(
            InstalledShip(
                path.stem,
                path,
                title if isinstance(title, str) else path.stem,
                Path(base).stem if isinstance(base, str) else None,
            )
        )
    return found


def find_ship(name: Path | str) -> Path:
    """The file a ``--ship`` names: the path itself if it is there, else the installed ship of that name.

    A name with a folder in it is a path only. A name that is neither is returned as it is,
    for the reader to say it is not found (and which ships are installed).
    """
    path = Path(name)
    if path.exists() or len(path.parts) != 1:
        return path
    installed = default_ship_path().parent / (path.name if path.suffix == ".toml" else f"{path.name}.toml")
    return installed if installed.is_file() else path


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _read(path: Path) -> dict[str, Any]:
    """A ship file's TOML: a regular file of at most _MAX_FILE_BYTES, UTF-8; anything else a ShipFileError."""
    try:
        # Checked before opening: opening a FIFO or a device would block or read without end.
        mode = path.stat().st_mode
        if stat.S_ISDIR(mode):
            raise ShipFileError(f"ship file {path}: is a directory")
        if not stat.S_ISREG(mode):
            raise ShipFileError(f"ship file {path}: not a regular file")
        with path.open("rb") as f:
            data = f.read(_MAX_FILE_BYTES + 1)
        if len(data) > _MAX_FILE_BYTES:
            raise ShipFileError(f"ship file {path}: larger than {_MAX_FILE_BYTES // 1024} KiB, not a ship file")
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ShipFileError(f"ship file {path}: not UTF-8 text") from None
    except FileNotFoundError:
        names = ", ".join(ship.name for ship in installed_ships())
        raise ShipFileError(
            f"ship file {path}: not found (a path, or an installed ship: {names}; hil-bench ships lists them)"
        ) from None
    except IsADirectoryError:
        raise ShipFileError(f"ship file {path}: is a directory") from None
    except OSError as err:
        raise ShipFileError(f"ship file {path}: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise ShipFileError(f"ship file {path}: not valid TOML: {err}") from None


def read_ship_data(path: Path | str | None = None) -> tuple[Path, dict[str, Any]]:
    """The ship file's data with its `base` chain merged in (the packaged ship when path is None, an installed one by name)."""
    path = default_ship_path() if path is None else find_ship(path)
    data = _read(path)
    chain = [path.resolve()]
    while isinstance(data.get("ship"), dict) and "base" in data["ship"]:
        ship = dict(data["ship"])
        base_name = ship.pop("base")
        if not isinstance(base_name, str):
            raise ShipFileError(f"ship file {chain[-1]}: ship.base must be a file name")
        base_path = (chain[-1].parent / base_name).resolve()
        if base_path in chain or len(chain) > _MAX_BASE_DEPTH:
            raise ShipFileError(f"ship file {path}: ship.base chain loops through {base_path.name}")
        chain.append(base_path)
        data = _merge(_read(base_path), {**data, "ship": ship})
    return path, data


def ship_identity(path: Path | str | None = None) -> str:
    """The ship a file describes, as one line: its name and a hash of its merged content, ``frigate sha256:0123abcd...``.

    The hash is over the data with its `base` chain merged (canonical JSON, sorted keys), so
    two files that describe the same ship share it whatever their layout, comments or bases,
    and a file whose ship changed in any number does not. The bench publishes it
    (``diag/ctrl/ship``) and ``hil-bench compare`` checks a log against it.

    Raises:
        ShipFileError: the file cannot be read.
    """
    path, data = read_ship_data(path)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, default=str)
    digest = hashlib.sha256(text.encode("ascii")).hexdigest()[:_IDENTITY_HEX]
    ship = data.get("ship")
    name = ship.get("name") if isinstance(ship, dict) else None
    return f"{name if isinstance(name, str) else path.stem} sha256:{digest}"
