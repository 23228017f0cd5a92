"""Model step: what one real-time step of the plant and one controller cycle cost, and what compiling them costs.

Four figures:

- the plant's step as the real-time plant takes it (``client_plant.stepper.PlantStepper.step_fields``:
  the step and the field tags' values in one compiled call), us, the best of ``--repeat`` runs
  of ``--steps`` steps;
- the controller's cycle as the tag server takes it (``ShipController.step`` of one ship,
  measurements in, ``ShaftlineOutputs`` of arrays out), us, the same way;
- the first run's compilation: a fresh process on an empty ``NUMBA_CACHE_DIR`` making the
  plant's stepper, the controller and one offline crash stop (the offline driver's threaded
  kernels included), s each; then a second process on that cache, s each.

Prints its figures and merges them into benchmarks/results.json. Not a test: the numbers depend
on the machine and its load (the host's steal time is printed beside them).
Run: python benchmarks/model_step.py [--steps 20000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import record, stamp, steal_s

ROOT = Path(__file__).resolve().parents[1]

_MAKE = """
import json, time
t = time.perf_counter()
from client_plant.plant import plant_params
from client_plant.runner import rest_state
from client_plant.stepper import make_stepper
from offline.manoeuvres import crash_stop, run_manoeuvres
from offline.shipfile import load_ship
from server_controller.ship_controller import make_controller
ship = load_ship()
times = {"import_s": time.perf_counter() - t}
t = time.perf_counter(); params = plant_params(ship.plant); make_stepper("compiled", params, rest_state(params))
times["plant_s"] = time.perf_counter() - t
t = time.perf_counter(); make_controller("compiled", ship.automation); times["controller_s"] = time.perf_counter() - t
t = time.perf_counter(); run_manoeuvres([ship.plant] * 8, [ship.automation] * 8, [crash_stop(max_duration_s=1.0)] * 8)
times["offline_s"] = time.perf_counter() - t
print(json.dumps(times))
"""


def _best_us(step: object, steps: int, repeat: int) -> tuple[float, list[float]]:
    """The best and every mean of ``repeat`` runs of ``steps`` calls of ``step`` (us a call)."""
    means = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(steps):
            step()  # type: ignore[operator]
        means.append((time.perf_counter() - start) / steps * 1e6)
    return min(means), means


def _compile_times() -> dict[str, dict[str, float]]:
    """A cold and a warm process making the models, on a cache of their own."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = {}
        for name in ("cold", "warm"):
            out = subprocess.run([sys.executable, "-c", _MAKE], cwd=ROOT, env=env, check=True, capture_output=True, text=True)
            runs[name] = json.loads(out.stdout.strip().splitlines()[-1])
        return runs


def main() -> None:
    """Time the plant's step, the controller's cycle and the compilation; print and record the figures."""
    from client_plant._runner_io import FieldMap
    from client_plant.plant import PlantInputs, plant_params
    from client_plant.runner import rest_state
    from client_plant.stepper import make_stepper
    from offline.shipfile import load_ship
    from protocol.tag_table import default_catalogue
    from server_controller.shaftline import ShaftMeasurements
    from server_controller.ship_controller import make_controller

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-compile", action="store_true", help="skip the compile-time figures")
    args = parser.parse_args()
    steal0 = steal_s()
    ship = load_ship()
    params = plant_params(ship.plant)
    stepper = make_stepper("compiled", params, rest_state(params))
    fields = FieldMap.from_catalogue(default_catalogue())
    inputs = PlantInputs(np.full((1, 2), 0.5), np.full((1, 2), 0.2), np.zeros(1))
    plant_us, plant_all = _best_us(lambda: stepper.step_fields(inputs, fields), args.steps, args.repeat)
    controller = make_controller("compiled", ship.automation)
    meas = ShaftMeasurements(*(np.full((1, 2), v) for v in (2.0, 0.5, 1e5, 5e5, 11.0)))
    ctrl_us, ctrl_all = _best_us(lambda: controller.step(0.05, [50.0], [0], meas), args.steps, args.repeat)
    steal = steal_s() - steal0
    compiled = {} if args.no_compile else _compile_times()
    print(f"plant step (with the field tags): {plant_us:6.2f} us (best of {args.repeat}; {', '.join(f'{m:.2f}' for m in plant_all)})")
    print(f"controller cycle (one ship):      {ctrl_us:6.2f} us (best of {args.repeat}; {', '.join(f'{m:.2f}' for m in ctrl_all)})")
    print(f"host steal while timing: {steal:.2f} s")
    for name, times in compiled.items():
        print(f"{name:4s} process: " + ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in times.items()))
    command = f"python benchmarks/model_step.py --steps {args.steps} --repeat {args.repeat}"
    record("model_step", {**stamp(command), "plant_step_us": plant_us, "controller_cycle_us": ctrl_us,
                          "steal_s": steal, "compile": compiled})


if __name__ == "__main__":
    main()
