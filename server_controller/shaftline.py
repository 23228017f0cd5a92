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

What the automation CPU reads, per shaftline: shaft speed n (rev/s at the propeller), pitch
(P/D at 0.7R), engine torque QE (N m at the engine), shaft torque QS (N m, torsionmeter on
the propeller shaft) and engine speed (rev/s). It does not read the ship's speed or the
propeller thrust: no control law here uses them. Engine speed is read (monitoring) but no
law of the paper uses it; the speed loop closes on the shaft speed. What it writes: the
governor setpoint S in [0, 1] (0 idle, 1 rated speed) and the pitch valve command u_pitch
in [-1, 1].

Hand-back from an adaptive logic is bumpless (ours): the pitch ramp is re-seeded at the
lever whose table pitch equals the pitch reference in force (nearest the actual lever
where the table is flat), after a slam start the rpm ramp at the same lever, and the
combinator's transfer offsets absorb what remains and ramp it out (as after a mode change).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from server_controller.adaptive import (
    LOGIC_CRASH_STOP,
    LOGIC_SLAM_START,
    LOGIC_STANDARD,
    CrashStop,
    CrashStopParams,
    LeverTriggerParams,
    Resume,
    SlamStart,
    SlamStartParams,
)
from server_controller.blocks import (
    PID,
    Combinator,
    CombinatorParams,
    IncrementalPIDParams,
    MinSelect,
    PIDParams,
    PitchReduction,
    PitchReductionParams,
    PitchServo,
    PitchServoParams,
    Ramp,
    RampParams,
)
from server_controller.config import AutomationConfig

