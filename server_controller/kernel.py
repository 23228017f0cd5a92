"""Compiled kernel of ``server_controller.ship_controller.ShipController.step``: one ship per call.

A scalar mirror of the numpy reference (which stays the readable model and is not changed), for
the offline driver that loops over ships itself: both shaftlines of one ship, each a
``ShaftlineController`` cycle (ramps, combinator, governor PIDs with min-select, pitch
reduction, pitch servo, slam start, crash stop, bumpless hand-back), composed from the block
kernels of ``server_controller._kernel_blocks``. Same operations in the same order as the
reference, so the results agree to the last bit but for libm ulps in exp (derivative filters).

The reference's sides are independent elementwise arrays (its two aggregate ``np.any`` tests only
skip work that would change nothing), so the kernel runs the sides one after the other.

Parameters: ``pack_params(ShaftlineParams)`` gives one record per ship, dtype ``params_dtype(params)``,
with the ``ShaftlineParams`` field names; the blocks' parameters are the block module's records,
the adaptive logics' are ``slam_start_dtype()`` / ``crash_stop_dtype()`` (each with a nested
``trigger`` and ``pid`` record). ``feedforward`` and ``adaptive`` are bool fields.

State row of one ship (``CTRL_STATE_SIZE`` float64), one block per reference attribute of the
``ShaftlineController``; a block's per-side slots lie side-major (port's, then starboard's), so
side i of a block of size s starts at ``S_<BLOCK> + i * s``::

    S_RAMP_N      _ramp_n       Ramp, RAMP_STATE_SIZE per side (rpm-channel lever, %)
    S_RAMP_PHI    _ramp_phi     Ramp (pitch-channel lever, %)
    S_COMB        _comb         Combinator, COMBINATOR_STATE_SIZE per side (mode, o_n, o_phi)
    S_MIN_SELECT  _min_select   MinSelect, its PIDs S1, S2, S3 (MIN_SELECT_STATE_SIZE per side)
    S_REDUCTION   _reduction    PitchReduction (PITCH_REDUCTION_STATE_SIZE per side)
    S_SLAM        _slam         SlamStart, SLAM_STATE_SIZE per side (SLAM_* offsets)
    S_CRASH       _crash        CrashStop, CRASH_STATE_SIZE per side (CRASH_* offsets)
    S_N_SP        _n_sp         n_sp in force last cycle (rev/s), 2 slots [port, stbd]
    S_PHI_REF     _phi_ref      phi_ref in force last cycle (P/D), 2 slots [port, stbd]

Adaptive logic state (offsets relative to the logic's start ``k``; flags 0.0/1.0, phases 0.0/1.0/2.0)::

    TRIGGER_PREV, TRIGGER_SINCE                       LeverTrigger _prev (%), _since (s; inf: none)
    SLAM_TRIGGER, SLAM_INC, SLAM_ACTIVE, SLAM_PHASE, SLAM_N_BAR, SLAM_BASE
    CRASH_TRIGGER, CRASH_DEC, CRASH_ACTIVE, CRASH_PHASE, CRASH_BASE

Measurements ``meas`` (10 float64, the layout of ``client_plant.kernel``): ``M_SHAFT_SPEED`` n
(rev/s), ``M_PITCH`` phi (P/D), ``M_ENGINE_TORQUE`` QE (N m), ``M_SHAFT_TORQUE`` QS (N m),
``M_ENGINE_SPEED`` (rev/s, read by nobody), 2 slots each [port, stbd].

Output row (``OUT_SIZE`` float64): every ``ShaftlineOutputs`` field in declared order, 2 slots each
(``O_ENGINE_SIGNAL`` ... ``O_CRASH_STOP_ERROR``); ``selected``, ``logic``, ``logic_phase`` as
0.0/1.0/2.0 and ``idle_forced`` 0.0/1.0, restored to int64 / bool by ``unpack_outputs``.

Kernels (``@njit``; flags in may be bool or 0.0/1.0, flags out are 0.0/1.0 floats)::

    controller_step(dt, lever_pct, mode, meas, x, p, out) -> None      ShipController.step, one ship
    controller_steps(dt, lever_pct, mode, meas, x, p, out) -> None     the same over (T, B), serially
    lever_trigger_at_stop(p, lever_pct) -> bool                        LeverTrigger.at_stop
    lever_trigger_step(dt, st, k, p, lever_pct) -> fired               LeverTrigger.step
    slam_start_step(dt, st, k, p, lever_pct, n, pitch, n_setpoint, n_max, pitch_design, enabled)
        -> (active, phase, n_bar, pitch_setpoint, error, triggered, handed_back, released)
    crash_stop_step(dt, st, k, p, lever_pct, n, pitch, pitch_setpoint, pitch_astern, settled, enabled)
        -> (active, phase, pitch_setpoint, idle, error, triggered, handed_back, released)
    speed_feedforward(p, n_setpoint) -> S_ff                           ShaftlineParams.speed_feedforward

Python helpers: ``params_dtype``, ``pack_params``, ``pack_state``, ``unpack_state``,
``unpack_outputs``, and for the logics alone ``lever_trigger_dtype``, ``slam_start_dtype``,
``crash_stop_dtype``, ``pack_lever_trigger``, ``pack_slam_start``, ``pack_crash_stop``,
``pack_lever_trigger_state`` / ``unpack_lever_trigger_state``, ``pack_slam_start_state`` /
``unpack_slam_start_state``, ``pack_crash_stop_state`` / ``unpack_crash_stop_state``.
"""

