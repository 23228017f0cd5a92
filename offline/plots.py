"""Figures of one manoeuvre run, as the paper plots them (Figs. 9-23): time histories in % of their maxima.

Maxima (paper 4.1): ship speed of the steady full-ahead speed, shaft speed of the full-ahead
combinator speed, pitch of the design (+100 %) pitch, thrust of the thrust-bearing limit,
engine torque of the continuous engine torque limit QE_lim, engine signal S itself (0-100 %);
the crash stop's head reach in % of the IMO MSC.137(76) limit of 15 ship lengths (the paper's
Fig. 18 shows it in % of the ship's requirement, 100 % being the limit). Written to PNG files,
nothing shown on screen.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from client_plant import prime_mover as pm
from offline.manoeuvres import CRASH_STOP, IMO_STOPPING_LENGTHS, SLAM_START, ManoeuvreResult
from server_controller.config import AutomationConfig

__all__ = ["FIGURES", "manoeuvre_figures"]

FIGURES = {
    SLAM_START: (
        "ship_speed.png", "shaft_speed.png", "pitch.png", "thrust.png", "engine_signal.png", "engine_torque.png",
        "engine_load_diagram.png",
    ),
    CRASH_STOP: (
        "ship_speed.png", "head_reach.png", "shaft_speed.png", "pitch.png", "thrust.png", "engine_signal.png",
        "engine_torque.png",
    ),
}
"""File names of the figures of each manoeuvre."""

_SIDES = (("port", "-", "tab:red"), ("stbd", "--", "tab:green"))


def _title(r: ManoeuvreResult, what: str) -> str:
    kind = "Slam start" if r.manoeuvre.kind == SLAM_START else "Crash stop"
    lever = f"lever {r.manoeuvre.from_lever_pct:+.0f} -> {r.manoeuvre.to_lever_pct:+.0f} %"
    return f"{kind}, {r.logic} logic ({lever}): {what}"


def _axes(r: ManoeuvreResult, what: str, ylabel: str) -> tuple[plt.Figure, plt.Axes]:
    fig, ax = plt.subplots(figsize=(8.5, 4.8))
    ax.set_title(_title(r, what), fontsize=10)
    ax.set_xlabel("time since the lever movement (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    return fig, ax


def _save(fig: plt.Figure, ax: plt.Axes, path: Path) -> Path:
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _per_side(ax: plt.Axes, t: np.ndarray, y: np.ndarray, label: str, setpoint: np.ndarray | None = None) -> None:
    """Both shaftlines (they coincide in straight running), with their setpoints dotted."""
    for i, (side, style, colour) in enumerate(_SIDES):
        ax.plot(t, y[:, i], style, color=colour, lw=1.6, label=f"{label}, {side}")
        if setpoint is not None:
            ax.plot(t, setpoint[:, i], ":", color=colour, lw=1.4, label=f"setpoint, {side}")


def _ship_speed(r: ManoeuvreResult, path: Path) -> Path:
    s, ref = r.series, float(r.references.full_ahead_speed[0])
    fig, ax = _axes(r, "ship speed", f"ship speed (% of steady full ahead, {ref * 3600 / 1852:.1f} kn)")
    ax.plot(s.time_s, 100 * s.plant.nu[:, 0, 0] / ref, color="tab:blue", lw=1.8, label="surge speed u")
    if r.manoeuvre.kind == SLAM_START:
        ax.axhline(95, color="grey", ls="--", lw=1, label="95 % (time_to_95pct_speed_s)")
    ax.axhline(0, color="k", lw=0.6)
    return _save(fig, ax, path)


def _head_reach(r: ManoeuvreResult, path: Path) -> Path:
    s = r.series
    limit = IMO_STOPPING_LENGTHS * float(r.references.length[0])
    fig, ax = _axes(r, "head reach", f"distance along the initial heading (% of {IMO_STOPPING_LENGTHS:.0f} Lpp = {limit:.0f} m)")
    ax.plot(s.time_s, 100 * (s.plant.eta[:, 0, 0] - s.plant.eta[0, 0, 0]) / limit, color="tab:blue", lw=1.8, label="head reach")
    ax.axhline(100, color="r", ls="--", lw=1, label="IMO MSC.137(76) limit, 15 Lpp")
    return _save(fig, ax, path)


def _shaft_speed(r: ManoeuvreResult, path: Path, automation: AutomationConfig | None) -> Path:
    s, n_max = r.series, float(r.references.full_ahead_shaft_speed[0])
    fig, ax = _axes(r, "shaft speed", f"shaft speed (% of full ahead, {60 * n_max:.1f} rpm)")
    c = s.controller
    _per_side(ax, s.time_s, 100 * s.plant.shaft_speed[:, 0] / n_max, "n", 100 * c.shaft_speed_setpoint[:, 0] / n_max)
    if automation is not None and r.manoeuvre.kind == CRASH_STOP and r.logic == "adaptive":
        n_th = automation.crash_stop.threshold_rpm / 60.0
        ax.axhline(100 * n_th / n_max, color="grey", ls="-.", lw=1, label=f"threshold n_th ({automation.crash_stop.threshold_rpm:g} rpm)")
    return _save(fig, ax, path)


def _pitch(r: ManoeuvreResult, path: Path, automation: AutomationConfig | None) -> Path:
    s, phi_d = r.series, float(r.references.design_pitch[0])
    fig, ax = _axes(r, "propeller pitch", f"pitch (% of design, P/D {phi_d:.2f} at 0.7R)")
    _per_side(ax, s.time_s, 100 * s.plant.pitch_ratio[:, 0] / phi_d, "pitch", 100 * s.controller.pitch_setpoint[:, 0] / phi_d)
    if automation is not None:
        phi_0 = automation.zero_thrust_pitch_ratio
        ax.axhline(100 * phi_0 / phi_d, color="grey", ls="-.", lw=1, label=f"zero-thrust pitch phi_0 (P/D {phi_0:+.2f})")
    return _save(fig, ax, path)


def _thrust(r: ManoeuvreResult, path: Path) -> Path:
    s, lim = r.series, float(r.references.thrust_bearing_limit[0])
    fig, ax = _axes(r, "propeller thrust", f"thrust (% of the thrust-bearing limit, {lim / 1e3:.0f} kN)")
    _per_side(ax, s.time_s, 100 * s.plant.thrust[:, 0] / lim, "thrust T")
    for y in (100, -100):
        ax.axhline(y, color="r", ls="--", lw=1)
    ax.axhline(0, color="k", lw=0.6)
    return _save(fig, ax, path)


def _engine_signal(r: ManoeuvreResult, path: Path) -> Path:
    s = r.series
    fig, ax = _axes(r, "engine signal", "governor signal S (%: 0 idle, 100 rated speed)")
    _per_side(ax, s.time_s, 100 * s.controller.engine_signal[:, 0], "S")
    ax.set_ylim(-5, 105)
    return _save(fig, ax, path)


def _engine_torque(r: ManoeuvreResult, path: Path) -> Path:
    s, lim = r.series, float(r.references.engine_torque_limit[0])
    fig, ax = _axes(r, "engine torque", f"engine brake torque (% of QE_lim, {lim / 1e3:.1f} kN m)")
    _per_side(ax, s.time_s, 100 * s.plant.engine_torque[:, 0] / lim, "QE")
    ax.axhline(100, color="r", ls="--", lw=1, label="QE_lim")
    ax.axhline(0, color="k", lw=0.6)
    return _save(fig, ax, path)


def _load_diagram(r: ManoeuvreResult, path: Path, prime_mover: pm.PrimeMoverParams | None) -> Path:
    """Working points on the engine load diagram (paper Fig. 16): power against speed, with the limits."""
    s = r.series
    fig, ax = plt.subplots(figsize=(8.5, 5.5))
    ax.set_title(_title(r, "engine working points"), fontsize=10)
    if prime_mover is not None:
        rated_n = float(prime_mover.rated_speed)
        rated_p = float(prime_mover.rated_power)
        n = np.linspace(0.3 * rated_n, 1.15 * rated_n, 300)[None, :]
        env = pm.speed_curve(pm.envelope, n, prime_mover)[0]
        ax.plot(100 * n[0] / rated_n, 100 * env * 2 * np.pi * n[0] / rated_p, "k-", lw=2, label="envelope (governor limit)")
        ax.axhline(100, color="r", ls="-.", lw=1.2, label="max power line (MCR)")
    else:
        rated_n = float(np.max(s.plant.engine_speed))
        rated_p = float(np.max(s.plant.engine_power))
    for i, (side, style, colour) in enumerate(_SIDES):
        ax.plot(
            100 * s.plant.engine_speed[:, 0, i] / rated_n, 100 * s.plant.engine_power[:, 0, i] / rated_p,
            style, color=colour, lw=1.4, label=f"working points, {side}",
        )
    ax.set_xlabel("engine speed (% of rated)")
    ax.set_ylabel("engine brake power (% of MCR)")
    ax.set_ylim(0, 120)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")  # high speed at low power: no load line goes there
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def manoeuvre_figures(
    result: ManoeuvreResult,
    out: Path,
    automation: AutomationConfig | None = None,
    prime_mover: pm.PrimeMoverParams | None = None,
) -> list[Path]:
    """Write the figures of ``result`` into directory ``out`` (names in ``FIGURES``); returns their paths.

    Args:
        result: one variant's run.
        out: existing output directory.
        automation: the automation in force, for phi_0 and n_th reference lines (optional).
        prime_mover: the plant's prime mover, for the load diagram's limit lines (optional).
    """
    makers: dict[str, Callable[[Path], Path]] = {
        "ship_speed.png": lambda p: _ship_speed(result, p),
        "head_reach.png": lambda p: _head_reach(result, p),
        "shaft_speed.png": lambda p: _shaft_speed(result, p, automation),
        "pitch.png": lambda p: _pitch(result, p, automation),
        "thrust.png": lambda p: _thrust(result, p),
        "engine_signal.png": lambda p: _engine_signal(result, p),
        "engine_torque.png": lambda p: _engine_torque(result, p),
        "engine_load_diagram.png": lambda p: _load_diagram(result, p, prime_mover),
    }
    return [makers[name](out / name) for name in FIGURES[result.manoeuvre.kind]]
