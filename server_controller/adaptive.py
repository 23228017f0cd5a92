"""The adaptive logics of Altosole & Martelli (2017), section 3: slam start and crash stop.

Both compute the pitch setpoint from the measured shaft speed instead of the combinator,
each with one tuning parameter (delta_rpm, n_th). They are blocks like those of
``server_controller.blocks``: one step function over one shaftline, explicit state. Each has
an ``active`` output and a ``phase`` output, 0 when inactive, else 1 or 2 as ``slam_start_step``
and ``crash_stop_step`` define them; the logic in force per shaftline is coded
``LOGIC_STANDARD`` (0), ``LOGIC_SLAM_START`` (1), ``LOGIC_CRASH_STOP`` (2), named by ``LOGIC_NAMES``.

Readings marked *ours* are decisions where the paper is silent (PAPER_NOTES 3-4).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from runtime.jit import inline_kernel
from runtime.scalar import maximum, minimum
from server_controller.blocks import IncrementalPIDParams, IncrementalPIDState, incremental_pid_step

__all__ = [
    "LOGIC_CRASH_STOP",
    "LOGIC_NAMES",
    "LOGIC_SLAM_START",
    "LOGIC_STANDARD",
    "CrashStopOutputs",
    "CrashStopParams",
    "CrashStopState",
    "LeverTriggerParams",
    "LeverTriggerState",
    "SlamStartOutputs",
    "SlamStartParams",
    "SlamStartState",
    "crash_stop_reset",
    "crash_stop_resume",
    "crash_stop_step",
    "lever_trigger_reset",
    "lever_trigger_step",
    "logic_names",
    "slam_start_reset",
    "slam_start_resume",
    "slam_start_step",
]

LOGIC_STANDARD = 0
LOGIC_SLAM_START = 1
LOGIC_CRASH_STOP = 2
LOGIC_NAMES: tuple[str, str, str] = ("standard", "slam_start", "crash_stop")
"""Names of the logic codes, in code order."""

_LEVER_END_TOLERANCE_PCT = 1e-6
"""A lever within this of +-100 % is at its end stop: absorbs only float round-trips (%)."""

# Slack on the trigger window (s): the elapsed time is a sum of cycle times, whose rounding
# must not turn a lever movement of exactly one window into a miss.
_WINDOW_SLACK_S = 1e-6

_IDLE = IncrementalPIDState(0.0, 0.0, 0.0)  # an incremental PID at its reset


def logic_names(codes: npt.ArrayLike) -> npt.NDArray[np.str_]:
    """Names of an array of logic codes, elementwise."""
    return np.asarray(LOGIC_NAMES)[np.asarray(codes, dtype=np.intp)]


# ------------------------------------------------------------------------- trigger


class LeverTriggerParams(NamedTuple):
    """Lever movement that starts a logic.

    ``direction`` +1: from strictly below ``threshold_pct`` to +100 %; -1: from strictly above
    ``threshold_pct`` to -100 %. ``window_s`` (s): the lever must reach the end stop at most
    this long after its last sample on the far side of the threshold (0: within one cycle).
    """

    direction: float
    threshold_pct: float
    window_s: float


class LeverTriggerState(NamedTuple):
    """The lever last cycle (%) and the time since its last sample beyond the threshold (s; inf: none)."""

    prev: float
    since: float


@inline_kernel
def lever_trigger_reset(lever_pct: float) -> LeverTriggerState:
    """A lever held at ``lever_pct`` (%), with no pending movement."""
    return LeverTriggerState(lever_pct, math.inf)


@inline_kernel
def _lever_at_stop(lever_pct: float, params: LeverTriggerParams) -> bool:
    """Whether the lever (%) is at the trigger's end stop."""
    return params.direction * lever_pct >= 100.0 - _LEVER_END_TOLERANCE_PCT