from __future__ import annotations

from dataclasses import fields

import numba
import numpy as np
import numpy.typing as npt

from server_controller import _kernel_blocks as kb
from server_controller.adaptive import (
    _WINDOW_SLACK_S,
    LEVER_END_TOLERANCE_PCT,
    LOGIC_CRASH_STOP,
    LOGIC_SLAM_START,
    LOGIC_STANDARD,
    CrashStop,
    CrashStopParams,
    LeverTrigger,
    LeverTriggerParams,
    SlamStart,
    SlamStartParams,
)
from server_controller.shaftline import ShaftlineOutputs, ShaftlineParams
from server_controller.ship_controller import N_SIDES, ShipController

__all__ = [
    "CRASH_ACTIVE",
    "KERNEL_MODULES",
    "CRASH_BASE",
    "CRASH_DEC",
    "CRASH_PHASE",
    "CRASH_STATE_SIZE",
    "CRASH_TRIGGER",
    "CTRL_STATE_SIZE",
    "MEAS_SIZE",
    "M_ENGINE_SPEED",
    "M_ENGINE_TORQUE",
    "M_PITCH",
    "M_SHAFT_SPEED",
    "M_SHAFT_TORQUE",
    "OUTPUT_FIELDS",
    "OUT_SIZE",
    "O_COMBINATOR_PITCH",
    "O_COMBINATOR_SHAFT_SPEED",
    "O_CRASH_STOP_ERROR",
    "O_ENGINE_SIGNAL",
    "O_IDLE_FORCED",
    "O_LEVER_PITCH_RAMPED",
    "O_LEVER_SPEED_RAMPED",
    "O_LOGIC",
    "O_LOGIC_PHASE",
    "O_PITCH_COMMAND",
    "O_PITCH_REDUCTION",
    "O_PITCH_REFERENCE",
    "O_PITCH_SETPOINT",
    "O_S1",
    "O_S2",
    "O_S3",
    "O_SELECTED",
    "O_SHAFT_SPEED_SETPOINT",
    "O_SLAM_START_ERROR",
    "SLAM_ACTIVE",
    "SLAM_BASE",
    "SLAM_INC",
    "SLAM_N_BAR",
    "SLAM_PHASE",
    "SLAM_STATE_SIZE",
    "SLAM_TRIGGER",
    "S_COMB",
    "S_CRASH",
    "S_MIN_SELECT",
    "S_N_SP",
    "S_PHI_REF",
    "S_RAMP_N",
    "S_RAMP_PHI",
    "S_REDUCTION",
    "S_SLAM",
    "TRIGGER_PREV",
    "TRIGGER_SINCE",
    "TRIGGER_STATE_SIZE",
    "controller_step",
    "controller_step_of",
    "controller_steps",
    "crash_stop_dtype",
    "crash_stop_step",
    "lever_trigger_at_stop",
    "lever_trigger_dtype",
    "lever_trigger_step",
    "output_field",
    "pack_crash_stop",
    "pack_crash_stop_state",
    "pack_lever_trigger",
    "pack_lever_trigger_state",
    "pack_params",
    "pack_slam_start",
    "pack_slam_start_state",
    "pack_state",
    "params_dtype",
    "slam_start_dtype",
    "slam_start_step",
    "speed_feedforward",
    "unpack_crash_stop_state",
    "unpack_lever_trigger_state",
    "unpack_outputs",
    "unpack_slam_start_state",
    "unpack_state",
]

FloatArray = npt.NDArray[np.float64]

# ------------------------------------------------------------------------ layouts

M_SHAFT_SPEED = 0  # n (rev/s at the propeller), 2 sides
M_PITCH = 2  # phi (P/D at 0.7R), 2 sides
M_ENGINE_TORQUE = 4  # QE (N m at the engine), 2 sides
M_SHAFT_TORQUE = 6  # QS (N m on the propeller shaft), 2 sides
M_ENGINE_SPEED = 8  # (rev/s at the engine), 2 sides; monitoring only, no law reads it
MEAS_SIZE = 10

TRIGGER_PREV = 0  # _prev, the lever last cycle (%)
TRIGGER_SINCE = 1  # _since, time since the last sample beyond the threshold (s), inf: none
TRIGGER_STATE_SIZE = 2

SLAM_TRIGGER = 0  # _trigger (TRIGGER_* slots)
SLAM_INC = SLAM_TRIGGER + TRIGGER_STATE_SIZE  # _inc, the pitch-increment IncrementalPID
SLAM_ACTIVE = SLAM_INC + kb.INCREMENTAL_PID_STATE_SIZE  # _active, 0.0 / 1.0
SLAM_PHASE = SLAM_ACTIVE + 1  # _phase, 0.0 / 1.0 / 2.0
SLAM_N_BAR = SLAM_PHASE + 1  # _n_bar, the rpm setpoint ramp (rev/s)
SLAM_BASE = SLAM_N_BAR + 1  # _base, phi(t0) (P/D)
SLAM_STATE_SIZE = SLAM_BASE + 1

CRASH_TRIGGER = 0  # _trigger (TRIGGER_* slots)
CRASH_DEC = CRASH_TRIGGER + TRIGGER_STATE_SIZE  # _dec, the pitch-decrement IncrementalPID
CRASH_ACTIVE = CRASH_DEC + kb.INCREMENTAL_PID_STATE_SIZE  # _active, 0.0 / 1.0
CRASH_PHASE = CRASH_ACTIVE + 1  # _phase, 0.0 / 1.0 / 2.0
CRASH_BASE = CRASH_PHASE + 1  # _base, phi_c(t0) (P/D)
CRASH_STATE_SIZE = CRASH_BASE + 1