__all__ = [
    "ShaftMeasurements",
    "ShaftlineController",
    "ShaftlineOutputs",
    "ShaftlineParams",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

_RPM = 1.0 / 60.0  # rev/s per rpm


@dataclass(frozen=True)
class ShaftMeasurements:
    """What the automation reads from the field, per shaftline (arrays of the controller's shape)."""

    shaft_speed: npt.ArrayLike  # n (rev/s at the propeller)
    pitch: npt.ArrayLike  # phi (P/D at 0.7R)
    engine_torque: npt.ArrayLike  # QE (N m at the engine)
    shaft_torque: npt.ArrayLike  # QS (N m on the propeller shaft)
    engine_speed: npt.ArrayLike = np.nan  # (rev/s at the engine), monitoring only


@dataclass(frozen=True)
class ShaftlineOutputs:
    """Commands and the internal signals a designer plots, per shaftline, SI units.

    Commands: ``engine_signal`` S in [0, 1], ``pitch_command`` u_pitch in [-1, 1].
    Setpoints: ``shaft_speed_setpoint`` (rev/s, n_c or n_bar), ``pitch_setpoint`` (P/D, after
    the reduction), ``pitch_reference`` (P/D, before it), ``combinator_shaft_speed`` n_c and
    ``combinator_pitch`` phi_c (standard chain), ``pitch_reduction`` phi_r (P/D), the ramped
    levers (%). Governor: ``s1``, ``s2``, ``s3``, ``selected`` (0, 1, 2), ``idle_forced``
    (crash stop). Logic: ``logic`` (0 standard, 1 slam start, 2 crash stop), ``logic_phase``,
    ``slam_start_error`` and ``crash_stop_error`` (rev/s, the saturated PID inputs).
    Discrete codes are int64 and flags bool; everything else float64.
    """

    engine_signal: FloatArray
    pitch_command: FloatArray
    shaft_speed_setpoint: FloatArray
    pitch_setpoint: FloatArray
    pitch_reference: FloatArray
    combinator_shaft_speed: FloatArray
    combinator_pitch: FloatArray
    pitch_reduction: FloatArray
    lever_speed_ramped: FloatArray
    lever_pitch_ramped: FloatArray
    s1: FloatArray
    s2: FloatArray
    s3: FloatArray
    selected: IntArray
    idle_forced: BoolArray
    logic: IntArray
    logic_phase: IntArray
    slam_start_error: FloatArray
    crash_stop_error: FloatArray


@dataclass(frozen=True)
class ShaftlineParams:
    """Every block's parameters, SI, broadcastable against the controller's state.

    ``from_configs`` gives arrays of shape (B, 1) (tables (B, 1, ...)) for states (B, sides);
    ``from_config`` gives scalars for any state shape.
    """

    ramp_speed: RampParams
    ramp_pitch: RampParams
    combinator: CombinatorParams
    speed_pid: PIDParams
    engine_torque_pid: PIDParams
    shaft_torque_pid: PIDParams
    pitch_reduction: PitchReductionParams
    pitch_servo: PitchServoParams
    slam_start: SlamStartParams
    crash_stop: CrashStopParams
    engine_torque_limit: FloatArray  # QE_lim (N m)
    shaft_torque_limit: FloatArray  # QS_lim (N m)
    feedforward: BoolArray
    gear_ratio: FloatArray  # engine speed / shaft speed (-)
    engine_idle_speed: FloatArray  # at S = 0 (rev/s at the engine)
    engine_rated_speed: FloatArray  # at S = 1 (rev/s at the engine)
    adaptive: BoolArray
    cycle_time: float  # (s)

    @classmethod
    def from_configs(cls, configs: Sequence[AutomationConfig]) -> ShaftlineParams:
        """Stack B configs into parameters of shape (B, 1): one variant per batch row, both sides alike."""
        if not configs:
            raise ValueError("at least one automation config is needed")
        return _build(configs, (len(configs), 1))

    @classmethod
    def from_config(cls, config: AutomationConfig) -> ShaftlineParams:
        """Parameters of one config as scalars (broadcast to any state shape)."""
        return _build([config], ())

    def speed_feedforward(self, n_setpoint: npt.ArrayLike) -> FloatArray:
        """S_ff = (n_sp i_gear - n_idle) / (n_rated - n_idle), where switched on (ours), else 0."""
        s_ff = (np.asarray(n_setpoint) * self.gear_ratio - self.engine_idle_speed) / (
            self.engine_rated_speed - self.engine_idle_speed
        )
        return np.where(self.feedforward, s_ff, 0.0)


def _build(configs: Sequence[AutomationConfig], lead: tuple[int, ...]) -> ShaftlineParams:
    """Parameters of ``configs`` with leading shape ``lead`` (() for one config)."""
    times = {c.cycle_time_s for c in configs}
    if len(times) != 1:
        raise ValueError(f"all configs of a batch must share one cycle time, got {sorted(times)}")

    def arr(get: Callable[[AutomationConfig], Any], dtype: type = np.float64) -> Any:
        """One value (or list) per config, shaped lead + trailing."""
        values = np.asarray([get(c) for c in configs], dtype=dtype)
        return values.reshape(lead + values.shape[1:])

    comb = [c.combinator for c in configs]
    tables_n = np.asarray([[m.cruising.shaft_speed_rpm, m.manoeuvring.shaft_speed_rpm] for m in comb]) * _RPM
    tables_phi = np.asarray([[m.cruising.pitch_ratio, m.manoeuvring.pitch_ratio] for m in comb])
    ff = arr(lambda c: c.speed_regulation.feedforward, bool)
    ss, cs = (lambda c: c.slam_start), (lambda c: c.crash_stop)
    return ShaftlineParams(
        ramp_speed=RampParams.rpm_channel(
            arr(lambda c: c.ramps.rpm_acceleration_pct_per_s), arr(lambda c: c.ramps.rpm_deceleration_pct_per_s)
        ),
        ramp_pitch=RampParams.pitch_channel(arr(lambda c: c.ramps.pitch_pct_per_s)),
        combinator=CombinatorParams(
            shaft_speed=tables_n.reshape(lead + (2, 21)),
            pitch=tables_phi.reshape(lead + (2, 21)),
            transfer_rate_speed=arr(lambda c: c.combinator.transfer_rate_rpm_per_s) * _RPM,
            transfer_rate_pitch=arr(lambda c: c.combinator.transfer_rate_pitch_per_s),
        ),
        # With the feedforward the PID trims around S_ff, so its own range is [-1, 1].
        speed_pid=_pid(arr, lambda c: c.speed_regulation, np.where(ff, -1.0, 0.0), 1.0),
        engine_torque_pid=_pid(arr, lambda c: c.engine_torque_protection, 0.0, 1.0),
        shaft_torque_pid=_pid(arr, lambda c: c.shaft_torque_protection, 0.0, 1.0),
        pitch_reduction=PitchReductionParams(
            kp=arr(lambda c: c.pitch_reduction.kp),
            ki=arr(lambda c: c.pitch_reduction.ki),
            kd=arr(lambda c: c.pitch_reduction.kd),
            t_filter=arr(lambda c: c.pitch_reduction.derivative_filter_s),
            kaw=arr(lambda c: _tracking_gain(c.pitch_reduction)),
            delta_phi=arr(lambda c: c.pitch_reduction.delta_phi),
            shaft_torque_limit=arr(lambda c: c.limits.shaft_torque_limit_nm),
        ),
        pitch_servo=PitchServoParams(
            gain=arr(lambda c: c.pitch_servo.gain_per_pitch_ratio),
            dead_band=arr(lambda c: c.pitch_servo.dead_band_pitch_ratio),
        ),
        slam_start=SlamStartParams(
            trigger=LeverTriggerParams(
                direction=np.ones(lead),
                threshold_pct=arr(lambda c: ss(c).trigger_below_pct),
                window_s=arr(lambda c: ss(c).trigger_window_s),
            ),
            zero_thrust_pitch=arr(lambda c: c.zero_thrust_pitch_ratio),
            delta_speed=arr(lambda c: ss(c).delta_rpm) * _RPM,
            ramp_rate=arr(lambda c: ss(c).rpm_ramp_rpm_per_s) * _RPM,
            pid=IncrementalPIDParams(
                arr(lambda c: ss(c).kp), arr(lambda c: ss(c).ki), arr(lambda c: ss(c).kd), np.ones(lead)
            ),
        ),
        crash_stop=CrashStopParams(
            trigger=LeverTriggerParams(
                direction=-np.ones(lead),
                threshold_pct=arr(lambda c: cs(c).trigger_above_pct),
                window_s=arr(lambda c: cs(c).trigger_window_s),
            ),
            zero_thrust_pitch=arr(lambda c: c.zero_thrust_pitch_ratio),
            threshold_speed=arr(lambda c: cs(c).threshold_rpm) * _RPM,
            pid=IncrementalPIDParams(
                arr(lambda c: cs(c).kp), arr(lambda c: cs(c).ki), arr(lambda c: cs(c).kd), -np.ones(lead)
            ),
        ),
        engine_torque_limit=arr(lambda c: c.limits.engine_torque_limit_nm),
        shaft_torque_limit=arr(lambda c: c.limits.shaft_torque_limit_nm),
        feedforward=ff,
        gear_ratio=arr(lambda c: c.speed_regulation.gear_ratio),
        engine_idle_speed=arr(lambda c: c.speed_regulation.engine_idle_rpm) * _RPM,
        engine_rated_speed=arr(lambda c: c.speed_regulation.engine_rated_rpm) * _RPM,
        adaptive=arr(lambda c: c.adaptive, bool),
        cycle_time=times.pop(),
    )


def _pid(
    arr: Callable[..., Any], section: Callable[[AutomationConfig], Any], u_min: npt.ArrayLike, u_max: float
) -> PIDParams:
    """PIDParams of one governor PID section."""
    return PIDParams.of(
        kp=arr(lambda c: section(c).kp),
        ki=arr(lambda c: section(c).ki),
        kd=arr(lambda c: section(c).kd),
        t_filter=arr(lambda c: section(c).derivative_filter_s),
        kaw=arr(lambda c: _tracking_gain(section(c))),
        u_min=u_min,
        u_max=u_max,
    )


def _tracking_gain(section: Any) -> float:
    """kaw of a PID section: as configured, else Ki/Kp (tracking time constant Ti, see config)."""
    if section.tracking_gain_per_s is not None:
        return float(section.tracking_gain_per_s)
    if section.ki == 0.0:
        return 0.0
    # kp = 0 (pure I): track within one cycle (the PID caps kaw dt at 1).
    return float(section.ki / section.kp) if section.kp > 0.0 else float("inf")


class ShaftlineController:
    """The propulsion controller of one shaftline per element of its state shape.

    Elementwise over any shape: the ship controller runs both shaftlines of B variants as
    one ``(B, 2)`` instance, so each side has its own pitch reduction, its own min-select
    and its own adaptive logic.
    """

    def __init__(self, params: ShaftlineParams, shape: tuple[int, ...]) -> None:
        """Create the controller of state shape ``shape``, reset to zero thrust in cruising mode."""
        self.params = params
        self.shape = shape
        self._ramp_n = Ramp(params.ramp_speed, shape)
        self._ramp_phi = Ramp(params.ramp_pitch, shape)
        self._comb = Combinator(params.combinator, shape)
        self._min_select = MinSelect(
            (PID(params.speed_pid, shape), PID(params.engine_torque_pid, shape), PID(params.shaft_torque_pid, shape))
        )
        self._reduction = PitchReduction(params.pitch_reduction, shape)
        self._servo = PitchServo(params.pitch_servo)
        self._slam = SlamStart(params.slam_start, shape)
        self._crash = CrashStop(params.crash_stop, shape)
        self._n_sp = np.zeros(shape)
        self._phi_ref = np.zeros(shape)
        self.reset()

    def set_tuning(
        self,
        *,
        delta_rpm: float | None = None,
        threshold_rpm: float | None = None,
        delta_phi: float | None = None,
        adaptive: bool | None = None,
    ) -> None:
        """Change the operator's tuning parameters between two cycles, keeping every state.

        Args:
            delta_rpm: slam-start speed tolerance delta_rpm (rpm).
            threshold_rpm: crash-stop threshold n_th (rpm).
            delta_phi: largest pitch reduction delta_phi (P/D).
            adaptive: adaptive logics enabled.
        """
        p = self.params
        slam, crash, red = p.slam_start, p.crash_stop, p.pitch_reduction
        if delta_rpm is not None:
            slam = replace(slam, delta_speed=np.full_like(slam.delta_speed, delta_rpm * _RPM))
        if threshold_rpm is not None:
            crash = replace(crash, threshold_speed=np.full_like(crash.threshold_speed, threshold_rpm * _RPM))
        if delta_phi is not None:
            red = replace(red, delta_phi=np.full_like(red.delta_phi, delta_phi))
        on = p.adaptive if adaptive is None else np.full_like(p.adaptive, adaptive)
        self.params = replace(p, slam_start=slam, crash_stop=crash, pitch_reduction=red, adaptive=on)
        self._slam.params = slam
        self._crash.params = crash
        self._reduction.params = red
        self._reduction._pid.params = red.pid()

    def reset(
        self,
        lever_pct: npt.ArrayLike = 0.0,
        mode: npt.ArrayLike = 0,
        engine_signal: npt.ArrayLike | None = None,
        resume: Resume | None = None,
    ) -> None:
        """Steady start: lever held at ``lever_pct`` (%), ``mode``, governor signal ``engine_signal``.

        The ramps sit at the lever, the setpoints on the combinator, the standard logic in
        force, and the PIDs' integrals such that S = ``engine_signal`` with zero errors
        (default: the feedforward, i.e. the steady signal for n_c, or 0 without it). Where
        ``resume`` has a finite crash stop pitch (P/D), the crash stop logic is taken up again
        from that pitch setpoint instead (``CrashStop.resume``); where it has a finite slam
        start speed (rev/s), the slam start logic from that shaft speed setpoint (``SlamStart.resume``).
        """
        lever = np.broadcast_to(np.clip(np.asarray(lever_pct, dtype=np.float64), -100.0, 100.0), self.shape)
        self._ramp_n.reset(lever)
        self._ramp_phi.reset(lever)
        self._comb.reset(np.broadcast_to(mode, self.shape))
        self._n_sp, self._phi_ref = self._comb.lookup(lever, lever, np.broadcast_to(mode, self.shape))
        ff = np.broadcast_to(self.params.speed_feedforward(self._n_sp), self.shape)
        s0 = (
            np.clip(ff, 0.0, 1.0)
            if engine_signal is None
            else np.broadcast_to(np.asarray(engine_signal, dtype=np.float64), self.shape)
        )
        self._min_select.reset(s0, (ff, 0.0, 0.0))
        self._reduction.reset()
        self._slam.reset(lever)
        self._crash.reset(lever)
        if resume is not None:
            self._crash.resume(resume.crash_stop_pitch)
            speed = np.broadcast_to(np.asarray(resume.slam_start_speed, dtype=np.float64), self.shape)
            slamming = np.isfinite(speed)
            self._slam.resume(slamming)
            self._n_sp = np.where(slamming, speed, self._n_sp)  # n_bar's start at the first cycle

    def step(
        self, dt: float, lever_pct: npt.ArrayLike, mode: npt.ArrayLike, meas: ShaftMeasurements
    ) -> ShaftlineOutputs:
        """Advance one controller cycle.

        Args:
            dt: cycle time (s).
            lever_pct: bridge lever (%), -100 full astern ... +100 full ahead; clipped.
            mode: 0 cruising, 1 manoeuvring.
            meas: the field measurements of this cycle.

        Returns:
            Commands and internal signals.
        """
        prm, shape = self.params, self.shape
        lever = np.broadcast_to(np.clip(np.asarray(lever_pct, dtype=np.float64), -100.0, 100.0), shape)
        mode_ = np.broadcast_to(mode, shape)
        n, phi = np.asarray(meas.shaft_speed, dtype=np.float64), np.asarray(meas.pitch, dtype=np.float64)
        comb = self.params.combinator
        n_max, phi_design = comb.end("shaft_speed", mode_, 100.0), comb.end("pitch", mode_, 100.0)
        phi_astern = comb.end("pitch", mode_, -100.0)

        ss = self._slam.step(dt, lever, n, phi, self._n_sp, n_max, phi_design, prm.adaptive)
        o_n, o_phi = self._comb.offsets
        settled = (self._ramp_n.output == lever) & (self._ramp_phi.output == lever) & (o_n == 0.0) & (o_phi == 0.0)
        cs = self._crash.step(dt, lever, n, phi, self._phi_ref, phi_astern, settled, prm.adaptive)
        self._hand_back(mode_, lever, ss.released, ss.released | cs.released)

        lever_n = self._ramp_n.step(dt, lever)
        lever_phi = self._ramp_phi.step(dt, lever)
        n_c, phi_c = self._comb.step(dt, lever_n, lever_phi, mode_)
        ss_on = ss.active & (ss.phase == 2)
        cs_on = cs.active & (cs.phase == 1)
        n_sp = np.where(ss_on, ss.n_bar, n_c)
        phi_ref = np.where(ss_on, ss.pitch_setpoint, np.where(cs_on, cs.pitch_setpoint, phi_c))

        reduction = self._reduction.step(dt, meas.shaft_torque)
        phi_sp = phi_ref - reduction.output
        ff = prm.speed_feedforward(n_sp)
        gov = self._min_select.step(
            dt,
            (n_sp, prm.engine_torque_limit, prm.shaft_torque_limit),
            (n, meas.engine_torque, meas.shaft_torque),
            (ff, 0.0, 0.0),
            force=cs.idle,
            forced_value=0.0,
        )
        u_pitch = self._servo.step(dt, phi_sp, phi)
        self._n_sp, self._phi_ref = n_sp, phi_ref
        logic = np.where(cs.active, LOGIC_CRASH_STOP, np.where(ss.active, LOGIC_SLAM_START, LOGIC_STANDARD)).astype(
            np.int64
        )
        return ShaftlineOutputs(
            engine_signal=gov.output,
            pitch_command=u_pitch,
            shaft_speed_setpoint=n_sp,
            pitch_setpoint=phi_sp,
            pitch_reference=phi_ref,
            combinator_shaft_speed=n_c,
            combinator_pitch=phi_c,
            pitch_reduction=reduction.output,
            lever_speed_ramped=lever_n,
            lever_pitch_ramped=lever_phi,
            s1=gov.candidates[..., 0],
            s2=gov.candidates[..., 1],
            s3=gov.candidates[..., 2],
            selected=gov.selected,
            idle_forced=gov.forced,
            logic=logic,
            logic_phase=np.where(cs.active, cs.phase, np.where(ss.active, ss.phase, 0)).astype(np.int64),
            slam_start_error=ss.error,
            crash_stop_error=cs.error,
        )

    def _hand_back(self, mode: npt.ArrayLike, lever: FloatArray, speed: BoolArray, pitch: BoolArray) -> None:
        """Give the setpoints back to the ramps and combinator without a jump (see module doc)."""
        if not np.any(pitch):  # aggregate test only: nothing is handed back this cycle
            return
        seed = self._comb.lever_for_pitch(self._phi_ref, mode, lever)
        self._ramp_phi.seed(seed, pitch)
        self._ramp_n.seed(seed, speed)
        self._comb.align(mode, self._ramp_n.output, self._ramp_phi.output, self._n_sp, self._phi_ref, speed, pitch)
