"""Compiled kernels of ``server_controller.blocks``: scalar code over ONE shaftline side of one ship.

The numpy blocks stay the reference; ``tests/server_controller/test_kernel_blocks.py`` pins each
kernel here to it. Conventions (see the shared kernel contract):

- State: a float64 1-D array ``st``; a block's slots start at index ``k`` (offsets below, relative
  to ``k``). The kernels update ``st`` in place. Integer/bool states are stored as 0.0/1.0 floats
  (the combinator mode 0.0/1.0). ``y_prev`` of a PID is NaN until its first cycle, as in the reference.
- Parameters: one numpy structured record per ship (shape (B,) arrays from the ``pack_*`` helpers;
  pass ``records[b]``). Field names are the reference dataclass field names; one scalar per ship
  where the reference holds (B, 1), tables as sub-arrays. Both sides of a ship share the record.
- Flags passed in (``where``, ``force``, ``run``) may be bool or 0.0/1.0 floats; flags returned are
  0.0/1.0 floats, discrete codes (``selected``) floats 0.0/1.0/2.0.
- Modes: any float; ``mode_code`` gives 1 (manoeuvring) where mode >= 0.5, else 0 (cruising).

State offsets (relative to ``k``) and sizes::

    RAMP_Y = 0                                        y, the ramp output (signal units)
    RAMP_STATE_SIZE = 1
    COMBINATOR_MODE = 0, COMBINATOR_O_N = 1, COMBINATOR_O_PHI = 2   mode (0.0/1.0), o_n (rev/s), o_phi (P/D)
    COMBINATOR_STATE_SIZE = 3
    PID_I = 0, PID_D = 1, PID_Y_PREV = 2              I (output units), D (output units), y_(k-1) (NaN: none)
    PID_STATE_SIZE = 3
    MIN_SELECT_PID = (0, 3, 6)                        start of PID i's 3 slots (S1, S2, S3)
    MIN_SELECT_STATE_SIZE = 9
    PITCH_REDUCTION_STATE_SIZE = 3                    its PID's slots (PID_I, PID_D, PID_Y_PREV)
    PITCH_SERVO_STATE_SIZE = 0                        stateless
    INCREMENTAL_PID_U = 0, INCREMENTAL_PID_E1 = 1, INCREMENTAL_PID_E2 = 2   u, e_(k-1), e_(k-2)
    INCREMENTAL_PID_STATE_SIZE = 3

Parameter record dtypes and pack helpers (Python)::

    ramp_dtype(k: int = 20) -> np.dtype        edges (k+1,), up (k,), down (k,)
    pack_ramp(p: RampParams, batch: int | None = None) -> (B,) records
    combinator_dtype() -> np.dtype             shaft_speed (2, 21), pitch (2, 21), transfer_rate_speed,
                                               transfer_rate_pitch  (mode 0 cruising, 1 manoeuvring)
    pack_combinator(p: CombinatorParams, batch=None) -> (B,)
    pid_dtype() -> np.dtype                    kp, ki, kd, t_filter, kaw, u_min, u_max
    pack_pid(p: PIDParams, batch=None) -> (B,)
    pitch_reduction_dtype() -> np.dtype        kp, ki, kd, t_filter, kaw, delta_phi, shaft_torque_limit
    pack_pitch_reduction(p: PitchReductionParams, batch=None) -> (B,)
    pitch_servo_dtype() -> np.dtype            gain, dead_band
    pack_pitch_servo(p: PitchServoParams, batch=None) -> (B,)
    incremental_pid_dtype() -> np.dtype        kp, ki, kd, direction
    pack_incremental_pid(p: IncrementalPIDParams, batch=None) -> (B,)

    ``batch`` defaults to the arrays' leading dimension (1 for scalar params); a (B, 2) parameter whose
    sides differ is refused (one record per ship).

State pack/unpack helpers (Python; ``obj`` the reference block of state shape S, normally (B, 2))::

    pack_ramp_state(ramp) -> S + (RAMP_STATE_SIZE,)            unpack_ramp_state(x, ramp) -> None
    pack_combinator_state(comb) -> S + (3,)                    unpack_combinator_state(x, comb)
    pack_pid_state(pid) -> S + (3,)                            unpack_pid_state(x, pid)
    pack_min_select_state(sel) -> S + (9,)                     unpack_min_select_state(x, sel)
    pack_pitch_reduction_state(red) -> S + (3,)                unpack_pitch_reduction_state(x, red)
    pack_incremental_pid_state(inc) -> S + (3,)                unpack_incremental_pid_state(x, inc)

    unpack_* write the reference object's private state (``_y``, ``_mode`` int64, ``_i``, ...), exact.

Kernels (``@njit(cache=True)``; ``p`` a record of the block's dtype)::

    mode_code(mode) -> int                                         blocks._mode_code
    move_toward(value, target, max_step) -> float                  blocks.move_toward
    lookup_table(lever_pct, table) -> float                        blocks.lookup_table, table (21,); NaN
                                                                   at a NaN lever (the reference raises)
    nondecreasing_table_inverse(value, table, hint_pct) -> float   blocks.nondecreasing_table_inverse

    ramp_step(dt, st, k, p, target) -> y                           Ramp.step (returns the new output)
    ramp_reset(st, k, value) -> None                               Ramp.reset
    ramp_seed(st, k, value, where) -> None                         Ramp.seed
    ramp_output(st, k) -> y                                        Ramp.output

    combinator_lookup(p, lever_n, lever_phi, mode) -> (n, phi)     Combinator.lookup
    combinator_step(dt, st, k, p, lever_n, lever_phi, mode) -> (n_c, phi_c)   Combinator.step
    combinator_align(st, k, p, mode, lever_n, lever_phi, n_target, phi_target, where_n, where_phi) -> None
                                                                   Combinator.align
    combinator_lever_for_pitch(p, phi, mode, hint_pct) -> lever    Combinator.lever_for_pitch
    combinator_offsets(st, k) -> (o_n, o_phi)                      Combinator.offsets
    combinator_reset(st, k, mode) -> None                          Combinator.reset
    combinator_end_shaft_speed(p, mode, lever_pct) -> float        CombinatorParams.end("shaft_speed", ...)
    combinator_end_pitch(p, mode, lever_pct) -> float              CombinatorParams.end("pitch", ...)

    pid_evaluate(dt, st, k, p, setpoint, measurement) -> (p, i, d, u, output, error, measurement)
                                                                   PID.evaluate (PIDOutputs field order)
    pid_commit(dt, st, k, p, u, d, error, measurement, applied) -> None
                                                                   PID.commit (applied explicit: pass
                                                                   the evaluated ``output`` for the default)
    pid_step(dt, st, k, p, setpoint, measurement) -> 7-tuple       PID.step, applied = its own output
    pid_step_tracking(dt, st, k, p, setpoint, measurement, applied) -> 7-tuple   PID.step(applied=...)
    pid_reset(st, k, integral) -> None                             PID.reset
    pid_integral(st, k) -> float                                   PID.integral

    min_select_step(dt, st, k, p1, p2, p3, s_min, s_max, r1, r2, r3, y1, y2, y3, ff1, ff2, ff3,
                    force, forced_value) -> (output, s1, s2, s3, selected, forced)
                                                                   MinSelect.step; p1..p3 pid records
                                                                   (S1, S2, S3); s1..s3 = candidates;
                                                                   ShaftlineController: s_min 0, s_max 1
    min_select_reset(st, k, output, ff1, ff2, ff3) -> None         MinSelect.reset

    pitch_reduction_step(dt, st, k, p, shaft_torque) -> 7-tuple    PitchReduction.step (output = phi_r)
    pitch_reduction_reset(st, k) -> None                           PitchReduction.reset

    pitch_servo_step(dt, st, k, p, pitch_setpoint, pitch) -> u_pitch   PitchServo.step (st, k unused)

    incremental_pid_step(dt, st, k, p, error, lo, hi, run) -> u    IncrementalPID.step
    incremental_pid_reset(st, k, where) -> None                    IncrementalPID.reset
    incremental_pid_output(st, k) -> u                             IncrementalPID.output
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from server_controller.blocks import (
    PID,
    Combinator,
    CombinatorParams,
    IncrementalPID,
    IncrementalPIDParams,
    MinSelect,
    PIDParams,
    PitchReduction,
    PitchReductionParams,
    PitchServoParams,
    Ramp,
    RampParams,
)

__all__ = [
    "COMBINATOR_MODE",
    "COMBINATOR_O_N",
    "COMBINATOR_O_PHI",
    "COMBINATOR_STATE_SIZE",
    "INCREMENTAL_PID_E1",
    "INCREMENTAL_PID_E2",
    "INCREMENTAL_PID_STATE_SIZE",
    "INCREMENTAL_PID_U",
    "MIN_SELECT_PID",
    "MIN_SELECT_STATE_SIZE",
    "PID_D",
    "PID_I",
    "PID_STATE_SIZE",
    "PID_Y_PREV",
    "PITCH_REDUCTION_STATE_SIZE",
    "PITCH_SERVO_STATE_SIZE",
    "RAMP_STATE_SIZE",
    "RAMP_Y",
    "combinator_align",
    "combinator_dtype",
    "combinator_end_pitch",
    "combinator_end_shaft_speed",
    "combinator_lever_for_pitch",
    "combinator_lookup",
    "combinator_offsets",
    "combinator_reset",
    "combinator_step",
    "incremental_pid_dtype",
    "incremental_pid_output",
    "incremental_pid_reset",
    "incremental_pid_step",
    "lookup_table",
    "min_select_reset",
    "min_select_step",
    "mode_code",
    "move_toward",
    "nondecreasing_table_inverse",
    "pack_combinator",
    "pack_combinator_state",
    "pack_incremental_pid",
    "pack_incremental_pid_state",
    "pack_min_select_state",
    "pack_pid",
    "pack_pid_state",
    "pack_pitch_reduction",
    "pack_pitch_reduction_state",
    "pack_pitch_servo",
    "pack_ramp",
    "pack_ramp_state",
    "pid_commit",
    "pid_dtype",
    "pid_evaluate",
    "pid_integral",
    "pid_reset",
    "pid_step",
    "pid_step_tracking",
    "pitch_reduction_dtype",
    "pitch_reduction_reset",
    "pitch_reduction_step",
    "pitch_servo_dtype",
    "pitch_servo_step",
    "ramp_dtype",
    "ramp_output",
    "ramp_reset",
    "ramp_seed",
    "ramp_step",
    "unpack_combinator_state",
    "unpack_incremental_pid_state",
    "unpack_min_select_state",
    "unpack_pid_state",
    "unpack_pitch_reduction_state",
    "unpack_ramp_state",
]

RAMP_Y = 0  # y, the ramp output (signal units)
RAMP_STATE_SIZE = 1

COMBINATOR_MODE = 0  # mode code, 0.0 cruising / 1.0 manoeuvring
COMBINATOR_O_N = 1  # o_n, transfer offset of n_c (rev/s)
COMBINATOR_O_PHI = 2  # o_phi, transfer offset of phi_c (P/D)
COMBINATOR_STATE_SIZE = 3

PID_I = 0  # I, integral term (output units)
PID_D = 1  # D, filtered derivative term (output units)
PID_Y_PREV = 2  # y_(k-1), previous measurement; NaN before the first cycle
PID_STATE_SIZE = 3

MIN_SELECT_PID = (0, 3, 6)  # start of S1's, S2's and S3's PID slots
MIN_SELECT_STATE_SIZE = 3 * PID_STATE_SIZE

PITCH_REDUCTION_STATE_SIZE = PID_STATE_SIZE  # the PID of eq. 6 (PID_* offsets)

PITCH_SERVO_STATE_SIZE = 0  # static law

INCREMENTAL_PID_U = 0  # u, accumulated output
INCREMENTAL_PID_E1 = 1  # e_(k-1)
INCREMENTAL_PID_E2 = 2  # e_(k-2)
INCREMENTAL_PID_STATE_SIZE = 3

FloatArray = npt.NDArray[np.float64]

_N_LEVER = 21  # telegraph steps of a combinator table
_LEVER_STEP_PCT = 10.0  # spacing of the telegraph steps (%)

njit = numba.njit(cache=True, error_model="numpy")


# ------------------------------------------------------------------- scalar numpy semantics
# np.minimum, np.maximum, np.clip and np.sign propagate NaN; Python's min/max do not. These keep
# the reference's results for every input, NaN included.


@njit
def _minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats (NaN if either is NaN)."""
    if math.isnan(a):
        return a
    if math.isnan(b):
        return b
    return min(a, b)


