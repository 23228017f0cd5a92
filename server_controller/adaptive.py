"""The adaptive logics of Altosole & Martelli (2017), section 3: slam start and crash stop.

Both compute the pitch setpoint from the measured shaft speed instead of the combinator,
each with one tuning parameter (delta_rpm, n_th). They are blocks like those of
``server_controller.blocks``: explicit state, ``step(dt, ...)``, elementwise over arrays of
any shape, no branching on element values. Each has an ``active`` output; the logic in
force per shaftline is coded ``LOGIC_STANDARD`` (0), ``LOGIC_SLAM_START`` (1),
``LOGIC_CRASH_STOP`` (2), named by ``logic_name``.

Phases (output ``phase``; 0 when inactive):
    slam start  1: pitch and rpm follow the combinator up to zero thrust (measured phi < phi_0);
                2: n_bar(t) ramps to its maximum, the pitch grows by an incremental PID on the
                   speed tolerance (eq. 8) and freezes while n_bar - n - delta_rpm >= 0.
    crash stop  1: pitch = combinator pitch at the start + an incremental PID on n - n_th,
                   frozen while n > n_th; the engine idles while n > n_th;
                2: measured phi < phi_0: pitch and rpm from the combinator again (astern).

Readings marked *ours* are decisions where the paper is silent (PAPER_NOTES 3-4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from server_controller.blocks import IncrementalPID, IncrementalPIDParams

__all__ = [
    "LEVER_END_TOLERANCE_PCT",
    "LOGIC_CRASH_STOP",
    "LOGIC_NAMES",
    "LOGIC_SLAM_START",
    "LOGIC_STANDARD",
    "CrashStop",
    "CrashStopOutputs",
    "CrashStopParams",
    "LeverTrigger",
    "LeverTriggerParams",
    "Resume",
    "SlamStart",
    "SlamStartOutputs",
    "SlamStartParams",
    "logic_name",
    "logic_names",
]

LOGIC_STANDARD = 0
LOGIC_SLAM_START = 1
LOGIC_CRASH_STOP = 2
LOGIC_NAMES: tuple[str, str, str] = ("standard", "slam_start", "crash_stop")
"""Names of the logic codes, in code order."""

LEVER_END_TOLERANCE_PCT = 1e-6
"""A lever within this of +-100 % is at its end stop: absorbs only float round-trips (%)."""

# Slack on the trigger window (s): the elapsed time is a sum of cycle times, whose rounding
# must not turn a lever movement of exactly one window into a miss.
_WINDOW_SLACK_S = 1e-6


FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]


def logic_name(code: int) -> str:
    """Name of a logic code: 0 "standard", 1 "slam_start", 2 "crash_stop"."""
    return LOGIC_NAMES[int(code)]


def logic_names(codes: npt.ArrayLike) -> npt.NDArray[np.str_]:
    """Names of an array of logic codes, elementwise."""
    return np.asarray(LOGIC_NAMES)[np.asarray(codes, dtype=np.intp)]


def _f(x: npt.ArrayLike) -> FloatArray:
    """Float64 array of ``x``."""
    return np.asarray(x, dtype=np.float64)


# ------------------------------------------------------------------------- trigger



@dataclass(frozen=True)
class Resume:
    """The adaptive logics under way when a controller stopped, per side, NaN where none was: taken up again at its warm restart."""

    crash_stop_pitch: npt.ArrayLike = np.nan
    """The crash stop's pitch setpoint (P/D): ``CrashStop.resume``."""
    slam_start_speed: npt.ArrayLike = np.nan
    """The slam start's shaft speed setpoint (rev/s), n_bar's start: ``SlamStart.resume``."""

@dataclass(frozen=True)
class LeverTriggerParams:
    """Lever movement that starts a logic.

    ``direction`` +1: from strictly below ``threshold_pct`` to +100 %; -1: from strictly above
    ``threshold_pct`` to -100 %. ``window_s`` (s): the lever must reach the end stop at most
    this long after its last sample on the far side of the threshold (0: within one cycle).
    """

    direction: FloatArray
    threshold_pct: FloatArray
    window_s: FloatArray