S_RAMP_N = 0  # _ramp_n (lever %), 2 sides
S_RAMP_PHI = S_RAMP_N + N_SIDES * kb.RAMP_STATE_SIZE  # _ramp_phi (lever %), 2 sides
S_COMB = S_RAMP_PHI + N_SIDES * kb.RAMP_STATE_SIZE  # _comb (mode, o_n rev/s, o_phi P/D), 2 sides
S_MIN_SELECT = S_COMB + N_SIDES * kb.COMBINATOR_STATE_SIZE  # _min_select's PIDs S1, S2, S3, 2 sides
S_REDUCTION = S_MIN_SELECT + N_SIDES * kb.MIN_SELECT_STATE_SIZE  # _reduction's PID (P/D), 2 sides
S_SLAM = S_REDUCTION + N_SIDES * kb.PITCH_REDUCTION_STATE_SIZE  # _slam, 2 sides
S_CRASH = S_SLAM + N_SIDES * SLAM_STATE_SIZE  # _crash, 2 sides
S_N_SP = S_CRASH + N_SIDES * CRASH_STATE_SIZE  # _n_sp (rev/s), 2 sides
S_PHI_REF = S_N_SP + N_SIDES  # _phi_ref (P/D), 2 sides
CTRL_STATE_SIZE = S_PHI_REF + N_SIDES

KERNEL_MODULES = ("server_controller._kernel_blocks", "server_controller.kernel")
"""The modules of the controller's numba-cached code, callee first (``runtime.kernel_cache``)."""

OUTPUT_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(ShaftlineOutputs))
"""The ``ShaftlineOutputs`` fields in declared order, i.e. in output-row order (2 slots each)."""

O_ENGINE_SIGNAL = 0  # S in [0, 1]
O_PITCH_COMMAND = 2  # u_pitch in [-1, 1]
O_SHAFT_SPEED_SETPOINT = 4  # n_sp (rev/s)
O_PITCH_SETPOINT = 6  # phi_sp (P/D)
O_PITCH_REFERENCE = 8  # phi_ref (P/D)
O_COMBINATOR_SHAFT_SPEED = 10  # n_c (rev/s)
O_COMBINATOR_PITCH = 12  # phi_c (P/D)
O_PITCH_REDUCTION = 14  # phi_r (P/D)
O_LEVER_SPEED_RAMPED = 16  # L_n (%)
O_LEVER_PITCH_RAMPED = 18  # L_phi (%)
O_S1 = 20  # S1 candidate (-)
O_S2 = 22  # S2 candidate (-)
O_S3 = 24  # S3 candidate (-)
O_SELECTED = 26  # index of the smallest candidate, 0.0 / 1.0 / 2.0
O_IDLE_FORCED = 28  # crash-stop idle, 0.0 / 1.0
O_LOGIC = 30  # 0.0 standard, 1.0 slam start, 2.0 crash stop
O_LOGIC_PHASE = 32  # phase of the logic in force, 0.0 / 1.0 / 2.0
O_SLAM_START_ERROR = 34  # saturated slam-start PID input (rev/s)
O_CRASH_STOP_ERROR = 36  # saturated crash-stop PID input (rev/s)
OUT_SIZE = 2 * len(OUTPUT_FIELDS)

_INT_OUTPUTS = ("selected", "logic", "logic_phase")
_BOOL_OUTPUTS = ("idle_forced",)
_OUTPUT_INDEX = {name: j for j, name in enumerate(OUTPUT_FIELDS)}


def _check_output_offsets() -> None:
    """The O_* constants must follow ``ShaftlineOutputs``' declared order (a reordering there must fail here)."""
    for j, name in enumerate(OUTPUT_FIELDS):
        if globals()[f"O_{name.upper()}"] != 2 * j:
            raise RuntimeError(f"output offset of {name} does not follow ShaftlineOutputs")


_check_output_offsets()

# ------------------------------------------------------------------- scalar helpers


# np.minimum / np.maximum / np.clip semantics (NaN propagates): the block module's helpers.
_minimum, _maximum, _clip = kb._minimum, kb._maximum, kb._clip


@numba.njit(cache=True, error_model="numpy")
def _flag(b: bool) -> float:
    """A flag as the 0.0 / 1.0 float of the state and output rows."""
    return 1.0 if b else 0.0


# -------------------------------------------------------------------- lever trigger


@numba.njit(cache=True, error_model="numpy")
def lever_trigger_at_stop(p, lever_pct: float) -> bool:
    """Kernel of ``adaptive.LeverTrigger.at_stop``: whether the lever (%) is at the trigger's end stop."""
    return p.direction * lever_pct >= 100.0 - LEVER_END_TOLERANCE_PCT


@numba.njit(cache=True, error_model="numpy")
def lever_trigger_step(dt: float, st, k: int, p, lever_pct: float) -> bool:
    """Kernel of ``adaptive.LeverTrigger.step``: advance by dt (s) with the lever (%); whether it fired."""
    d = p.direction
    prev = st[k + TRIGGER_PREV]
    prev_far = d * prev < d * p.threshold_pct
    since = dt if prev_far else st[k + TRIGGER_SINCE] + dt
    arrived = lever_trigger_at_stop(p, lever_pct) and not lever_trigger_at_stop(p, prev)
    fired = arrived and since <= _maximum(p.window_s, dt) + _WINDOW_SLACK_S
    st[k + TRIGGER_PREV] = lever_pct
    st[k + TRIGGER_SINCE] = since
    return fired