@njit
def _maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats (NaN if either is NaN)."""
    if math.isnan(a):
        return a
    if math.isnan(b):
        return b
    return max(a, b)


@njit
def _clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of a float: ``min(max(x, lo), hi)``, NaN kept."""
    return _minimum(_maximum(x, lo), hi)


@njit
def _sign(x: float) -> float:
    """``np.sign`` of a float: -1.0, 0.0, 1.0, or NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


@njit
def _lever_point(j: int) -> float:
    """``LEVER_POINTS_PCT[j]`` (%): the telegraph steps are integers, so this is exact."""
    return -100.0 + _LEVER_STEP_PCT * j


# --------------------------------------------------------------------------- table helpers


@njit
def mode_code(mode: float) -> int:
    """Kernel of ``blocks._mode_code``: 1 (manoeuvring) where mode >= 0.5, else 0 (cruising)."""
    return 1 if mode >= 0.5 else 0


@njit
def move_toward(value: float, target: float, max_step: float) -> float:
    """Kernel of ``blocks.move_toward``: ``value`` toward ``target`` by at most ``max_step``, landing on it."""
    if abs(target - value) <= max_step:
        return target
    return value + _sign(target - value) * max_step


@njit
def lookup_table(lever_pct: float, table: FloatArray) -> float:
    """Kernel of ``blocks.lookup_table``: the 21-point lever table (21,) at ``lever_pct`` (%); NaN at a NaN lever."""
    if math.isnan(lever_pct):  # the reference raises IndexError here; an index from NaN would read anywhere
        return math.nan
    lever = _clip(lever_pct, -100.0, 100.0)
    j = int(_clip(np.floor((lever + 100.0) / _LEVER_STEP_PCT), 0.0, 20.0))
    frac = (lever - _lever_point(j)) / _LEVER_STEP_PCT
    y0 = table[j]
    return y0 + frac * (table[min(j + 1, 20)] - y0)


@njit
def _segment_lever(y: FloatArray, seg: int, v: float) -> float:
    """Kernel of ``blocks._segment_lever``: lever (%) where segment ``seg`` of ``y`` reaches ``v``."""
    y0, y1 = y[seg], y[seg + 1]
    rise = y1 - y0
    frac = (v - y0) / rise if rise > 0.0 else 0.0
    return _lever_point(seg) + _LEVER_STEP_PCT * _clip(frac, 0.0, 1.0)


@njit
def nondecreasing_table_inverse(value: float, table: FloatArray, hint_pct: float) -> float:
    """Kernel of ``blocks.nondecreasing_table_inverse``: lever (%) where ``table`` (21,) is ``value``, nearest the hint."""
    j = 20  # first node with y >= v (20 if none)
    ge_any = False
    for i in range(_N_LEVER):
        if table[i] >= value:
            j, ge_any = i, True
            break
    k = 0  # last node with y <= v (0 if none)
    le_any = False
    for i in range(_N_LEVER - 1, -1, -1):
        if table[i] <= value:
            k, le_any = i, True
            break
    lo = -100.0 if j == 0 else _segment_lever(table, max(j - 1, 0), value)
    if k == 20:
        hi = 100.0
    elif le_any:
        hi = _segment_lever(table, min(k, 19), value)
    else:
        hi = -100.0
    if not ge_any:
        lo = 100.0
    return _clip(hint_pct, lo, _maximum(lo, hi))


# ------------------------------------------------------------------------------------ Ramp


@njit
def _search_left(edges: FloatArray, y: float) -> int:
    """``np.searchsorted(edges, y, side="left")``: edges below y (NaN sorts last)."""
    n = edges.shape[0]
    if math.isnan(y):
        return n
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if edges[mid] < y:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit
def _search_right(edges: FloatArray, y: float) -> int:
    """``np.searchsorted(edges, y, side="right")``: edges at or below y (NaN sorts last)."""
    n = edges.shape[0]
    if math.isnan(y):
        return n
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if edges[mid] <= y:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit
def ramp_step(dt: float, st: FloatArray, k: int, p: Any, target: float) -> float:
    """Kernel of ``Ramp.step``: y toward ``target`` over ``dt`` (s), slope per range crossed; the new y."""
    edges, k_last = p.edges, p.edges.shape[0] - 2
    x, y, remaining = target, st[k + RAMP_Y], float(dt)
    # The reference repeats its passes until no element moves; a pass on a finished element
    # leaves it unchanged, so stopping this element early gives the same y.
    for _ in range(k_last + 2):
        rising = x > y
        if rising:
            j = min(max(_search_right(edges, y) - 1, 0), k_last)
            rate = p.up[j]
            edge = math.inf if j == k_last else edges[j + 1]
            stop = _minimum(edge, x)
        else:
            j = min(max(_search_left(edges, y) - 1, 0), k_last)
            rate = p.down[j]
            edge = -math.inf if j == 0 else edges[j]
            stop = _maximum(edge, x)
        need = abs(stop - y) / rate
        used = _minimum(need, remaining)
        y = stop if used >= need else y + _sign(x - y) * rate * used
        remaining = remaining - used
        if not (remaining > 0.0 and y != x):
            break
    st[k + RAMP_Y] = y
    return y


@njit
def ramp_reset(st: FloatArray, k: int, value: float) -> None:
    """Kernel of ``Ramp.reset``: output set to ``value``."""
    st[k + RAMP_Y] = value


@njit
def ramp_seed(st: FloatArray, k: int, value: float, where: Any) -> None:
    """Kernel of ``Ramp.seed``: output set to ``value`` if ``where`` (bumpless re-entry)."""
    if where:
        st[k + RAMP_Y] = value


@njit
def ramp_output(st: FloatArray, k: int) -> float:
    """Kernel of ``Ramp.output``: the ramp's current output."""
    return st[k + RAMP_Y]


