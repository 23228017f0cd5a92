"""`hil-bench simulate MANOEUVRE`: one offline run of a slam start or a crash stop, written to a directory.

The edge of the offline package: it reads the ship file, applies ``--logic`` and ``--set``,
runs ``offline.manoeuvres`` (pure) with a progress bar, and writes:

    timeseries.csv  one row per controller cycle; ``TIMESERIES_COLUMNS``, units in the names:
                    time_s, lever_pct, logic (name of the logic in force; "port/stbd" when the
                    sides differ), ship_speed_kn, distance_m (along the initial heading, x of eta
                    with psi0 = 0), then per side (port, stbd) shaft_speed_rpm,
                    shaft_speed_setpoint_rpm, pitch_ratio, pitch_setpoint_ratio, thrust_kN,
                    engine_torque_pct (of QE_lim), engine_signal_pct (S); then, per side again,
                    for the designer: engine_speed_rpm, engine_power_kW, shaft_torque_kNm,
                    pitch_reduction_ratio (phi_r), governor_limit_flag (1: the governor's torque
                    or smoke limiter clips the fuel), selected_pid (1 S1 speed, 2 S2 engine
                    torque, 3 S3 shaft torque), idle_forced_flag (crash stop, n > n_th),
                    overspeed_cutoff_flag, tripped_flag; then sway_speed_m_s, heading_deg.
    kpi.json        the KPIs of DESIGN.md, the run's context, for a crash stop the loads' window
                    (``load_window_s``, from the lever order to rest) and when their peaks
                    occur in it (``peak_thrust_at_s``, ``peak_engine_torque_at_s``), ``engine_trips`` (each engine that
                    tripped: side, time_s, cause, engine_speed_pct of rated; empty when none),
                    ``params`` (every automation tuning parameter in force, by dotted name) and
                    ``wall_time_s``. The summary on the terminal names the trips too.
    *.png           the figures of ``offline.plots``.

Mistakes (unknown ``--set`` name, bad value, cycle times that do not couple) are one-line
``UserError``s raised before anything is written.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from client_plant.plant import plant_params
from runtime.errors import UserError
from runtime.signals import interruptible
from offline.coupling import CouplingError, steps_per_interval
from offline.first_compile import compile_first_run
from offline.kpi import crash_stop_load_window
from offline.manoeuvres import CRASH_STOP, Manoeuvre, ManoeuvreResult, manoeuvre, run_manoeuvres
from offline.shipfile import ShipFile, load_ship
from server_controller.adaptive import logic_names
from server_controller.config import (
    AutomationConfig,
    ParameterNameError,
    ParameterValueError,
    set_by_dotted_name,
    tuning_parameter_names,
)

__all__ = [
    "LOGICS",
    "TIMESERIES_COLUMNS",
    "apply_settings",
    "kpi_record",
    "main",
    "parse_setting",
    "timeseries_table",
    "tuning_parameters",
]

LOGICS = ("standard", "adaptive")
_KN = 1852.0 / 3600.0  # m/s per knot
_SIDES = ("port", "stbd")
_SHIP_COLUMNS = ("time_s", "lever_pct", "logic", "ship_speed_kn", "distance_m")
_SIDE_COLUMNS = (
    "shaft_speed_rpm",
    "shaft_speed_setpoint_rpm",
    "pitch_ratio",
    "pitch_setpoint_ratio",
    "thrust_kN",
    "engine_torque_pct",
    "engine_signal_pct",
)
_SIDE_EXTRA_COLUMNS = (
    "engine_speed_rpm",
    "engine_power_kW",
    "shaft_torque_kNm",
    "pitch_reduction_ratio",
    "governor_limit_flag",
    "selected_pid",
    "idle_forced_flag",
    "overspeed_cutoff_flag",
    "tripped_flag",
)
_TAIL_COLUMNS = ("sway_speed_m_s", "heading_deg")
TIMESERIES_COLUMNS = (
    _SHIP_COLUMNS
    + tuple(f"{side}_{c}" for side in _SIDES for c in _SIDE_COLUMNS)
    + tuple(f"{side}_{c}" for side in _SIDES for c in _SIDE_EXTRA_COLUMNS)
    + _TAIL_COLUMNS
)
"""Header of timeseries.csv, in order."""

_PROGRESS_AFTER_S = 1.0  # wall time (s) after which a progress bar is worth showing


# ------------------------------------------------------------------------- settings


def parse_setting(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` as (dotted name without an ``automation.`` prefix, value).

    The value is read as JSON where it parses (numbers, true/false, lists such as
    ``[1, 2]``), otherwise kept as text for the config to validate.
    """
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key:
        raise UserError(f"--set {text!r}: expected KEY=VALUE, e.g. slam_start.delta_rpm=5")
    key = key.removeprefix("automation.")
    try:
        value: Any = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key, value


