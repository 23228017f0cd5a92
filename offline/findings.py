"""The paper's findings (section 4.1) checked on a study: does the ship behave as the paper says it should?

Each check states a claim of the paper, whether it holds on the run, the numbers that show
it, and why where it does not. ``findings(run)`` gives them for the study's manoeuvre;
``offline.report`` writes them into report.md and the console summary.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from offline.kpi import engine_limit_time
from offline.manoeuvres import SLAM_START, ManoeuvreResult
from offline.study import StudyRun
from server_controller.adaptive import LOGIC_CRASH_STOP

__all__ = ["Finding", "findings", "slam_start_frozen"]

_KN = 1852.0 / 3600.0  # m/s per knot


@dataclass(frozen=True)
class Finding:
    """One of the paper's findings checked on the study: the claim, whether it holds, the numbers, the why."""

    claim: str
    holds: bool
    evidence: str
    explanation: str = ""

def _falling(values: Sequence[float]) -> bool:
    """Strictly decreasing over at least two values (inf, not reached, is above every number)."""
    v = list(values)
    return len(v) > 1 and all(a > b for a, b in zip(v, v[1:]))


def _ranked(values: Sequence[float]) -> np.ndarray:
    """Not reached (NaN) ranked as +inf: later than any time, longer than any distance."""
    v = np.asarray(values, dtype=float)
    return np.where(np.isnan(v), np.inf, v)


def _fmt(v: float, digits: int = 1) -> str:
    return f"{v:.{digits}f}" if math.isfinite(v) else "not reached"


def _adaptive(run: StudyRun) -> list[int]:
    return [i for i, v in enumerate(run.variants) if v.logic == "adaptive"]


def _series_of(run: StudyRun, key: str, digits: int = 1) -> str:
    """``value: KPI`` for every adaptive variant."""
    return ", ".join(
        f"{run.variants[i].param_value:g} {run.spec.unit}: {_fmt(float(run.rows[i][key]), digits)}" for i in _adaptive(run)
    )


def _pitch_rate(r: ManoeuvreResult) -> float:
    """Mean pitch rate of the slam start's phase 2 (P/D per s), from phi_0 up to 95 % of the design pitch."""
    s = r.series
    phi = s.plant.pitch_ratio[:, 0, 0]
    design = float(r.references.design_pitch[0])
    i0 = np.flatnonzero(s.controller.logic_phase[:, 0, 0] == 2)
    i1 = np.flatnonzero(phi >= 0.95 * design)
    if not i0.size or not i1.size or i1[0] <= i0[0]:
        return float("nan")
    return float((phi[i1[0]] - phi[i0[0]]) / (s.time_s[i1[0]] - s.time_s[i0[0]]))


def slam_start_frozen(r: ManoeuvreResult) -> np.ndarray:
    """Where the slam start's pitch setpoint is frozen (eq. 8): phase 2 with its saturated PID input at zero (bool, N)."""
    c = r.series.controller
    return (c.logic_phase[:, 0, 0] == 2) & (c.slam_start_error[:, 0, 0] <= 0.0)


def _frozen_share(r: ManoeuvreResult) -> float:
    """Share of the slam start's phase 2 with the pitch setpoint frozen (-; NaN without a phase 2)."""
    phase2 = r.series.controller.logic_phase[:, 0, 0] == 2
    return float(np.mean(slam_start_frozen(r)[phase2])) if np.any(phase2) else float("nan")


def _at_max_torque(r: ManoeuvreResult) -> float:
    """Time with the engine torque at 99 % of QE_lim or more, by any path (governor limiter or S2) (s)."""
    s = r.series
    high = s.plant.engine_torque[:, 0] >= 0.99 * r.references.engine_torque_limit[0]
    return engine_limit_time(s.time_s, high)[0]


def _why_below_limit(r: ManoeuvreResult) -> str:
    """Why a slam start stays below 95 % engine torque: the pitch cap and the n_bar ramp, or too slow a loading."""
    p = r.series.plant
    design = float(r.references.design_pitch[0])
    at_cap = np.flatnonzero(p.pitch_ratio[:, 0, 0] >= 0.99 * design)
    if not at_cap.size:
        return "The largest value loads the propeller too slowly to reach the engine limit: sweep larger values."
    q = 100 * float(np.max(p.engine_torque[: at_cap[0] + 1, 0])) / float(r.references.engine_torque_limit[0])
    return (
        f"The pitch reaches its design value {r.series.time_s[at_cap[0]]:.0f} s in, with the engine torque at {q:.0f} % "
        "of QE_lim at most so far: from there the n_bar ramp, not delta_rpm, sets the pace, and the engine has "
        "power to spare on it (a larger delta_rpm does not load the propeller more)."
    )