# ------------------------------------------------------------------------------ Combinator


@njit
def _lookup_code(p: Any, lever_n: float, lever_phi: float, m: int) -> tuple[float, float]:
    """``Combinator.lookup`` with the mode already a code (0 or 1)."""
    return lookup_table(lever_n, p.shaft_speed[m]), lookup_table(lever_phi, p.pitch[m])


@njit
def combinator_lookup(p: Any, lever_n: float, lever_phi: float, mode: float) -> tuple[float, float]:
    """Kernel of ``Combinator.lookup``: table values (n_c rev/s, phi_c P/D) at the levers (%), no offsets."""
    return _lookup_code(p, lever_n, lever_phi, mode_code(mode))


@njit
def combinator_step(
    dt: float, st: FloatArray, k: int, p: Any, lever_n: float, lever_phi: float, mode: float
) -> tuple[float, float]:
    """Kernel of ``Combinator.step``: (n_c rev/s, phi_c P/D) at the ramped levers (%), offsets ramped out."""
    m = mode_code(mode)
    old = int(st[k + COMBINATOR_MODE])
    n_new, phi_new = _lookup_code(p, lever_n, lever_phi, m)
    o_n, o_phi = st[k + COMBINATOR_O_N], st[k + COMBINATOR_O_PHI]
    if m != old:  # bumpless: the offset takes the jump between the two tables
        n_old, phi_old = _lookup_code(p, lever_n, lever_phi, old)
        o_n = o_n + n_old - n_new
        o_phi = o_phi + phi_old - phi_new
    o_n = move_toward(o_n, 0.0, p.transfer_rate_speed * dt)
    o_phi = move_toward(o_phi, 0.0, p.transfer_rate_pitch * dt)
    st[k + COMBINATOR_O_N] = o_n
    st[k + COMBINATOR_O_PHI] = o_phi
    st[k + COMBINATOR_MODE] = float(m)
    return n_new + o_n, phi_new + o_phi


