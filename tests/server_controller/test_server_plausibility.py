"""The freeze check: constant while its command and the other shaftline move is frozen; anything else is not."""

from __future__ import annotations

import pytest

from server_controller._server_plausibility import FreezeCheck

PATHS = ("field/port/shaft_speed", "field/stbd/shaft_speed")
RANGES = {path: (0.0, 250.0) for path in PATHS}


def _run(port: list[float], stbd: list[float], signal: list[float]) -> list[tuple[str, ...]]:
    check = FreezeCheck(PATHS, RANGES, window_cycles=5)
    frozen = []
    for p, s, u in zip(port, stbd, signal, strict=True):
        values = {PATHS[0]: p, PATHS[1]: s, "ctrl/port/engine_signal": u, "ctrl/port/pitch_command": 50.0,
                  "ctrl/stbd/engine_signal": u, "ctrl/stbd/pitch_command": 50.0}
        frozen.append(check.step(values.get))
    return frozen


def test_a_measurement_stuck_while_its_command_and_the_other_side_move_is_frozen_after_the_window() -> None:
    ramp = [100.0 + i for i in range(10)]
    frozen = _run([100.0] * 10, ramp, [40.0 + i for i in range(10)])
    assert frozen[:5] == [()] * 5 and all(f == ("field/port/shaft_speed",) for f in frozen[5:])


@pytest.mark.parametrize(
    ("port", "stbd", "signal"),
    [
        ([100.0] * 10, [100.0] * 10, [40.0] * 10),  # a steady state: both constant, nothing commanded
        ([100.0] * 10, [100.0 + i for i in range(10)], [40.0] * 10),  # the command did not move
        ([100.0] * 10, [100.0] * 10, [40.0 + i for i in range(10)]),  # the other side did not move either
        ([100.0 + (i % 2) for i in range(10)], [100.0 + i for i in range(10)], [40.0 + i for i in range(10)]),
        ([250.0] * 10, [100.0 + i for i in range(10)], [40.0 + i for i in range(10)]),  # saturated, not frozen
    ],
    ids=["steady", "no-command", "other-still", "moving", "saturated"],
)
def test_nothing_else_is_frozen(port: list[float], stbd: list[float], signal: list[float]) -> None:
    assert all(f == () for f in _run(port, stbd, signal))
