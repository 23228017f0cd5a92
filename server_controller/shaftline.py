"""One shaftline's propulsion controller, composed of the blocks of the paper's Fig. 1 and section 3.

Signal flow per cycle (each arrow a block of ``server_controller.blocks`` or ``.adaptive``)::

    lever --ramp(rpm)--> L_n ---+                  n_c (or n_bar in a slam start) --+
          --ramp(pitch)-> L_phi +-> combinator --> phi_c --+                         |
                                                            |                         v
    slam start / crash stop ----- pitch reference phi_ref <-+     S1: e1 = n_sp - n (+ feedforward)
                                          |                       S2: e2 = QE_lim - QE
                          pitch reduction phi_r (QS)              S3: e3 = QS_lim - QS
                                          v                             |  min-select (crash stop: idle)
                     phi_sp = phi_ref - phi_r --> pitch servo --> u_pitch   S --> governor

What the automation CPU reads, per shaftline, is ``ShaftMeasurements``; it does not read the
ship's speed or the propeller thrust: no control law here uses them. Engine speed is read
(monitoring) but no law of the paper uses it; the speed loop closes on the shaft speed. What
it writes: the governor setpoint S in [0, 1] (0 idle, 1 rated speed) and the pitch valve
command u_pitch in [-1, 1].

Hand-back from an adaptive logic is bumpless (ours): the pitch ramp is re-seeded at the
lever whose table pitch equals the pitch reference in force (nearest the actual lever
where the table is flat), after a slam start the rpm ramp at the same lever, and the
combinator's transfer offsets absorb what remains and ramp it out (as after a mode change).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from runtime.jit import borrowing_kernel, inline_kernel, kernel
from runtime.scalar import clip
from server_controller.adaptive import (
    LOGIC_CRASH_STOP,
    LOGIC_SLAM_START,
    LOGIC_STANDARD,
    CrashStopParams,
    CrashStopState,
    LeverTriggerParams,
    SlamStartParams,
    SlamStartState,
    crash_stop_reset,
    crash_stop_resume,
    crash_stop_step,
    slam_start_reset,
    slam_start_resume,
    slam_start_step,
)
from server_controller.blocks import (
    COMB_PITCH,
    COMB_SPEED,
    CombinatorParams,
    CombinatorState,
    IncrementalPIDParams,
    MinSelectParams,
    MinSelectState,
    PIDParams,
    PIDState,
    PitchReductionParams,
    PitchServoParams,
    RampParams,
    RampState,
    combinator_align,
    combinator_end,
    combinator_lookup,
    combinator_params,
    combinator_step,
    min_select_reset,
    min_select_step,
    mode_code,
    nondecreasing_table_inverse,
    pid_reset,
    pitch_channel,
    pitch_reduction_step,
    pitch_servo_law,
    ramp_step,
    rpm_channel,
)
from server_controller.config import AutomationConfig

__all__ = [
    "REV_S_PER_RPM",
    "ShaftMeasurements",
    "ShaftlineOutputs",
    "ShaftlineParams",
    "ShaftlineState",
    "shaftline_params",
    "shaftline_reset",
    "shaftline_step",
]

REV_S_PER_RPM = 1.0 / 60.0  # rev/s per rpm


class ShaftMeasurements(NamedTuple):
    """What the automation reads from the field, per shaftline (floats in a step; arrays (B, 2) for a batch)."""

    shaft_speed: Any  # n (rev/s at the propeller)
    pitch: Any  # phi (P/D at 0.7R)
    engine_torque: Any  # QE (N m at the engine)
    shaft_torque: Any  # QS (N m on the propeller shaft)
    engine_speed: Any = math.nan  # (rev/s at the engine), monitoring only


class ShaftlineOutputs(NamedTuple):
    """Commands and the internal signals a designer plots, per shaftline, SI units.

    Commands: ``engine_signal`` S in [0, 1], ``pitch_command`` u_pitch in [-1, 1].
    Setpoints: ``shaft_speed_setpoint`` (rev/s, n_c or n_bar), ``pitch_setpoint`` (P/D, after
    the reduction), ``pitch_reference`` (P/D, before it), ``combinator_shaft_speed`` n_c and
    ``combinator_pitch`` phi_c (standard chain), ``pitch_reduction`` phi_r (P/D), the ramped
    levers (%). Governor: ``s1``, ``s2``, ``s3``, ``selected`` (0, 1, 2), ``idle_forced``
    (crash stop). Logic: ``logic`` (0 standard, 1 slam start, 2 crash stop), ``logic_phase``,
    ``slam_start_error`` and ``crash_stop_error`` (rev/s, the saturated PID inputs). A step
    gives floats (codes and flags too); a batch's arrays (B, 2) have the codes as int64 and
    the flag as bool (``server_controller.ship_controller.outputs_of``).
    """

    engine_signal: Any
    pitch_command: Any
    shaft_speed_setpoint: Any
    pitch_setpoint: Any
    pitch_reference: Any
    combinator_shaft_speed: Any
    combinator_pitch: Any
    pitch_reduction: Any
    lever_speed_ramped: Any
    lever_pitch_ramped: Any
    s1: Any
    s2: Any
    s3: Any
    selected: Any
    idle_forced: Any
    logic: Any
    logic_phase: Any
    slam_start_error: Any
    crash_stop_error: Any


class ShaftlineParams(NamedTuple):
    """Every block's parameters of one shaftline, SI (``shaftline_params`` makes them from a config)."""

    ramp_speed: RampParams
    ramp_pitch: RampParams
    combinator: CombinatorParams
    governor: MinSelectParams  # S1 speed, S2 engine torque, S3 shaft torque
    pitch_reduction: PitchReductionParams
    pitch_servo: PitchServoParams
    slam_start: SlamStartParams
    crash_stop: CrashStopParams
    engine_torque_limit: float  # QE_lim (N m)
    shaft_torque_limit: float  # QS_lim (N m)
    feedforward: bool
    gear_ratio: float  # engine speed / shaft speed (-)
    engine_idle_speed: float  # at S = 0 (rev/s at the engine)
    engine_rated_speed: float  # at S = 1 (rev/s at the engine)
    adaptive: bool
    cycle_time: float  # (s)