@njit
def combinator_align(
    st: FloatArray,
    k: int,
    p: Any,
    mode: float,
    lever_n: float,
    lever_phi: float,
    n_target: float,
    phi_target: float,
    where_n: Any,
    where_phi: Any,
) -> None:
    """Kernel of ``Combinator.align``: offsets such that the outputs at these levers equal the targets.

    A channel not aligned in a cycle whose mode changed takes the jump between the tables, as there.
    """
    m = mode_code(mode)
    n_tab, phi_tab = _lookup_code(p, lever_n, lever_phi, m)
    if not (where_n or where_phi):
        return
    old = int(st[k + COMBINATOR_MODE])
    if m != old:
        n_old, phi_old = _lookup_code(p, lever_n, lever_phi, old)
        if not where_n:
            st[k + COMBINATOR_O_N] = st[k + COMBINATOR_O_N] + n_old - n_tab
        if not where_phi:
            st[k + COMBINATOR_O_PHI] = st[k + COMBINATOR_O_PHI] + phi_old - phi_tab
    if where_n:
        st[k + COMBINATOR_O_N] = n_target - n_tab
    if where_phi:
        st[k + COMBINATOR_O_PHI] = phi_target - phi_tab
    st[k + COMBINATOR_MODE] = float(m)


@njit
def combinator_lever_for_pitch(p: Any, phi: float, mode: float, hint_pct: float) -> float:
    """Kernel of ``Combinator.lever_for_pitch``: lever (%) whose table pitch is ``phi``, nearest the hint."""
    return nondecreasing_table_inverse(phi, p.pitch[mode_code(mode)], hint_pct)


