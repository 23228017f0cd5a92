"""The standard propulsion control blocks of Altosole & Martelli (2017), Fig. 1, eqs. 1-7.

Every block is a small class with explicit state and one ``step(dt, ...)`` method, like a PLC
function block: elementwise over arrays of any shape (the ship controller uses ``(B, 2)``,
batch x side), parameters broadcastable against the state, ``dt`` (s) always passed in, no
clock, no I/O, no branching on element values. Units are SI except the bridge lever, which
is a percentage (-100 % full astern ... +100 % full ahead) because the ramps and the
combinator tables are defined on it.

Blocks:
    Ramp           rate limiter, up/down slopes per lever range (the paper's ramps)
    Combinator     21-point lever tables of n_c and phi_c, two modes, bumpless mode change
    PID            eq. 1, derivative on measurement, back-calculation anti-windup, tracking
    MinSelect      S = min(S1, S2, S3) override control with tracking of the applied output
    PitchReduction eqs. 5-7, phi_r in [0, delta_phi] from a PID on the shaft over-torque
    PitchServo     pitch setpoint vs measured pitch -> proportional valve command u_pitch
    IncrementalPID velocity-form PID whose increments have one sign (the adaptive logics)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

__all__ = [
    "LEVER_POINTS_PCT",
    "LEVER_RANGE_EDGES_PCT",
    "Combinator",
    "CombinatorParams",
    "IncrementalPID",
    "IncrementalPIDParams",
    "MinSelect",
    "MinSelectOutputs",
    "PID",
    "PIDOutputs",
    "PIDParams",
    "PitchReduction",
    "PitchReductionParams",
    "PitchServo",
    "PitchServoParams",
    "Ramp",
    "RampParams",
    "lookup_table",
    "move_toward",
    "nondecreasing_table_inverse",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

LEVER_POINTS_PCT: FloatArray = np.arange(-100.0, 101.0, 10.0)
"""The 21 telegraph steps (%): 10 astern, zero thrust, 10 ahead (paper section 3)."""

LEVER_RANGE_EDGES_PCT: FloatArray = LEVER_POINTS_PCT
"""Edges of the 20 lever step intervals (%) on which the ramps select their slopes."""

_LEVER_STEP_PCT = 10.0  # spacing of the telegraph steps (%)


def _f(x: npt.ArrayLike) -> FloatArray:
    """``x`` as a float64 array (no copy when it already is one)."""
    return np.asarray(x, dtype=np.float64)


def _take_last(table: FloatArray, index: npt.NDArray[np.intp]) -> FloatArray:
    """Pick ``table[..., index]`` elementwise, broadcasting the table's leading axes against ``index``."""
    if table.ndim == 1:
        return table[index]
    nd = max(table.ndim - 1, index.ndim)
    t = table.reshape((1,) * (nd + 1 - table.ndim) + table.shape)
    i = np.reshape(index, (1,) * (nd - index.ndim) + index.shape + (1,))
    return np.take_along_axis(t, i, axis=-1)[..., 0]


def move_toward(value: npt.ArrayLike, target: npt.ArrayLike, max_step: npt.ArrayLike) -> FloatArray:
    """Move ``value`` toward ``target`` by at most ``max_step`` (>= 0), landing on it exactly."""
    v, t, m = _f(value), _f(target), _f(max_step)
    return np.where(np.abs(t - v) <= m, t, v + np.sign(t - v) * m)


def lookup_table(lever_pct: npt.ArrayLike, table: FloatArray) -> FloatArray:
    """Linear interpolation of a 21-point lever table, exact at the telegraph steps.

    Args:
        lever_pct: lever position (%), clipped to [-100, 100]; any shape.
        table: values at ``LEVER_POINTS_PCT`` along the last axis (21), leading axes
            broadcastable against ``lever_pct``.

    Returns:
        table(lever) elementwise, ``y_k + f (y_(k+1) - y_k)``: exact at the nodes (including
        +100 %) and on flat segments.
    """
    lever = np.clip(_f(lever_pct), -100.0, 100.0)
    k = np.clip(np.floor((lever + 100.0) / _LEVER_STEP_PCT), 0, 20).astype(np.intp)
    frac = (lever - LEVER_POINTS_PCT[k]) / _LEVER_STEP_PCT
    y0 = _take_last(table, k)
    return y0 + frac * (_take_last(table, np.minimum(k + 1, 20)) - y0)