class ShaftlineState(NamedTuple):
    """Every block's state of one shaftline, and the setpoints n_sp (rev/s) and phi_ref (P/D) in force last cycle."""

    ramp_n: RampState
    ramp_phi: RampState
    comb: CombinatorState
    governor: MinSelectState
    reduction: PIDState
    slam: SlamStartState
    crash: CrashStopState
    n_sp: float
    phi_ref: float


# ------------------------------------------------------------------------ parameters


def shaftline_params(c: AutomationConfig) -> ShaftlineParams:
    """The parameters of one shaftline from an automation config (rpm to rev/s)."""
    comb, sr, red, ss, cs = c.combinator, c.speed_regulation, c.pitch_reduction, c.slam_start, c.crash_stop
    # With the feedforward the speed PID trims around S_ff, so its own range is [-1, 1].
    speed_pid = _pid(sr, -1.0 if sr.feedforward else 0.0)
    return ShaftlineParams(
        ramp_speed=rpm_channel(c.ramps.rpm_acceleration_pct_per_s, c.ramps.rpm_deceleration_pct_per_s),
        ramp_pitch=pitch_channel(c.ramps.pitch_pct_per_s),
        combinator=combinator_params(
            shaft_speed=np.array([comb.cruising.shaft_speed_rpm, comb.manoeuvring.shaft_speed_rpm]) * REV_S_PER_RPM,
            pitch=[comb.cruising.pitch_ratio, comb.manoeuvring.pitch_ratio],
            transfer_rate_speed=comb.transfer_rate_rpm_per_s * REV_S_PER_RPM,
            transfer_rate_pitch=comb.transfer_rate_pitch_per_s,
        ),
        governor=MinSelectParams(
            speed_pid, _pid(c.engine_torque_protection, 0.0), _pid(c.shaft_torque_protection, 0.0), 0.0, 1.0
        ),
        pitch_reduction=PitchReductionParams(*_gains(red), red.delta_phi, c.limits.shaft_torque_limit_nm),
        pitch_servo=PitchServoParams(c.pitch_servo.gain_per_pitch_ratio, c.pitch_servo.dead_band_pitch_ratio),
        slam_start=SlamStartParams(
            trigger=LeverTriggerParams(1.0, ss.trigger_below_pct, ss.trigger_window_s),
            zero_thrust_pitch=c.zero_thrust_pitch_ratio,
            delta_speed=ss.delta_rpm * REV_S_PER_RPM,
            ramp_rate=ss.rpm_ramp_rpm_per_s * REV_S_PER_RPM,
            pid=IncrementalPIDParams(ss.kp, ss.ki, ss.kd, 1.0),
        ),
        crash_stop=CrashStopParams(
            trigger=LeverTriggerParams(-1.0, cs.trigger_above_pct, cs.trigger_window_s),
            zero_thrust_pitch=c.zero_thrust_pitch_ratio,
            threshold_speed=cs.threshold_rpm * REV_S_PER_RPM,
            pid=IncrementalPIDParams(cs.kp, cs.ki, cs.kd, -1.0),
            idle_band=cs.idle_band_rpm * REV_S_PER_RPM,
        ),
        engine_torque_limit=c.limits.engine_torque_limit_nm,
        shaft_torque_limit=c.limits.shaft_torque_limit_nm,
        feedforward=sr.feedforward,
        gear_ratio=sr.gear_ratio,
        engine_idle_speed=sr.engine_idle_rpm * REV_S_PER_RPM,
        engine_rated_speed=sr.engine_rated_rpm * REV_S_PER_RPM,
        adaptive=c.adaptive,
        cycle_time=c.cycle_time_s,
    )


