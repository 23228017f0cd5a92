"""The one switch between compiled and uncompiled models: the same source gives the same ship either way."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from runtime.jit import COMPILED, borrowing_kernel, kernel, ship_list
from runtime.switch import PURE_ENV, import_models_as

ROOT = Path(__file__).resolve().parents[2]
# The models' and blocks' behaviour tests, run again uncompiled: the readable reference passes them too.
PURE_SUBSET = [
    "tests/server_controller/test_blocks.py",
    "tests/server_controller/test_adaptive.py",
    "tests/server_controller/test_shaftline.py",
    "tests/server_controller/test_ship_controller.py",
    "tests/client_plant/test_hull.py",
    "tests/client_plant/test_rudder.py",
    "tests/client_plant/test_ship_motion.py",
    "tests/client_plant/test_propeller.py",
    "tests/client_plant/test_pitch_mechanism.py",
    "tests/client_plant/test_shaftline.py",
    "tests/client_plant/test_governor.py",
    "tests/client_plant/test_diesel.py",
    "tests/client_plant/test_gas_turbine.py",
    "tests/client_plant/test_prime_mover.py",
]


def scenario() -> np.ndarray:
    """A slam start then a crash stop of the reference ship's controller on an ideal first-order plant: every output, (cycles, OUT)."""
    from offline.shipfile import load_ship
    from server_controller.shaftline import ShaftMeasurements
    from server_controller.ship_controller import ShipController

    automation = load_ship().automation
    ctrl = ShipController.from_configs([automation])
    ctrl.reset(0.0, 0)
    dt = ctrl.cycle_time
    n, phi = np.full((1, 2), 110.0 / 60.0), np.zeros((1, 2))
    rows = []
    for k in range(1200):
        lever = 100.0 if k < 600 else -100.0
        q = 4e5 * (1.0 + phi) * n**2
        out = ctrl.step(dt, [lever], [0], ShaftMeasurements(n, phi, q / 5.75, q, 5.75 * n))
        n = n + dt * (0.4 + 3.0 * out.engine_signal - n) / 8.0  # the shaft lags the governor
        phi = phi + dt * 0.1 * out.pitch_command  # the pitch moves at the valve's rate
        rows.append(np.concatenate([np.asarray(f, dtype=np.float64).ravel() for f in out]))
    return np.array(rows)


def plant_scenario() -> np.ndarray:
    """30 s of the reference ship's plant (diesel) and of its gas-turbine sister, full ahead then astern with the helm over: every output row."""
    from client_plant import plant as P
    from client_plant.runner import rest_state
    from offline.shipfile import load_ship

    params = [P.plant_params(load_ship(ROOT / "ships" / name).plant) for name in ("frigate.toml", "frigate_gt.toml")]
    plant = P.Plant(params, [rest_state(p) for p in params])
    rows = []
    for k in range(3000):
        ahead = k < 1500
        signal, valve = (np.full((2, 2), 0.9), np.full((2, 2), 1.0)) if ahead else (np.full((2, 2), 0.1), np.full((2, 2), -1.0))
        out = plant.step(P.PlantInputs(signal, valve, np.full(2, 0.0 if k < 800 else 0.35)))
        rows.append(np.concatenate([np.asarray(f, dtype=np.float64).reshape(2, -1) for f in out], axis=1))
    return np.array(rows)


def test_the_models_are_compiled_unless_the_switch_says_otherwise():
    from client_plant.plant import plant_step
    from server_controller.blocks import ramp_step

    assert COMPILED == (os.environ.get(PURE_ENV) != "1")
    for fn in (ramp_step, plant_step):  # a numba dispatcher keeps the source as py_func; the source is a plain function
        assert hasattr(fn, "py_func") == COMPILED, fn


def test_choosing_the_models_sets_or_clears_the_switch(monkeypatch):
    monkeypatch.delenv(PURE_ENV, raising=False)
    import_models_as("numpy")
    assert os.environ[PURE_ENV] == "1"
    import_models_as("compiled")
    assert PURE_ENV not in os.environ


def test_a_ship_list_needs_a_ship():
    with pytest.raises(ValueError, match="at least one ship"):
        ship_list([])


class _Line(NamedTuple):
    """A straight line's coefficients per point: what a borrowing step reads."""

    slope: np.ndarray
    offset: np.ndarray