class LeverTrigger:
    """Detects "lever moved (suddenly) from beyond a threshold to the end stop" on the commanded lever.

    Fires on the cycle the lever arrives at the end stop (+100 % or -100 %) if its last sample
    on the far side of the threshold (L < threshold for +1, L > threshold for -1, strictly) is
    no older than ``max(window_s, dt)``. Holding the lever at the stop does not fire again.
    """

    def __init__(self, params: LeverTriggerParams, shape: tuple[int, ...] = ()) -> None:
        """Create a trigger whose lever history starts at 0 % (zero thrust)."""
        self.params = params
        self._prev = np.zeros(shape)
        self._since = np.full(shape, np.inf)

    def reset(self, lever_pct: npt.ArrayLike = 0.0) -> None:
        """Start from a lever held at ``lever_pct`` (%), with no pending movement."""
        self._prev = np.broadcast_to(_f(lever_pct), self._prev.shape).copy()
        self._since = np.full(self._prev.shape, np.inf)

    def at_stop(self, lever_pct: npt.ArrayLike) -> BoolArray:
        """Whether the lever is at this trigger's end stop."""
        return self.params.direction * _f(lever_pct) >= 100.0 - LEVER_END_TOLERANCE_PCT

    def step(self, dt: float, lever_pct: npt.ArrayLike) -> BoolArray:
        """Advance by ``dt`` (s) with the commanded lever (%); true where the logic must start."""
        d = self.params.direction
        lever = np.broadcast_to(_f(lever_pct), self._prev.shape)
        prev_far = d * self._prev < d * self.params.threshold_pct
        since = np.where(prev_far, dt, self._since + dt)
        arrived = self.at_stop(lever) & ~self.at_stop(self._prev)
        fired = arrived & (since <= np.maximum(self.params.window_s, dt) + _WINDOW_SLACK_S)
        self._prev = lever.copy()
        self._since = since
        return fired


# ---------------------------------------------------------------------- slam start


@dataclass(frozen=True)
class SlamStartParams:
    """Slam start: trigger, phi_0 (P/D), delta_rpm as ``delta_speed`` (rev/s), n_bar slope (rev/s^2), pitch PID."""

    trigger: LeverTriggerParams
    zero_thrust_pitch: FloatArray
    delta_speed: FloatArray
    ramp_rate: FloatArray
    pid: IncrementalPIDParams


@dataclass(frozen=True)
class SlamStartOutputs:
    """Slam start outputs this cycle.

    ``n_bar`` (rev/s) and ``pitch_setpoint`` (P/D) are the logic's setpoints, meaningful in
    phase 2; ``error`` (rev/s) the saturated PID input max(n + delta_n - n_bar, 0);
    ``released`` marks a hand-back from phase 2, where the standard chain must take the
    setpoints over bumplessly.
    """

    active: BoolArray
    phase: IntArray
    n_bar: FloatArray
    pitch_setpoint: FloatArray
    error: FloatArray
    triggered: BoolArray
    handed_back: BoolArray
    released: BoolArray