def apply_settings(automation: AutomationConfig, logic: str | None, settings: Sequence[str]) -> AutomationConfig:
    """The automation with ``--set`` values and then ``--logic`` applied, validated; a mistake is a UserError."""
    config = automation
    for text in settings:
        key, value = parse_setting(text)
        if logic is not None and key == "adaptive":
            raise UserError(f"--set {text!r} contradicts --logic {logic}: give one of them")
        try:
            config = set_by_dotted_name(config, key, value)
        except (ParameterNameError, ParameterValueError) as err:
            raise UserError(" ".join(str(err).split())) from None
    if logic is not None:
        if logic not in LOGICS:
            raise UserError(f"--logic {logic!r}: expected one of {', '.join(LOGICS)}")
        config = config.model_copy(update={"adaptive": logic == "adaptive"})
    return config


def tuning_parameters(automation: AutomationConfig) -> dict[str, Any]:
    """Every tuning parameter in force by its dotted name (list items as ``name.i``)."""
    data = automation.model_dump()
    values: dict[str, Any] = {}
    for name in tuning_parameter_names(automation):
        node: Any = data
        for part in name.split("."):
            node = node[int(part)] if isinstance(node, (list, tuple)) else node[part]
        values[name] = node
    return values


# ---------------------------------------------------------------------------- files


def _logic_column(codes: np.ndarray) -> list[str]:
    """Name of the logic in force per sample; "port/stbd" where the sides differ."""
    names = logic_names(codes)
    return [p if p == s else f"{p}/{s}" for p, s in zip(names[:, 0], names[:, 1], strict=True)]


def timeseries_table(result: ManoeuvreResult) -> dict[str, np.ndarray | list[str]]:
    """The columns of timeseries.csv, in engineering units, keyed by ``TIMESERIES_COLUMNS``."""
    s, refs = result.series, result.references
    p, c = s.plant, s.controller
    qe_lim = float(refs.engine_torque_limit[0])
    cols: dict[str, np.ndarray | list[str]] = {
        "time_s": s.time_s,
        "lever_pct": s.lever_pct[:, 0],
        "logic": _logic_column(c.logic[:, 0]),
        "ship_speed_kn": p.nu[:, 0, 0] / _KN,
        "distance_m": p.eta[:, 0, 0] - p.eta[0, 0, 0],
    }
    for i, side in enumerate(_SIDES):
        per = {
            "shaft_speed_rpm": 60.0 * p.shaft_speed[:, 0, i],
            "shaft_speed_setpoint_rpm": 60.0 * c.shaft_speed_setpoint[:, 0, i],
            "pitch_ratio": p.pitch_ratio[:, 0, i],
            "pitch_setpoint_ratio": c.pitch_setpoint[:, 0, i],
            "thrust_kN": p.thrust[:, 0, i] / 1e3,
            "engine_torque_pct": 100.0 * p.engine_torque[:, 0, i] / qe_lim,
            "engine_signal_pct": 100.0 * c.engine_signal[:, 0, i],
            "engine_speed_rpm": 60.0 * p.engine_speed[:, 0, i],
            "engine_power_kW": p.engine_power[:, 0, i] / 1e3,
            "shaft_torque_kNm": p.shaft_torque[:, 0, i] / 1e3,
            "pitch_reduction_ratio": c.pitch_reduction[:, 0, i],
            "governor_limit_flag": p.governor_limit[:, 0, i].astype(np.int64),
            "selected_pid": c.selected[:, 0, i] + 1,
            "idle_forced_flag": c.idle_forced[:, 0, i].astype(np.int64),
            "overspeed_cutoff_flag": p.overspeed_cutoff[:, 0, i].astype(np.int64),
            "tripped_flag": p.tripped[:, 0, i].astype(np.int64),
        }
        cols |= {f"{side}_{k}": v for k, v in per.items()}
    cols["sway_speed_m_s"] = p.nu[:, 0, 1]
    cols["heading_deg"] = np.degrees(p.eta[:, 0, 2])
    return {name: cols[name] for name in TIMESERIES_COLUMNS}


