"""Key performance indicators of the emergency manoeuvres, from a run's time series.

Percentages as in the paper: engine torque of the continuous engine torque limit QE_lim,
thrust of the thrust-bearing limit. Names as in DESIGN.md.

Crash-stop loads are the loads of the manoeuvre, not of the full-ahead state it leaves (ours):
    peak_thrust_pct        largest astern thrust magnitude max(-T, 0) up to rest: the ahead
                           thrust only falls from its steady full-ahead value, which is the
                           ship's normal running, while the astern thrust on a ship still
                           running ahead is the crash stop's own load on the thrust bearing;
    peak_engine_torque_pct largest QE on each shaft from the first sample at which its
                           propeller windmills (absorbed torque Q <= 0: from then on the water,
    max_shaft_speed_rpm    not the engine, drives the shaft, and the engine has shed its
                           full-ahead load) up to rest; before that instant the shaft only runs
                           down from its full-ahead state. A shaft whose propeller never
                           windmills is counted over its whole record.

Governor saturation (``engine_limit_time``): the total time on the governor's torque or smoke
limit (DESIGN.md's ``time_on_engine_limit_s``) and its longest unbroken stretch, which tells a
sustained saturation (the paper's Fig. 16) from the one-sample clips of the smoke limiter when
an idling engine picks up load.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "CRASH_STOP_KPIS",
    "EngineTrip",
    "engine_trips",
    "SLAM_START_KPIS",
    "Limits",
    "crash_stop_kpis",
    "crash_stop_load_window",
    "engine_limit_time",
    "slam_start_kpis",
]

SLAM_START_KPIS = (
    "time_to_95pct_speed_s",
    "final_speed_kn",
    "peak_engine_torque_pct",
    "peak_thrust_pct",
    "time_on_engine_limit_s",
)
CRASH_STOP_KPIS = (
    "stopping_time_s",
    "stopping_distance_m",
    "stopping_distance_lengths",
    "peak_thrust_pct",
    "peak_engine_torque_pct",
    "max_shaft_speed_rpm",
)

_KN = 1852.0 / 3600.0  # m/s per knot


@dataclass(frozen=True)
class Limits:
    """The limits the percentages refer to."""

    engine_torque: float  # QE_lim, max continuous engine torque (N m)
    thrust_bearing: float  # thrust-bearing design load (N)
    length: float  # Lpp (m), for the stopping distance in ship lengths


SIDES = ("port", "starboard")


@dataclass(frozen=True)
class EngineTrip:
    """An engine's overspeed trip in a run: which side, when (s), and the engine speed that tripped it (% of rated)."""

    side: str
    time_s: float
    cause: str  # the model's only trip: "overspeed" (fuel shut off, latched)
    engine_speed_pct: float  # the highest engine speed up to the trip (% of rated)

    def text(self) -> str:
        """One line for a summary or a report."""
        return f"{self.side} engine tripped at {self.time_s:.1f} s: {self.cause}, {self.engine_speed_pct:.0f} % of rated speed"


def engine_trips(t: np.ndarray, tripped: np.ndarray, engine_speed: np.ndarray, rated_speed: float) -> tuple[EngineTrip, ...]:
    """The sides whose trip latched during the record, in the order they tripped.

    Args:
        t: time (s), shape (N,).
        tripped: the trip latch of each side (bool or 0/1), shape (N, sides).
        engine_speed: engine speed (rev/s), shape (N, sides).
        rated_speed: the engine's rated speed (rev/s).
    """
    latch = np.asarray(tripped).reshape(len(t), -1) > 0.5
    speed = np.asarray(engine_speed, dtype=float).reshape(len(t), -1)
    trips = []
    for side in range(latch.shape[1]):
        on = np.flatnonzero(latch[:, side])
        if on.size and on[0] > 0:  # a latch already set at the start is not this run's trip
            k = int(on[0])
            peak = float(np.max(speed[: k + 1, side]))
            trips.append(EngineTrip(SIDES[side], float(t[k] - t[0]), "overspeed", 100.0 * peak / rated_speed))
    return tuple(sorted(trips, key=lambda trip: trip.time_s))


def _first_time(t: np.ndarray, mask: np.ndarray) -> float:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else float("nan")


def _time_where(t: np.ndarray, mask: np.ndarray) -> float:
    dt = np.diff(t, append=t[-1])
    return float(np.sum(dt * mask))


def engine_limit_time(t: np.ndarray, at_engine_limit: np.ndarray) -> tuple[float, float]:
    """Total time on the governor limit and its longest unbroken stretch (s), any side.

    Each sample counts for the interval to the next one, as ``time_on_engine_limit_s``.

    Args:
        t: time (s), shape (N,).
        at_engine_limit: governor on its torque or smoke limit (bool), shape (N, sides).
    """
    on = np.any(np.asarray(at_engine_limit, dtype=bool).reshape(len(t), -1), axis=1)
    dt = np.diff(t, append=t[-1]) * on
    # Running sum of dt that restarts after every sample off the limit.
    run = np.cumsum(dt)
    restart = np.maximum.accumulate(np.where(on, 0.0, run))
    stretch = run - restart
    return float(np.sum(dt)), float(np.max(stretch, initial=0.0))