# ----------------------------------------------------------------------- slam start


@numba.njit(cache=True, error_model="numpy")
def slam_start_step(
    dt: float,
    st,
    k: int,
    p,
    lever_pct: float,
    n: float,
    pitch: float,
    n_setpoint: float,
    n_max: float,
    pitch_design: float,
    enabled,
) -> tuple[float, float, float, float, float, float, float, float]:
    """Kernel of ``adaptive.SlamStart.step``: one cycle of one side; ``SlamStartOutputs`` as floats."""
    on = enabled != 0
    fired = lever_trigger_step(dt, st, k + SLAM_TRIGGER, p.trigger, lever_pct) and on
    top = lever_trigger_at_stop(p.trigger, lever_pct)
    ki = k + SLAM_INC
    was = st[k + SLAM_ACTIVE] != 0.0
    phase_was = st[k + SLAM_PHASE]
    complete = (
        was
        and phase_was == 2.0
        and st[k + SLAM_N_BAR] >= n_max
        and kb.incremental_pid_output(st, ki) >= pitch_design - st[k + SLAM_BASE]
    )
    exit_ = was and (complete or not top or not on)
    active = (was and not exit_) or fired
    phase = 1.0 if fired else (phase_was if active else 0.0)
    n_bar = st[k + SLAM_N_BAR]
    if active and phase == 1.0 and pitch >= p.zero_thrust_pitch:  # phase 2 from t0: n_bar at n_sp, phi(t0)
        n_bar = n_setpoint
        st[k + SLAM_BASE] = pitch
        kb.incremental_pid_reset(st, ki, True)
        phase = 2.0
    run = active and phase == 2.0
    error = 0.0
    if run:
        n_bar = _minimum(n_bar + p.ramp_rate * dt, n_max)
        error = _maximum(n + p.delta_speed - n_bar, 0.0)  # eq. 8, saturated
    base = st[k + SLAM_BASE]
    room = pitch_design - base
    inc = kb.incremental_pid_step(dt, st, ki, p.pid, error, 0.0, room, run)
    released = exit_ and phase_was == 2.0
    st[k + SLAM_ACTIVE] = _flag(active)
    st[k + SLAM_PHASE] = phase
    st[k + SLAM_N_BAR] = n_bar
    pitch_setpoint = pitch_design if inc >= room else base + inc  # the cap exactly
    return _flag(active), phase, n_bar, pitch_setpoint, error, _flag(fired), _flag(exit_), _flag(released)


# ----------------------------------------------------------------------- crash stop


@numba.njit(cache=True, error_model="numpy")
def crash_stop_step(
    dt: float,
    st,
    k: int,
    p,
    lever_pct: float,
    n: float,
    pitch: float,
    pitch_setpoint: float,
    pitch_astern: float,
    settled,
    enabled,
) -> tuple[float, float, float, float, float, float, float, float]:
    """Kernel of ``adaptive.CrashStop.step``: one cycle of one side; ``CrashStopOutputs`` as floats."""
    on = enabled != 0
    fired = lever_trigger_step(dt, st, k + CRASH_TRIGGER, p.trigger, lever_pct) and on
    bottom = lever_trigger_at_stop(p.trigger, lever_pct)
    kd = k + CRASH_DEC
    was = st[k + CRASH_ACTIVE] != 0.0
    phase_was = st[k + CRASH_PHASE]
    exit_ = was and ((phase_was == 2.0 and settled != 0) or not bottom or not on)
    active = (was and not exit_) or fired
    phase = 1.0 if fired else (phase_was if active else 0.0)
    if fired:  # phi_c(t0): the pitch setpoint in force before the trigger
        st[k + CRASH_BASE] = pitch_setpoint
        kb.incremental_pid_reset(st, kd, True)
    leave = active and phase == 1.0 and pitch < p.zero_thrust_pitch
    if leave:
        phase = 2.0
    run = active and phase == 1.0
    error = _minimum(n - p.threshold_speed, 0.0) if run else 0.0
    base = st[k + CRASH_BASE]
    room = _minimum(pitch_astern - base, 0.0)
    dec = kb.incremental_pid_step(dt, st, kd, p.pid, error, room, 0.0, run)
    released = (exit_ and phase_was == 1.0) or leave
    st[k + CRASH_ACTIVE] = _flag(active)
    st[k + CRASH_PHASE] = phase
    setpoint = _minimum(pitch_astern, base) if dec <= room else base + dec  # the floor exactly
    idle = run and n > p.threshold_speed
    return _flag(active), phase, setpoint, _flag(idle), error, _flag(fired), _flag(exit_), _flag(released)


# ---------------------------------------------------------------------- controller


@numba.njit(cache=True, error_model="numpy")
def speed_feedforward(p, n_setpoint: float) -> float:
    """Kernel of ``ShaftlineParams.speed_feedforward``: S_ff = (n_sp i_gear - n_idle) / (n_rated - n_idle), or 0."""
    if not p.feedforward:
        return 0.0
    return (n_setpoint * p.gear_ratio - p.engine_idle_speed) / (p.engine_rated_speed - p.engine_idle_speed)