def _formatted(name: str, values: np.ndarray | list[str]) -> np.ndarray:
    """One column as text: integers as they are, time to 10 digits, other numbers to 6."""
    if isinstance(values, list):
        return np.asarray(values, dtype=str)
    if np.issubdtype(values.dtype, np.integer):
        return values.astype(str)
    return np.char.mod("%.10g" if name == "time_s" else "%.6g", values)


def _write_timeseries(result: ManoeuvreResult, path: Path) -> None:
    table = timeseries_table(result)
    text = np.stack([_formatted(k, v) for k, v in table.items()], axis=1)
    with path.open("w", newline="") as f:
        f.write(",".join(table) + "\n")
        for row in text:
            f.write(",".join(row) + "\n")


def _json_number(x: Any) -> Any:
    """JSON has no NaN: a KPI that was not reached is null."""
    return None if isinstance(x, float) and not math.isfinite(x) else x


def kpi_record(
    result: ManoeuvreResult, ship: ShipFile, automation: AutomationConfig, wall_time_s: float
) -> dict[str, Any]:
    """The content of kpi.json: context, KPIs (DESIGN.md names), ``params`` and ``wall_time_s``."""
    m, s = result.manoeuvre, result.series
    record: dict[str, Any] = {
        "manoeuvre": m.kind,
        "logic": result.logic,
        "ship": ship.name,
        "ship_file": str(ship.path),
        "from_lever_pct": m.from_lever_pct,
        "to_lever_pct": m.to_lever_pct,
        "mode": "manoeuvring" if m.mode == 1 else "cruising",
        "ended_by": result.ended_by,
        "end_time_s": float(s.time_s[-1]),
        "full_ahead_speed_kn": float(result.references.full_ahead_speed[0] / _KN),
        "initial_speed_kn": float(s.plant.nu[0, 0, 0] / _KN),
    }
    record |= {k: _json_number(v) for k, v in result.kpis.items()}
    if m.kind == CRASH_STOP:
        p = s.plant
        record |= crash_stop_load_window(s.time_s, p.nu[:, 0, 0], p.engine_torque[:, 0], p.thrust[:, 0], p.propeller_torque[:, 0])
    record["engine_trips"] = [dataclasses.asdict(trip) for trip in result.trips]
    record["params"] = tuning_parameters(automation)
    record["wall_time_s"] = wall_time_s
    return record


def _summary(result: ManoeuvreResult, wall_time_s: float, out: Path) -> str:
    m = result.manoeuvre
    head = (
        f"{m.kind} ({result.logic} logic), lever {m.from_lever_pct:+.0f} -> {m.to_lever_pct:+.0f} %: "
        f"ended {result.ended_by} at {result.series.time_s[-1]:.1f} s simulated, {wall_time_s:.1f} s wall"
    )
    lines = [head]
    width = max(len(k) for k in result.kpis)
    for k, v in result.kpis.items():
        lines.append(f"  {k:<{width}}  {v:10.2f}" if math.isfinite(v) else f"  {k:<{width}}  {'not reached':>10}")
    lines.extend(f"  {trip.text()}" for trip in result.trips)
    lines.append(f"written to {out}")
    return "\n".join(lines)


# -------------------------------------------------------------------------- running


class _ProgressBar:
    """A rich progress bar over simulated time, shown on a terminal once the run has taken a second."""

    def __init__(self, total_s: float) -> None:
        from rich.console import Console

        self._console = Console(stderr=True)
        self._total = total_s
        self._start = time.perf_counter()
        self._bar: Any = None
        self._task: Any = None

    def __call__(self, sim_time_s: float) -> None:
        """Show the simulated time reached (s)."""
        if self._bar is None:
            if not self._console.is_terminal or time.perf_counter() - self._start < _PROGRESS_AFTER_S:
                return
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._bar = Progress(
                TextColumn("simulating"), BarColumn(), TextColumn("{task.completed:.0f} / {task.total:.0f} s"),
                TimeElapsedColumn(), console=self._console, transient=True,
            )
            self._bar.start()
            self._task = self._bar.add_task("run", total=self._total)
        self._bar.update(self._task, completed=sim_time_s)

    def close(self) -> None:
        """Remove the bar."""
        if self._bar is not None:
            self._bar.stop()