def slam_start_kpis(
    t: np.ndarray,
    u: np.ndarray,
    engine_torque: np.ndarray,
    thrust: np.ndarray,
    at_engine_limit: np.ndarray,
    limits: Limits,
    reference_speed: float,
) -> dict[str, float]:
    """KPIs of a slam start.

    Args:
        t: time (s), shape (N,).
        u: ship surge speed (m/s), shape (N,).
        engine_torque: QE (N m), shape (N, sides).
        thrust: T (N), shape (N, sides).
        at_engine_limit: governor on its torque limit (bool), shape (N, sides).
        limits: reference limits.
        reference_speed: the steady full-ahead speed (m/s) the 95 % refers to.
    """
    return {
        "time_to_95pct_speed_s": _first_time(t, u >= 0.95 * reference_speed),
        "final_speed_kn": float(u[-1] / _KN),
        "peak_engine_torque_pct": float(100.0 * np.max(engine_torque) / limits.engine_torque),
        "peak_thrust_pct": float(100.0 * np.max(thrust) / limits.thrust_bearing),
        "time_on_engine_limit_s": _time_where(t, np.any(at_engine_limit, axis=1)),
    }


def _after_windmilling(values: np.ndarray, propeller_torque: np.ndarray) -> np.ndarray:
    """``values`` (N, sides) from the first sample where each side's propeller windmills (Q <= 0), -inf before.

    A side whose propeller never windmills keeps its whole record.
    """
    started = np.cumsum(propeller_torque <= 0.0, axis=0) > 0
    never = ~np.any(started, axis=0)
    return np.where(started | never, values, -np.inf)


@dataclass(frozen=True)
class _CrashStopWindow:
    """A crash stop's load window (samples 0 ... end, to rest or the record's end) and its loads."""

    end: int
    stopped: bool
    propeller_torque: np.ndarray  # Q over the window, the windmilling test's input
    torque: np.ndarray  # QE from the first windmilling sample on, -inf before (N, sides)
    astern: np.ndarray  # max(-T, 0) (N, sides)


def _crash_stop_window(
    u: np.ndarray, engine_torque: np.ndarray, thrust: np.ndarray, propeller_torque: np.ndarray | None
) -> _CrashStopWindow:
    """Where a crash stop's load KPIs are taken, and the loads they are taken over."""
    stop_idx = np.flatnonzero(u <= 0.0)
    end = int(stop_idx[0]) if stop_idx.size else len(u) - 1
    upto = slice(0, end + 1)
    q = (np.ones_like(engine_torque) if propeller_torque is None else np.asarray(propeller_torque))[upto]
    torque = _after_windmilling(np.asarray(engine_torque)[upto], q)
    return _CrashStopWindow(end, bool(stop_idx.size), q, torque, np.maximum(-np.asarray(thrust)[upto], 0.0))


def crash_stop_kpis(
    t: np.ndarray,
    u: np.ndarray,
    x: np.ndarray,
    engine_torque: np.ndarray,
    thrust: np.ndarray,
    shaft_speed: np.ndarray,
    limits: Limits,
    propeller_torque: np.ndarray | None = None,
) -> dict[str, float]:
    """KPIs of a crash stop: stopping time and head reach until the ship is at rest (u <= 0), and its loads.

    The loads are those of the manoeuvre (module docstring): the largest astern thrust, and the
    engine torque and shaft speed from the first sample at which the propeller windmills.

    Args:
        t: time (s), shape (N,), the manoeuvre starting at t[0].
        u: ship surge speed (m/s), shape (N,).
        x: distance along the initial heading (m), shape (N,).
        engine_torque: QE (N m), shape (N, sides).
        thrust: T (N), shape (N, sides); astern thrust is negative.
        shaft_speed: n (rev/s), shape (N, sides).
        limits: reference limits.
        propeller_torque: absorbed torque Q (N m), shape (N, sides), positive in ahead running;
            None counts the engine torque and shaft speed over the whole record.
    """
    w = _crash_stop_window(u, engine_torque, thrust, propeller_torque)
    distance = float(x[w.end] - x[0]) if w.stopped else float("nan")
    speed = _after_windmilling(np.asarray(shaft_speed)[: w.end + 1], w.propeller_torque)
    return {
        "stopping_time_s": float(t[w.end] - t[0]) if w.stopped else float("nan"),
        "stopping_distance_m": distance,
        "stopping_distance_lengths": distance / limits.length,
        "peak_thrust_pct": float(100.0 * np.max(w.astern) / limits.thrust_bearing),
        "peak_engine_torque_pct": float(100.0 * np.max(w.torque) / limits.engine_torque),
        "max_shaft_speed_rpm": float(60.0 * np.max(speed)),
    }


def crash_stop_load_window(
    t: np.ndarray, u: np.ndarray, engine_torque: np.ndarray, thrust: np.ndarray, propeller_torque: np.ndarray | None = None
) -> dict[str, float]:
    """Where a crash stop's load KPIs are taken and where their peaks lie (s from the record's start).

    ``load_window_s``: the KPIs' window, from the lever order to rest (or the record's end);
    ``peak_thrust_at_s``, ``peak_engine_torque_at_s``: when ``crash_stop_kpis``' peaks occur in it.
    A peak at the window's end would say that the loads were still rising at rest.
    """
    w = _crash_stop_window(u, engine_torque, thrust, propeller_torque)
    at = lambda a: float(t[int(np.argmax(np.max(a.reshape(len(a), -1), axis=1)))] - t[0])  # noqa: E731
    return {"load_window_s": float(t[w.end] - t[0]), "peak_thrust_at_s": at(w.astern), "peak_engine_torque_at_s": at(w.torque)}