@numba.njit(cache=True, error_model="numpy")
def _hand_back(x, i: int, p, mode: float, lever: float, speed: bool, pitch: bool) -> None:
    """Kernel of ``ShaftlineController._hand_back`` for side i: ramps re-seeded, offsets absorb the rest."""
    if not pitch:
        return
    kn = S_RAMP_N + i * kb.RAMP_STATE_SIZE
    kp = S_RAMP_PHI + i * kb.RAMP_STATE_SIZE
    seed = kb.combinator_lever_for_pitch(p.combinator, x[S_PHI_REF + i], mode, lever)
    kb.ramp_seed(x, kp, seed, True)
    kb.ramp_seed(x, kn, seed, speed)
    kb.combinator_align(
        x,
        S_COMB + i * kb.COMBINATOR_STATE_SIZE,
        p.combinator,
        mode,
        kb.ramp_output(x, kn),
        kb.ramp_output(x, kp),
        x[S_N_SP + i],
        x[S_PHI_REF + i],
        speed,
        pitch,
    )


@numba.njit(cache=True, error_model="numpy")
def _side_step(dt: float, lever: float, mode: float, meas, x, p, out, i: int) -> None:
    """Kernel of ``ShaftlineController.step`` for side i of one ship (lever already clipped)."""
    n, phi = meas[M_SHAFT_SPEED + i], meas[M_PITCH + i]
    qe, qs = meas[M_ENGINE_TORQUE + i], meas[M_SHAFT_TORQUE + i]
    comb = p.combinator
    n_max = kb.combinator_end_shaft_speed(comb, mode, 100.0)
    phi_design = kb.combinator_end_pitch(comb, mode, 100.0)
    phi_astern = kb.combinator_end_pitch(comb, mode, -100.0)
    kn = S_RAMP_N + i * kb.RAMP_STATE_SIZE
    kp = S_RAMP_PHI + i * kb.RAMP_STATE_SIZE
    kc = S_COMB + i * kb.COMBINATOR_STATE_SIZE

    ss_active, ss_phase, ss_n_bar, ss_pitch, ss_error, _, _, ss_released = slam_start_step(
        dt, x, S_SLAM + i * SLAM_STATE_SIZE, p.slam_start, lever, n, phi, x[S_N_SP + i], n_max, phi_design, p.adaptive
    )
    o_n, o_phi = kb.combinator_offsets(x, kc)
    settled = kb.ramp_output(x, kn) == lever and kb.ramp_output(x, kp) == lever and o_n == 0.0 and o_phi == 0.0
    cs_active, cs_phase, cs_pitch, cs_idle, cs_error, _, _, cs_released = crash_stop_step(
        dt, x, S_CRASH + i * CRASH_STATE_SIZE, p.crash_stop, lever, n, phi, x[S_PHI_REF + i], phi_astern, settled,
        p.adaptive,
    )
    ss_back = ss_released != 0.0
    _hand_back(x, i, p, mode, lever, ss_back, ss_back or cs_released != 0.0)

    lever_n = kb.ramp_step(dt, x, kn, p.ramp_speed, lever)
    lever_phi = kb.ramp_step(dt, x, kp, p.ramp_pitch, lever)
    n_c, phi_c = kb.combinator_step(dt, x, kc, comb, lever_n, lever_phi, mode)
    ss_on = ss_active != 0.0 and ss_phase == 2.0
    cs_on = cs_active != 0.0 and cs_phase == 1.0
    n_sp = ss_n_bar if ss_on else n_c
    phi_ref = ss_pitch if ss_on else (cs_pitch if cs_on else phi_c)

    phi_r = kb.pitch_reduction_step(dt, x, S_REDUCTION + i * kb.PITCH_REDUCTION_STATE_SIZE, p.pitch_reduction, qs)[4]
    phi_sp = phi_ref - phi_r
    ff = speed_feedforward(p, n_sp)
    s, s1, s2, s3, selected, forced = kb.min_select_step(
        dt, x, S_MIN_SELECT + i * kb.MIN_SELECT_STATE_SIZE,
        p.speed_pid, p.engine_torque_pid, p.shaft_torque_pid, 0.0, 1.0,
        n_sp, p.engine_torque_limit, p.shaft_torque_limit,
        n, qe, qs,
        ff, 0.0, 0.0,
        cs_idle, 0.0,
    )  # fmt: skip
    u_pitch = kb.pitch_servo_step(dt, x, 0, p.pitch_servo, phi_sp, phi)
    x[S_N_SP + i] = n_sp
    x[S_PHI_REF + i] = phi_ref

    out[O_ENGINE_SIGNAL + i] = s
    out[O_PITCH_COMMAND + i] = u_pitch
    out[O_SHAFT_SPEED_SETPOINT + i] = n_sp
    out[O_PITCH_SETPOINT + i] = phi_sp
    out[O_PITCH_REFERENCE + i] = phi_ref
    out[O_COMBINATOR_SHAFT_SPEED + i] = n_c
    out[O_COMBINATOR_PITCH + i] = phi_c
    out[O_PITCH_REDUCTION + i] = phi_r
    out[O_LEVER_SPEED_RAMPED + i] = lever_n
    out[O_LEVER_PITCH_RAMPED + i] = lever_phi
    out[O_S1 + i] = s1
    out[O_S2 + i] = s2
    out[O_S3 + i] = s3
    out[O_SELECTED + i] = selected
    out[O_IDLE_FORCED + i] = forced
    if cs_active != 0.0:
        out[O_LOGIC + i] = LOGIC_CRASH_STOP
        out[O_LOGIC_PHASE + i] = cs_phase
    elif ss_active != 0.0:
        out[O_LOGIC + i] = LOGIC_SLAM_START
        out[O_LOGIC_PHASE + i] = ss_phase
    else:
        out[O_LOGIC + i] = LOGIC_STANDARD
        out[O_LOGIC_PHASE + i] = 0.0
    out[O_SLAM_START_ERROR + i] = ss_error
    out[O_CRASH_STOP_ERROR + i] = cs_error