class SlamStart:
    """Slam start logic (paper 3.1, Figs. 3-4, eq. 8).

    Trigger: the commanded lever reaches +100 % from a value below 70 % within the window
    (also from astern). Phase 1 while the measured pitch phi < phi_0: the standard chain
    (ramps and combinator) keeps the setpoints, up to zero thrust. On phi >= phi_0, phase 2::

        n_bar(t) = min(n_sp(t0) + a (t - t0), n_max)             rpm setpoint ramp
        e(t)     = max(n(t) + delta_rpm - n_bar(t), 0)           eq. 8, saturated
        phi_sp   = phi(t0) + min(dphi_PID(e), phi_design - phi(t0))

    so the pitch grows only while n_bar - n - delta_rpm < 0 and otherwise freezes. ``t0`` is
    the start of phase 2, ``n_sp(t0)`` the shaft speed setpoint then in force (bumpless for
    the speed loop), ``phi(t0)`` the measured pitch (ours: the paper says "the pitch at that
    moment"). The increment comes from an ``IncrementalPID`` that only adds (ours). Hand-back
    when n_bar = n_max and the pitch setpoint is at the design pitch, or at once when the
    lever leaves +100 %.
    """

    def __init__(self, params: SlamStartParams, shape: tuple[int, ...] = ()) -> None:
        """Create the logic, inactive, of state shape ``shape``."""
        self.params = params
        self._trigger = LeverTrigger(params.trigger, shape)
        self._inc = IncrementalPID(params.pid, shape)
        self._active = np.zeros(shape, dtype=bool)
        self._phase = np.zeros(shape, dtype=np.int64)
        self._n_bar = np.zeros(shape)
        self._base = np.zeros(shape)

    @property
    def active(self) -> BoolArray:
        """Where the logic is in force."""
        return self._active.copy()

    def reset(self, lever_pct: npt.ArrayLike = 0.0) -> None:
        """Inactive, with the lever history starting at ``lever_pct`` (%)."""
        self._trigger.reset(lever_pct)
        self._inc.reset()
        self._active[...] = False
        self._phase[...] = 0

    def resume(self, where: npt.ArrayLike) -> None:
        """Take the logic up again in phase 1 where ``where`` is true (a controller's warm restart).

        Ours: the first cycle enters phase 2 at once if the pitch is at or above phi_0, as at
        any entry. n_bar starts from the shaft speed setpoint in force (the caller restores the
        retained one) and the pitch from the measured one, the paper's "pitch at that moment".
        The first cycle hands back if the lever has left +100 % or the adaptive logics are off.
        """
        on = np.broadcast_to(np.asarray(where, dtype=bool), self._active.shape)
        self._active = self._active | on
        self._phase = np.where(on, 1, self._phase).astype(np.int64)
        self._inc.reset(where=on)

    def step(
        self,
        dt: float,
        lever_pct: npt.ArrayLike,
        n: npt.ArrayLike,
        pitch: npt.ArrayLike,
        n_setpoint: npt.ArrayLike,
        n_max: npt.ArrayLike,
        pitch_design: npt.ArrayLike,
        enabled: npt.ArrayLike = True,
    ) -> SlamStartOutputs:
        """Advance one cycle.

        Args:
            dt: cycle time (s).
            lever_pct: commanded lever (%).
            n: measured shaft speed (rev/s).
            pitch: measured pitch (P/D).
            n_setpoint: shaft speed setpoint in force last cycle (rev/s), n_bar's start value.
            n_max: shaft speed at +100 % (rev/s), n_bar's end value.
            pitch_design: pitch at +100 % (P/D), the cap of the pitch setpoint.
            enabled: adaptive logics enabled (per element).

        Returns:
            The outputs of this cycle.
        """
        prm = self.params
        on = np.asarray(enabled, dtype=bool)
        fired = self._trigger.step(dt, lever_pct) & on
        top = self._trigger.at_stop(lever_pct)
        was, phase = self._active, self._phase
        complete = was & (phase == 2) & (self._n_bar >= n_max) & (self._inc.output >= _f(pitch_design) - self._base)
        exit_ = was & (complete | ~top | ~on)
        active = (was & ~exit_) | fired
        phase = np.where(fired, 1, np.where(active, phase, 0))
        enter = active & (phase == 1) & (_f(pitch) >= prm.zero_thrust_pitch)
        n_bar = np.where(enter, _f(n_setpoint), self._n_bar)
        self._base = np.where(enter, _f(pitch), self._base)
        self._inc.reset(where=enter)
        phase = np.where(enter, 2, phase)
        run = active & (phase == 2)
        n_bar = np.where(run, np.minimum(n_bar + prm.ramp_rate * dt, n_max), n_bar)
        error = np.where(run, np.maximum(_f(n) + prm.delta_speed - n_bar, 0.0), 0.0)
        room = _f(pitch_design) - self._base
        inc = self._inc.step(dt, error, 0.0, room, run)
        released = exit_ & (self._phase == 2)
        self._active, self._phase, self._n_bar = active, phase.astype(np.int64), n_bar
        return SlamStartOutputs(
            active=active.copy(),
            phase=self._phase.copy(),
            n_bar=n_bar.copy(),
            pitch_setpoint=np.where(inc >= room, _f(pitch_design), self._base + inc),  # the cap exactly
            error=error,
            triggered=fired,
            handed_back=exit_,
            released=released,
        )


# ---------------------------------------------------------------------- crash stop


@dataclass(frozen=True)
class CrashStopParams:
    """Crash stop: trigger, phi_0 (P/D), n_th as ``threshold_speed`` (rev/s), pitch PID."""

    trigger: LeverTriggerParams
    zero_thrust_pitch: FloatArray
    threshold_speed: FloatArray
    pid: IncrementalPIDParams


@dataclass(frozen=True)
class CrashStopOutputs:
    """Crash stop outputs this cycle.

    ``pitch_setpoint`` (P/D) is meaningful in phase 1; ``idle`` forces the governor signal to
    0 (phase 1 and n > n_th); ``error`` (rev/s) the saturated PID input min(n - n_th, 0);
    ``released`` marks the cycles where the pitch channel returns to the combinator (phase 1
    left, by phi < phi_0 or by hand-back).
    """

    active: BoolArray
    phase: IntArray
    pitch_setpoint: FloatArray
    idle: BoolArray
    error: FloatArray
    triggered: BoolArray
    handed_back: BoolArray
    released: BoolArray


