"""The tag server's compiled controller: ShipController's API on the kernel, cycle for cycle the reference's."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from offline.shipfile import load_ship
from server_controller.compiled_controller import (
    MODELS,
    CompiledShipController,
    make_controller,
)
from server_controller.shaftline import ShaftMeasurements
from server_controller.ship_controller import ShipController

SHIPS = Path(__file__).resolve().parents[2] / "ships"


def _meas(k: int) -> ShaftMeasurements:
    """Measurements that move as a ship's would through a slam start and a crash stop (not a plant: a drive)."""
    n = 1.0 + 2.0 * np.sin(k / 150.0)
    return ShaftMeasurements(
        shaft_speed=np.array([[n, n * 0.98]]),
        pitch=np.array([[0.4 + 0.8 * np.cos(k / 90.0), 0.5]]),
        engine_torque=np.array([[3.0e4 + 2.0e4 * np.sin(k / 40.0), 4.0e4]]),
        shaft_torque=np.array([[2.0e5 * (1.0 + np.sin(k / 60.0)), 1.5e5]]),
        engine_speed=np.array([[6.6 * n, 6.6 * n * 0.98]]),
    )


def _lever(k: int) -> float:
    return 100.0 if k < 400 else (-100.0 if k < 900 else 30.0)


@pytest.mark.parametrize("ship_file", ["frigate.toml", "frigate_gt.toml"])
def test_the_compiled_controller_gives_the_reference_outputs_cycle_for_cycle(ship_file: str) -> None:
    automation = load_ship(SHIPS / ship_file).automation
    fast, slow = make_controller("compiled", automation), make_controller("numpy", automation)
    assert isinstance(fast, CompiledShipController) and isinstance(slow, ShipController)
    logics = set()
    for k in range(1200):
        if k == 600:  # the operator's tuning, live, on both
            for c in (fast, slow):
                c.set_tuning(threshold_rpm=110.0, delta_rpm=2.0)
        a = fast.step(fast.cycle_time, np.array([_lever(k)]), np.array([k // 1000]), _meas(k))
        b = slow.step(slow.cycle_time, np.array([_lever(k)]), np.array([k // 1000]), _meas(k))
        for f in fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            assert x.dtype == y.dtype, f.name
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=f"cycle {k}: {f.name}")
        logics |= set(a.logic.ravel().tolist())
    assert logics >= {0, 2}  # the standard scheme and a crash stop at least
    assert fast.params.crash_stop.threshold_speed.ravel()[0] == pytest.approx(110.0 / 60.0)


def test_a_reset_starts_the_compiled_controller_where_it_starts_the_reference() -> None:
    automation = load_ship().automation
    fast, slow = make_controller("compiled", automation), make_controller("numpy", automation)
    for c in (fast, slow):
        c.reset(np.array([50.0]), np.array([0]), np.array([[0.4, 0.45]]))
    for k in range(50):
        a = fast.step(0.05, np.array([50.0]), np.array([0]), _meas(k))
        b = slow.step(0.05, np.array([50.0]), np.array([0]), _meas(k))
        np.testing.assert_allclose(a.engine_signal, b.engine_signal, rtol=1e-12)
        np.testing.assert_array_equal(a.lever_speed_ramped, [[50.0, 50.0]])  # the ramps start at the lever


def test_an_unknown_model_and_a_batch_are_refused() -> None:
    automation = load_ship().automation
    assert MODELS == ("compiled", "numpy")
    with pytest.raises(ValueError, match="unknown controller model 'fortran'"):
        make_controller("fortran", automation)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="one ship"):
        CompiledShipController(ShipController.from_configs([automation, automation]))
