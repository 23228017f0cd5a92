"""The standard propulsion control blocks of Altosole & Martelli (2017), Fig. 1, eqs. 1-7.

Every block is one pure step function over one shaftline, like a PLC function block with its
instance data passed in: ``x_step(dt, state, inputs..., params) -> (state, outputs)`` over
NamedTuples of floats (tables as arrays), compiled by ``runtime.jit.kernel`` or run as written
(``HIL_BENCH_PURE=1``). ``dt`` (s) is always passed in; no clock, no I/O. Units are SI except
the bridge lever, a percentage (-100 % full astern ... +100 % full ahead), because the ramps
and the combinator tables are defined on it.

Blocks:
    ramp_step             rate limiter, up/down slopes per lever range (the paper's ramps)
    combinator_step       21-point lever tables of n_c and phi_c, two modes, bumpless mode change
    pid_step              eq. 1, derivative on measurement, back-calculation anti-windup, tracking
    min_select_step       S = min(S1, S2, S3) override control with tracking of the applied output
    pitch_reduction_step  eqs. 5-7, phi_r in [0, delta_phi] from a PID on the shaft over-torque
    pitch_servo_law       pitch setpoint vs measured pitch -> proportional valve command u_pitch
    incremental_pid_step  velocity-form PID whose increments have one sign (the adaptive logics)

A NaN measurement (a failed sensor) propagates as numpy would (``runtime.scalar``'s helpers), so
the compiled and the uncompiled code agree on it too.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from runtime.jit import inline_kernel
from runtime.scalar import clip, maximum, minimum, sign

__all__ = [
    "COMB_PITCH",
    "COMB_SPEED",
    "LEVER_POINTS_PCT",
    "RAMP_DOWN",
    "RAMP_EDGES",
    "RAMP_UP",
    "CombinatorParams",
    "CombinatorState",
    "IncrementalPIDParams",
    "IncrementalPIDState",
    "MinSelectOutputs",
    "MinSelectParams",
    "MinSelectState",
    "PIDOutputs",
    "PIDParams",
    "PIDState",
    "PitchReductionParams",
    "PitchServoParams",
    "RampParams",
    "RampState",
    "combinator_align",
    "combinator_end",
    "combinator_lookup",
    "combinator_params",
    "combinator_step",
    "incremental_pid_step",
    "lookup_table",
    "min_select_reset",
    "min_select_step",
    "mode_code",
    "nondecreasing_table_inverse",
    "pid_commit",
    "pid_evaluate",
    "pid_reset",
    "pid_step",
    "pitch_channel",
    "pitch_reduction_step",
    "pitch_servo_law",
    "ramp_params",
    "ramp_step",
    "rpm_channel",
]

FloatArray = npt.NDArray[np.float64]

LEVER_POINTS_PCT: FloatArray = np.arange(-100.0, 101.0, 10.0)
"""The 21 telegraph steps (%): 10 astern, zero thrust, 10 ahead (paper section 3); the ramps' range edges too."""
LEVER_POINTS_PCT.flags.writeable = False  # compiled lookups bake these values in: a write would reach the source alone

_N_LEVER = 21  # telegraph steps of a combinator table
_LEVER_STEP_PCT = 10.0  # spacing of the telegraph steps (%)


@inline_kernel
def _move_toward(value: float, target: float, max_step: float) -> float:
    """Move ``value`` toward ``target`` by at most ``max_step`` (>= 0), landing on it exactly."""
    if abs(target - value) <= max_step:
        return target
    return value + sign(target - value) * max_step


@inline_kernel
def mode_code(mode: float) -> int:
    """Propulsion mode as a code: 1 manoeuvring (any value >= 0.5), else 0 cruising."""
    return 1 if mode >= 0.5 else 0


# --------------------------------------------------------------------------- lever tables


@inline_kernel
def lookup_table(lever_pct: float, table: FloatArray) -> float:
    """Linear interpolation of a 21-point lever table at ``lever_pct`` (%, clipped to [-100, 100]).

    ``y_k + f (y_(k+1) - y_k)``: exact at the nodes (including +100 %) and on flat segments.
    NaN at a NaN lever.
    """
    if math.isnan(lever_pct):  # an index from NaN would read anywhere
        return math.nan
    lever = clip(lever_pct, -100.0, 100.0)
    j = int(clip(math.floor((lever + 100.0) / _LEVER_STEP_PCT), 0.0, 20.0))
    frac = (lever - LEVER_POINTS_PCT[j]) / _LEVER_STEP_PCT
    y0 = table[j]
    return y0 + frac * (table[min(j + 1, 20)] - y0)


