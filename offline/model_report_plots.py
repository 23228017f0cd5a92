"""Figures of the model report (matplotlib, written to PNG files, nothing shown on screen)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from client_plant import prime_mover as pm  # noqa: E402
from offline.steady_state import SteadyState  # noqa: E402

__all__ = ["open_water_figure", "propeller_checks_figure", "resistance_figure", "speed_power_figure", "load_diagram_figure"]


def _save(fig: plt.Figure, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def open_water_figure(curves: dict, design_pitch: float, path: Path) -> None:
    """CT* and CQ* against beta over the four quadrants, one line per pitch setting."""
    fig, (ax_t, ax_q) = plt.subplots(2, 1, figsize=(9, 8), sharex=True)
    cmap = plt.get_cmap("coolwarm")
    pitches = curves["pitch"]
    for i, pr in enumerate(pitches):
        colour = cmap((pr - pitches.min()) / (np.ptp(pitches) or 1.0))
        width = 2.5 if np.isclose(pr, design_pitch) else 1.2
        label = f"P/D {pr:+.2f}" + (" (design)" if np.isclose(pr, design_pitch) else "")
        ax_t.plot(curves["beta"], curves["ct"][i], color=colour, lw=width, label=label)
        ax_q.plot(curves["beta"], 10 * curves["cq"][i], color=colour, lw=width)
    for ax in (ax_t, ax_q):
        ax.axhline(0, color="k", lw=0.6)
        for q in (-90, 0, 90):
            ax.axvline(q, color="grey", lw=0.6, ls=":")
        ax.grid(alpha=0.3)
    ax_t.set_ylabel("CT* (-)")
    ax_q.set_ylabel("10 CQ* (-)")
    ax_q.set_xlabel("hydrodynamic pitch angle beta (deg)")
    ax_q.set_xticks(np.arange(-180, 181, 45))
    ax_t.set_title("CPP four-quadrant open water (equivalent 0.7R section, anchored on B4-70)")
    ax_t.legend(fontsize=7, ncol=3, loc="upper right")
    _save(fig, path)


def resistance_figure(rows: np.ndarray, path: Path) -> None:
    """Hull resistance against ship speed, ahead and astern."""
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(rows[:, 0], rows[:, 1], lw=2)
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("ship speed (kn), negative astern")
    ax.set_ylabel("resistance R (kN), opposing the motion")
    ax.set_title("Hull resistance (Holtrop-Mennen ahead; astern factor on the ahead value)")
    ax.grid(alpha=0.3)
    _save(fig, path)


def speed_power_figure(ss: SteadyState, rated_power_w: float, path: Path) -> None:
    """Engine power per shaftline against ship speed at the telegraph steps."""
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(ss.ship_speed_kn, ss.engine_power_kW / 1e3, "o-", lw=1.5)
    for lever, v, p in zip(ss.lever_pct, ss.ship_speed_kn, ss.engine_power_kW):
        ax.annotate(f"{lever:+.0f}", (v, p / 1e3), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.axhline(rated_power_w / 1e6, color="r", ls="--", label="MCR")
    ax.set_xlabel("ship speed (kn)")
    ax.set_ylabel("engine power per shaftline (MW)")
    ax.set_title("Steady speed and power at each telegraph step (cruising combinator)")
    ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, path)


def load_diagram_figure(params: pm.PrimeMoverParams, ss: SteadyState, path: Path) -> None:
    """Engine load diagram: power against engine speed with the envelope and the working points."""
    g = params.governor
    rated_n, rated_p = float(params.rated_speed), float(params.rated_power)
    n = np.linspace(0.3 * rated_n, 1.2 * rated_n, 300)[None, :]
    max_torque = pm.speed_curve(pm.max_torque_curve, n, params)[0]
    envelope = pm.speed_curve(pm.envelope, n, params)[0]
    fig, ax = plt.subplots(figsize=(8, 5.5))
    x = 100 * n[0] / rated_n
    ax.plot(x, 100 * envelope * 2 * np.pi * n[0] / rated_p, "k-", lw=2.2, label="envelope (governor limit)")
    ax.plot(x, 100 * max_torque * 2 * np.pi * n[0] / rated_p, "k:", lw=1, label="max torque curve")
    ax.axhline(100, color="r", ls="-.", lw=1.2, label="max power line (MCR)")
    idle = 100 * float(g.idle_speed) / rated_n
    ax.axvline(idle, color="grey", ls="--", lw=1, label=f"idle ({idle:.0f} %)")
    for frac, name in ((float(g.cutoff_speed), "overspeed cut-off"), (float(g.trip_speed), "overspeed trip")):
        ax.axvline(100 * frac, color="orange", ls="--", lw=1, label=f"{name} ({100 * frac:.0f} %)")
    ahead = ss.lever_pct >= 0
    ax.plot(100 * ss.engine_speed_rpm[ahead] / 60 / rated_n, 100 * ss.engine_power_kW[ahead] * 1e3 / rated_p, "bo-", label="steady working points, ahead")
    ax.plot(100 * ss.engine_speed_rpm[~ahead] / 60 / rated_n, 100 * ss.engine_power_kW[~ahead] * 1e3 / rated_p, "gs-", label="steady working points, astern")
    ax.set_xlabel("engine speed (% of rated)")
    ax.set_ylabel("engine brake power (% of MCR)")
    ax.set_ylim(0, 120)
    ax.set_title("Engine load diagram")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    _save(fig, path)


def propeller_checks_figure(
    beta: np.ndarray, sets: dict, leave_one_out: dict, b_series: dict, pitch: np.ndarray, bollard: np.ndarray, path: Path
) -> None:
    """The propeller model's checks: the sets, leave one out, the B-series at reduced pitch, bollard thrust over the hub."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    deg = np.degrees(beta)
    ax = axes[0, 0]
    for name, (measured, model) in sets.items():
        line = ax.plot(deg, measured, lw=2.5, alpha=0.4, label=f"{name} set")[0]
        ax.plot(deg, model, lw=1.0, ls="--", color=line.get_color(), label=f"{name} model")
    ax.set(title="At the measured pitches: model and set", xlabel="beta (deg)", ylabel="CT* (-)")
    ax = axes[0, 1]
    for name, (measured, predicted) in leave_one_out.items():
        line = ax.plot(deg, measured, lw=2.5, alpha=0.4, label=f"{name} set")[0]
        ax.plot(deg, predicted, lw=1.0, ls="--", color=line.get_color(), label=f"{name} without its set")
    ax.set(title="Leave one out", xlabel="beta (deg)", ylabel="CT* (-)", xlim=(-40, 70))
    ax = axes[1, 0]
    for p, (j, kt, kt_b, kq, kq_b) in b_series.items():
        line = ax.plot(j, kt, label=f"P/D {p:g} model")[0]
        ax.plot(j, kt_b, color=line.get_color(), ls=":", label=f"P/D {p:g} B-series")
        ax.plot(j, 10 * kq, color=line.get_color(), lw=0.8)
        ax.plot(j, 10 * kq_b, color=line.get_color(), lw=0.8, ls=":")
    ax.set(title="Reduced pitch against the B-series (KT; 10 KQ thin)", xlabel="J (-)", ylabel="KT, 10 KQ (-)", ylim=(0, None))
    ax = axes[1, 1]
    ax.plot(pitch, bollard[:, 0], label="CT*")
    ax.plot(pitch, 10 * bollard[:, 1], label="10 CQ*")
    ax.set(title="Bollard coefficients over the hub's range", xlabel="P/D (-)", ylabel="(-)")
    for ax in axes.ravel():
        ax.axhline(0, color="k", lw=0.6)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    _save(fig, path)