def nondecreasing_table_inverse(value: npt.ArrayLike, table: FloatArray, hint_pct: npt.ArrayLike) -> FloatArray:
    """The lever (%) at which a non-decreasing 21-point table takes ``value``, nearest ``hint_pct``.

    Where the table is flat the levers giving ``value`` form an interval [L_lo, L_hi]; the
    result is ``clip(hint, L_lo, L_hi)``, so the lever closest to the hint is chosen. Values
    below (above) the table give -100 % (+100 %).
    """
    v = _f(value)[..., None]
    lead = np.broadcast_shapes(table.shape[:-1], v.shape[:-1])
    y = np.broadcast_to(table, lead + (21,))
    v = np.broadcast_to(v, lead + (1,))
    ge, le = y >= v, y <= v
    j = np.where(ge.any(-1), np.argmax(ge, axis=-1), 20)  # first node with y >= v
    k = np.where(le.any(-1), 20 - np.argmax(le[..., ::-1], axis=-1), 0)  # last node with y <= v
    v0 = v[..., 0]
    lo = _segment_lever(y, np.maximum(j - 1, 0), v0)
    lo = np.where(j == 0, -100.0, lo)
    hi = _segment_lever(y, np.minimum(k, 19), v0)
    hi = np.where(k == 20, 100.0, np.where(le.any(-1), hi, -100.0))
    lo = np.where(ge.any(-1), lo, 100.0)
    return np.clip(_f(hint_pct), lo, np.maximum(lo, hi))


def _segment_lever(y: FloatArray, seg: npt.NDArray[np.intp], v: FloatArray) -> FloatArray:
    """Lever (%) where segment ``seg`` of table ``y`` reaches ``v`` (clipped to the segment)."""
    y0, y1 = _take_last(y, seg), _take_last(y, seg + 1)
    rise = y1 - y0
    frac = np.where(rise > 0.0, (v - y0) / np.where(rise > 0.0, rise, 1.0), 0.0)
    return LEVER_POINTS_PCT[seg] + _LEVER_STEP_PCT * np.clip(frac, 0.0, 1.0)


# --------------------------------------------------------------------------------- Ramp


@dataclass(frozen=True)
class RampParams:
    """Ramp slopes per range: ``up[..., k]`` / ``down[..., k]`` (signal units/s) on [edges[k], edges[k+1]].

    ``edges`` (K+1,) are shared by the batch; the slopes have K along their last axis and
    leading axes broadcastable against the ramp's state. All slopes must be > 0.
    """

    edges: FloatArray
    up: FloatArray
    down: FloatArray

    def __post_init__(self) -> None:
        """Check the shapes and signs the exact stepping relies on."""
        k = self.edges.shape[-1] - 1
        if self.edges.ndim != 1 or k < 1 or np.any(np.diff(self.edges) <= 0.0):
            raise ValueError("ramp edges must be a strictly increasing 1-D array of at least 2 values")
        for name in ("up", "down"):
            slopes = getattr(self, name)
            if slopes.shape[-1] != k or np.any(~(slopes > 0.0)):
                raise ValueError(f"ramp {name} slopes must have {k} positive values on the last axis")

    @classmethod
    def rpm_channel(cls, acceleration: npt.ArrayLike, deceleration: npt.ArrayLike) -> RampParams:
        """Slopes of the rpm lever channel from 10 acceleration and 10 deceleration slopes (%/s).

        Slope ``k`` belongs to the lever-magnitude interval [10 k, 10 (k+1)] %, ahead and astern
        alike, because a CPP shaft turns the same way whatever the sign of the lever:
        *acceleration* means the lever moving away from zero (more shaft speed), *deceleration*
        toward zero. On the signed lever this gives, for the astern intervals, up = deceleration
        and down = acceleration (ours: the paper gives only the count, 10 + 10).
        """
        acc, dec = _f(acceleration), _f(deceleration)
        up = np.concatenate([dec[..., ::-1], acc], axis=-1)
        down = np.concatenate([acc[..., ::-1], dec], axis=-1)
        return cls(edges=LEVER_RANGE_EDGES_PCT, up=up, down=down)

    @classmethod
    def pitch_channel(cls, slopes: npt.ArrayLike) -> RampParams:
        """Slopes of the pitch lever channel, one per signed lever step interval (20, %/s).

        Interval ``k`` is [-100 + 10 k, -90 + 10 k] %. The paper counts 20 pitch slopes and no
        separate up/down set, so each applies in both directions (ours).
        """
        s = _f(slopes)
        return cls(edges=LEVER_RANGE_EDGES_PCT, up=s, down=s)