@inline_kernel
def _segment_lever(y: FloatArray, seg: int, v: float) -> float:
    """Lever (%) where segment ``seg`` of table ``y`` reaches ``v`` (clipped to the segment)."""
    rise = y[seg + 1] - y[seg]
    frac = (v - y[seg]) / rise if rise > 0.0 else 0.0
    return LEVER_POINTS_PCT[seg] + _LEVER_STEP_PCT * clip(frac, 0.0, 1.0)


@inline_kernel
def nondecreasing_table_inverse(value: float, table: FloatArray, hint_pct: float) -> float:
    """The lever (%) at which a non-decreasing 21-point table takes ``value``, nearest ``hint_pct``.

    Where the table is flat the levers giving ``value`` form an interval [L_lo, L_hi]; the
    result is ``clip(hint, L_lo, L_hi)``, so the lever closest to the hint is chosen. Values
    below (above) the table give -100 % (+100 %).
    """
    j = np.searchsorted(table, value, side="left")  # first node with y >= v (none: v above the table, or NaN)
    k = np.searchsorted(table, value, side="right") - 1  # last node with y <= v (none: v below the table)
    if j == _N_LEVER:  # clip, not the bound alone: a NaN hint stays NaN, as on the table
        return clip(hint_pct, 100.0, 100.0)
    if k < 0:
        return clip(hint_pct, -100.0, -100.0)
    lo = -100.0 if j == 0 else _segment_lever(table, j - 1, value)
    hi = 100.0 if k == _N_LEVER - 1 else _segment_lever(table, k, value)
    return clip(hint_pct, lo, maximum(lo, hi))


# ------------------------------------------------------------------------------------ Ramp


class RampParams(NamedTuple):
    """Ramp slopes per range, one (3, K+1) array made by ``ramp_params``.

    Row ``RAMP_EDGES`` holds the K+1 strictly increasing edges; rows ``RAMP_UP`` and
    ``RAMP_DOWN`` the slopes (signal units/s, > 0) on [edges[k], edges[k+1]] in column k, and 0
    in column K, which no step reads. One array, not three: a compiled call counts a reference
    on each array its arguments hold, at its start and at its end.
    """

    table: FloatArray


RAMP_EDGES, RAMP_UP, RAMP_DOWN = 0, 1, 2
"""The rows of ``RampParams.table``."""


class RampState(NamedTuple):
    """A ramp's output y (signal units): the reset value is ``RampState(value)``."""

    y: float


def ramp_params(edges: npt.ArrayLike, up: npt.ArrayLike, down: npt.ArrayLike) -> RampParams:
    """``RampParams`` checked: edges strictly increasing (at least 2), one positive slope per range.

    Raises:
        ValueError: names what is wrong.
    """
    e, u, d = (np.array(a, dtype=np.float64) for a in (edges, up, down))
    k = e.shape[-1] - 1
    if e.ndim != 1 or k < 1 or np.any(np.diff(e) <= 0.0):
        raise ValueError("ramp edges must be a strictly increasing 1-D array of at least 2 values")
    for name, slopes in (("up", u), ("down", d)):
        if slopes.shape != (k,) or np.any(~(slopes > 0.0)):
            raise ValueError(f"ramp {name} slopes must be {k} positive values")
    return RampParams(np.stack([e, np.append(u, 0.0), np.append(d, 0.0)]))


def rpm_channel(acceleration: npt.ArrayLike, deceleration: npt.ArrayLike) -> RampParams:
    """Slopes of the rpm lever channel from 10 acceleration and 10 deceleration slopes (%/s).

    Slope ``k`` belongs to the lever-magnitude interval [10 k, 10 (k+1)] %, ahead and astern
    alike, because a CPP shaft turns the same way whatever the sign of the lever:
    *acceleration* means the lever moving away from zero (more shaft speed), *deceleration*
    toward zero. On the signed lever this gives, for the astern intervals, up = deceleration
    and down = acceleration (ours: the paper gives only the count, 10 + 10).
    """
    acc, dec = np.asarray(acceleration, dtype=np.float64), np.asarray(deceleration, dtype=np.float64)
    return ramp_params(LEVER_POINTS_PCT, np.concatenate([dec[::-1], acc]), np.concatenate([acc[::-1], dec]))