@inline_kernel
def lever_trigger_step(
    dt: float, state: LeverTriggerState, lever_pct: float, params: LeverTriggerParams
) -> tuple[LeverTriggerState, bool]:
    """Detects "lever moved (suddenly) from beyond a threshold to the end stop" on the commanded lever; whether it fired.

    Fires on the cycle the lever arrives at the end stop (+100 % or -100 %) if its last sample
    on the far side of the threshold (L < threshold for +1, L > threshold for -1, strictly) is
    no older than ``max(window_s, dt)``. Holding the lever at the stop does not fire again.
    """
    d = params.direction
    since = dt if d * state.prev < d * params.threshold_pct else state.since + dt
    arrived = _lever_at_stop(lever_pct, params) and not _lever_at_stop(state.prev, params)
    fired = arrived and since <= maximum(params.window_s, dt) + _WINDOW_SLACK_S
    return LeverTriggerState(lever_pct, since), fired


@inline_kernel
def _in_force(
    dt: float, state: SlamStartState | CrashStopState, lever_pct: float, done: bool, enabled: bool, params: LeverTriggerParams
) -> tuple[LeverTriggerState, bool, bool, bool, float]:
    """A logic's trigger state, whether it fires, hands back, is in force, and its phase (``done``: its phase 2 is over)."""
    trigger, fired = lever_trigger_step(dt, state.trigger, lever_pct, params)
    fired = fired and enabled
    exit_ = state.active and ((state.phase == 2.0 and done) or not _lever_at_stop(lever_pct, params) or not enabled)
    active = (state.active and not exit_) or fired
    return trigger, fired, exit_, active, 1.0 if fired else (state.phase if active else 0.0)


# ---------------------------------------------------------------------- slam start


class SlamStartParams(NamedTuple):
    """Slam start: trigger, phi_0 (P/D), delta_rpm as ``delta_speed`` (rev/s), n_bar slope (rev/s^2), pitch PID."""

    trigger: LeverTriggerParams
    zero_thrust_pitch: float
    delta_speed: float
    ramp_rate: float
    pid: IncrementalPIDParams


class SlamStartState(NamedTuple):
    """Trigger, pitch-increment PID, whether in force, phase (0.0, 1.0, 2.0), n_bar (rev/s), phi(t0) (P/D)."""

    trigger: LeverTriggerState
    inc: IncrementalPIDState
    active: bool
    phase: float
    n_bar: float
    base: float


class SlamStartOutputs(NamedTuple):
    """Slam start outputs this cycle, flags as 0.0/1.0.

    ``n_bar`` (rev/s) and ``pitch_setpoint`` (P/D) are the logic's setpoints, meaningful in
    phase 2; ``error`` (rev/s) the saturated PID input max(n + delta_n - n_bar, 0);
    ``released`` marks a hand-back from phase 2, where the standard chain must take the
    setpoints over bumplessly.
    """

    active: float
    phase: float
    n_bar: float
    pitch_setpoint: float
    error: float
    triggered: float
    handed_back: float
    released: float


@inline_kernel
def slam_start_reset(lever_pct: float) -> SlamStartState:
    """Inactive, with the lever history starting at ``lever_pct`` (%)."""
    return SlamStartState(lever_trigger_reset(lever_pct), _IDLE, False, 0.0, 0.0, 0.0)


@inline_kernel
def slam_start_resume(state: SlamStartState) -> SlamStartState:
    """The logic taken up again in phase 1 (a controller's warm restart).

    Ours: the first cycle enters phase 2 at once if the pitch is at or above phi_0, as at any
    entry. n_bar starts from the shaft speed setpoint in force (the caller restores the
    retained one) and the pitch from the measured one, the paper's "pitch at that moment".
    The first cycle hands back if the lever has left +100 % or the adaptive logics are off.
    """
    return SlamStartState(state.trigger, _IDLE, True, 1.0, state.n_bar, state.base)