def _pid(section: Any, u_min: float) -> PIDParams:
    """PIDParams of one governor PID section, output in [u_min, 1]."""
    return PIDParams(*_gains(section), u_min, 1.0)


def _gains(section: Any) -> tuple[float, float, float, float, float]:
    """(Kp, Ki, Kd, filter time (s), kaw) of a PID section; kaw as configured, else Ki/Kp (tracking time constant Ti, see config)."""
    if section.tracking_gain_per_s is not None:
        kaw = section.tracking_gain_per_s
    elif section.ki == 0.0:
        kaw = 0.0
    else:
        # kp = 0 (pure I): track within one cycle (the PID caps kaw dt at 1).
        kaw = section.ki / section.kp if section.kp > 0.0 else math.inf
    return section.kp, section.ki, section.kd, section.derivative_filter_s, kaw


# ----------------------------------------------------------------------- the cycle


@inline_kernel
def _speed_feedforward(n_setpoint: float, p: ShaftlineParams) -> float:
    """S_ff = (n_sp i_gear - n_idle) / (n_rated - n_idle) for n_sp (rev/s), where switched on (ours), else 0."""
    if not p.feedforward:
        return 0.0
    return (n_setpoint * p.gear_ratio - p.engine_idle_speed) / (p.engine_rated_speed - p.engine_idle_speed)


@kernel
def shaftline_reset(
    lever_pct: float,
    mode: float,
    engine_signal: float,
    crash_stop_pitch: float,
    slam_start_speed: float,
    params: ShaftlineParams,
) -> ShaftlineState:
    """A steady start: lever held at ``lever_pct`` (%), ``mode``, governor signal ``engine_signal`` (NaN: the steady one).

    The ramps sit at the lever, the setpoints on the combinator, the standard logic in force,
    and the PIDs' integrals such that S = ``engine_signal`` with zero errors (NaN: the
    feedforward, i.e. the steady signal for n_c, or 0 without it). Where ``crash_stop_pitch``
    (P/D) is finite, the crash stop logic is taken up again from that pitch setpoint
    (``crash_stop_resume``); where ``slam_start_speed`` (rev/s) is finite, the slam start logic
    from that shaft speed setpoint (``slam_start_resume``): a controller's warm restart.
    """
    lever = clip(lever_pct, -100.0, 100.0)
    n_sp, phi_ref = combinator_lookup(lever, lever, mode, params.combinator)
    ff = _speed_feedforward(n_sp, params)
    s0 = clip(ff, 0.0, 1.0) if math.isnan(engine_signal) else engine_signal
    slam, crash = slam_start_reset(lever), crash_stop_reset(lever)
    if math.isfinite(crash_stop_pitch):
        crash = crash_stop_resume(crash, crash_stop_pitch)
    if math.isfinite(slam_start_speed):
        slam = slam_start_resume(slam)
        n_sp = slam_start_speed  # n_bar's start at the first cycle
    return ShaftlineState(
        RampState(lever), RampState(lever), CombinatorState(float(mode_code(mode)), 0.0, 0.0),
        min_select_reset(s0, ff, 0.0, 0.0), pid_reset(0.0), slam, crash, n_sp, phi_ref,
    )  # fmt: skip