def pitch_channel(slopes: npt.ArrayLike) -> RampParams:
    """Slopes of the pitch lever channel, one per signed lever step interval (20, %/s).

    Interval ``k`` is [-100 + 10 k, -90 + 10 k] %. The paper counts 20 pitch slopes and no
    separate up/down set, so each applies in both directions (ours).
    """
    return ramp_params(LEVER_POINTS_PCT, slopes, slopes)


@inline_kernel
def ramp_step(dt: float, state: RampState, target: float, params: RampParams) -> tuple[RampState, float]:
    """Rate limiter whose slope is chosen by the current output's range and direction of change.

    The output y moves toward the target at ``up[k]`` when rising and ``down[k]`` when falling,
    k being the range holding y (at an edge, the range entered by the motion). A step that
    crosses an edge continues with the next range's slope for the rest of ``dt`` (s), so the
    result does not depend on the cycle time; the output lands exactly on the target.
    """
    t = params.table
    k_last = t.shape[1] - 2
    x, y, remaining = target, state.y, dt
    for _ in range(k_last + 2):  # at most one pass per range crossed
        if x > y:
            j = min(max(np.searchsorted(t[RAMP_EDGES], y, side="right") - 1, 0), k_last)
            rate = t[RAMP_UP, j]
            stop = minimum(math.inf if j == k_last else t[RAMP_EDGES, j + 1], x)
        else:
            j = min(max(np.searchsorted(t[RAMP_EDGES], y, side="left") - 1, 0), k_last)
            rate = t[RAMP_DOWN, j]
            stop = maximum(-math.inf if j == 0 else t[RAMP_EDGES, j], x)
        need = abs(stop - y) / rate
        used = minimum(need, remaining)
        y = stop if used >= need else y + sign(x - y) * rate * used
        remaining = remaining - used
        if not (remaining > 0.0 and y != x):
            break
    return RampState(y), y


# ------------------------------------------------------------------------------ Combinator


class CombinatorParams(NamedTuple):
    """Combinator laws: tables of n_c (rev/s) and phi_c (P/D) at the 21 lever steps, per mode.

    ``table`` is (2, 2, 21), made by ``combinator_params``: [COMB_SPEED] n_c, [COMB_PITCH]
    phi_c; then row 0 cruising, row 1 manoeuvring; then the lever steps of
    ``LEVER_POINTS_PCT`` (one array, not two, for the count of references a compiled call
    makes; see ``RampParams``). ``transfer_rate_speed`` (rev/s per s) and
    ``transfer_rate_pitch`` (P/D per s) are the rates at which the outputs move from one
    mode's table to the other's.
    """

    table: FloatArray
    transfer_rate_speed: float
    transfer_rate_pitch: float


COMB_SPEED, COMB_PITCH = 0, 1
"""The quantities of ``CombinatorParams.table``."""


def combinator_params(
    shaft_speed: npt.ArrayLike, pitch: npt.ArrayLike, transfer_rate_speed: float, transfer_rate_pitch: float
) -> CombinatorParams:
    """``CombinatorParams`` from the (2, 21) tables of n_c (rev/s) and phi_c (P/D), cruising then manoeuvring.

    Raises:
        ValueError: a table is not (2, 21).
    """
    table = np.stack([np.array(shaft_speed, dtype=np.float64), np.array(pitch, dtype=np.float64)])
    if table.shape != (2, 2, _N_LEVER):
        raise ValueError(f"combinator tables must be (2, {_N_LEVER}): a row per mode, a value per lever step")
    return CombinatorParams(table, float(transfer_rate_speed), float(transfer_rate_pitch))


class CombinatorState(NamedTuple):
    """The mode in force (0.0 cruising, 1.0 manoeuvring) and the transfer offsets o_n (rev/s), o_phi (P/D)."""

    mode: float
    o_n: float
    o_phi: float