@borrowing_kernel
def _line_into(p: _Line, x: float, rows: np.ndarray) -> float:
    """``rows[j, k] = slope[k] x + offset[k] + j``; the sum of row 0."""
    total = 0.0
    for j in range(rows.shape[0]):
        row = rows[j]
        for k in range(row.shape[0]):
            row[k] = p.slope[k] * x + p.offset[k] + j
    for k in range(rows.shape[1]):
        total += rows[0, k]
    return total


@kernel
def _lines_summed(p: _Line, rows: np.ndarray, calls: int) -> float:
    """``_line_into`` called ``calls`` times from a compiled caller, at x = 0, 1, ...; the sum of the results."""
    s = 0.0
    for i in range(calls):
        s += _line_into(p, float(i), rows)
    return s


def test_a_borrowing_kernel_writes_its_callers_arrays_and_leaves_their_reference_counts_as_they_were():
    p, rows = _Line(np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, -0.5])), np.zeros((4, 3))
    before = [sys.getrefcount(a) for a in (p.slope, p.offset, rows)]
    for _ in range(1000):
        assert _line_into(p, 2.0, rows) == 12.0
    assert _lines_summed(p, rows, 3) == 0.0 + 6.0 + 12.0
    np.testing.assert_array_equal(rows, [[2.5, 4.0, 5.5], [3.5, 5.0, 6.5], [4.5, 6.0, 7.5], [5.5, 7.0, 8.5]])
    assert [sys.getrefcount(a) for a in (p.slope, p.offset, rows)] == before


@pytest.mark.skipif(not COMPILED, reason="what numba refuses to compile")
def test_a_borrowing_kernel_may_neither_make_an_array_nor_return_one():
    from numba.core.errors import TypingError

    def makes(n: int) -> np.ndarray:
        return np.zeros(n)

    def returns_a_view(a: np.ndarray) -> np.ndarray:
        return a[1:]

    with pytest.raises(TypingError):
        borrowing_kernel(makes)(3)
    with pytest.raises(TypingError, match="Only accept returning of array passed into the function as argument"):
        borrowing_kernel(returns_a_view)(np.arange(4.0))


@pytest.mark.skipif(not COMPILED, reason="compares the compiled models with a process running them uncompiled")
def test_the_compiled_controller_gives_what_its_source_gives_uncompiled(tmp_path):
    out = tmp_path / "pure.npy"
    env = {**os.environ, PURE_ENV: "1"}
    subprocess.run([sys.executable, __file__, str(out)], cwd=ROOT, env=env, check=True, timeout=300)
    pure, compiled = np.load(out), scenario()
    assert pure.shape == compiled.shape == (1200, 38)
    assert np.any(compiled[:600, 30] == 1.0) and np.any(compiled[600:, 30] == 2.0)  # both logics ran
    np.testing.assert_allclose(compiled, pure, rtol=1e-12, atol=1e-12)


@pytest.mark.skipif(not COMPILED, reason="compares the compiled models with a process running them uncompiled")
def test_the_compiled_plant_gives_what_its_source_gives_uncompiled(tmp_path):
    out = tmp_path / "pure.npy"
    env = {**os.environ, PURE_ENV: "1"}
    subprocess.run([sys.executable, __file__, str(out), "plant"], cwd=ROOT, env=env, check=True, timeout=300)
    pure, compiled = np.load(out), plant_scenario()
    assert pure.shape == compiled.shape == (3000, 2, 35)
    assert np.any(compiled[:, :, 12:14] < 0.0) and np.any(compiled[:, :, 12:14] > 0.0)  # thrust ahead, then astern
    scale = np.max(np.abs(compiled), axis=0) + 1e-9  # each signal's largest value over the run
    np.testing.assert_allclose(compiled / scale, pure / scale, rtol=0, atol=1e-9)


@pytest.mark.skipif(not COMPILED, reason="runs the subset in a process of its own, uncompiled")
def test_the_models_behaviour_tests_pass_uncompiled():
    env = {**os.environ, PURE_ENV: "1"}
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider", *PURE_SUBSET],  # in this worker alone
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    last = run.stdout.splitlines()[-1]
    assert " passed" in last and "failed" not in last and "error" not in last, last  # the skips: compiled-only checks


if __name__ == "__main__":
    np.save(sys.argv[1], plant_scenario() if sys.argv[2:] == ["plant"] else scenario())