def _slam_findings(run: StudyRun) -> list[Finding]:
    idx = _adaptive(run)
    rows = [run.rows[i] for i in idx]
    t95 = _ranked([r["time_to_95pct_speed_s"] for r in rows])
    torque = np.array([r["peak_engine_torque_pct"] for r in rows])
    rates = ", ".join(f"{run.variants[i].param_value:g} rpm: {_pitch_rate(run.results[i]):.4f}" for i in idx)
    shares = [_frozen_share(run.results[i]) for i in idx]
    ki = run.ship.automation.slam_start.ki
    mechanism = (
        f"Mechanism: the pitch-increment PID (Ki = {ki:g} P/D per rev/s per s) raises the pitch at up to Ki delta_rpm "
        "while the shaft keeps within delta_rpm of n_bar, and freezes it (eq. 8) when the shaft falls further behind; "
        f"measured mean pitch rates (P/D per s) {rates}."
    )
    out = [
        Finding(
            "A larger delta_rpm gives a shorter time to 95 % speed.",
            _falling(t95),
            f"time_to_95pct_speed_s: {_series_of(run, 'time_to_95pct_speed_s')}.",
            mechanism,
        ),
        Finding(
            "A larger delta_rpm gives a higher peak engine torque (or equal, once it is capped at 100 %).",
            bool(np.all(np.diff(torque) >= -0.05)) and len(rows) > 1,
            f"peak_engine_torque_pct: {_series_of(run, 'peak_engine_torque_pct')}.",
            "The governor caps the torque at exactly QE_lim, so the peaks of the larger values coincide at 100 % and "
            "the over-torque risk shows as time on the governor limit instead.",
        ),
        Finding(
            "The largest value reaches at least 95 % engine torque.",
            bool(torque[-1] >= 95.0) if len(rows) else False,
            f"{run.variants[idx[-1]].param_value:g} rpm: {torque[-1]:.1f} % of QE_lim." if idx else "no adaptive variant.",
            "" if not idx or torque[-1] >= 95.0 else _why_below_limit(run.results[idx[-1]]),
        ),
        Finding(
            "The pitch setpoint freezes while the shaft lags n_bar by more than delta_rpm (eq. 8, Figs. 5-6).",
            bool(shares) and all(math.isfinite(f) and f >= 0.1 for f in shares),
            "frozen share of phase 2: "
            + ", ".join(f"{run.variants[i].param_value:g} rpm: {100 * f:.0f} %" for i, f in zip(idx, shares, strict=True))
            + " (fig05_freezing.png).",
            "" if all(math.isfinite(f) and f >= 0.1 for f in shares) else
            f"The pitch PID is too slow for the tolerance: with Ki = {ki:g} the pitch rises at Ki delta_rpm, slower than "
            "the shaft can absorb, so the shaft never falls delta_rpm behind and delta_rpm acts as a pitch-rate gain.",
        ),
    ]
    return out + _against_standard(run)