@inline_kernel
def combinator_end(params: CombinatorParams, quantity: int, mode: float, lever_pct: float) -> float:
    """A combinator table's value (``COMB_SPEED`` or ``COMB_PITCH``) in ``mode`` at the end stop of ``lever_pct``'s sign."""
    return params.table[quantity, mode_code(mode), 0 if lever_pct < 0.0 else 20]


@inline_kernel
def combinator_lookup(lever_n: float, lever_phi: float, mode: float, params: CombinatorParams) -> tuple[float, float]:
    """Pure table values (n_c rev/s, phi_c P/D) at the given levers (%) and mode, no offsets."""
    m = mode_code(mode)
    return lookup_table(lever_n, params.table[COMB_SPEED, m]), lookup_table(lever_phi, params.table[COMB_PITCH, m])


@inline_kernel
def _mode_jump(
    state: CombinatorState, lever_n: float, lever_phi: float, mode: float, params: CombinatorParams
) -> tuple[float, float, float, float]:
    """The table values in ``mode`` at the levers (%) and the offsets, which take in the jump of a change of mode."""
    n_new, phi_new = combinator_lookup(lever_n, lever_phi, mode, params)
    if mode_code(mode) == mode_code(state.mode):
        return n_new, phi_new, state.o_n, state.o_phi
    n_old, phi_old = combinator_lookup(lever_n, lever_phi, state.mode, params)
    return n_new, phi_new, state.o_n + n_old - n_new, state.o_phi + phi_old - phi_new


@inline_kernel
def combinator_step(
    dt: float, state: CombinatorState, lever_n: float, lever_phi: float, mode: float, params: CombinatorParams
) -> tuple[CombinatorState, tuple[float, float]]:
    """Steady-state combinator laws n_c(L), phi_c(L) with a bumpless change of mode; (n_c, phi_c).

    ``n_c = table_n[mode](L_n) + o_n``, ``phi_c = table_phi[mode](L_phi) + o_phi`` with L_n and
    L_phi the ramped lever of each channel (%). The offsets o are zero in steady use. At a
    change of mode an offset takes the jump between the two tables at the current lever,
    ``o += table_old(L) - table_new(L)``, so the outputs are continuous, and then ramps to
    zero at the transfer rates: the outputs move from the old table to the new one along a
    ramp rather than by a jump. The same offsets make the hand-back from an adaptive logic
    bumpless (``combinator_align``).
    """
    n_new, phi_new, o_n, o_phi = _mode_jump(state, lever_n, lever_phi, mode, params)
    o_n = _move_toward(o_n, 0.0, params.transfer_rate_speed * dt)
    o_phi = _move_toward(o_phi, 0.0, params.transfer_rate_pitch * dt)
    return CombinatorState(float(mode_code(mode)), o_n, o_phi), (n_new + o_n, phi_new + o_phi)


@inline_kernel
def combinator_align(
    state: CombinatorState,
    mode: float,
    lever_n: float,
    lever_phi: float,
    n_target: float,
    phi_target: float,
    where_n: bool,
    where_phi: bool,
    params: CombinatorParams,
) -> CombinatorState:
    """Offsets such that the outputs at these levers (%) equal the targets (rev/s, P/D), where asked.

    Used when the standard chain takes the setpoints back from an adaptive logic: the offsets
    then ramp out at the transfer rates, as after a change of mode. The mode is taken where
    either channel is aligned; a channel that is not, in a cycle whose mode changed (a crash
    stop hands back the pitch alone), takes here the jump between the two tables that
    ``combinator_step`` would have given it, so that it too stays continuous.
    """
    if not (where_n or where_phi):
        return state
    n_tab, phi_tab, o_n, o_phi = _mode_jump(state, lever_n, lever_phi, mode, params)
    o_n = n_target - n_tab if where_n else o_n
    o_phi = phi_target - phi_tab if where_phi else o_phi
    return CombinatorState(float(mode_code(mode)), o_n, o_phi)


# ------------------------------------------------------------------------------------- PID