@inline_kernel
def slam_start_step(
    dt: float,
    state: SlamStartState,
    lever_pct: float,
    n: float,
    pitch: float,
    n_setpoint: float,
    n_max: float,
    pitch_design: float,
    enabled: bool,
    params: SlamStartParams,
) -> tuple[SlamStartState, SlamStartOutputs]:
    """Slam start logic (paper 3.1, Figs. 3-4, eq. 8), one cycle of ``dt`` (s).

    Trigger: the commanded lever (%) reaches +100 % from a value below 70 % within the window
    (also from astern). Phase 1 while the measured pitch phi < phi_0: the standard chain
    (ramps and combinator) keeps the setpoints, up to zero thrust. On phi >= phi_0, phase 2::

        n_bar(t) = min(n_sp(t0) + a (t - t0), n_max)             rpm setpoint ramp
        e(t)     = max(n(t) + delta_rpm - n_bar(t), 0)           eq. 8, saturated
        phi_sp   = phi(t0) + min(dphi_PID(e), phi_design - phi(t0))

    so the pitch grows only while n_bar - n - delta_rpm < 0 and otherwise freezes. ``t0`` is
    the start of phase 2, ``n_sp(t0)`` the shaft speed setpoint in force last cycle
    (``n_setpoint``, rev/s; bumpless for the speed loop), ``phi(t0)`` the measured pitch (ours:
    the paper says "the pitch at that moment"). ``n`` is the measured shaft speed (rev/s),
    ``n_max`` its value at +100 %, ``pitch_design`` the pitch there (P/D), the cap. The
    increment comes from an incremental PID that only adds (ours). Hand-back when n_bar =
    n_max and the pitch setpoint is at the design pitch, or at once when the lever leaves
    +100 % or ``enabled`` (the adaptive logics' switch) goes off.
    """
    complete = state.n_bar >= n_max and state.inc.u >= pitch_design - state.base
    trigger, fired, exit_, active, phase = _in_force(dt, state, lever_pct, complete, enabled, params.trigger)
    n_bar, base, inc = state.n_bar, state.base, state.inc
    if active and phase == 1.0 and pitch >= params.zero_thrust_pitch:  # phase 2 from t0
        n_bar, base, inc, phase = n_setpoint, pitch, _IDLE, 2.0
    run = active and phase == 2.0
    error = 0.0
    if run:
        n_bar = minimum(n_bar + params.ramp_rate * dt, n_max)
        error = maximum(n + params.delta_speed - n_bar, 0.0)  # eq. 8, saturated
    room = pitch_design - base
    inc, du = incremental_pid_step(dt, inc, error, 0.0, room, run, params.pid)
    pitch_setpoint = pitch_design if du >= room else base + du  # the cap exactly
    released = exit_ and state.phase == 2.0
    out = SlamStartOutputs(
        _flag(active), phase, n_bar, pitch_setpoint, error, _flag(fired), _flag(exit_), _flag(released)
    )
    return SlamStartState(trigger, inc, active, phase, n_bar, base), out


# ---------------------------------------------------------------------- crash stop


class CrashStopParams(NamedTuple):
    """Crash stop: trigger, phi_0 (P/D), n_th as ``threshold_speed`` (rev/s), pitch PID, the idle switch's band (rev/s)."""

    trigger: LeverTriggerParams
    zero_thrust_pitch: float
    threshold_speed: float
    pid: IncrementalPIDParams
    idle_band: float = 0.0  # the idle switch releases only once n < n_th - idle_band (ours)


class CrashStopState(NamedTuple):
    """Trigger, pitch-decrement PID, whether in force, phase (0.0, 1.0, 2.0), phi_c(t0) (P/D), whether the engine idles."""

    trigger: LeverTriggerState
    dec: IncrementalPIDState
    active: bool
    phase: float
    base: float
    idling: bool


class CrashStopOutputs(NamedTuple):
    """Crash stop outputs this cycle, flags as 0.0/1.0.

    ``pitch_setpoint`` (P/D) is meaningful in phase 1; ``idle`` forces the governor signal to
    0 (phase 1 and n > n_th); ``error`` (rev/s) the saturated PID input min(n - n_th, 0);
    ``released`` marks the cycles where the pitch channel returns to the combinator (phase 1
    left, by phi < phi_0 or by hand-back).
    """

    active: float
    phase: float
    pitch_setpoint: float
    idle: float
    error: float
    triggered: float
    handed_back: float
    released: float


@inline_kernel
def crash_stop_reset(lever_pct: float) -> CrashStopState:
    """Inactive, with the lever history starting at ``lever_pct`` (%)."""
    return CrashStopState(lever_trigger_reset(lever_pct), _IDLE, False, 0.0, 0.0, False)


