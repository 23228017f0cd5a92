"""A plausibility check of the measurements: one that stays constant while its command and the other shaftline move is frozen.

Pure and stepped (no zenoh, no clock: a cycle is one ``step``). A stuck transmitter repeats
its last value; a true measurement answers its shaftline's commands, as the same measurement
of the other shaftline does. So a measurement is declared frozen when, for ``window_cycles``
cycles or more, its value has not changed at all while, over the same cycles, its own
shaftline's engine signal or pitch command moved by ``COMMAND_PCT`` or more and the same
measurement of the other shaftline moved by ``OTHER_SHARE`` of its EU span or more. A value
at an end of its EU range is a saturated transmitter, not a frozen one, and is not judged.
A frozen measurement is valid again as soon as its value changes.

Detection time: ``window_cycles`` cycles after the freeze, at the earliest, once both movements
have been seen since it began (20 cycles, 1.0 s at the default 50 ms cycle); measured on the
bench in tests/hil/test_hil_faults.py.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Final

from protocol.catalogue import SIDES
from protocol.datavalue import Scalar

__all__ = ["FreezeCheck", "WINDOW_S"]

WINDOW_S: Final = 1.0  # ours: 20 default cycles; a lever order moves the commands within a few
COMMAND_PCT: Final = 2.0  # ours: 2 % of engine signal or pitch command, well above a steady loop's dither
OTHER_SHARE: Final = 0.005  # ours: 0.5 % of the tag's EU span, e.g. 1 rpm of shaft speed


@dataclass
class _Track:
    """One measurement since its value last changed: that value, the cycles since, and the spans that moved meanwhile."""

    value: Scalar | None = None
    cycles: int = 0
    spans: dict[str, list[float]] = field(default_factory=dict)  # tag path -> [lowest, highest] seen

    def restart(self, value: Scalar | None) -> None:
        """A new value: nothing has been seen constant yet."""
        self.value, self.cycles = value, 0
        self.spans.clear()

    def see(self, path: str, value: Scalar | None) -> float:
        """Note ``value`` of ``path``; how far that tag has moved since the restart (its units)."""
        if isinstance(value, float):
            span = self.spans.setdefault(path, [value, value])
            span[0], span[1] = min(span[0], value), max(span[1], value)
        span = self.spans.get(path)
        return span[1] - span[0] if span is not None else 0.0


class FreezeCheck:
    """The frozen measurements of each cycle (module docstring)."""

    def __init__(
        self,
        paths: tuple[str, ...],
        ranges: Mapping[str, tuple[float, float]],
        window_cycles: int,
    ) -> None:
        """Watch ``paths`` (field/<side>/<name>, EU ``ranges``) over ``window_cycles`` cycles."""
        self._ranges = ranges
        self._window = window_cycles
        self._tracks = {path: _Track() for path in paths}

    def step(self, value: Callable[[str], Scalar | None]) -> tuple[str, ...]:
        """One cycle: the paths judged frozen now, given the current value of every tag path."""
        frozen = []
        for path, track in self._tracks.items():
            now = value(path)
            if not isinstance(now, float) or now != track.value:
                track.restart(now)
                continue
            track.cycles += 1
            _, side, name = path.split("/")
            other = f"field/{SIDES[1 - SIDES.index(side)]}/{name}"
            commanded = max(track.see(c, value(c)) for c in (f"ctrl/{side}/engine_signal", f"ctrl/{side}/pitch_command"))
            moved = track.see(other, value(other))
            low, high = self._ranges[path]
            if (
                track.cycles >= self._window
                and low < now < high
                and commanded >= COMMAND_PCT
                and moved >= OTHER_SHARE * (high - low)
            ):
                frozen.append(path)
        return tuple(frozen)
