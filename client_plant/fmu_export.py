"""``export-fmu``: the built-in plant of a ship file packaged as an FMI 2.0 co-simulation FMU (pythonfmu).

The FMU holds the slave (``client_plant.ship_fmu``), the ship file (``resources/ship.toml``, its
[plant] section checked first) and the bench's code the plant runs on (``client_plant``,
``runtime``, ``protocol``, ``ships``, as sources), so that an importer needs only Python and
the libraries that code imports (README, "FMI").
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from importlib.util import find_spec
from pathlib import Path

from runtime.errors import UserError
from ships import ShipFileError, read_ship_data

__all__ = ["PACKAGES", "bench_map", "export_fmu"]

PACKAGES = ("client_plant", "runtime", "protocol", "ships")
"""The bench's packages the exported plant imports, bundled in the FMU's resources."""

# TOML 1.0 basic strings: the quote, the backslash and every control character but tab must be
# escaped; a short escape where TOML has one, else \uXXXX.
_ESCAPES = {c: f"\\u{c:04X}" for c in (*range(0x20), 0x7F)} | {ord(c): "\\" + e for c, e in zip('"\\\b\t\n\f\r', '"\\btnfr')}


def export_fmu(ship: Path | None, out: Path) -> Path:
    """Write the FMU of ``ship``'s plant (None: the packaged frigate) to ``out``, its bench map beside it; the FMU's path.

    Raises:
        UserError: a bad ship file, pythonfmu missing, or ``out`` not writable (one line).
    """
    from client_plant.runner import load_plant_config

    load_plant_config(ship)  # the [plant] section checked here, not in an importer's first call
    try:
        path, data = read_ship_data(ship)
    except ShipFileError as error:
        raise UserError(str(error)) from None
    try:
        from pythonfmu.builder import FmuBuilder
    except ImportError as error:
        raise UserError(f"export-fmu needs pythonfmu ({error}); pip install 'ship-propulsion-hil-bench[fmi]'") from None
    if out.suffix != ".fmu":
        raise UserError(f"--out {out}: an FMU's name ends in .fmu")
    if not out.parent.is_dir():
        raise UserError(f"--out {out}: no directory {out.parent}")
    with tempfile.TemporaryDirectory(prefix="hil-bench-export-") as staging:
        project = _staged(Path(staging), data)
        script = Path(staging) / "ship_fmu.py"
        shutil.copy2(Path(__file__).with_name("ship_fmu.py"), script)
        try:
            built = Path(FmuBuilder.build_FMU(script, dest=out, project_files=project))
        except OSError as error:
            raise UserError(f"--out {out}: cannot write: {error.strerror}") from None
    _declare_initial_unknowns(built)
    built.with_suffix(".map.toml").write_text(bench_map(), encoding="utf-8")
    return built


def bench_map() -> str:
    """The map that runs the exported FMU as the bench's plant: every command in, every field tag out, unscaled."""
    from client_plant._runner_io import FieldMap
    from client_plant.ship_fmu import COMMANDS, output_name
    from protocol.tag_table import default_catalogue

    lines = ["# hil-bench plant --fmu ship.fmu --map this file: the exported ship as the bench's plant", ""]
    for variable, tag in COMMANDS:
        lines += ["[[input]]", f'tag = "{tag}"', f'variable = "{variable}"', ""]
    for path in FieldMap.from_catalogue(default_catalogue()).paths:
        lines += ["[[output]]", f'variable = "{output_name(path)}"', f'tag = "{path}"', ""]
    return "\n".join(lines)


def _declare_initial_unknowns(fmu: Path) -> None:
    """List the outputs as InitialUnknowns, as FMI 2.0 asks of calculated outputs (pythonfmu writes only Outputs)."""
    with zipfile.ZipFile(fmu) as archive:
        entries = [(info, archive.read(info)) for info in archive.infolist()]
    for k, (info, content) in enumerate(entries):
        if info.filename == "modelDescription.xml":
            text = content.decode("utf-8")
            unknowns = text[text.index("<Outputs>") + len("<Outputs>") : text.index("</Outputs>")]
            text = text.replace("</Outputs>", f"</Outputs><InitialUnknowns>{unknowns}</InitialUnknowns>", 1)
            entries[k] = (info, text.encode("utf-8"))
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        for info, content in entries:
            archive.writestr(info, content)


def _staged(staging: Path, data: dict[str, object]) -> list[Path]:
    """The packages' sources and the ship file copied under ``staging``; the paths to bundle."""
    files: list[Path] = []
    for name in PACKAGES:
        spec = find_spec(name)
        assert spec is not None and spec.origin is not None
        target = staging / "pkg" / name
        shutil.copytree(Path(spec.origin).parent, target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        files.append(target)
    ship = staging / "pkg" / "ship.toml"
    lines: list[str] = []  # the resolved tables, a base file merged in; only [plant] is read
    _write_table(lines, ("plant",), data["plant"])  # type: ignore[arg-type]
    ship.write_text("\n".join(lines) + "\n", encoding="utf-8")
    files.append(ship)
    return files


def _write_table(lines: list[str], name: tuple[str, ...], table: dict[str, object]) -> None:
    """One table and its sub-tables, scalars and arrays of numbers as TOML."""
    lines.append(f"[{'.'.join(name)}]")
    nested = {k: v for k, v in table.items() if isinstance(v, dict)}
    for key, value in table.items():
        if key not in nested:
            lines.append(f"{key} = {_value(value)}")
    for key, value in nested.items():
        _write_table(lines, (*name, key), value)  # type: ignore[arg-type]


def _value(value: object) -> str:
    """A TOML scalar or array."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.translate(_ESCAPES) + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"not a TOML value: {value!r}")