class PIDParams(NamedTuple):
    """Gains and limits of one PID (eq. 1).

    ``kp`` (output/error), ``ki`` (output/(error s)), ``kd`` (output s/error), ``t_filter`` (s)
    derivative filter time constant (0: unfiltered difference), ``kaw`` (1/s) back-calculation
    (tracking) gain, ``u_min``/``u_max`` output limits.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    t_filter: float = 0.0
    kaw: float = 0.0
    u_min: float = -math.inf
    u_max: float = math.inf


class PIDState(NamedTuple):
    """Integral term I and filtered derivative D (output units), the last measurement y (NaN: none yet)."""

    i: float
    d: float
    y_prev: float


class PIDOutputs(NamedTuple):
    """One PID evaluation: P, I, D, their sum ``u``, ``output = clip(u)``, the error e and the measurement y."""

    p: float
    i: float
    d: float
    u: float
    output: float
    error: float
    measurement: float


@inline_kernel
def pid_reset(integral: float) -> PIDState:
    """A PID's state with integral term ``integral`` (output units) and no measurement history."""
    return PIDState(integral, 0.0, math.nan)


@inline_kernel
def pid_evaluate(dt: float, state: PIDState, setpoint: float, measurement: float, params: PIDParams) -> PIDOutputs:
    """PID of eq. 1 with derivative on the measurement, filtered: the outputs of this cycle, to ``pid_commit``.

    With e = r - y (setpoint r, measurement y), at each cycle k::

        P_k = Kp e_k
        D_k = a D_(k-1) - (1 - a) Kd (y_k - y_(k-1)) / dt,   a = exp(-dt / T_f)
        u_k = P_k + I_k + D_k,                              output_k = clip(u_k)

    The derivative acts on -y, not on e, so a setpoint step gives no derivative kick; the
    filter is exact for a measurement linear within the cycle.
    """
    y = measurement
    e = setpoint - y
    y_prev = y if math.isnan(state.y_prev) else state.y_prev  # first cycle: no derivative
    if params.kd == 0.0 and state.d == 0.0 and math.isfinite((y - y_prev) / dt):
        d = 0.0  # no derivative action and none left to decay: exactly 0, without the filter's exp
    else:
        a = math.exp(-dt / params.t_filter) if params.t_filter > 0.0 else 0.0
        d = a * state.d - (1.0 - a) * params.kd * (y - y_prev) / dt
    pe = params.kp * e
    u = pe + state.i + d
    return PIDOutputs(pe, state.i, d, u, clip(u, params.u_min, params.u_max), e, y)


@inline_kernel
def pid_commit(dt: float, state: PIDState, out: PIDOutputs, applied: float, params: PIDParams) -> PIDState:
    """Finish the cycle evaluated as ``out``: integrate, with back-calculation from the output ``applied``.

    ``I_(k+1) = I_k + dt Ki e_k + min(kaw dt, 1) (applied_k - u_k)``. ``applied`` is the
    output actually applied to the plant; the term ``kaw (applied - u)`` is the
    back-calculation ``u_aw = kaw/ki (applied - u)`` of the integrated error, written on
    I = Ki * integral(e). It stops wind-up under saturation and lets the PID track an
    externally chosen output (min-select). Under a held output the PID settles at
    ``u = applied + Ki e / kaw``. With ``kaw = Ki / Kp`` (tracking time constant = Ti) the
    update becomes ``I_(k+1) = I_k + (dt / Ti) (applied_k - I_k - D_k)``: the external reset
    feedback of override control, for which a saturated or losing PID sits exactly ``Kp e``
    away from the applied output and comes back exactly when its error crosses zero. A faster
    kaw brings it back early while its error is still shrinking. ``kaw dt`` is capped at 1:
    forward Euler would otherwise overshoot the applied output.
    """
    gain = minimum(params.kaw * dt, 1.0)
    return PIDState(state.i + dt * params.ki * out.error + gain * (applied - out.u), out.d, out.measurement)


@inline_kernel
def pid_step(
    dt: float, state: PIDState, setpoint: float, measurement: float, params: PIDParams
) -> tuple[PIDState, PIDOutputs]:
    """One cycle of ``dt`` (s) of the PID tracking its own clipped output."""
    out = pid_evaluate(dt, state, setpoint, measurement, params)
    return pid_commit(dt, state, out, out.output, params), out


# ------------------------------------------------------------------------------- MinSelect


