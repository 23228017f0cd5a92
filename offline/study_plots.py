"""Figures of a study: the paper's Figs. 9-16 (slam start) and 17-23 (crash stop), every variant on one axis.

As in the paper (section 4.1), every quantity is in % of its maximum: ship speed of the steady
full-ahead speed, shaft speed of the full-ahead combinator speed, pitch of the design pitch,
thrust of the thrust-bearing limit, engine torque of QE_lim, the engine signal S itself, the
head reach of the IMO MSC.137(76) limit of 15 ship lengths. The port shaftline is drawn: in
straight running both sides are identical (the study checks nothing that differs by side).
Setpoints are dotted in their variant's colour. The adaptive variants run from light to dark
in the order of their value; the standard scheme is black.

Also here: the Monte Carlo figure (KPI percentiles per variant) and the tuning figure (every
evaluated candidate of the search). Written to PNG files, nothing shown on screen.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.ticker import FuncFormatter
import numpy as np

from client_plant import prime_mover as pm
from client_plant.plant import plant_params
from offline.findings import slam_start_frozen
from offline.manoeuvres import CRASH_STOP, IMO_STOPPING_LENGTHS, SLAM_START, ManoeuvreResult
from offline.robustness import kpi_percentiles
from offline.study import StudyRun, StudySpec

__all__ = ["STUDY_FIGURES", "monte_carlo_figure", "study_figures", "tune_figure"]

STUDY_FIGURES: dict[str, tuple[tuple[str, str], ...]] = {
    SLAM_START: (
        ("fig05_freezing.png", "Pitch freezing of eq. 8 on the compromise: shaft speed against n_bar - delta_rpm, pitch setpoint held (paper Figs. 5-6)"),
        ("fig09_ship_speed.png", "Ship speed during slam start (paper Fig. 9)"),
        ("fig10_shaft_speed.png", "Shaft speed and its setpoint n_bar(t) during slam start (paper Fig. 10)"),
        ("fig11_pitch.png", "Propeller pitch and its setpoint during slam start (paper Fig. 11)"),
        ("fig12_thrust.png", "Propeller thrust during slam start (paper Fig. 12)"),
        ("fig13_engine_signal.png", "Engine signal during slam start (paper Fig. 13)"),
        ("fig14_engine_torque.png", "Engine torque during slam start (paper Fig. 14)"),
        ("fig15_standard_vs_adaptive_speed.png", "Ship speed, standard scheme against the compromise (paper Fig. 15)"),
        ("fig16_engine_load_diagram.png", "Engine working points on the load diagram, standard against the compromise (paper Fig. 16)"),
    ),
    CRASH_STOP: (
        ("fig17_ship_speed.png", "Ship speed during crash stop (paper Fig. 17)"),
        ("fig18_head_reach.png", "Stopping distance (head reach) against the requirement (paper Fig. 18)"),
        ("fig19_shaft_speed.png", "Shaft speed during crash stop, with the thresholds n_th (paper Fig. 19)"),
        ("fig20_pitch.png", "Propeller pitch and its setpoint during crash stop, with phi_0 (paper Fig. 20)"),
        ("fig21_thrust.png", "Propeller thrust during crash stop (paper Fig. 21)"),
        ("fig22_engine_signal.png", "Engine signal during crash stop (paper Fig. 22)"),
        ("fig23_engine_torque.png", "Engine torque during crash stop (paper Fig. 23)"),
    ),
}
"""File names and captions of a study's figures, in the paper's order."""

_KN = 1852.0 / 3600.0  # m/s per knot
_STANDARD = "black"
_DPI = 110


# ----------------------------------------------------------------------- helpers


def _colours(run: StudyRun) -> list[str | tuple[float, ...]]:
    """Black for the standard scheme, light to dark blue-green for the adaptive values in order."""
    n = sum(v.logic == "adaptive" for v in run.variants)
    shades = iter(plt.get_cmap("viridis")(np.linspace(0.85, 0.1, max(n, 1))))
    return [_STANDARD if v.logic == "standard" else tuple(next(shades)) for v in run.variants]


def _label(run: StudyRun, i: int) -> str:
    v = run.variants[i]
    if v.logic == "standard":
        unended = run.spec.kind == CRASH_STOP and run.results[i].ended_by == "duration"
        return f"standard scheme (not at rest after {run.results[i].series.time_s[-1]:.0f} s)" if unended else "standard scheme"
    tag = " (compromise)" if i == run.compromise else ""
    return f"adaptive, {run.spec.symbol} = {v.param_value:g} {run.spec.unit}{tag}"


def _axes(run: StudyRun, title: str, ylabel: str) -> tuple[plt.Figure, plt.Axes]:
    fig, ax = plt.subplots(figsize=(9.0, 5.0))
    kind = "Slam start" if run.spec.kind == SLAM_START else "Crash stop"
    ax.set_title(f"{kind}, {run.spec.symbol} sweep: {title}", fontsize=11)
    ax.set_xlabel("time since the lever movement (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    return fig, ax


def _save(fig: plt.Figure, ax: plt.Axes, path: Path, legend_loc: str = "outside") -> Path:
    """The legend, then the file. "outside": beside the axes, right, where it can hide no curve
    (a sweep's curves fill any corner, whatever the variants); else a location inside them."""
    if legend_loc == "outside":
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    else:
        ax.legend(fontsize=8, loc=legend_loc)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _which(run: StudyRun, standard: bool) -> list[int]:
    """Indices of the adaptive variants, and the standard scheme first when ``standard``."""
    return [i for i, v in enumerate(run.variants) if v.logic == "adaptive" or (standard and v.logic == "standard")]


def _lines(
    ax: plt.Axes,
    run: StudyRun,
    value: Callable[[ManoeuvreResult], np.ndarray],
    setpoint: Callable[[ManoeuvreResult], np.ndarray] | None = None,
    standard: bool = False,
) -> None:
    """One line per variant (and its setpoint dotted), in the variant's colour."""
    colours = _colours(run)
    for i in _which(run, standard):
        r = run.results[i]
        lw = 2.4 if i == run.compromise else 1.6
        ax.plot(r.series.time_s, value(r), color=colours[i], lw=lw, label=_label(run, i))
        if setpoint is not None:
            ax.plot(r.series.time_s, setpoint(r), ":", color=colours[i], lw=1.3)
    if setpoint is not None:
        ax.plot([], [], ":", color="grey", lw=1.3, label="setpoints (dotted)")
    _time_window(ax, run)


def _time_window(ax: plt.Axes, run: StudyRun) -> None:
    """Crash stop: the adaptive runs' span (the standard scheme, which may never stop, is cut there)."""
    ends = [float(run.results[i].series.time_s[-1]) for i in _which(run, False)]
    if run.spec.kind == CRASH_STOP and ends:
        ax.set_xlim(0.0, 1.1 * max(ends))


def _ref(r: ManoeuvreResult, name: str) -> float:
    return float(getattr(r.references, name)[0])


# ---------------------------------------------------------- the time histories


def _ship_speed(run: StudyRun, path: Path) -> Path:
    ref = _ref(run.results[0], "full_ahead_speed")
    fig, ax = _axes(run, "ship speed", f"ship speed (% of steady full ahead, {ref / _KN:.1f} kn)")
    crash = run.spec.kind == CRASH_STOP
    _lines(ax, run, lambda r: 100 * r.series.plant.nu[:, 0, 0] / _ref(r, "full_ahead_speed"), standard=crash)
    if not crash:
        ax.axhline(95, color="grey", ls="--", lw=1, label="95 % (time_to_95pct_speed_s)")
    ax.axhline(0, color="k", lw=0.6)
    return _save(fig, ax, path)


def _head_reach(run: StudyRun, path: Path) -> Path:
    limit = IMO_STOPPING_LENGTHS * _ref(run.results[0], "length")
    fig, ax = _axes(run, "head reach", f"distance along the initial heading (% of {IMO_STOPPING_LENGTHS:.0f} Lpp = {limit:.0f} m)")
    _lines(
        ax, run,
        lambda r: 100 * (r.series.plant.eta[:, 0, 0] - r.series.plant.eta[0, 0, 0]) / (IMO_STOPPING_LENGTHS * _ref(r, "length")),
        standard=True,
    )
    ax.axhline(100, color="r", ls="--", lw=1.2, label="requirement: IMO MSC.137(76), 15 Lpp")
    return _save(fig, ax, path)


def _shaft_speed(run: StudyRun, path: Path) -> Path:
    n_max = _ref(run.results[0], "full_ahead_shaft_speed")
    fig, ax = _axes(run, "shaft speed", f"shaft speed (% of full ahead, {60 * n_max:.1f} rpm)")
    crash = run.spec.kind == CRASH_STOP
    _lines(
        ax, run,
        lambda r: 100 * r.series.plant.shaft_speed[:, 0, 0] / _ref(r, "full_ahead_shaft_speed"),
        lambda r: 100 * r.series.controller.shaft_speed_setpoint[:, 0, 0] / _ref(r, "full_ahead_shaft_speed"),
        standard=crash,
    )
    if crash:
        colours = _colours(run)
        for i in _which(run, False):
            ax.axhline(100 * run.variants[i].param_value / (60 * n_max), color=colours[i], ls="-.", lw=0.9)
        ax.plot([], [], "-.", color="grey", lw=0.9, label="thresholds n_th (dash-dot)")
    return _save(fig, ax, path)


def _pitch(run: StudyRun, path: Path) -> Path:
    phi_d = _ref(run.results[0], "design_pitch")
    fig, ax = _axes(run, "propeller pitch", f"pitch (% of design, P/D {phi_d:.2f} at 0.7R)")
    _lines(
        ax, run,
        lambda r: 100 * r.series.plant.pitch_ratio[:, 0, 0] / _ref(r, "design_pitch"),
        lambda r: 100 * r.series.controller.pitch_setpoint[:, 0, 0] / _ref(r, "design_pitch"),
    )
    phi_0 = run.ship.automation.zero_thrust_pitch_ratio
    ax.axhline(100 * phi_0 / phi_d, color="grey", ls="-.", lw=1, label=f"zero-thrust pitch phi_0 (P/D {phi_0:+.2f})")
    return _save(fig, ax, path)


def _freezing(run: StudyRun, path: Path) -> Path:
    """Paper Figs. 5-6 on one variant: n, n_bar and n_bar - delta_rpm above, the pitch setpoint below, frozen spans shaded."""
    i = _pair(run)[-1]
    r, v = run.results[i], run.variants[i]
    t, c, p = r.series.time_s, r.series.controller, r.series.plant
    hold, delta = slam_start_frozen(r), v.param_value or 0.0
    fig, (top, low) = plt.subplots(2, 1, figsize=(9.0, 6.4), sharex=True)
    top.set_title(f"Slam start, pitch freezing of eq. 8: {_label(run, i)}", fontsize=11)
    n_bar = 60 * c.shaft_speed_setpoint[:, 0, 0]
    top.plot(t, n_bar, ":", color="k", lw=1.3, label="n_bar(t), the ramped setpoint")
    top.plot(t, n_bar - delta, "--", color="grey", lw=1.0, label=f"n_bar - delta_rpm ({delta:g} rpm)")
    top.plot(t, 60 * p.shaft_speed[:, 0, 0], color="tab:blue", lw=1.6, label="shaft speed n")
    top.set_ylabel("shaft speed (rpm)")
    low.plot(t, c.pitch_setpoint[:, 0, 0], color="tab:green", lw=1.6, label="pitch setpoint")
    low.plot(t, p.pitch_ratio[:, 0, 0], color="tab:olive", lw=1.0, label="pitch")
    low.set_ylabel("pitch (P/D at 0.7R)")
    low.set_xlabel("time since the lever movement (s)")
    for ax in (top, low):
        ax.fill_between(t, 0, 1, where=hold, transform=ax.get_xaxis_transform(), color="tab:orange", alpha=0.18, lw=0)
        ax.grid(alpha=0.3)
    low.fill_between([], [], color="tab:orange", alpha=0.18, label=f"frozen ({100 * np.mean(hold[c.logic_phase[:, 0, 0] == 2]):.0f} % of phase 2)")
    top.legend(fontsize=8, loc="lower right")
    return _save(fig, low, path, "lower right")


def _thrust(run: StudyRun, path: Path) -> Path:
    lim = _ref(run.results[0], "thrust_bearing_limit")
    fig, ax = _axes(run, "propeller thrust", f"thrust (% of the thrust-bearing limit, {lim / 1e3:.0f} kN)")
    _lines(ax, run, lambda r: 100 * r.series.plant.thrust[:, 0, 0] / _ref(r, "thrust_bearing_limit"))
    # Astern thrust is the crash stop's load, ahead thrust the slam start's: one limit line each.
    ax.axhline(100 if run.spec.kind == SLAM_START else -100, color="r", ls="--", lw=1, label="thrust-bearing limit")
    ax.axhline(0, color="k", lw=0.6)
    return _save(fig, ax, path)


def _engine_signal(run: StudyRun, path: Path) -> Path:
    fig, ax = _axes(run, "engine signal", "governor signal S (%: 0 idle, 100 rated speed)")
    _lines(ax, run, lambda r: 100 * r.series.controller.engine_signal[:, 0, 0])
    ax.set_ylim(-5, 105)
    return _save(fig, ax, path)


def _engine_torque(run: StudyRun, path: Path) -> Path:
    lim = _ref(run.results[0], "engine_torque_limit")
    fig, ax = _axes(run, "engine torque", f"engine brake torque (% of QE_lim, {lim / 1e3:.1f} kN m)")
    _lines(ax, run, lambda r: 100 * r.series.plant.engine_torque[:, 0, 0] / _ref(r, "engine_torque_limit"))
    ax.axhline(100, color="r", ls="--", lw=1, label="QE_lim (max continuous torque)")
    ax.axhline(0, color="k", lw=0.6)
    return _save(fig, ax, path)


def _pair(run: StudyRun) -> list[int]:
    """The standard scheme and the compromise (or, without one, the largest value)."""
    std = [i for i, v in enumerate(run.variants) if v.logic == "standard"]
    adaptive = _which(run, False)
    pick = run.compromise if run.compromise is not None else (adaptive[-1] if adaptive else None)
    return std + ([pick] if pick is not None else [])


def _standard_vs_adaptive(run: StudyRun, path: Path) -> Path:
    ref = _ref(run.results[0], "full_ahead_speed")
    fig, ax = _axes(run, "standard scheme against the compromise", f"ship speed (% of steady full ahead, {ref / _KN:.1f} kn)")
    for i, style in zip(_pair(run), ("-", "--"), strict=False):
        r = run.results[i]
        colour = _STANDARD if run.variants[i].logic == "standard" else "tab:blue"
        ax.plot(r.series.time_s, 100 * r.series.plant.nu[:, 0, 0] / _ref(r, "full_ahead_speed"), style, color=colour, lw=2, label=_label(run, i))
    ax.axhline(95, color="grey", ls=":", lw=1, label="95 %")
    return _save(fig, ax, path, "lower right")


def _load_diagram(run: StudyRun, path: Path) -> Path:
    """Power against speed with the envelope and the max power line (paper Fig. 16)."""
    params = plant_params(run.ship.plant).prime_mover
    rated_n = float(params.rated_speed)
    rated_p = float(params.rated_power)
    fig, ax = plt.subplots(figsize=(9.0, 5.8))
    ax.set_title("Slam start: engine working points, standard scheme against the compromise", fontsize=11)
    n = np.linspace(0.3 * rated_n, 1.12 * rated_n, 300)[None, :]
    env = pm.speed_curve(pm.envelope, n, params)[0]
    ax.plot(100 * n[0] / rated_n, 100 * env * 2 * np.pi * n[0] / rated_p, "k-", lw=2, label="envelope: max torque, then max power")
    ax.axhline(100, color="r", ls="-.", lw=1.3, label="max power line (MCR)")
    for i, style in zip(_pair(run), ("-", "--"), strict=False):
        s = run.results[i].series
        colour = _STANDARD if run.variants[i].logic == "standard" else "tab:blue"
        ax.plot(
            100 * s.plant.engine_speed[:, 0, 0] / rated_n, 100 * s.plant.engine_power[:, 0, 0] / rated_p, style,
            color=colour if colour != _STANDARD else "tab:red", lw=1.6, label=f"working points, {_label(run, i)}",
        )
    ax.set_xlabel("engine speed (% of rated)")
    ax.set_ylabel("engine brake power (% of MCR)")
    ax.set_ylim(0, 115)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")  # high speed at low power: no load line goes there
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


_MAKERS: dict[str, Callable[[StudyRun, Path], Path]] = {
    "freezing": _freezing,
    "ship_speed": _ship_speed,
    "head_reach": _head_reach,
    "shaft_speed": _shaft_speed,
    "pitch": _pitch,
    "thrust": _thrust,
    "engine_signal": _engine_signal,
    "engine_torque": _engine_torque,
    "standard_vs_adaptive_speed": _standard_vs_adaptive,
    "engine_load_diagram": _load_diagram,
}


def study_figures(run: StudyRun, out: Path, tick: Callable[[], None] | None = None) -> list[Path]:
    """Write the figures of ``run`` (``STUDY_FIGURES``) into directory ``out``; ``tick`` after each one."""
    paths = []
    for name, _ in STUDY_FIGURES[run.spec.kind]:
        paths.append(_MAKERS[name.split("_", 1)[1].removesuffix(".png")](run, out / name))
        if tick is not None:
            tick()
    return paths


# ------------------------------------------------------------------ Monte Carlo


def _mc_kpis(kind: str) -> tuple[tuple[str, str], ...]:
    if kind == SLAM_START:
        return (
            ("time_to_95pct_speed_s", "time to 95 % speed (s)"),
            ("peak_engine_torque_pct", "peak engine torque (% of QE_lim)"),
            ("time_on_engine_limit_s", "time on the governor limit (s)"),
        )
    return (
        ("stopping_distance_lengths", "head reach (ship lengths)"),
        ("peak_thrust_pct", "peak astern thrust (% of bearing limit)"),
        ("peak_engine_torque_pct", "peak engine torque (% of QE_lim)"),
    )


def monte_carlo_figure(
    names: Sequence[str], nominal: Sequence[dict[str, float]], samples: Sequence[Sequence[dict[str, float]]],
    spec: StudySpec, path: Path, title: str,
) -> Path:
    """Per variant and KPI: the 5-95 % band over the sampled ships, the median, and the ship as designed.

    Args:
        names: variant names, one per column.
        nominal: KPIs of each variant on the ship as designed.
        samples: KPIs of each variant on every sampled ship.
        spec: the study (for the manoeuvre's KPIs).
        path: PNG file to write.
        title: figure title.
    """
    kpis = _mc_kpis(spec.kind)
    fig, axes = plt.subplots(1, len(kpis), figsize=(4.2 * len(kpis), 4.6), squeeze=False)
    x = np.arange(len(names))
    for ax, (key, label) in zip(axes[0], kpis, strict=True):
        pct = [kpi_percentiles(list(s))[key] for s in samples]
        lo, mid, hi = (np.array([p[q] for p in pct]) for q in (5.0, 50.0, 95.0))
        top = np.nanmax(np.where(np.isfinite(hi), hi, np.nan)) if np.any(np.isfinite(hi)) else 1.0
        shown_hi = np.where(np.isfinite(hi), hi, 1.1 * top)  # "not reached" drawn above the top
        ax.vlines(x, np.where(np.isfinite(lo), lo, 1.1 * top), shown_hi, color="tab:blue", lw=6, alpha=0.45, label="5-95 % of ships")
        ax.plot(x, np.where(np.isfinite(mid), mid, 1.1 * top), "o", color="tab:blue", label="median")
        ax.plot(x, [n[key] for n in nominal], "x", color="k", ms=8, label="ship as designed")
        for xi, h in zip(x, hi, strict=True):
            if not math.isfinite(h):
                ax.annotate("not reached", (xi, 1.1 * top), fontsize=7, ha="center", va="bottom")
        if key.endswith("_pct"):
            ax.axhline(100.0, color="r", ls="--", lw=1, label="limit (100 %)")
        ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8, loc="best")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------- tuning