@njit
def combinator_offsets(st: FloatArray, k: int) -> tuple[float, float]:
    """Kernel of ``Combinator.offsets``: (o_n rev/s, o_phi P/D)."""
    return st[k + COMBINATOR_O_N], st[k + COMBINATOR_O_PHI]


@njit
def combinator_reset(st: FloatArray, k: int, mode: float) -> None:
    """Kernel of ``Combinator.reset``: the mode set, offsets cleared."""
    st[k + COMBINATOR_MODE] = float(mode_code(mode))
    st[k + COMBINATOR_O_N] = 0.0
    st[k + COMBINATOR_O_PHI] = 0.0


@njit
def combinator_end_shaft_speed(p: Any, mode: float, lever_pct: float) -> float:
    """Kernel of ``CombinatorParams.end("shaft_speed", ...)``: n_c (rev/s) at the end stop of ``lever_pct``'s sign."""
    return p.shaft_speed[mode_code(mode), 0 if lever_pct < 0.0 else 20]


@njit
def combinator_end_pitch(p: Any, mode: float, lever_pct: float) -> float:
    """Kernel of ``CombinatorParams.end("pitch", ...)``: phi_c (P/D) at the end stop of ``lever_pct``'s sign."""
    return p.pitch[mode_code(mode), 0 if lever_pct < 0.0 else 20]


# ------------------------------------------------------------------------------------- PID


@njit
def _pid_evaluate(
    dt: float,
    st: FloatArray,
    k: int,
    kp: float,
    kd: float,
    t_filter: float,
    u_min: float,
    u_max: float,
    setpoint: float,
    measurement: float,
) -> tuple[float, float, float, float, float, float, float]:
    """``PID.evaluate`` on gains passed one by one (the pitch reduction has no u_min/u_max fields)."""
    y = measurement
    e = setpoint - y
    y_prev = st[k + PID_Y_PREV]
    if math.isnan(y_prev):  # first cycle: no derivative
        y_prev = y
    d_prev = st[k + PID_D]
    if kd == 0.0 and d_prev == 0.0 and math.isfinite((y - y_prev) / dt):
        # No derivative action and none left to decay: d is 0 whatever the filter's factor, so
        # its exp is not taken (the ship files' PIDs: 8 of them a cycle).
        d = 0.0
    else:
        a = math.exp(-dt / t_filter) if t_filter > 0.0 else 0.0
        d = a * d_prev - (1.0 - a) * kd * (y - y_prev) / dt
    i = st[k + PID_I]
    pe = kp * e
    u = pe + i + d
    return pe, i, d, u, _clip(u, u_min, u_max), e, y


@njit
def _pid_commit(
    dt: float, st: FloatArray, k: int, ki: float, kaw: float, u: float, d: float, error: float, y: float, applied: float
) -> None:
    """``PID.commit`` on gains passed one by one."""
    gain = _minimum(kaw * dt, 1.0)  # forward Euler must not overshoot the applied output
    st[k + PID_I] = st[k + PID_I] + dt * ki * error + gain * (applied - u)
    st[k + PID_D] = d
    st[k + PID_Y_PREV] = y


@njit
def pid_evaluate(
    dt: float, st: FloatArray, k: int, p: Any, setpoint: float, measurement: float
) -> tuple[float, float, float, float, float, float, float]:
    """Kernel of ``PID.evaluate``: (p, i, d, u, output, error, measurement), state unchanged."""
    return _pid_evaluate(dt, st, k, p.kp, p.kd, p.t_filter, p.u_min, p.u_max, setpoint, measurement)


@njit
def pid_commit(
    dt: float, st: FloatArray, k: int, p: Any, u: float, d: float, error: float, measurement: float, applied: float
) -> None:
    """Kernel of ``PID.commit``: integrate with back-calculation from ``applied`` (the default: the output)."""
    _pid_commit(dt, st, k, p.ki, p.kaw, u, d, error, measurement, applied)


@njit
def pid_step(
    dt: float, st: FloatArray, k: int, p: Any, setpoint: float, measurement: float
) -> tuple[float, float, float, float, float, float, float]:
    """Kernel of ``PID.step`` without ``applied``: tracks its own clipped output."""
    out = pid_evaluate(dt, st, k, p, setpoint, measurement)
    pid_commit(dt, st, k, p, out[3], out[2], out[5], out[6], out[4])
    return out


@njit
def pid_step_tracking(
    dt: float, st: FloatArray, k: int, p: Any, setpoint: float, measurement: float, applied: float
) -> tuple[float, float, float, float, float, float, float]:
    """Kernel of ``PID.step(..., applied)``: tracks the output actually applied."""
    out = pid_evaluate(dt, st, k, p, setpoint, measurement)
    pid_commit(dt, st, k, p, out[3], out[2], out[5], out[6], applied)
    return out