class Ramp:
    """Rate limiter whose slope is chosen by the current output's range and direction of change.

    The output y moves toward the target x at ``up[k]`` when rising and ``down[k]`` when falling,
    k being the range holding y (at an edge, the range entered by the motion). A step that
    crosses an edge continues with the next range's slope for the rest of ``dt``, so the result
    does not depend on the cycle time; the output lands exactly on the target.
    """

    def __init__(self, params: RampParams, shape: tuple[int, ...] = ()) -> None:
        """Create a ramp of state shape ``shape`` with output 0."""
        self.params = params
        self._y = np.zeros(shape)

    @property
    def output(self) -> FloatArray:
        """The ramp's current output (signal units)."""
        return self._y.copy()

    def reset(self, value: npt.ArrayLike = 0.0) -> None:
        """Set the output to ``value`` everywhere."""
        self._y = np.broadcast_to(_f(value), self._y.shape).copy()

    def seed(self, value: npt.ArrayLike, where: npt.ArrayLike) -> None:
        """Set the output to ``value`` where ``where`` is true (bumpless re-entry)."""
        self._y = np.where(where, _f(value), self._y)

    def step(self, dt: float, target: npt.ArrayLike) -> FloatArray:
        """Advance by ``dt`` (s) toward ``target``; returns the new output."""
        edges, k_last = self.params.edges, self.params.edges.size - 2
        x = np.broadcast_to(_f(target), self._y.shape)
        y, remaining = self._y, np.full(self._y.shape, float(dt))
        for _ in range(k_last + 2):  # at most one pass per range crossed
            rising = x > y
            k = np.where(
                rising,
                np.searchsorted(edges, y, side="right") - 1,
                np.searchsorted(edges, y, side="left") - 1,
            )
            k = np.clip(k, 0, k_last)
            rate = np.where(rising, _take_last(self.params.up, k), _take_last(self.params.down, k))
            edge = np.where(
                rising,
                np.where(k == k_last, np.inf, edges[np.minimum(k + 1, k_last + 1)]),
                np.where(k == 0, -np.inf, edges[k]),
            )
            stop = np.where(rising, np.minimum(edge, x), np.maximum(edge, x))
            need = np.abs(stop - y) / rate
            used = np.minimum(need, remaining)
            y = np.where(used >= need, stop, y + np.sign(x - y) * rate * used)
            remaining = remaining - used
            if not np.any((remaining > 0.0) & (y != x)):
                break
        self._y = y
        return y.copy()


# --------------------------------------------------------------------------- Combinator


@dataclass(frozen=True)
class CombinatorParams:
    """Combinator laws: tables of n_c (rev/s) and phi_c (P/D) at the 21 lever steps, per mode.

    ``shaft_speed`` and ``pitch`` have shape (..., 2, 21): mode 0 cruising, mode 1
    manoeuvring, then the lever steps of ``LEVER_POINTS_PCT``. ``transfer_rate_speed``
    (rev/s per s) and ``transfer_rate_pitch`` (P/D per s) are the rates at which the
    outputs move from one mode's table to the other's.
    """

    shaft_speed: FloatArray
    pitch: FloatArray
    transfer_rate_speed: FloatArray
    transfer_rate_pitch: FloatArray

    def table(self, which: str, mode: npt.ArrayLike) -> FloatArray:
        """The 21-point table ``which`` ("shaft_speed" or "pitch") of ``mode`` elementwise, (..., 21)."""
        tables: FloatArray = getattr(self, which)
        m = np.asarray(mode)
        if m.ndim == 0:
            return tables[..., int(m), :]
        return np.where(m[..., None] == 1, tables[..., 1, :], tables[..., 0, :])

    def end(self, which: str, mode: npt.ArrayLike, lever_pct: float) -> FloatArray:
        """Table value of ``which`` at an end stop (``lever_pct`` = -100 or +100) for ``mode``."""
        tables: FloatArray = getattr(self, which)
        j = 0 if lever_pct < 0.0 else 20
        return np.where(_mode_code(mode) == 1, tables[..., 1, j], tables[..., 0, j])