@borrowing_kernel
def shaftline_step(
    dt: float, state: ShaftlineState, lever_pct: float, mode: float, meas: ShaftMeasurements, params: ShaftlineParams
) -> tuple[ShaftlineState, ShaftlineOutputs]:
    """One controller cycle of ``dt`` (s) of one shaftline.

    Args:
        dt: cycle time (s).
        state: the shaftline's state after the last cycle.
        lever_pct: bridge lever (%), -100 full astern ... +100 full ahead; clipped.
        mode: 0 cruising, 1 manoeuvring.
        meas: the field measurements of this cycle (floats).
        params: the shaftline's parameters.

    Returns:
        The new state, and the commands and internal signals.
    """
    p = params
    lever = clip(lever_pct, -100.0, 100.0)
    n, phi = meas.shaft_speed, meas.pitch
    n_max = combinator_end(p.combinator, COMB_SPEED, mode, 100.0)
    phi_design = combinator_end(p.combinator, COMB_PITCH, mode, 100.0)
    phi_astern = combinator_end(p.combinator, COMB_PITCH, mode, -100.0)

    slam, ss = slam_start_step(dt, state.slam, lever, n, phi, state.n_sp, n_max, phi_design, p.adaptive, p.slam_start)
    settled = state.ramp_n.y == lever and state.ramp_phi.y == lever and state.comb.o_n == 0.0 and state.comb.o_phi == 0.0
    crash, cs = crash_stop_step(
        dt, state.crash, lever, n, phi, state.phi_ref, phi_astern, settled, p.adaptive, p.crash_stop
    )
    ramp_n, ramp_phi, comb = state.ramp_n, state.ramp_phi, state.comb
    ss_back = ss.released != 0.0
    if ss_back or cs.released != 0.0:  # hand-back to the standard chain, bumpless (module doc)
        seed = nondecreasing_table_inverse(state.phi_ref, p.combinator.table[COMB_PITCH, mode_code(mode)], lever)
        ramp_n = RampState(seed) if ss_back else ramp_n
        ramp_phi = RampState(seed)
        comb = combinator_align(comb, mode, ramp_n.y, seed, state.n_sp, state.phi_ref, ss_back, True, p.combinator)

    ramp_n, lever_n = ramp_step(dt, ramp_n, lever, p.ramp_speed)
    ramp_phi, lever_phi = ramp_step(dt, ramp_phi, lever, p.ramp_pitch)
    comb, (n_c, phi_c) = combinator_step(dt, comb, lever_n, lever_phi, mode, p.combinator)
    ss_on, cs_on = ss.phase == 2.0, cs.phase == 1.0  # the phases in which a logic holds the setpoints
    n_sp = ss.n_bar if ss_on else n_c
    phi_ref = ss.pitch_setpoint if ss_on else (cs.pitch_setpoint if cs_on else phi_c)

    reduction, red = pitch_reduction_step(dt, state.reduction, meas.shaft_torque, p.pitch_reduction)
    phi_sp = phi_ref - red.output
    governor, gov = min_select_step(
        dt, state.governor,
        (n_sp, p.engine_torque_limit, p.shaft_torque_limit),
        (n, meas.engine_torque, meas.shaft_torque),
        (_speed_feedforward(n_sp, p), 0.0, 0.0),
        cs.idle != 0.0, 0.0, p.governor,
    )  # fmt: skip
    u_pitch = pitch_servo_law(phi_sp, phi, p.pitch_servo)

    logic = LOGIC_CRASH_STOP if cs.active != 0.0 else (LOGIC_SLAM_START if ss.active != 0.0 else LOGIC_STANDARD)
    logic_phase = cs.phase if cs.active != 0.0 else ss.phase  # a logic's phase is 0 while it is inactive
    out = ShaftlineOutputs(
        gov.output, u_pitch, n_sp, phi_sp, phi_ref, n_c, phi_c, red.output, lever_n, lever_phi,
        gov.s1, gov.s2, gov.s3, gov.selected, gov.forced, float(logic), logic_phase, ss.error, cs.error,
    )  # fmt: skip
    return ShaftlineState(ramp_n, ramp_phi, comb, governor, reduction, slam, crash, n_sp, phi_ref), out