_OBJECTIVE_LABELS = {"time_to_95pct_speed_s": "time to 95 % speed (s)", "stopping_distance_m": "stopping distance (m)"}
_DECISION_MARKERS = {
    "within the limits": ("o", "within the limits"),
    "outside the limits": ("x", "outside the limits"),
    "beaten": ("v", "beaten: stopped once it could not better the best"),
}


def tune_figure(
    values: Sequence[float], objectives: Sequence[float], decisions: Sequence[str], rounds: Sequence[int],
    best: float, spec: StudySpec, path: Path,
) -> Path:
    """Every evaluated candidate of the search: the objective against the parameter, by round and decision.

    A candidate stopped before its objective was reached has no value to plot: it is marked in a
    strip of its own above the axes, "not reached", not at an invented objective.
    """
    v, obj, dec, rd = (np.asarray(a) for a in (values, objectives, decisions, rounds))
    finite = np.isfinite(obj)
    if np.all(finite):
        fig, ax = plt.subplots(figsize=(9.0, 5.0), layout="constrained")
        strip = None
    else:
        fig, (strip, ax) = plt.subplots(
            2, 1, figsize=(9.0, 5.6), sharex=True, gridspec_kw={"height_ratios": [1, 6]}, layout="constrained"
        )
    colours = plt.get_cmap("tab10")
    for k in np.unique(rd):
        for decision, (marker, text) in _DECISION_MARKERS.items():
            sel = (rd == k) & (dec == decision)
            label = f"round {k}, {text}"
            style = {"marker": marker, "s": 45, "color": colours(int(k) - 1), "zorder": 3}
            if np.any(sel & finite):
                ax.scatter(v[sel & finite], obj[sel & finite], label=label, **style)
                label = None  # once in the legend
            if strip is not None and np.any(sel & ~finite):
                unreached = sel & ~finite
                strip.scatter(v[unreached], np.zeros(int(unreached.sum())), **style)
                if label is not None:
                    ax.scatter([], [], label=label, **style)
    for axes in (ax, strip):
        if axes is not None:
            axes.axvline(best, color="k", ls="--", lw=1)
            axes.grid(alpha=0.3, which="both")
    ax.plot([], [], color="k", ls="--", lw=1, label=f"result: {spec.symbol} = {best:.4g} {spec.unit}")
    if strip is not None:
        strip.set_yticks([0.0], ["not\nreached"], fontsize=8)
        strip.set_ylim(-1.0, 1.0)
        strip.tick_params(axis="x", which="both", bottom=False)
    ax.set_xscale("log" if spec.kind == SLAM_START else "linear")
    if spec.kind == SLAM_START:  # plain numbers (0.5, 1, 2), not powers of ten, on a log axis
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: f"{x:g}"))
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda x, _pos: f"{x:g}" if f"{x:.0e}"[0] in "1235" else ""))
    ax.set_xlabel(f"{spec.symbol} ({spec.unit})")
    ax.set_ylabel(_OBJECTIVE_LABELS.get(spec.objective, spec.objective))
    kind = "slam start" if spec.kind == SLAM_START else "crash stop"
    title = f"Tuning {spec.symbol} for the {kind}: every candidate evaluated"
    (strip if strip is not None else ax).set_title(title, fontsize=11)
    ax.legend(fontsize=8, loc="best")
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path