@numba.njit(cache=True, error_model="numpy")
def controller_step(dt: float, lever_pct: float, mode: float, meas, x, p, out) -> None:
    """Kernel of ``ShipController.step``: one cycle of one ship; advances x in place, writes out."""
    lever = _clip(lever_pct, -100.0, 100.0)
    for i in range(N_SIDES):
        _side_step(dt, lever, mode, meas, x, p, out, i)


@numba.njit(cache=True, error_model="numpy")
def controller_step_of(dt: float, lever_pct: float, mode: float, meas, x, records, ship: int, out) -> None:
    """``controller_step`` with the parameters of ``records[ship]``, for a caller in Python.

    numba takes an array by reference but copies a record passed on its own at every call.
    """
    controller_step(dt, lever_pct, mode, meas, x, records[ship], out)


@numba.njit(cache=True, error_model="numpy")
def controller_steps(dt: float, lever_pct, mode, meas, x, p, out) -> None:
    """``controller_step`` over T cycles of B ships, serially: lever, mode (T, B), meas (T, B, 10), out (T, B, NO)."""
    for t in range(lever_pct.shape[0]):
        for b in range(x.shape[0]):
            controller_step(dt, lever_pct[t, b], mode[t, b], meas[t, b], x[b], p[b], out[t, b])


# ------------------------------------------------------------------ parameter records


def _ship_values(a: npt.ArrayLike, batch: int, name: str) -> np.ndarray:
    """One value per ship, (B,), from a (B, 1), (B,), (B, 2) with equal sides, or scalar parameter."""
    v = np.asarray(a)
    if v.ndim == 0:
        return np.broadcast_to(v, (batch,))
    if v.ndim == 2:
        if np.any(v[:, 1:] != v[:, :1]):
            raise ValueError(f"{name} differs between the sides of a ship; the kernel takes one value per ship")
        v = v[:, 0]
    if v.shape != (batch,):
        raise ValueError(f"{name} has shape {np.shape(a)}, expected one value per ship of {batch}")
    return v


def _batch_of(*arrays: npt.ArrayLike) -> int:
    """The batch size: the leading dimension of the first non-scalar array, 1 if all are scalars."""
    for a in arrays:
        if np.ndim(a) > 0:
            return int(np.shape(a)[0])
    return 1


def lever_trigger_dtype() -> np.dtype:
    """Record dtype of one ship's ``adaptive.LeverTriggerParams``."""
    return np.dtype([(f.name, np.float64) for f in fields(LeverTriggerParams)])


def slam_start_dtype() -> np.dtype:
    """Record dtype of one ship's ``adaptive.SlamStartParams`` (nested ``trigger`` and ``pid`` records)."""
    return np.dtype(
        [
            ("trigger", lever_trigger_dtype()),
            ("zero_thrust_pitch", np.float64),
            ("delta_speed", np.float64),
            ("ramp_rate", np.float64),
            ("pid", kb.incremental_pid_dtype()),
        ]
    )


def crash_stop_dtype() -> np.dtype:
    """Record dtype of one ship's ``adaptive.CrashStopParams`` (nested ``trigger`` and ``pid`` records)."""
    return np.dtype(
        [
            ("trigger", lever_trigger_dtype()),
            ("zero_thrust_pitch", np.float64),
            ("threshold_speed", np.float64),
            ("pid", kb.incremental_pid_dtype()),
        ]
    )