class MinSelectParams(NamedTuple):
    """The PIDs of S1, S2, S3 and the range [s_min, s_max] of S."""

    s1: PIDParams
    s2: PIDParams
    s3: PIDParams
    s_min: float
    s_max: float


class MinSelectState(NamedTuple):
    """The states of the PIDs of S1, S2, S3."""

    s1: PIDState
    s2: PIDState
    s3: PIDState


class MinSelectOutputs(NamedTuple):
    """S = min(S1, S2, S3) clipped to its range, each S_i clipped, the index (0, 1, 2) of the smallest, and 1.0 where forced."""

    output: float
    s1: float
    s2: float
    s3: float
    selected: float
    forced: float


@inline_kernel
def _argmin3(t1: float, t2: float, t3: float) -> int:
    """``np.argmin`` of three floats: the first smallest, or the first NaN."""
    best, v = 0, t1
    if not math.isnan(v) and (t2 < v or math.isnan(t2)):
        best, v = 1, t2
    if not math.isnan(v) and (t3 < v or math.isnan(t3)):
        best = 2
    return best


@inline_kernel
def min_select_reset(output: float, ff1: float, ff2: float, ff3: float) -> MinSelectState:
    """A bumpless start at S = ``output``: every PID's integral set to ``output - ff_i``."""
    return MinSelectState(pid_reset(output - ff1), pid_reset(output - ff2), pid_reset(output - ff3))


@inline_kernel
def min_select_step(
    dt: float,
    state: MinSelectState,
    setpoints: tuple[float, float, float],
    measurements: tuple[float, float, float],
    feedforwards: tuple[float, float, float],
    force: bool,
    forced_value: float,
    params: MinSelectParams,
) -> tuple[MinSelectState, MinSelectOutputs]:
    """Override (min-select) control: S = min_i (ff_i + u_i), with tracking of the applied S.

    The PIDs that lose the selection must not wind up: each is committed with the output
    actually applied, ``applied_i = S - ff_i``, so its integral tracks the selected output
    (external reset feedback, the classic override scheme; how it settles and takes over:
    ``pid_commit``). Where ``force`` holds, S = ``forced_value`` whatever the PIDs say (the
    crash stop's idle), and they track it.
    """
    r1, r2, r3 = setpoints
    y1, y2, y3 = measurements
    ff1, ff2, ff3 = feedforwards
    o1 = pid_evaluate(dt, state.s1, r1, y1, params.s1)
    o2 = pid_evaluate(dt, state.s2, r2, y2, params.s2)
    o3 = pid_evaluate(dt, state.s3, r3, y3, params.s3)
    t1, t2, t3 = ff1 + o1.u, ff2 + o2.u, ff3 + o3.u
    lo, hi = params.s_min, params.s_max
    s = forced_value if force else clip(minimum(minimum(t1, t2), t3), lo, hi)
    new = MinSelectState(
        pid_commit(dt, state.s1, o1, s - ff1, params.s1),
        pid_commit(dt, state.s2, o2, s - ff2, params.s2),
        pid_commit(dt, state.s3, o3, s - ff3, params.s3),
    )
    out = MinSelectOutputs(
        s, clip(t1, lo, hi), clip(t2, lo, hi), clip(t3, lo, hi), float(_argmin3(t1, t2, t3)), 1.0 if force else 0.0
    )
    return new, out


# -------------------------------------------------------------------------- PitchReduction


class PitchReductionParams(NamedTuple):
    """Pitch reduction PID on the shaft over-torque (N m -> P/D) and its limits.

    ``kp`` (P/D per N m), ``ki`` (P/D per N m s), ``kd`` (P/D s per N m), ``t_filter`` (s),
    ``kaw`` (1/s), ``delta_phi`` (P/D) the largest reduction, ``shaft_torque_limit`` QS_lim (N m).
    """

    kp: float
    ki: float
    kd: float
    t_filter: float
    kaw: float
    delta_phi: float
    shaft_torque_limit: float