def _prepare(
    kind: str, ship_path: Path | None, logic: str | None, settings: Sequence[str], duration_s: float | None,
    from_lever_pct: float | None,
) -> tuple[ShipFile, AutomationConfig, Manoeuvre]:
    """Everything a run needs, checked, before a file is touched."""
    ship = load_ship(ship_path)
    automation = apply_settings(ship.automation, logic, settings)
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0.0):
        raise UserError(f"--duration {duration_s:g}: must be a positive number of seconds")
    if from_lever_pct is not None and not -100.0 <= from_lever_pct <= 100.0:
        raise UserError(f"--from {from_lever_pct:g}: the lever lies within -100 ... +100 %")
    try:
        m = manoeuvre(kind, from_lever_pct, duration_s)
    except ValueError as err:
        raise UserError(str(err)) from None
    try:
        steps_per_interval(automation.cycle_time_s, ship.plant.step, "controller cycle time")
    except CouplingError as err:
        raise UserError(str(err)) from None
    return ship, automation, m


def _simulate_fmu(
    fmu: Path, fmu_map: Path, shipfile: ShipFile, automation: AutomationConfig, m: Manoeuvre, duration_s: float | None, out: Path
) -> int:
    """The manoeuvre against an FMU plant (offline.fmu_run): timeseries.csv only; 0."""
    from offline.fmu_run import HOLD_S, run_fmu
    from runtime.jit import COMPILED
    from server_controller.ship_controller import make_controller

    controller = make_controller("compiled" if COMPILED else "numpy", automation)
    duration = duration_s if duration_s is not None else HOLD_S + 60.0
    start = time.perf_counter()
    written = run_fmu(fmu, fmu_map, controller, m, duration, out, shipfile.plant.step)
    print(
        f"hil-bench simulate: {m.kind} against FMU {fmu.name}, lever {m.from_lever_pct:+g} % for {HOLD_S:g} s then "
        f"{m.to_lever_pct:+g} %, {duration:g} s simulated in {time.perf_counter() - start:.1f} s; wrote {written}"
    )
    return 0


def main(
    manoeuvre_kind: str,
    out: Path,
    logic: str | None = None,
    settings: Sequence[str] = (),
    duration_s: float | None = None,
    from_lever_pct: float | None = None,
    ship: Path | None = None,
    fmu: Path | None = None,
    fmu_map: Path | None = None,
) -> int:
    """Run one manoeuvre and write timeseries.csv, kpi.json and the figures into ``out`` (with ``fmu``: timeseries.csv).

    Args:
        manoeuvre_kind: "slam-start" or "crash-stop".
        out: output directory (created).
        logic: "standard" or "adaptive"; None keeps the ship file's ``automation.adaptive``.
        settings: ``KEY=VALUE`` tuning parameters by dotted name.
        duration_s: longest simulated time (s); None: the manoeuvre's default.
        from_lever_pct: starting lever (%); None: the manoeuvre's default.
        ship: ship file; None: the packaged reference frigate.
        fmu: a co-simulation FMU as the plant, through ``fmu_map`` (``offline.fmu_run``); None: the built-in plant.
        fmu_map: the FMU's map (``client_plant.fmu_map``).

    Returns:
        The exit code, 0.

    Raises:
        UserError: a mistake in the options or the ship file, before anything is written.
    """
    shipfile, automation, m = _prepare(manoeuvre_kind, ship, logic, settings, duration_s, from_lever_pct)
    if (fmu is None) != (fmu_map is None):
        raise UserError("--fmu and --map go together: the FMU and which of its variables is which tag")
    if fmu is not None:
        from client_plant.fmu_plant import check_fmu
        from offline.fmu_run import check_measured

        check_measured(check_fmu(fmu, fmu_map)[1], fmu_map)  # type: ignore[arg-type]  (checked before a file is touched)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"cannot create output directory {out}: {err.strerror}") from None
    if fmu is not None:
        return _simulate_fmu(fmu, fmu_map, shipfile, automation, m, duration_s, out)  # type: ignore[arg-type]
    with interruptible():  # Ctrl-C ends a compile or a run at once
        compile_first_run(shipfile)
        bar = _ProgressBar(m.max_duration_s)
        start = time.perf_counter()
        try:
            (result,) = run_manoeuvres([shipfile.plant], [automation], [m], progress=bar)
        finally:
            bar.close()
    wall = time.perf_counter() - start
    _write_timeseries(result, out / "timeseries.csv")
    record = kpi_record(result, shipfile, automation, wall)
    (out / "kpi.json").write_text(json.dumps(record, indent=2, allow_nan=False) + "\n")
    from offline.plots import manoeuvre_figures

    prime_mover = plant_params(shipfile.plant).prime_mover
    manoeuvre_figures(result, out, automation, prime_mover)
    print(_summary(result, wall, out))
    return 0