def _against_standard(run: StudyRun) -> list[Finding]:
    """The paper's Figs. 15-16: the compromise against the standard scheme, time to speed and time on the limit."""
    std = [i for i, v in enumerate(run.variants) if v.logic == "standard"]
    if not std or run.compromise is None:
        return []
    s_row, c_row = run.rows[std[0]], run.rows[run.compromise]
    s_t95, c_t95 = float(s_row["time_to_95pct_speed_s"]), float(c_row["time_to_95pct_speed_s"])
    s_lim, c_lim = float(s_row["time_on_engine_limit_s"]), float(c_row["time_on_engine_limit_s"])
    s_max, c_max = _at_max_torque(run.results[std[0]]), _at_max_torque(run.results[run.compromise])
    name = run.variants[run.compromise].name
    r = run.results[std[0]]
    final = 100 * float(np.max(r.series.plant.engine_torque[-1, 0])) / float(r.references.engine_torque_limit[0])
    return [
        Finding(
            "The compromise reaches full speed in about the standard scheme's time (95 % speed within 15 %).",
            math.isfinite(c_t95) and math.isfinite(s_t95) and c_t95 <= 1.15 * s_t95,
            f"time to 95 % speed: standard {_fmt(s_t95)} s, compromise ({name}) {_fmt(c_t95)} s "
            f"({100 * (c_t95 / s_t95 - 1):+.1f} %)." if math.isfinite(c_t95 * s_t95) else
            f"time to 95 % speed: standard {_fmt(s_t95)} s, compromise ({name}) {_fmt(c_t95)} s.",
        ),
        Finding(
            "The standard scheme spends longer on the engine limit than the compromise (Fig. 16).",
            s_lim > c_lim,
            f"on the governor's limit: standard {s_lim:.1f} s, compromise {c_lim:.1f} s "
            f"({100 * c_lim / s_lim:.0f} % of the standard's); at 99 % of QE_lim or more by any path (the governor's "
            f"limiter or the S2 torque protection): standard {s_max:.1f} s, compromise {c_max:.1f} s."
            if s_lim > 0 else f"on the governor's limit: standard {s_lim:.1f} s, compromise {c_lim:.1f} s.",
            "Not all the way off the limit, as the paper's compromise is: with an isochronous governor the shaft "
            "falls more than delta_rpm behind n_bar only once the engine cannot follow, its torque held at QE_lim by "
            "S2 or by the governor's limiter, so the freezing stops the pitch from growing there but gives no load "
            "back, and the logic works along the limit rather than below it. Once n_bar is at its top, the design "
            "pitch at full rpm absorbs more than QE_lim until the ship is within about a knot of full speed "
            f"({final:.1f} % of QE_lim at the standard scheme's end): a logic that keeps pace with the standard scheme "
            "ends on the limit too, and only a slower one stays off it.",
        ),
    ]


def _freezing(r: ManoeuvreResult) -> tuple[float, float]:
    """Crash stop: how long the pitch setpoint stays frozen from the lever movement (s), and the frozen
    share of the last 10 s before the pitch passes phi_0 (-).

    Frozen: phase 1 of the crash-stop logic with its PID input min(n - n_th, 0) at zero (n >= n_th).
    """
    s = r.series
    c, t = s.controller, s.time_s
    phase1 = (c.logic[:, 0, 0] == LOGIC_CRASH_STOP) & (c.logic_phase[:, 0, 0] == 1)
    frozen = phase1 & (c.crash_stop_error[:, 0, 0] == 0.0)
    first_thawed = np.flatnonzero(~frozen)
    start = float(t[first_thawed[0]] - t[0]) if first_thawed.size else float(t[-1] - t[0])
    leave = np.flatnonzero((c.logic_phase[:, 0, 0] == 2))
    if not leave.size:
        return start, float("nan")
    window = (t >= t[leave[0]] - 10.0) & (t < t[leave[0]])
    return start, float(np.mean(frozen[window])) if np.any(window) else float("nan")


def _astern_phase(r: ManoeuvreResult) -> tuple[float, float]:
    """Crash stop: ship speed (kn) when the pitch passes phi_0 (phase 2 begins), and the time from then to the end (s)."""
    s = r.series
    i = np.flatnonzero(s.controller.logic_phase[:, 0, 0] == 2)
    if not i.size:
        return float("nan"), float("nan")
    return float(s.plant.nu[i[0], 0, 0] / _KN), float(s.time_s[-1] - s.time_s[i[0]])


def _peaks_at_rest(r: ManoeuvreResult) -> bool:
    """Crash stop: both KPI peaks (astern thrust; engine torque once windmilling) within the last second before rest."""
    p, t = r.series.plant, r.series.time_s
    last = t >= t[-1] - 1.0
    thrust = -p.thrust[:, 0].min(axis=1)
    windmilled = np.cumsum(p.propeller_torque[:, 0] <= 0.0, axis=0) > 0
    torque = np.where(windmilled, p.engine_torque[:, 0], -np.inf).max(axis=1)
    return bool(last[int(np.argmax(thrust))] and last[int(np.argmax(torque))])


def _signal_unrest(r: ManoeuvreResult) -> tuple[float, float, float]:
    """Crash stop: standard deviation of the engine signal S (-) in phase 1, idle switches per minute there, and S's in phase 2."""
    c = r.series.controller
    phase = c.logic_phase[:, 0, 0]
    phase1, phase2 = phase == 1, phase == 2
    after = float(np.std(c.engine_signal[phase2, 0, 0])) if phase2.sum() >= 2 else float("nan")
    if phase1.sum() < 2:
        return float("nan"), float("nan"), after
    idle = c.idle_forced[:, 0, 0].astype(np.int64)
    switches = np.sum(np.abs(np.diff(idle))[phase1[1:]])
    minutes = phase1.sum() * float(np.diff(r.series.time_s[:2])[0]) / 60.0
    return float(np.std(c.engine_signal[phase1, 0, 0])), float(switches / minutes), after