@njit
def pid_reset(st: FloatArray, k: int, integral: float) -> None:
    """Kernel of ``PID.reset``: integral set, derivative and measurement history cleared."""
    st[k + PID_I] = integral
    st[k + PID_D] = 0.0
    st[k + PID_Y_PREV] = math.nan


@njit
def pid_integral(st: FloatArray, k: int) -> float:
    """Kernel of ``PID.integral``: I (output units) of the next cycle."""
    return st[k + PID_I]


# ------------------------------------------------------------------------------- MinSelect


@njit
def _argmin3(t1: float, t2: float, t3: float) -> int:
    """``np.argmin`` of three floats: the first smallest, or the first NaN."""
    best, v = 0, t1
    if not math.isnan(v) and (t2 < v or math.isnan(t2)):
        best, v = 1, t2
    if not math.isnan(v) and (t3 < v or math.isnan(t3)):
        best = 2
    return best


@njit
def min_select_step(
    dt: float,
    st: FloatArray,
    k: int,
    p1: Any,
    p2: Any,
    p3: Any,
    s_min: float,
    s_max: float,
    r1: float,
    r2: float,
    r3: float,
    y1: float,
    y2: float,
    y3: float,
    ff1: float,
    ff2: float,
    ff3: float,
    force: Any,
    forced_value: float,
) -> tuple[float, float, float, float, float, float]:
    """Kernel of ``MinSelect.step``: (S, S1, S2, S3, selected, forced); every PID tracks S - ff_i."""
    k1, k2, k3 = k + MIN_SELECT_PID[0], k + MIN_SELECT_PID[1], k + MIN_SELECT_PID[2]
    o1 = pid_evaluate(dt, st, k1, p1, r1, y1)
    o2 = pid_evaluate(dt, st, k2, p2, r2, y2)
    o3 = pid_evaluate(dt, st, k3, p3, r3, y3)
    t1, t2, t3 = ff1 + o1[3], ff2 + o2[3], ff3 + o3[3]
    selected = _argmin3(t1, t2, t3)
    forced = 1.0 if force else 0.0
    s = forced_value if force else _clip(_minimum(_minimum(t1, t2), t3), s_min, s_max)
    pid_commit(dt, st, k1, p1, o1[3], o1[2], o1[5], o1[6], s - ff1)
    pid_commit(dt, st, k2, p2, o2[3], o2[2], o2[5], o2[6], s - ff2)
    pid_commit(dt, st, k3, p3, o3[3], o3[2], o3[5], o3[6], s - ff3)
    return s, _clip(t1, s_min, s_max), _clip(t2, s_min, s_max), _clip(t3, s_min, s_max), float(selected), forced


@njit
def min_select_reset(st: FloatArray, k: int, output: float, ff1: float, ff2: float, ff3: float) -> None:
    """Kernel of ``MinSelect.reset``: every PID's integral set to ``output - ff_i`` (bumpless start)."""
    pid_reset(st, k + MIN_SELECT_PID[0], output - ff1)
    pid_reset(st, k + MIN_SELECT_PID[1], output - ff2)
    pid_reset(st, k + MIN_SELECT_PID[2], output - ff3)


# -------------------------------------------------------------------------- PitchReduction


@njit
def pitch_reduction_step(
    dt: float, st: FloatArray, k: int, p: Any, shaft_torque: float
) -> tuple[float, float, float, float, float, float, float]:
    """Kernel of ``PitchReduction.step``: PID on QS - QS_lim (N m), ``output`` phi_r in [0, delta_phi] (P/D)."""
    # The PID runs on -e3 = QS - QS_lim, written as setpoint -QS_lim and measurement -QS.
    out = _pid_evaluate(dt, st, k, p.kp, p.kd, p.t_filter, 0.0, p.delta_phi, -p.shaft_torque_limit, -shaft_torque)
    _pid_commit(dt, st, k, p.ki, p.kaw, out[3], out[2], out[5], out[6], out[4])
    return out


@njit
def pitch_reduction_reset(st: FloatArray, k: int) -> None:
    """Kernel of ``PitchReduction.reset``: phi_r back to zero, measurement history cleared."""
    pid_reset(st, k, 0.0)


# ------------------------------------------------------------------------------ PitchServo


@njit
def pitch_servo_step(dt: float, st: FloatArray, k: int, p: Any, pitch_setpoint: float, pitch: float) -> float:
    """Kernel of ``PitchServo.step``: u_pitch = clip(K dz(phi_sp - phi), -1, 1); ``st``, ``k`` unused (no state)."""
    e = pitch_setpoint - pitch
    dz = _sign(e) * _maximum(abs(e) - p.dead_band, 0.0)
    return _clip(p.gain * dz, -1.0, 1.0)


# -------------------------------------------------------------------------- IncrementalPID


@njit
def incremental_pid_step(
    dt: float, st: FloatArray, k: int, p: Any, error: float, lo: float, hi: float, run: Any
) -> float:
    """Kernel of ``IncrementalPID.step``: u advanced by one-sided increments where ``run``, clipped to [lo, hi]."""
    e = error
    e1, e2 = st[k + INCREMENTAL_PID_E1], st[k + INCREMENTAL_PID_E2]
    du = p.kp * (e - e1) + p.ki * dt * e + p.kd * (e - 2.0 * e1 + e2) / dt
    du = p.direction * _maximum(p.direction * du, 0.0)
    u = _clip(st[k + INCREMENTAL_PID_U] + du, lo, _maximum(lo, hi))
    if run:
        st[k + INCREMENTAL_PID_U] = u
        st[k + INCREMENTAL_PID_E2] = e1
        st[k + INCREMENTAL_PID_E1] = e
    return st[k + INCREMENTAL_PID_U]