class CrashStop:
    """Crash stop logic (paper 3.2, Figs. 7-8).

    Trigger: the commanded lever reaches -100 % from a value above +20 % within the window.
    Phase 1, while the measured pitch phi >= phi_0 (ahead)::

        e(t)   = min(n(t) - n_th, 0)
        phi_sp = phi_c(t0) + max(dphi_PID(e), phi_astern - phi_c(t0))
        S      = 0 (idle) if n > n_th, else the usual speed regulation

    The pitch may decrease only while n <= n_th and freezes while n > n_th (ours, PAPER_NOTES
    4: the mirror of slam start, and the paper's Fig. 20 freezing at the start, when the
    shaft still turns fast). ``phi_c(t0)`` is the pitch setpoint in force before the trigger
    (the combinator pitch under the standard logic). On phi < phi_0, phase 2: pitch and rpm
    from the combinator law again. Hand-back when the lever leaves -100 % or, in phase 2,
    once the standard chain has settled at full astern (``settled``).
    """

    def __init__(self, params: CrashStopParams, shape: tuple[int, ...] = ()) -> None:
        """Create the logic, inactive, of state shape ``shape``."""
        self.params = params
        self._trigger = LeverTrigger(params.trigger, shape)
        self._dec = IncrementalPID(params.pid, shape)
        self._active = np.zeros(shape, dtype=bool)
        self._phase = np.zeros(shape, dtype=np.int64)
        self._base = np.zeros(shape)

    @property
    def active(self) -> BoolArray:
        """Where the logic is in force."""
        return self._active.copy()

    def reset(self, lever_pct: npt.ArrayLike = 0.0) -> None:
        """Inactive, with the lever history starting at ``lever_pct`` (%)."""
        self._trigger.reset(lever_pct)
        self._dec.reset()
        self._active[...] = False
        self._phase[...] = 0

    def resume(self, pitch_setpoint: npt.ArrayLike) -> None:
        """Take the logic up again in phase 1 from ``pitch_setpoint`` (P/D) where it is finite (a controller's warm restart).

        Ours: the pitch setpoint in force when the controller stopped becomes phi_c(t0), and
        the PID starts from zero there. The PID is incremental, so the setpoint goes on from
        where it was held (frozen while n > n_th, decreasing while n <= n_th). The first
        cycle moves to phase 2 if the pitch is already astern of phi_0, and hands back if
        the lever is no longer at -100 % or the adaptive logics are off, as a running logic would.
        """
        where = np.isfinite(np.broadcast_to(_f(pitch_setpoint), self._active.shape))
        self._active = self._active | where
        self._phase = np.where(where, 1, self._phase).astype(np.int64)
        self._base = np.where(where, np.nan_to_num(_f(pitch_setpoint)), self._base)
        self._dec.reset(where=where)

    def step(
        self,
        dt: float,
        lever_pct: npt.ArrayLike,
        n: npt.ArrayLike,
        pitch: npt.ArrayLike,
        pitch_setpoint: npt.ArrayLike,
        pitch_astern: npt.ArrayLike,
        settled: npt.ArrayLike,
        enabled: npt.ArrayLike = True,
    ) -> CrashStopOutputs:
        """Advance one cycle.

        Args:
            dt: cycle time (s).
            lever_pct: commanded lever (%).
            n: measured shaft speed (rev/s).
            pitch: measured pitch (P/D).
            pitch_setpoint: pitch setpoint in force last cycle (P/D), phi_c(t0) at the trigger.
            pitch_astern: pitch at -100 % (P/D), the floor of the pitch setpoint.
            settled: the standard chain has reached full astern and is steady (hand-back).
            enabled: adaptive logics enabled (per element).

        Returns:
            The outputs of this cycle.
        """
        prm = self.params
        on = np.asarray(enabled, dtype=bool)
        fired = self._trigger.step(dt, lever_pct) & on
        bottom = self._trigger.at_stop(lever_pct)
        was, phase = self._active, self._phase
        exit_ = was & (((phase == 2) & np.asarray(settled, dtype=bool)) | ~bottom | ~on)
        active = (was & ~exit_) | fired
        phase = np.where(fired, 1, np.where(active, phase, 0))
        self._base = np.where(fired, _f(pitch_setpoint), self._base)
        self._dec.reset(where=fired)
        leave = active & (phase == 1) & (_f(pitch) < prm.zero_thrust_pitch)
        phase = np.where(leave, 2, phase)
        run = active & (phase == 1)
        n_ = _f(n)
        error = np.where(run, np.minimum(n_ - prm.threshold_speed, 0.0), 0.0)
        room = np.minimum(_f(pitch_astern) - self._base, 0.0)
        dec = self._dec.step(dt, error, room, 0.0, run)
        released = (exit_ & (self._phase == 1)) | leave
        self._active, self._phase = active, phase.astype(np.int64)
        return CrashStopOutputs(
            active=active.copy(),
            phase=self._phase.copy(),
            pitch_setpoint=np.where(
                dec <= room, np.minimum(_f(pitch_astern), self._base), self._base + dec
            ),  # the floor exactly
            idle=run & (n_ > prm.threshold_speed),
            error=error,
            triggered=fired,
            handed_back=exit_,
            released=released,
        )