def _after_phi0(run: StudyRun, idx: list[int], unrest: list[tuple[float, float, float]]) -> str:
    """How S after phi_0 compares with S before it, threshold by threshold, and its trend in n_th, as a clause."""
    rpm = [f"{run.variants[i].param_value:g}" for i in idx]
    steadier = [u[2] < u[0] for u in unrest]
    if all(steadier):
        clause = "S is steadier than before phi_0 for every threshold"
    elif not any(steadier):
        clause = "S is no steadier than before phi_0 at any threshold"
    else:
        clause = (f"S is steadier than before phi_0 at {', '.join(r for r, s in zip(rpm, steadier) if s)} rpm, not at "
                  f"{', '.join(r for r, s in zip(rpm, steadier) if not s)} rpm (where the switch toggles least before it)")
    after = [u[2] for u in unrest]
    if len(after) > 1 and all(a < b for a, b in zip(after, after[1:])):
        return clause + ", rising with n_th"
    if len(after) > 1 and all(a > b for a, b in zip(after, after[1:])):
        return clause + ", falling with n_th"
    return clause + ", with no trend in n_th"


def _crash_findings(run: StudyRun) -> list[Finding]:
    idx = _adaptive(run)
    rows = [run.rows[i] for i in idx]
    dist = _ranked([r["stopping_distance_m"] for r in rows])
    stop = _ranked([r["stopping_time_s"] for r in rows])
    thrust = np.array([r["peak_thrust_pct"] for r in rows])
    torque = np.array([r["peak_engine_torque_pct"] for r in rows])
    spread_t, spread_q = float(np.ptp(thrust)) if rows else 0.0, float(np.ptp(torque)) if rows else 0.0
    astern = [_astern_phase(run.results[i]) for i in idx]
    at_phi0 = ", ".join(f"{run.variants[i].param_value:g} rpm: {a[0]:.1f} kn" for i, a in zip(idx, astern, strict=True))
    to_rest = ", ".join(f"{run.variants[i].param_value:g} rpm: {a[1]:.1f} s" for i, a in zip(idx, astern, strict=True))
    freeze = [_freezing(run.results[i]) for i in idx]
    start_ok = all(f[0] >= 0.5 for f in freeze)
    near_ok = all(math.isfinite(f[1]) and f[1] > 0.0 for f in freeze)
    lengths = [float(r["stopping_distance_lengths"]) for r in rows]
    unrest = [_signal_unrest(run.results[i]) for i in idx]
    rising = len(unrest) > 1 and all(a[0] < b[0] for a, b in zip(unrest, unrest[1:]))
    band = float(run.variants[idx[0]].automation.crash_stop.idle_band_rpm) if idx else 0.0
    at_rest = sum(_peaks_at_rest(run.results[i]) for i in idx)
    peaks_where = (
        f"For {at_rest} of {len(idx)} thresholds both peaks are reached "
        "in the last second, as the ship comes to rest, where the crash stop and its KPIs end: the pitch has "
        "passed phi_0, the combinator drives it astern and the engine is still accelerating to the combinator's "
        "astern speed (the loads go on rising after the stop, as the ship gathers sternway). They measure how far "
        f"that acceleration has got, which depends on the ship speed when the pitch passes phi_0 ({at_phi0}) and "
        f"the time from then to rest ({to_rest}), neither of which is monotonic in n_th. A threshold well above the "
        "windmilling speed of the design-pitch propeller at full speed cuts the pitch at once and sends it astern on "
        "a ship still running fast, and the astern thrust rises steeply."
        if at_rest else
        "For every threshold both peaks come before the ship is at rest, inside the KPIs' window (from the "
        "lever order to rest, `load_window_s` in `simulate crash-stop`'s kpi.json): the astern thrust and the "
        "engine torque peak while the ship still runs ahead and fall in the sternway that follows."
    )
    return [
        Finding(
            "A larger n_th gives a shorter stopping distance and time.",
            _falling(dist) and _falling(stop),
            f"stopping_distance_m: {_series_of(run, 'stopping_distance_m', 0)}; "
            f"stopping_time_s: {_series_of(run, 'stopping_time_s')}.",
            "A higher threshold lets the pitch be cut earlier, at a higher shaft speed, so the propeller reaches "
            f"astern pitch sooner; ship speed when the pitch passes phi_0: {at_phi0}.",
        ),
        Finding(
            "Peak thrust and peak engine torque change little across the thresholds (within 10 percentage points).",
            spread_t <= 10.0 and spread_q <= 10.0,
            f"peak astern thrust {_series_of(run, 'peak_thrust_pct')} % (spread {spread_t:.1f} points); peak engine "
            f"torque {_series_of(run, 'peak_engine_torque_pct')} % (spread {spread_q:.1f} points).",
            peaks_where,
        ),
        Finding(
            "Every threshold stops the ship within the requirement (IMO MSC.137(76): head reach at most 15 ship lengths).",
            bool(all(math.isfinite(x) and x <= 15.0 for x in lengths)) and bool(rows),
            f"stopping_distance_lengths: {_series_of(run, 'stopping_distance_lengths', 2)}.",
        ),
        Finding(
            "Pitch freezing shows at the start and near phi_0 in the pitch figure.",
            start_ok and near_ok,
            "frozen from the lever movement for "
            + ", ".join(f"{run.variants[i].param_value:g} rpm: {f[0]:.1f} s" for i, f in zip(idx, freeze, strict=True))
            + "; frozen share of the last 10 s before phi_0: "
            + ", ".join(f"{run.variants[i].param_value:g} rpm: {100 * f[1]:.0f} %" for i, f in zip(idx, freeze, strict=True))
            + ".",
            "At the start the idling shaft runs above n_th and the setpoint holds the design pitch until the shaft has "
            "run down to the threshold (the higher n_th, the sooner). "
            + "Near phi_0 the setpoint freezes whenever the shaft runs above n_th again, which happens when the "
            "governor, regulating towards the astern combinator speed above n_th, drives it back over"
            + (
                f"; the idle switch's hysteresis (idle_band_rpm = {band:g}) makes that rarer, the more so the closer "
                "n_th lies below that speed (the frozen shares above). "
                if band > 0.0 else ". "
            )
            + "At phi_0 itself the logic hands the pitch to the combinator's astern ramp without a hold, whereas the "
            "paper's Fig. 20 shows one there from its change of setpoint calculation.",
        ),
        Finding(
            "A higher threshold makes the engine signal less stable while the engine accelerates (larger swings of S).",
            rising,
            "standard deviation of S before phi_0: "
            + ", ".join(f"{run.variants[i].param_value:g} rpm: {u[0]:.3f}" for i, u in zip(idx, unrest, strict=True))
            + "; idle switches per minute: "
            + ", ".join(f"{run.variants[i].param_value:g} rpm: {u[1]:.0f}" for i, u in zip(idx, unrest, strict=True))
            + "; standard deviation of S after phi_0, as the engine accelerates astern: "
            + ", ".join(f"{run.variants[i].param_value:g} rpm: {u[2]:.3f}" for i, u in zip(idx, unrest, strict=True))
            + ".",
            "S swings between 0 and the regulated value each time the idle switch toggles (the idle switches per "
            "minute above): the logic idles the engine whenever n > n_th and hands it back to speed regulation, whose "
            "setpoint (the astern combinator speed) lies above n_th"
            + (
                f"; the hysteresis (idle_band_rpm = {band:g}) keeps the engine idling until the shaft "
                "has fallen below n_th - band, which cuts the toggling the more, the closer n_th lies below that speed."
                if band > 0.0 else
                ", with no hysteresis; a higher threshold gives larger swings but fewer switches."
            )
            + " After phi_0 no switch acts: as the engine accelerates astern (the paper's \"during the engine "
            f"acceleration\") {_after_phi0(run, idx, unrest)}. The bench's "
            "governor follows its setpoint without the hunting that the paper's sea trial shows at the end of the "
            "manoeuvre, which the paper puts down to the controller's interplay with the real governor and its own "
            "simulation did not reproduce either.",
        ),
    ]


def findings(run: StudyRun) -> list[Finding]:
    """The paper's findings (section 4.1) checked on the study's KPIs and time series."""
    return _slam_findings(run) if run.spec.kind == SLAM_START else _crash_findings(run)