@njit
def incremental_pid_reset(st: FloatArray, k: int, where: Any) -> None:
    """Kernel of ``IncrementalPID.reset``: output and error history zeroed if ``where``."""
    if where:
        st[k + INCREMENTAL_PID_U] = 0.0
        st[k + INCREMENTAL_PID_E1] = 0.0
        st[k + INCREMENTAL_PID_E2] = 0.0


@njit
def incremental_pid_output(st: FloatArray, k: int) -> float:
    """Kernel of ``IncrementalPID.output``: the accumulated output u."""
    return st[k + INCREMENTAL_PID_U]


# ------------------------------------------------------------------- parameter records (Python)


def _per_ship(name: str, value: npt.ArrayLike, trailing: tuple[int, ...]) -> FloatArray:
    """``value`` as (b, *trailing), b = 1 or B: the per-side axis of a (B, 1) or (B, 2) parameter dropped."""
    a = np.asarray(value, dtype=np.float64)
    lead_nd = a.ndim - len(trailing)
    if lead_nd < 0 or a.shape[lead_nd:] != trailing:
        raise ValueError(f"parameter {name}: shape {a.shape} does not end in {trailing}")
    if lead_nd > 2:
        raise ValueError(f"parameter {name}: shape {a.shape} has more than (ships, sides) before {trailing}")
    if lead_nd == 2:
        if not np.array_equal(a, np.broadcast_to(a[:, :1], a.shape), equal_nan=True):
            raise ValueError(f"parameter {name}: the sides of a ship differ; a record holds one value per ship")
        a = a[:, 0]
    elif lead_nd == 0:
        a = a[None]
    return a


def _records(dtype: np.dtype, values: dict[str, npt.ArrayLike], batch: int | None) -> np.ndarray:
    """(B,) records of ``dtype`` filled from ``values`` (one entry per field)."""
    rows = {
        name: _per_ship(name, values[name], dtype.fields[name][0].shape)  # type: ignore[index]
        for name in dtype.names or ()
    }
    b = batch if batch is not None else max(r.shape[0] for r in rows.values())
    out = np.zeros(b, dtype=dtype)
    for name, r in rows.items():
        if r.shape[0] not in (1, b):
            raise ValueError(f"parameter {name}: {r.shape[0]} ships, expected {b}")
        out[name] = np.broadcast_to(r, (b,) + r.shape[1:])
    return out


def ramp_dtype(k: int = 20) -> np.dtype:
    """Record of ``RampParams`` with ``k`` ranges: edges (k+1,) (%), up and down slopes (k,) (units/s)."""
    return np.dtype([("edges", np.float64, (k + 1,)), ("up", np.float64, (k,)), ("down", np.float64, (k,))])