@inline_kernel
def pitch_reduction_step(
    dt: float, state: PIDState, shaft_torque: float, params: PitchReductionParams
) -> tuple[PIDState, PIDOutputs]:
    """Pitch reduction for shaft over-torque, eqs. 5-7: phi = phi_c - phi_r, 0 <= phi_r <= delta_phi (``output``, P/D).

    The paper writes phi_r = Kp e3 + Ki int(e3) + Kd de3/dt with e3 = QS_lim - QS and then
    saturates it to [0, delta_phi]; taken literally the reduction would act when the shaft is
    under-loaded. We run the PID on -e3 = QS - QS_lim (equivalently, eq. 6 with negative
    gains), so phi_r grows while QS > QS_lim and decays back to 0 when it is not (ours,
    PAPER_NOTES 2). The derivative acts on QS (a step of QS_lim gives no kick) and the
    back-calculation from the clipped output keeps the integral inside [0, delta_phi], so the
    reduction starts at once on the next over-torque; with ``kaw = Ki / Kp`` it also stays at
    zero while QS rises toward QS_lim (a faster kaw would cut pitch early, see ``pid_commit``).
    The state is the PID's; ``pid_reset(0.0)`` is phi_r = 0.
    """
    # the PID of eq. 6 with the saturation of eq. 7, [0, delta_phi]
    pid = PIDParams(params.kp, params.ki, params.kd, params.t_filter, params.kaw, 0.0, params.delta_phi)
    return pid_step(dt, state, -params.shaft_torque_limit, -shaft_torque, pid)


# ------------------------------------------------------------------------------ PitchServo


class PitchServoParams(NamedTuple):
    """Pitch servo: ``gain`` (valve opening per P/D of error) and ``dead_band`` (P/D)."""

    gain: float
    dead_band: float


@inline_kernel
def pitch_servo_law(pitch_setpoint: float, pitch: float, params: PitchServoParams) -> float:
    """Pitch servo loop: valve command u_pitch = clip(K dz(phi_sp - phi), -1, 1), static.

    dz is a continuous dead zone, dz(e) = sign(e) max(|e| - dead_band, 0). A proportional law
    suffices because the hydraulic actuator integrates the valve opening (piston speed is
    about proportional to the oil flow, eq. 12), so the loop is type 1 and has no steady
    error beyond the dead band; an integral term would only add overshoot. The dead band
    stops the valve hunting on measurement noise and the mechanism's backlash; it is kept
    below the usual pitch-indication accuracy of a CPP (about +-0.5 deg blade angle).
    """
    e = pitch_setpoint - pitch
    return clip(params.gain * sign(e) * maximum(abs(e) - params.dead_band, 0.0), -1.0, 1.0)


# -------------------------------------------------------------------------- IncrementalPID


class IncrementalPIDParams(NamedTuple):
    """Velocity-form PID: ``kp`` (out/err), ``ki`` (out/(err s)), ``kd`` (out s/err), ``direction`` (+1 or -1)."""

    kp: float
    ki: float
    kd: float
    direction: float = 1.0


class IncrementalPIDState(NamedTuple):
    """The accumulated output u and the errors e_(k-1), e_(k-2); all zero at a reset."""

    u: float
    e1: float
    e2: float


@inline_kernel
def incremental_pid_step(
    dt: float, state: IncrementalPIDState, error: float, lo: float, hi: float, run: bool, params: IncrementalPIDParams
) -> tuple[IncrementalPIDState, float]:
    """Incremental (velocity-form) PID whose accumulated output u moves only one way; u.

    Each cycle where ``run`` holds (elsewhere the state is held)::

        du_k = Kp (e_k - e_(k-1)) + Ki dt e_k + Kd (e_k - 2 e_(k-1) + e_(k-2)) / dt
        du_k = direction * max(direction * du_k, 0)
        u_k  = clip(u_(k-1) + du_k, lo, hi)

    With a zero input the output holds (only the integral keeps moving it), and it never moves
    back against ``direction``: this is the pitch "freezing" of the adaptive logics. The
    one-sided increments are ours (PAPER_NOTES 3): with plain P action the setpoint would drop
    back by Kp e when the input returns to zero, which is not a freeze.
    """
    if not run:
        return state, state.u
    e, e1, e2 = error, state.e1, state.e2
    du = params.kp * (e - e1) + params.ki * dt * e + params.kd * (e - 2.0 * e1 + e2) / dt
    du = params.direction * maximum(params.direction * du, 0.0)
    u = clip(state.u + du, lo, maximum(lo, hi))
    return IncrementalPIDState(u, e, e1), u
