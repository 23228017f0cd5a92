"""The controller as the tag server runs it: field tags in, one ShipController cycle, ctrl tags out.

Pure (no zenoh, no clock). Converts engineering units at the edge (docs/models.md):

==========================  =======================  ==========================================
tag (EU)                    ShaftMeasurements (SI)   conversion
==========================  =======================  ==========================================
field/<side>/shaft_speed    shaft_speed n            rpm / 60 -> rev/s
field/<side>/pitch          pitch phi                P/D, as is
field/<side>/engine_torque  engine_torque QE         kN m * 1000 -> N m, at the engine flange
field/<side>/shaft_torque   shaft_torque QS          kN m * 1000 -> N m
field/<side>/engine_speed   engine_speed             rpm / 60 -> rev/s at the engine
==========================  =======================  ==========================================

and back: S (0..1) -> ``ctrl/<side>/engine_signal`` in %, u_pitch (-1..1) ->
``ctrl/<side>/pitch_command`` in %, n_sp (rev/s) -> ``ctrl/<side>/shaft_speed_setpoint``
in rpm, P/D as is. ``ctrl/<side>/lever_ramped`` is the rpm channel's ramped lever (ours:
the tag is one signal and the pitch channel has a ramp of its own; the rpm channel is the
one whose ramps the standard scheme's acceleration limits live in). ``ctrl/logic`` is the
most severe of the two sides' logics (crash stop over slam start over standard).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from operator import attrgetter
from typing import Final

import numpy as np

from protocol.catalogue import SIDES
from protocol.datavalue import Scalar
from protocol.tag_table import OPERATOR_TAGS
from server_controller.adaptive import LOGIC_CRASH_STOP, LOGIC_SLAM_START
from server_controller.config import AutomationConfig
from server_controller.shaftline import ShaftlineOutputs, ShaftMeasurements
from server_controller.ship_controller import Resume, ShipController, make_controller

__all__ = [
    "MEASUREMENT_PATHS",
    "RETAINED",
    "RETAINED_LOGIC",
    "RETAINED_OP",
    "RETAINED_SIGNALS",
    "ControlTask",
    "crash_stop_pitch",
    "held_mismatch",
    "measurements_from_tags",
    "resume_of",
    "retained_values",
    "slam_start_speed",
    "tuning_values",
]

_RPM: Final = 60.0  # rpm per rev/s
_KILO: Final = 1000.0  # N m per kN m
_PCT: Final = 100.0  # % per unit
# the operator's tuning tags: the automation field each starts from (tuning_values) and the
# ShipController.set_tuning argument each sets (ControlTask.apply_tuning)
_TUNING: Final = {
    "op/adaptive": ("adaptive", "adaptive"),
    "op/tuning/delta_rpm": ("slam_start.delta_rpm", "delta_rpm"),
    "op/tuning/n_th": ("crash_stop.threshold_rpm", "threshold_rpm"),
    "op/tuning/delta_phi": ("pitch_reduction.delta_phi", "delta_phi"),
}

# (tag name, SI per EU): the order of ShaftMeasurements' fields.
_MEASURED: Final = (
    ("shaft_speed", 1.0 / _RPM),
    ("pitch", 1.0),
    ("engine_torque", _KILO),
    ("shaft_torque", _KILO),
    ("engine_speed", 1.0 / _RPM),
)
MEASUREMENT_PATHS: Final = tuple(f"field/{side}/{name}" for name, _ in _MEASURED for side in SIDES)


def measurements_from_tags(value: Callable[[str], Scalar | None]) -> ShaftMeasurements | None:
    """The controller's measurements (SI, shape (1, 2)) from the field tags, None while any is missing.

    Args:
        value: the current value of a tag path (None if it never had one).
    """
    columns = []
    for name, si_per_eu in _MEASURED:
        pair = [value(f"field/{side}/{name}") for side in SIDES]
        if None in pair:
            return None
        columns.append(np.asarray([pair], dtype=np.float64) * si_per_eu)
    return ShaftMeasurements(*columns)


def _ctrl_values(out: ShaftlineOutputs) -> list[tuple[str, Scalar]]:
    """The ctrl/* tags of one cycle's outputs (batch row 0), in engineering units, as Python scalars."""
    per_side = (
        ("logic", out.logic[0].tolist()),
        ("engine_signal", (out.engine_signal[0] * _PCT).tolist()),
        ("pitch_command", (out.pitch_command[0] * _PCT).tolist()),
        ("shaft_speed_setpoint", (out.shaft_speed_setpoint[0] * _RPM).tolist()),
        ("pitch_setpoint", out.pitch_setpoint[0].tolist()),
        ("pitch_reduction", out.pitch_reduction[0].tolist()),
        ("selected_pid", out.selected[0].tolist()),
        ("lever_ramped", out.lever_speed_ramped[0].tolist()),
    )
    values: list[tuple[str, Scalar]] = [("ctrl/logic", int(max(out.logic[0].tolist())))]
    for i, side in enumerate(SIDES):
        values.extend((f"ctrl/{side}/{name}", pair[i]) for name, pair in per_side)
    return values


def tuning_values(config: AutomationConfig) -> dict[str, Scalar]:
    """The op/* tags that mirror the ship file's automation settings (EU as in the catalogue)."""
    return {path: attrgetter(field)(config) for path, (field, _) in _TUNING.items()}


RETAINED_OP: Final = OPERATOR_TAGS
RETAINED_SIGNALS: Final = tuple(f"ctrl/{side}/engine_signal" for side in SIDES)
RETAINED_LOGIC: Final = tuple(
    f"ctrl/{side}/{name}" for side in SIDES for name in ("logic", "pitch_setpoint", "shaft_speed_setpoint")
)
"""Each side's logic in force and setpoints: an adaptive logic under way is taken up again from them."""
RETAINED: Final = (*RETAINED_OP, *RETAINED_SIGNALS, *RETAINED_LOGIC)  # every tag a controller keeps across a restart


# Ours: 20 % of the signal's range. The governor holds the engine at its setpoint in a few
# seconds; a restart takes longer, so the engine speed says the signal the plant holds to a few
# %, and 20 % tells a plant that idles (0 %) from a retained full signal with a wide margin.
HELD_SIGNAL_TOLERANCE_PCT: Final = 20.0


def held_mismatch(
    retained_pct: tuple[float, float], value: Callable[[str], Scalar | None], config: AutomationConfig
) -> str:
    """Why the retained governor signals (%) are not what the plant holds, '' if they are.

    The plant's diag/plant/command_seq says whether it holds a controller's command at all
    (0: it started afresh and idles, S = 0); its engine speeds bound the signals it holds from
    above (n = n_idle + S (n_rated - n_idle) once the governor has settled): an engine may run
    faster than its setpoint (slowing down, or driven by its propeller in a crash stop) but
    not slower, except where the governor limits (field/<side>/governor_limit). So a retained
    signal well above what the engine speed says is not what the plant holds: taken over, it
    would load the engine at once.

    Args:
        retained_pct: the retained ctrl/<side>/engine_signal (%), port then starboard.
        value: the current value of a tag path (None if it never had one).
        config: the automation, for the governor's idle and rated engine speeds (rpm).
    """
    if not value("diag/plant/command_seq"):
        return "the plant holds no controller's command (it started afresh, at idle)"
    regulation = config.speed_regulation
    idle, rated = regulation.engine_idle_rpm, regulation.engine_rated_rpm
    for side, retained in zip(SIDES, retained_pct, strict=True):
        rpm, limited = value(f"field/{side}/engine_speed"), value(f"field/{side}/governor_limit")
        if not isinstance(rpm, float):
            return f"no {side} engine speed to compare with"
        held = min(max((rpm - idle) / (rated - idle), 0.0), 1.0) * _PCT
        if not limited and retained - held > HELD_SIGNAL_TOLERANCE_PCT:
            return f"{side} engine signal {retained:.1f} % retained, the plant's engine speed {rpm:.0f} rpm says {held:.1f} %"
    return ""


def retained_values(value: Callable[[str], Scalar | None]) -> dict[str, Scalar]:
    """What a controller keeps across a restart (a PLC's retentive memory): the operator's
    settings, the governor signals it last sent and each side's logic, by tag path in engineering units."""
    return {path: v for path in RETAINED if (v := value(path)) is not None}


def resume_of(retained: Mapping[str, Scalar]) -> Resume:
    """The adaptive logics under way in the retained tags, per side, in SI: what a warm restart takes up again."""
    return Resume(crash_stop_pitch(retained), slam_start_speed(retained))


def crash_stop_pitch(retained: Mapping[str, Scalar]) -> tuple[float, float]:
    """Per side, the pitch setpoint (P/D) a crash stop under way was at when it was retained; NaN where none was."""
    return _under_way(retained, LOGIC_CRASH_STOP, "pitch_setpoint", 1.0)


def slam_start_speed(retained: Mapping[str, Scalar]) -> tuple[float, float]:
    """Per side, the shaft speed setpoint (rev/s) a slam start under way was at when it was retained; NaN where none was."""
    return _under_way(retained, LOGIC_SLAM_START, "shaft_speed_setpoint", 1.0 / _RPM)


def _under_way(retained: Mapping[str, Scalar], logic: int, name: str, scale: float) -> tuple[float, float]:
    """Per side, the retained ``ctrl/<side>/<name>`` times ``scale`` where ``logic`` was in force; NaN elsewhere."""
    return tuple(  # type: ignore[return-value]
        float(retained[f"ctrl/{side}/{name}"]) * scale  # type: ignore[arg-type]
        if retained.get(f"ctrl/{side}/logic") == logic and f"ctrl/{side}/{name}" in retained
        else math.nan
        for side in SIDES
    )


class ControlTask:
    """One ShipController of one ship, stepped from tag values (EU) at its cycle time."""

    def __init__(self, config: AutomationConfig, model: str = "compiled") -> None:
        """The controller of ``config`` (``model`` as the models were imported), reset to a steady start at lever 0, cruising.

        Its code loads (or compiles) here: make the task before the session opens.
        """
        self._controller: ShipController = make_controller(model, config)  # type: ignore[arg-type]
        self.cycle_time_s = self._controller.cycle_time

    def apply_tuning(self, path: str, value: Scalar) -> None:
        """An accepted operator write of op/adaptive or op/tuning/*, in force from the next cycle."""
        if path in _TUNING:
            self._controller.set_tuning(**{_TUNING[path][1]: value})  # type: ignore[arg-type]

    def restart(
        self,
        lever_pct: float,
        mode: int,
        engine_signal_pct: tuple[float, float],
        resume: Resume | None = None,
    ) -> None:
        """A bumpless warm start: lever and mode in force, each governor signal S (%) where it was held.

        The ramps sit at the lever and the PIDs' integrals give S = ``engine_signal_pct`` with
        zero errors, so the first commands equal the ones the plant holds. The standard logic
        is in force, except where ``resume`` (per side, SI) has an adaptive logic under way:
        that one is taken up again (``crash_stop_resume``, ``slam_start_resume``).
        """
        signal = np.asarray([engine_signal_pct], dtype=np.float64) / _PCT
        self._controller.reset(np.asarray([lever_pct]), np.asarray([mode]), np.clip(signal, 0.0, 1.0), resume)

    def step(
        self, lever_pct: float, mode: int, meas: ShaftMeasurements, held: tuple[bool, bool] = (False, False)
    ) -> list[tuple[str, Scalar]]:
        """One cycle of dt = the configured cycle time (s); returns the ctrl/* tag values.

        ``held``: per side, a degraded shaftline (ShipController.step): its state is kept and
        its ctrl/<side>/* values are left out, so that the tags hold their last values.
        """
        out = self._controller.step(self.cycle_time_s, np.asarray([lever_pct]), np.asarray([mode]), meas, held)
        kept = tuple(f"ctrl/{side}/" for side, h in zip(SIDES, held, strict=True) if h)
        return [(path, value) for path, value in _ctrl_values(out) if not path.startswith(kept)]