def pack_ramp(p: RampParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``RampParams`` (edges shared by the batch, slopes per ship)."""
    k = p.edges.shape[-1] - 1
    return _records(ramp_dtype(k), {"edges": p.edges, "up": p.up, "down": p.down}, batch)


def combinator_dtype() -> np.dtype:
    """Record of ``CombinatorParams``: tables (2 modes, 21 levers) of n_c (rev/s) and phi_c (P/D), rates."""
    return np.dtype(
        [
            ("shaft_speed", np.float64, (2, _N_LEVER)),
            ("pitch", np.float64, (2, _N_LEVER)),
            ("transfer_rate_speed", np.float64),
            ("transfer_rate_pitch", np.float64),
        ]
    )


def pack_combinator(p: CombinatorParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``CombinatorParams`` (both modes' tables)."""
    names = ("shaft_speed", "pitch", "transfer_rate_speed", "transfer_rate_pitch")
    return _records(combinator_dtype(), {n: getattr(p, n) for n in names}, batch)


def _scalar_dtype(names: tuple[str, ...]) -> np.dtype:
    """A record of float64 scalars named ``names``."""
    return np.dtype([(n, np.float64) for n in names])


_PID_FIELDS = ("kp", "ki", "kd", "t_filter", "kaw", "u_min", "u_max")
_PITCH_REDUCTION_FIELDS = ("kp", "ki", "kd", "t_filter", "kaw", "delta_phi", "shaft_torque_limit")
_PITCH_SERVO_FIELDS = ("gain", "dead_band")
_INCREMENTAL_PID_FIELDS = ("kp", "ki", "kd", "direction")


def pid_dtype() -> np.dtype:
    """Record of ``PIDParams``: kp, ki, kd, t_filter (s), kaw (1/s), u_min, u_max."""
    return _scalar_dtype(_PID_FIELDS)


def pack_pid(p: PIDParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``PIDParams``."""
    return _records(pid_dtype(), {n: getattr(p, n) for n in _PID_FIELDS}, batch)


def pitch_reduction_dtype() -> np.dtype:
    """Record of ``PitchReductionParams``: kp, ki, kd, t_filter (s), kaw (1/s), delta_phi (P/D), QS_lim (N m)."""
    return _scalar_dtype(_PITCH_REDUCTION_FIELDS)


def pack_pitch_reduction(p: PitchReductionParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``PitchReductionParams``."""
    return _records(pitch_reduction_dtype(), {n: getattr(p, n) for n in _PITCH_REDUCTION_FIELDS}, batch)


def pitch_servo_dtype() -> np.dtype:
    """Record of ``PitchServoParams``: gain (1/(P/D)), dead_band (P/D)."""
    return _scalar_dtype(_PITCH_SERVO_FIELDS)


def pack_pitch_servo(p: PitchServoParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``PitchServoParams``."""
    return _records(pitch_servo_dtype(), {n: getattr(p, n) for n in _PITCH_SERVO_FIELDS}, batch)


def incremental_pid_dtype() -> np.dtype:
    """Record of ``IncrementalPIDParams``: kp, ki, kd, direction (+1 or -1)."""
    return _scalar_dtype(_INCREMENTAL_PID_FIELDS)


def pack_incremental_pid(p: IncrementalPIDParams, batch: int | None = None) -> np.ndarray:
    """(B,) records of ``IncrementalPIDParams``."""
    return _records(incremental_pid_dtype(), {n: getattr(p, n) for n in _INCREMENTAL_PID_FIELDS}, batch)


# ---------------------------------------------------------------------- block states (Python)


def _stack(*fields: npt.ArrayLike) -> FloatArray:
    """The state fields (each of the block's shape) as slots on a last axis, float64."""
    arrays = np.broadcast_arrays(*(np.asarray(f, dtype=np.float64) for f in fields))
    return np.stack(arrays, axis=-1)


def pack_ramp_state(ramp: Ramp) -> FloatArray:
    """``Ramp`` state (its shape + (RAMP_STATE_SIZE,)): y."""
    return _stack(ramp._y)


def unpack_ramp_state(x: npt.ArrayLike, ramp: Ramp) -> None:
    """Write ``x`` (shape + (RAMP_STATE_SIZE,)) back into ``ramp``."""
    ramp._y = np.array(np.asarray(x)[..., RAMP_Y], dtype=np.float64)


def pack_combinator_state(comb: Combinator) -> FloatArray:
    """``Combinator`` state (its shape + (COMBINATOR_STATE_SIZE,)): mode, o_n, o_phi."""
    return _stack(comb._mode, comb._o_n, comb._o_phi)


def unpack_combinator_state(x: npt.ArrayLike, comb: Combinator) -> None:
    """Write ``x`` back into ``comb`` (mode as int64 codes)."""
    a = np.asarray(x)
    comb._mode = a[..., COMBINATOR_MODE].astype(np.int64)
    comb._o_n = np.array(a[..., COMBINATOR_O_N], dtype=np.float64)
    comb._o_phi = np.array(a[..., COMBINATOR_O_PHI], dtype=np.float64)


def pack_pid_state(pid: PID) -> FloatArray:
    """``PID`` state (its shape + (PID_STATE_SIZE,)): I, D, y_prev (NaN: none yet)."""
    return _stack(pid._i, pid._d, pid._y_prev)


def unpack_pid_state(x: npt.ArrayLike, pid: PID) -> None:
    """Write ``x`` back into ``pid``."""
    a = np.asarray(x)
    pid._i = np.array(a[..., PID_I], dtype=np.float64)
    pid._d = np.array(a[..., PID_D], dtype=np.float64)
    pid._y_prev = np.array(a[..., PID_Y_PREV], dtype=np.float64)


def pack_min_select_state(sel: MinSelect) -> FloatArray:
    """``MinSelect`` state (shape + (MIN_SELECT_STATE_SIZE,)): its three PIDs' slots, S1, S2, S3."""
    if len(sel.pids) != 3:
        raise ValueError(f"the min-select kernel selects among 3 PIDs, this one has {len(sel.pids)}")
    return np.concatenate(np.broadcast_arrays(*(pack_pid_state(pid) for pid in sel.pids)), axis=-1)


def unpack_min_select_state(x: npt.ArrayLike, sel: MinSelect) -> None:
    """Write ``x`` back into the three PIDs of ``sel``."""
    a = np.asarray(x)
    for start, pid in zip(MIN_SELECT_PID, sel.pids, strict=True):
        unpack_pid_state(a[..., start : start + PID_STATE_SIZE], pid)


def pack_pitch_reduction_state(red: PitchReduction) -> FloatArray:
    """``PitchReduction`` state (shape + (PITCH_REDUCTION_STATE_SIZE,)): its PID's slots."""
    return pack_pid_state(red._pid)


def unpack_pitch_reduction_state(x: npt.ArrayLike, red: PitchReduction) -> None:
    """Write ``x`` back into ``red``'s PID."""
    unpack_pid_state(x, red._pid)


def pack_incremental_pid_state(inc: IncrementalPID) -> FloatArray:
    """``IncrementalPID`` state (shape + (INCREMENTAL_PID_STATE_SIZE,)): u, e_(k-1), e_(k-2)."""
    return _stack(inc._u, inc._e1, inc._e2)


def unpack_incremental_pid_state(x: npt.ArrayLike, inc: IncrementalPID) -> None:
    """Write ``x`` back into ``inc``."""
    a = np.asarray(x)
    inc._u = np.array(a[..., INCREMENTAL_PID_U], dtype=np.float64)
    inc._e1 = np.array(a[..., INCREMENTAL_PID_E1], dtype=np.float64)
    inc._e2 = np.array(a[..., INCREMENTAL_PID_E2], dtype=np.float64)
