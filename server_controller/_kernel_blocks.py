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
    lookup_table(lever_pct, table) -> float                        blocks.lookup_table, table (21,)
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