class Combinator:
    """Steady-state combinator laws n_c(L), phi_c(L) with a bumpless change of mode.

    Outputs: ``n_c = table_n[mode](L_n) + o_n``, ``phi_c = table_phi[mode](L_phi) + o_phi``,
    with L_n and L_phi the ramped lever of each channel. The offsets o are zero in steady
    use. At a change of mode the offset takes the jump between the two tables at the
    current lever, ``o += table_old(L) - table_new(L)``, so the outputs are continuous, and
    then ramps to zero at the transfer rates: the outputs move from the old table to the
    new one along a ramp rather than by a jump. The same offsets make the hand-back from
    an adaptive logic bumpless (``align``).
    """

    def __init__(self, params: CombinatorParams, shape: tuple[int, ...] = ()) -> None:
        """Create a combinator of state shape ``shape`` in cruising mode, offsets zero."""
        self.params = params
        self._mode = np.zeros(shape, dtype=np.int64)
        self._o_n = np.zeros(shape)
        self._o_phi = np.zeros(shape)

    @property
    def offsets(self) -> tuple[FloatArray, FloatArray]:
        """The transfer offsets (o_n rev/s, o_phi P/D) still being ramped out."""
        return self._o_n.copy(), self._o_phi.copy()

    def reset(self, mode: npt.ArrayLike = 0) -> None:
        """Set the mode (0 cruising, 1 manoeuvring) and clear the offsets."""
        self._mode = np.broadcast_to(_mode_code(mode), self._mode.shape).copy()
        self._o_n = np.zeros(self._mode.shape)
        self._o_phi = np.zeros(self._mode.shape)

    def lookup(
        self, lever_n: npt.ArrayLike, lever_phi: npt.ArrayLike, mode: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Pure table values (n_c rev/s, phi_c P/D) at the given levers (%) and mode, no offsets."""
        m = _mode_code(mode)
        n = lookup_table(lever_n, self.params.table("shaft_speed", m))
        phi = lookup_table(lever_phi, self.params.table("pitch", m))
        return n, phi

    def lever_for_pitch(self, phi: npt.ArrayLike, mode: npt.ArrayLike, hint_pct: npt.ArrayLike) -> FloatArray:
        """Lever (%) whose table pitch is ``phi`` (nearest ``hint_pct`` where the table is flat)."""
        return nondecreasing_table_inverse(phi, self.params.table("pitch", _mode_code(mode)), hint_pct)

    def align(
        self,
        mode: npt.ArrayLike,
        lever_n: npt.ArrayLike,
        lever_phi: npt.ArrayLike,
        n_target: npt.ArrayLike,
        phi_target: npt.ArrayLike,
        where_n: npt.ArrayLike,
        where_phi: npt.ArrayLike,
    ) -> None:
        """Set the offsets so that the outputs at these levers equal the targets (where asked).

        Used when the standard chain takes the setpoints back from an adaptive logic: the
        offsets then ramp out at the transfer rates, as after a change of mode. The mode is
        taken where either channel is aligned; a channel that is not, in a cycle whose mode
        changed (a crash stop hands back the pitch alone), takes here the jump between the
        two tables that ``step`` would have given it, so that it too stays continuous.
        """
        m = _mode_code(mode)
        n_tab, phi_tab = self.lookup(lever_n, lever_phi, m)
        o_n, o_phi = self._o_n, self._o_phi
        aligned = np.logical_or(where_n, where_phi)
        switched = aligned & (m != self._mode)
        if np.any(switched):  # aggregate test only: the old tables are looked up when needed
            n_old, phi_old = self.lookup(lever_n, lever_phi, self._mode)
            o_n = np.where(switched & ~np.asarray(where_n, dtype=bool), o_n + n_old - n_tab, o_n)
            o_phi = np.where(switched & ~np.asarray(where_phi, dtype=bool), o_phi + phi_old - phi_tab, o_phi)
        self._o_n = np.where(where_n, _f(n_target) - n_tab, o_n)
        self._o_phi = np.where(where_phi, _f(phi_target) - phi_tab, o_phi)
        self._mode = np.where(aligned, m, self._mode)

    def step(
        self, dt: float, lever_n: npt.ArrayLike, lever_phi: npt.ArrayLike, mode: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Advance by ``dt`` (s); returns (n_c rev/s, phi_c P/D) at the ramped levers (%)."""
        m = np.broadcast_to(_mode_code(mode), self._mode.shape)
        changed = m != self._mode
        n_new, phi_new = self.lookup(lever_n, lever_phi, m)
        o_n, o_phi = self._o_n, self._o_phi
        if np.any(changed):  # aggregate test only: the old tables are looked up when needed
            n_old, phi_old = self.lookup(lever_n, lever_phi, self._mode)
            o_n = np.where(changed, o_n + n_old - n_new, o_n)
            o_phi = np.where(changed, o_phi + phi_old - phi_new, o_phi)
        self._o_n = move_toward(o_n, 0.0, self.params.transfer_rate_speed * dt)
        self._o_phi = move_toward(o_phi, 0.0, self.params.transfer_rate_pitch * dt)
        self._mode = m.copy()
        return n_new + self._o_n, phi_new + self._o_phi


def _mode_code(mode: npt.ArrayLike) -> IntArray:
    """Propulsion mode as integer codes: 0 cruising, 1 manoeuvring (any value >= 0.5)."""
    return np.where(_f(mode) >= 0.5, 1, 0).astype(np.int64)


# ---------------------------------------------------------------------------------- PID


@dataclass(frozen=True)
class PIDParams:
    """Gains and limits of one PID (eq. 1); all broadcastable against the state.

    ``kp`` (output/error), ``ki`` (output/(error s)), ``kd`` (output s/error),
    ``t_filter`` (s) derivative filter time constant (0: unfiltered difference),
    ``kaw`` (1/s) back-calculation (tracking) gain, ``u_min``/``u_max`` output limits.
    """

    kp: FloatArray
    ki: FloatArray
    kd: FloatArray
    t_filter: FloatArray
    kaw: FloatArray
    u_min: FloatArray
    u_max: FloatArray

    @classmethod
    def of(
        cls,
        kp: npt.ArrayLike,
        ki: npt.ArrayLike = 0.0,
        kd: npt.ArrayLike = 0.0,
        t_filter: npt.ArrayLike = 0.0,
        kaw: npt.ArrayLike = 0.0,
        u_min: npt.ArrayLike = -np.inf,
        u_max: npt.ArrayLike = np.inf,
    ) -> PIDParams:
        """Build from scalars or arrays (converted to float64)."""
        return cls(*(_f(v) for v in (kp, ki, kd, t_filter, kaw, u_min, u_max)))


@dataclass(frozen=True)
class PIDOutputs:
    """One PID evaluation: P, I, D, their sum ``u``, ``output = clip(u)``, the error e and the measurement y."""

    p: FloatArray
    i: FloatArray
    d: FloatArray
    u: FloatArray
    output: FloatArray
    error: FloatArray
    measurement: FloatArray


class PID:
    """PID of eq. 1 with derivative on the measurement, filtered, and back-calculation anti-windup.

    With e = r - y (setpoint r, measurement y), at each cycle k::

        P_k = Kp e_k
        D_k = a D_(k-1) - (1 - a) Kd (y_k - y_(k-1)) / dt,   a = exp(-dt / T_f)
        u_k = P_k + I_k + D_k,                              output_k = clip(u_k)
        I_(k+1) = I_k + dt Ki e_k + min(kaw dt, 1) (applied_k - u_k)

    The derivative acts on -y, not on e, so a setpoint step gives no derivative kick; the
    filter is exact for a measurement linear within the cycle. ``applied`` is the output
    actually applied to the plant (default: the PID's own clipped output); the term
    ``kaw (applied - u)`` is the back-calculation ``u_aw = kaw/ki (applied - u)`` of the
    integrated error, written on I = Ki * integral(e). It stops wind-up under saturation and
    lets the PID track an externally chosen output (min-select). Under a held output the
    PID settles at ``u = applied + Ki e / kaw``. With ``kaw = Ki / Kp`` (tracking time
    constant = Ti) the update becomes ``I_(k+1) = I_k + (dt / Ti) (applied_k - I_k - D_k)``:
    the external reset feedback of override control, for which a saturated or losing PID
    sits exactly ``Kp e`` away from the applied output and comes back exactly when its error
    crosses zero. A faster kaw brings it back early while its error is still shrinking.
    ``kaw dt`` is capped at 1: forward Euler would otherwise overshoot the applied output.
    """

    def __init__(self, params: PIDParams, shape: tuple[int, ...] = ()) -> None:
        """Create a PID of state shape ``shape`` with zero integral."""
        self.params = params
        self._i = np.zeros(shape)
        self._d = np.zeros(shape)
        self._y_prev = np.full(shape, np.nan)

    @property
    def integral(self) -> FloatArray:
        """The integral term I (output units) that the next cycle will use."""
        return self._i.copy()

    def reset(self, integral: npt.ArrayLike = 0.0) -> None:
        """Set the integral term (output units) and forget the measurement history."""
        self._i = np.broadcast_to(_f(integral), self._i.shape).copy()
        self._d = np.zeros(self._i.shape)
        self._y_prev = np.full(self._i.shape, np.nan)

    def evaluate(self, dt: float, setpoint: npt.ArrayLike, measurement: npt.ArrayLike) -> PIDOutputs:
        """The outputs this cycle gives, without changing the state (``commit`` them after)."""
        prm = self.params
        y = np.broadcast_to(_f(measurement), self._i.shape)
        e = _f(setpoint) - y
        y_prev = np.where(np.isnan(self._y_prev), y, self._y_prev)
        tf = prm.t_filter
        a = np.where(tf > 0.0, np.exp(-dt / np.where(tf > 0.0, tf, 1.0)), 0.0)
        d = a * self._d - (1.0 - a) * prm.kd * (y - y_prev) / dt
        p = prm.kp * e
        u = p + self._i + d
        return PIDOutputs(
            p=p, i=self._i.copy(), d=d, u=u, output=np.clip(u, prm.u_min, prm.u_max), error=e, measurement=y
        )

    def commit(self, dt: float, out: PIDOutputs, applied: npt.ArrayLike | None = None) -> None:
        """Finish the cycle evaluated as ``out``: integrate, with back-calculation from ``applied``."""
        a = out.output if applied is None else _f(applied)
        gain = np.minimum(self.params.kaw * dt, 1.0)
        self._i = self._i + dt * self.params.ki * out.error + gain * (a - out.u)
        self._d = out.d
        self._y_prev = out.measurement.copy()

    def step(
        self,
        dt: float,
        setpoint: npt.ArrayLike,
        measurement: npt.ArrayLike,
        applied: npt.ArrayLike | None = None,
    ) -> PIDOutputs:
        """Advance one cycle of ``dt`` (s); ``applied`` is the output actually applied (tracking)."""
        out = self.evaluate(dt, setpoint, measurement)
        self.commit(dt, out, applied)
        return out


# ---------------------------------------------------------------------------- MinSelect


@dataclass(frozen=True)
class MinSelectOutputs:
    """Governor setpoint S = min(S1, S2, S3) clipped to its range, each S_i, and the winner.

    ``candidates`` has the S_i (feedforward + PID output, clipped) on its last axis;
    ``selected`` is the index (0, 1, 2) of the smallest; ``forced`` marks elements where an
    external value (crash-stop idle) replaced the minimum.
    """

    output: FloatArray
    candidates: FloatArray
    selected: IntArray
    forced: BoolArray


class MinSelect:
    """Override (min-select) control: S = min_i (ff_i + u_i), with tracking of the applied S.

    The PIDs that lose the selection must not wind up: each is stepped with the output
    actually applied, ``applied_i = S - ff_i``, so its integral tracks the selected output
    (external reset feedback, the classic override scheme). A losing PID settles at
    ``S + Ki e / kaw``, i.e. ``S + Kp e`` with ``kaw = Ki / Kp``, and takes over bumplessly
    when its error reaches zero.
    """

    def __init__(self, pids: tuple[PID, ...], s_min: float = 0.0, s_max: float = 1.0) -> None:
        """Select among ``pids`` (S1, S2, S3 in the paper); S is clipped to [s_min, s_max]."""
        self.pids = pids
        self.s_min, self.s_max = s_min, s_max

    def reset(self, output: npt.ArrayLike = 0.0, feedforwards: tuple[npt.ArrayLike, ...] | None = None) -> None:
        """Start bumplessly at ``output``: every PID's integral is set to ``output - ff_i``."""
        ffs = feedforwards if feedforwards is not None else (0.0,) * len(self.pids)
        for pid, ff in zip(self.pids, ffs, strict=True):
            pid.reset(_f(output) - _f(ff))

    def step(
        self,
        dt: float,
        setpoints: tuple[npt.ArrayLike, ...],
        measurements: tuple[npt.ArrayLike, ...],
        feedforwards: tuple[npt.ArrayLike, ...] | None = None,
        force: npt.ArrayLike = False,
        forced_value: npt.ArrayLike = 0.0,
    ) -> MinSelectOutputs:
        """Advance one cycle of ``dt`` (s).

        Args:
            dt: cycle time (s).
            setpoints: r_i per PID (e.g. n_c, QE_lim, QS_lim).
            measurements: y_i per PID (e.g. n, QE, QS).
            feedforwards: ff_i added to each PID output (default 0).
            force: where true, S = ``forced_value`` whatever the PIDs say (and they track it).
            forced_value: the forced S.

        Returns:
            S, the S_i, the index of the selected PID and the forced mask.
        """
        ffs = feedforwards if feedforwards is not None else (0.0,) * len(self.pids)
        pending = [pid.evaluate(dt, r, y) for pid, r, y in zip(self.pids, setpoints, measurements, strict=True)]
        totals = np.stack(
            [np.broadcast_to(_f(ff) + o.u, pending[0].u.shape) for ff, o in zip(ffs, pending, strict=True)], axis=-1
        )
        selected = np.argmin(totals, axis=-1).astype(np.int64)
        forced = np.broadcast_to(np.asarray(force, dtype=bool), selected.shape)
        s = np.where(forced, _f(forced_value), np.clip(np.min(totals, axis=-1), self.s_min, self.s_max))
        for pid, out, ff in zip(self.pids, pending, ffs, strict=True):
            pid.commit(dt, out, applied=s - _f(ff))
        candidates = np.clip(totals, self.s_min, self.s_max)
        return MinSelectOutputs(output=s, candidates=candidates, selected=selected, forced=forced.copy())


# ----------------------------------------------------------------------- PitchReduction


@dataclass(frozen=True)
class PitchReductionParams:
    """Pitch reduction PID on the shaft over-torque (N m -> P/D) and its limits.

    ``kp`` (P/D per N m), ``ki`` (P/D per N m s), ``kd`` (P/D s per N m), ``t_filter`` (s),
    ``kaw`` (1/s), ``delta_phi`` (P/D) the largest reduction, ``shaft_torque_limit`` QS_lim (N m).
    """

    kp: FloatArray
    ki: FloatArray
    kd: FloatArray
    t_filter: FloatArray
    kaw: FloatArray
    delta_phi: FloatArray
    shaft_torque_limit: FloatArray

    def pid(self) -> PIDParams:
        """The PID of eq. 6 with the saturation of eq. 7, [0, delta_phi]."""
        return PIDParams(
            self.kp, self.ki, self.kd, self.t_filter, self.kaw, np.zeros_like(self.delta_phi), self.delta_phi
        )


class PitchReduction:
    """Pitch reduction for shaft over-torque, eqs. 5-7: phi = phi_c - phi_r, 0 <= phi_r <= delta_phi.

    The paper writes phi_r = Kp e3 + Ki int(e3) + Kd de3/dt with e3 = QS_lim - QS and then
    saturates it to [0, delta_phi]; taken literally the reduction would act when the shaft is
    under-loaded. We run the PID on -e3 = QS - QS_lim (equivalently, eq. 6 with negative
    gains), so phi_r grows while QS > QS_lim and decays back to 0 when it is not (ours,
    PAPER_NOTES 2). The derivative acts on QS (a step of QS_lim gives no kick) and the
    back-calculation from the clipped output keeps the integral inside [0, delta_phi], so the
    reduction starts at once on the next over-torque; with ``kaw = Ki / Kp`` it also stays at
    zero while QS rises toward QS_lim (a faster kaw would cut pitch early, see ``PID``).
    """

    def __init__(self, params: PitchReductionParams, shape: tuple[int, ...] = ()) -> None:
        """Create the block of state shape ``shape`` with phi_r = 0."""
        self.params = params
        self._pid = PID(params.pid(), shape)

    def reset(self) -> None:
        """phi_r back to zero, measurement history cleared."""
        self._pid.reset(0.0)

    def step(self, dt: float, shaft_torque: npt.ArrayLike) -> PIDOutputs:
        """Advance by ``dt`` (s) with the measured shaft torque QS (N m); ``output`` is phi_r (P/D)."""
        return self._pid.step(dt, -self.params.shaft_torque_limit, -_f(shaft_torque))


# --------------------------------------------------------------------------- PitchServo


@dataclass(frozen=True)
class PitchServoParams:
    """Pitch servo: ``gain`` (valve opening per P/D of error) and ``dead_band`` (P/D)."""

    gain: FloatArray
    dead_band: FloatArray


class PitchServo:
    """Pitch servo loop: valve command u_pitch = clip(K dz(phi_sp - phi), -1, 1).

    dz is a continuous dead zone, dz(e) = sign(e) max(|e| - dead_band, 0). A proportional law
    suffices because the hydraulic actuator integrates the valve opening (piston speed is
    about proportional to the oil flow, eq. 12), so the loop is type 1 and has no steady
    error beyond the dead band; an integral term would only add overshoot. The dead band
    stops the valve hunting on measurement noise and the mechanism's backlash; it is kept
    below the usual pitch-indication accuracy of a CPP (about +-0.5 deg blade angle).
    Stateless; ``step`` and ``reset`` keep the block interface.
    """

    def __init__(self, params: PitchServoParams) -> None:
        """Create the servo law (no state)."""
        self.params = params

    def reset(self) -> None:
        """Nothing to reset (the law is static)."""

    def step(self, dt: float, pitch_setpoint: npt.ArrayLike, pitch: npt.ArrayLike) -> FloatArray:
        """Valve command u_pitch in [-1, 1] from the pitch setpoint and measured pitch (P/D)."""
        e = _f(pitch_setpoint) - _f(pitch)
        dz = np.sign(e) * np.maximum(np.abs(e) - self.params.dead_band, 0.0)
        return np.clip(self.params.gain * dz, -1.0, 1.0)


# ----------------------------------------------------------------------- IncrementalPID


@dataclass(frozen=True)
class IncrementalPIDParams:
    """Velocity-form PID: ``kp`` (out/err), ``ki`` (out/(err s)), ``kd`` (out s/err), ``direction`` (+1 or -1)."""

    kp: FloatArray
    ki: FloatArray
    kd: FloatArray
    direction: FloatArray = field(default_factory=lambda: np.ones(()))


class IncrementalPID:
    """Incremental (velocity-form) PID whose accumulated output moves only one way.

    Each cycle::

        du_k = Kp (e_k - e_(k-1)) + Ki dt e_k + Kd (e_k - 2 e_(k-1) + e_(k-2)) / dt
        du_k = direction * max(direction * du_k, 0)
        u_k  = clip(u_(k-1) + du_k, lo, hi)

    With a zero input the output holds (only the integral keeps moving it), and it never moves
    back against ``direction``: this is the pitch "freezing" of the adaptive logics. The
    one-sided increments are ours (PAPER_NOTES 3): with plain P action the setpoint would drop
    back by Kp e when the input returns to zero, which is not a freeze.
    """

    def __init__(self, params: IncrementalPIDParams, shape: tuple[int, ...] = ()) -> None:
        """Create with zero output and zero error history."""
        self.params = params
        self._u = np.zeros(shape)
        self._e1 = np.zeros(shape)
        self._e2 = np.zeros(shape)

    @property
    def output(self) -> FloatArray:
        """The accumulated output u."""
        return self._u.copy()

    def reset(self, where: npt.ArrayLike = True) -> None:
        """Zero the output and the error history where ``where`` is true."""
        self._u = np.where(where, 0.0, self._u)
        self._e1 = np.where(where, 0.0, self._e1)
        self._e2 = np.where(where, 0.0, self._e2)

    def step(
        self, dt: float, error: npt.ArrayLike, lo: npt.ArrayLike, hi: npt.ArrayLike, run: npt.ArrayLike = True
    ) -> FloatArray:
        """Advance by ``dt`` (s) where ``run`` is true (elsewhere hold); returns u clipped to [lo, hi]."""
        prm = self.params
        e = np.broadcast_to(_f(error), self._u.shape)
        du = prm.kp * (e - self._e1) + prm.ki * dt * e + prm.kd * (e - 2.0 * self._e1 + self._e2) / dt
        du = prm.direction * np.maximum(prm.direction * du, 0.0)
        u = np.clip(self._u + du, lo, np.maximum(lo, hi))
        self._u = np.where(run, u, self._u)
        self._e2 = np.where(run, self._e1, self._e2)
        self._e1 = np.where(run, e, self._e1)
        return self._u.copy()