def pack_lever_trigger(p: LeverTriggerParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``lever_trigger_dtype()`` from ``LeverTriggerParams``."""
    b = _batch_of(*(getattr(p, f.name) for f in fields(p))) if batch is None else batch
    rec = np.zeros(b, dtype=lever_trigger_dtype())
    for f in fields(p):
        rec[f.name] = _ship_values(getattr(p, f.name), b, f"trigger.{f.name}")
    return rec


def pack_slam_start(p: SlamStartParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``slam_start_dtype()`` from ``SlamStartParams``."""
    b = _batch_of(p.zero_thrust_pitch, p.delta_speed, p.ramp_rate, p.trigger.direction) if batch is None else batch
    rec = np.zeros(b, dtype=slam_start_dtype())
    rec["trigger"] = pack_lever_trigger(p.trigger, b)
    rec["pid"] = kb.pack_incremental_pid(p.pid, b)
    for name in ("zero_thrust_pitch", "delta_speed", "ramp_rate"):
        rec[name] = _ship_values(getattr(p, name), b, f"slam_start.{name}")
    return rec


def pack_crash_stop(p: CrashStopParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``crash_stop_dtype()`` from ``CrashStopParams``."""
    b = _batch_of(p.zero_thrust_pitch, p.threshold_speed, p.trigger.direction) if batch is None else batch
    rec = np.zeros(b, dtype=crash_stop_dtype())
    rec["trigger"] = pack_lever_trigger(p.trigger, b)
    rec["pid"] = kb.pack_incremental_pid(p.pid, b)
    for name in ("zero_thrust_pitch", "threshold_speed"):
        rec[name] = _ship_values(getattr(p, name), b, f"crash_stop.{name}")
    return rec


# The blocks' records, by ShaftlineParams field: (dtype of these params, pack function).
_BLOCK_RECORDS = {
    "combinator": (lambda p: kb.combinator_dtype(), kb.pack_combinator),
    "speed_pid": (lambda p: kb.pid_dtype(), kb.pack_pid),
    "engine_torque_pid": (lambda p: kb.pid_dtype(), kb.pack_pid),
    "shaft_torque_pid": (lambda p: kb.pid_dtype(), kb.pack_pid),
    "pitch_reduction": (lambda p: kb.pitch_reduction_dtype(), kb.pack_pitch_reduction),
    "pitch_servo": (lambda p: kb.pitch_servo_dtype(), kb.pack_pitch_servo),
    "slam_start": (lambda p: slam_start_dtype(), pack_slam_start),
    "crash_stop": (lambda p: crash_stop_dtype(), pack_crash_stop),
    "ramp_speed": (lambda p: kb.ramp_dtype(p.edges.size - 1), kb.pack_ramp),
    "ramp_pitch": (lambda p: kb.ramp_dtype(p.edges.size - 1), kb.pack_ramp),
}
_FLOAT_FIELDS = ("engine_torque_limit", "shaft_torque_limit", "gear_ratio", "engine_idle_speed", "engine_rated_speed")
_BOOL_FIELDS = ("feedforward", "adaptive")


def params_dtype(p: ShaftlineParams) -> np.dtype:
    """Record dtype of one ship's ``ShaftlineParams`` (the ramps' sub-array sizes come from ``p``)."""
    spec: list[tuple[str, np.dtype | type]] = []
    for f in fields(ShaftlineParams):
        if f.name in _BLOCK_RECORDS:
            spec.append((f.name, _BLOCK_RECORDS[f.name][0](getattr(p, f.name))))
        elif f.name in _BOOL_FIELDS:
            spec.append((f.name, np.bool_))
        else:
            spec.append((f.name, np.float64))
    return np.dtype(spec)


def pack_params(p: ShaftlineParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``params_dtype(p)`` from ``ShaftlineParams`` (``from_configs``: B = its batch)."""
    b = _batch_of(*(getattr(p, name) for name in _FLOAT_FIELDS + _BOOL_FIELDS)) if batch is None else batch
    rec = np.zeros(b, dtype=params_dtype(p))
    for name, (_, pack) in _BLOCK_RECORDS.items():
        rec[name] = pack(getattr(p, name), b)
    for name in _FLOAT_FIELDS + _BOOL_FIELDS:
        rec[name] = _ship_values(getattr(p, name), b, name)
    rec["cycle_time"] = p.cycle_time
    return rec


# ------------------------------------------------------------------ state pack/unpack


def pack_lever_trigger_state(trig: LeverTrigger) -> FloatArray:
    """State S + (TRIGGER_STATE_SIZE,) of a reference ``LeverTrigger`` of state shape S."""
    return np.stack([trig._prev, trig._since], axis=-1).astype(np.float64)


def unpack_lever_trigger_state(x: npt.ArrayLike, trig: LeverTrigger) -> None:
    """Write S + (TRIGGER_STATE_SIZE,) slots back into a reference ``LeverTrigger``."""
    a = np.asarray(x, dtype=np.float64)
    trig._prev = a[..., TRIGGER_PREV].copy()
    trig._since = a[..., TRIGGER_SINCE].copy()


def pack_slam_start_state(ss: SlamStart) -> FloatArray:
    """State S + (SLAM_STATE_SIZE,) of a reference ``SlamStart`` of state shape S."""
    x = np.empty(ss._active.shape + (SLAM_STATE_SIZE,))
    x[..., SLAM_TRIGGER : SLAM_TRIGGER + TRIGGER_STATE_SIZE] = pack_lever_trigger_state(ss._trigger)
    x[..., SLAM_INC : SLAM_INC + kb.INCREMENTAL_PID_STATE_SIZE] = kb.pack_incremental_pid_state(ss._inc)
    x[..., SLAM_ACTIVE] = ss._active
    x[..., SLAM_PHASE] = ss._phase
    x[..., SLAM_N_BAR] = ss._n_bar
    x[..., SLAM_BASE] = ss._base
    return x


def unpack_slam_start_state(x: npt.ArrayLike, ss: SlamStart) -> None:
    """Write S + (SLAM_STATE_SIZE,) slots back into a reference ``SlamStart`` (bool / int64 restored)."""
    a = np.asarray(x, dtype=np.float64)
    unpack_lever_trigger_state(a[..., SLAM_TRIGGER : SLAM_TRIGGER + TRIGGER_STATE_SIZE], ss._trigger)
    kb.unpack_incremental_pid_state(a[..., SLAM_INC : SLAM_INC + kb.INCREMENTAL_PID_STATE_SIZE], ss._inc)
    ss._active = a[..., SLAM_ACTIVE] != 0.0
    ss._phase = a[..., SLAM_PHASE].astype(np.int64)
    ss._n_bar = a[..., SLAM_N_BAR].copy()
    ss._base = a[..., SLAM_BASE].copy()


def pack_crash_stop_state(cs: CrashStop) -> FloatArray:
    """State S + (CRASH_STATE_SIZE,) of a reference ``CrashStop`` of state shape S."""
    x = np.empty(cs._active.shape + (CRASH_STATE_SIZE,))
    x[..., CRASH_TRIGGER : CRASH_TRIGGER + TRIGGER_STATE_SIZE] = pack_lever_trigger_state(cs._trigger)
    x[..., CRASH_DEC : CRASH_DEC + kb.INCREMENTAL_PID_STATE_SIZE] = kb.pack_incremental_pid_state(cs._dec)
    x[..., CRASH_ACTIVE] = cs._active
    x[..., CRASH_PHASE] = cs._phase
    x[..., CRASH_BASE] = cs._base
    return x


def unpack_crash_stop_state(x: npt.ArrayLike, cs: CrashStop) -> None:
    """Write S + (CRASH_STATE_SIZE,) slots back into a reference ``CrashStop`` (bool / int64 restored)."""
    a = np.asarray(x, dtype=np.float64)
    unpack_lever_trigger_state(a[..., CRASH_TRIGGER : CRASH_TRIGGER + TRIGGER_STATE_SIZE], cs._trigger)
    kb.unpack_incremental_pid_state(a[..., CRASH_DEC : CRASH_DEC + kb.INCREMENTAL_PID_STATE_SIZE], cs._dec)
    cs._active = a[..., CRASH_ACTIVE] != 0.0
    cs._phase = a[..., CRASH_PHASE].astype(np.int64)
    cs._base = a[..., CRASH_BASE].copy()


def _blocks(ctrl: ShipController) -> list[tuple[int, int, object, object, object]]:
    """(offset, size per side, reference object, pack, unpack) of every block of the state row."""
    sl = ctrl._shaftlines
    return [
        (S_RAMP_N, kb.RAMP_STATE_SIZE, sl._ramp_n, kb.pack_ramp_state, kb.unpack_ramp_state),
        (S_RAMP_PHI, kb.RAMP_STATE_SIZE, sl._ramp_phi, kb.pack_ramp_state, kb.unpack_ramp_state),
        (S_COMB, kb.COMBINATOR_STATE_SIZE, sl._comb, kb.pack_combinator_state, kb.unpack_combinator_state),
        (
            S_MIN_SELECT,
            kb.MIN_SELECT_STATE_SIZE,
            sl._min_select,
            kb.pack_min_select_state,
            kb.unpack_min_select_state,
        ),
        (
            S_REDUCTION,
            kb.PITCH_REDUCTION_STATE_SIZE,
            sl._reduction,
            kb.pack_pitch_reduction_state,
            kb.unpack_pitch_reduction_state,
        ),
        (S_SLAM, SLAM_STATE_SIZE, sl._slam, pack_slam_start_state, unpack_slam_start_state),
        (S_CRASH, CRASH_STATE_SIZE, sl._crash, pack_crash_stop_state, unpack_crash_stop_state),
    ]


def pack_state(ctrl: ShipController) -> FloatArray:
    """State rows (B, CTRL_STATE_SIZE) of a reference ``ShipController`` (normally right after ``reset``)."""
    b = ctrl.batch
    x = np.empty((b, CTRL_STATE_SIZE))
    for k, size, obj, pack, _ in _blocks(ctrl):
        x[:, k : k + N_SIDES * size] = np.asarray(pack(obj), dtype=np.float64).reshape(b, N_SIDES * size)
    sl = ctrl._shaftlines
    x[:, S_N_SP : S_N_SP + N_SIDES] = np.broadcast_to(sl._n_sp, (b, N_SIDES))
    x[:, S_PHI_REF : S_PHI_REF + N_SIDES] = np.broadcast_to(sl._phi_ref, (b, N_SIDES))
    return x


def unpack_state(x: npt.ArrayLike, ctrl: ShipController) -> None:
    """Write state rows (B, CTRL_STATE_SIZE) into a reference ``ShipController`` of the same batch, exactly."""
    a = np.asarray(x, dtype=np.float64)
    b = ctrl.batch
    if a.shape != (b, CTRL_STATE_SIZE):
        raise ValueError(f"state rows of shape {a.shape}, expected {(b, CTRL_STATE_SIZE)}")
    for k, size, obj, _, unpack in _blocks(ctrl):
        unpack(a[:, k : k + N_SIDES * size].reshape(b, N_SIDES, size), obj)
    sl = ctrl._shaftlines
    sl._n_sp = a[:, S_N_SP : S_N_SP + N_SIDES].copy()
    sl._phi_ref = a[:, S_PHI_REF : S_PHI_REF + N_SIDES].copy()


def output_field(rows: np.ndarray, name: str, copy: bool = True) -> np.ndarray:
    """One ``ShaftlineOutputs`` field of output rows (..., B, OUT_SIZE), as ``unpack_outputs`` gives it.

    With ``copy`` false a float field is a view into ``rows`` (int and bool fields are always new).

    Raises:
        KeyError: ``name`` is not a ``ShaftlineOutputs`` field.
    """
    j = _OUTPUT_INDEX[name]
    v = rows[..., 2 * j : 2 * j + 2]
    if name in _INT_OUTPUTS:
        return v.astype(np.int64)
    if name in _BOOL_OUTPUTS:
        return v != 0.0
    return v.copy() if copy else v


def unpack_outputs(rows: npt.ArrayLike, copy: bool = True) -> ShaftlineOutputs:
    """``ShaftlineOutputs`` from output rows (..., B, OUT_SIZE): fields (..., B, 2), int64 / bool restored.

    With ``copy`` false the float fields are views into ``rows``.
    """
    a = np.asarray(rows, dtype=np.float64)
    return ShaftlineOutputs(**{name: output_field(a, name, copy) for name in OUTPUT_FIELDS})