@inline_kernel
def crash_stop_resume(state: CrashStopState, pitch_setpoint: float) -> CrashStopState:
    """The logic taken up again in phase 1 from ``pitch_setpoint`` (P/D), a controller's warm restart.

    Ours: the pitch setpoint in force when the controller stopped becomes phi_c(t0), and the
    PID starts from zero there. The PID is incremental, so the setpoint goes on from where it
    was held (frozen while n > n_th, decreasing while n <= n_th). The first cycle moves to
    phase 2 if the pitch is already astern of phi_0, and hands back if the lever is no longer
    at -100 % or the adaptive logics are off, as a running logic would.
    """
    return CrashStopState(state.trigger, _IDLE, True, 1.0, pitch_setpoint, False)


@inline_kernel
def crash_stop_step(
    dt: float,
    state: CrashStopState,
    lever_pct: float,
    n: float,
    pitch: float,
    pitch_setpoint: float,
    pitch_astern: float,
    settled: bool,
    enabled: bool,
    params: CrashStopParams,
) -> tuple[CrashStopState, CrashStopOutputs]:
    """Crash stop logic (paper 3.2, Figs. 7-8), one cycle of ``dt`` (s).

    Trigger: the commanded lever (%) reaches -100 % from a value above +20 % within the
    window. Phase 1, while the measured pitch phi >= phi_0 (ahead)::

        e(t)   = min(n(t) - n_th, 0)
        phi_sp = phi_c(t0) + max(dphi_PID(e), phi_astern - phi_c(t0))
        S      = 0 (idle) if n > n_th, else the usual speed regulation

    The idle switch has hysteresis (ours): once idling, the engine idles until n < n_th - band
    (``params.idle_band``, rev/s). Without it the switch chatters where the governor's setpoint
    lies above n_th (the astern combinator speed): it drives the shaft over n_th, the idle
    drops it back, some 50 switches in a crash stop. The pitch PID keeps the paper's error.

    The pitch may decrease only while n <= n_th and freezes while n > n_th (ours, PAPER_NOTES
    4: the mirror of slam start, and the paper's Fig. 20 freezing at the start, when the
    shaft still turns fast). ``phi_c(t0)`` is the pitch setpoint in force last cycle
    (``pitch_setpoint``, P/D) at the trigger; ``pitch_astern`` the pitch at -100 %, the floor.
    On phi < phi_0, phase 2: pitch and rpm from the combinator law again, taken over bumplessly
    from the pitch in force (``released``: the caller re-seeds its pitch ramp there, as at a
    hand-back), so the ramp goes on astern from phi_0. No hold at phi_0 (ours): the paper's
    Fig. 20 shows the setpoint pausing there and puts it down to "the transition to a different
    pitch setpoint calculation", which we read as an artefact of its switch, not a function of
    the logic; the bench's transfer has none, and the study's findings say so. Hand-back when the
    lever leaves -100 %, ``enabled`` goes off or, in phase 2, once the standard chain has
    settled at full astern (``settled``).
    """
    trigger, fired, exit_, active, phase = _in_force(dt, state, lever_pct, settled, enabled, params.trigger)
    base, dec = (pitch_setpoint, _IDLE) if fired else (state.base, state.dec)  # phi_c(t0): the setpoint before the trigger
    leave = active and phase == 1.0 and pitch < params.zero_thrust_pitch
    phase = 2.0 if leave else phase
    run = active and phase == 1.0
    error = minimum(n - params.threshold_speed, 0.0) if run else 0.0
    room = minimum(pitch_astern - base, 0.0)
    dec, du = incremental_pid_step(dt, dec, error, room, 0.0, run, params.pid)
    setpoint = minimum(pitch_astern, base) if du <= room else base + du  # the floor exactly
    released = (exit_ and state.phase == 1.0) or leave
    idle = run and (n > params.threshold_speed or (state.idling and n >= params.threshold_speed - params.idle_band))
    out = CrashStopOutputs(
        _flag(active), phase, setpoint, _flag(idle), error, _flag(fired), _flag(exit_), _flag(released)
    )
    return CrashStopState(trigger, dec, active, phase, base, idle), out


@inline_kernel
def _flag(b: bool) -> float:
    """A flag as the 0.0 / 1.0 of the outputs."""
    return 1.0 if b else 0.0
