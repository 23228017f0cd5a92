"""FMU plant: the step cost and jitter of the exported ship FMU run as the bench's plant (issue 23).

Two figures:

- the step as the real-time plant takes it, us, the best of ``--repeat`` runs of ``--steps``
  steps: the built-in stepper (``PlantStepper.step_fields``) and the exported FMU through fmpy
  and pythonfmu (``FmuStepper.step_fields``: set the inputs, read 28 outputs, doStep);
- the real-time plant running that FMU against a controller for ``--duration`` s: overruns and
  start-lateness p50/p99/max, read from its diag/plant/* tags at the end; then the built-in
  plant the same way, for the host's share of the figures.

Prints its figures and merges them into benchmarks/results.json. Not a test: the numbers depend
on the machine and its load.
Run: python benchmarks/fmu_plant.py [--steps 2000] [--repeat 3] [--duration 60]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import free_port, record, stamp

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]  # the packages of this checkout, before tests/ (whose client_plant/ holds tests)
sys.path.append(str(ROOT / "tests"))  # tests/support.py


def _step_us(stepper: object, steps: int, repeat: int) -> float:
    """The best mean of ``repeat`` runs of ``steps`` steps (us a step) under ahead commands."""
    from client_plant._runner_io import FieldMap, idle_inputs
    from protocol.tag_table import default_catalogue

    fields = FieldMap.from_catalogue(default_catalogue())
    inputs = idle_inputs()._replace(engine_signal=np.full((1, 2), 0.8), pitch_command=np.full((1, 2), 0.6))
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(steps):
            stepper.step_fields(inputs, fields)  # type: ignore[attr-defined]
        best = min(best, (time.perf_counter() - start) / steps * 1e6)
    return best


def _run_bench(fmu: Path | None, duration: float) -> dict[str, float]:
    """Controller and plant (the FMU's, or None: the built-in) as processes for ``duration`` s; the plant's diag figures at the end."""
    from support import CLI, operator_session, stop_process, wait_for_server, wait_until

    from protocol.datavalue import decode
    from protocol.keys import tag_key

    def read(session: object, bench: str, path: str) -> object:
        replies = [r.ok for r in session.get(tag_key(path, bench=bench), timeout=5.0) if r.ok is not None]  # type: ignore[attr-defined]
        return decode(replies[0].payload)

    endpoint, bench = f"tcp/127.0.0.1:{free_port()}", f"b{free_port()}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    controller = subprocess.Popen([*CLI, "controller", "--listen", endpoint, "--bench", bench], **quiet)
    model = ["--fmu", str(fmu), "--map", str(fmu.with_suffix(".map.toml"))] if fmu is not None else []
    plant = subprocess.Popen([*CLI, "plant", "--connect", endpoint, "--bench", bench, *model], **quiet)
    try:
        with operator_session(endpoint) as session:
            assert wait_for_server(session, bench, 60.0)
            assert wait_until(lambda: read(session, bench, "diag/plant/step_count").value is not None, 60.0)
            time.sleep(duration)  # the run being measured, not a wait for a condition
            names = ("overruns", "jitter_p50_ms", "jitter_p99_ms", "jitter_max_ms", "step_count")
            return {name: read(session, bench, f"diag/plant/{name}").value for name in names}
    finally:
        stop_process(plant)
        stop_process(controller)


def main() -> None:
    """Measure, print, record."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--duration", type=float, default=60.0)
    args = parser.parse_args()
    from client_plant.fmu_export import export_fmu
    from client_plant.fmu_plant import open_fmu
    from client_plant.plant import plant_params
    from client_plant.runner import load_plant_config
    from client_plant.stepper import make_stepper, rest_state

    with tempfile.TemporaryDirectory() as tmp:
        fmu = export_fmu(None, Path(tmp) / "ship.fmu")
        params = plant_params(load_plant_config(None))
        built_in = _step_us(make_stepper("compiled", params, rest_state(params)), args.steps, args.repeat)
        exported = open_fmu(fmu, fmu.with_suffix(".map.toml"), None, params.step)
        fmu_us = _step_us(exported, args.steps, args.repeat)
        exported.close()
        run = _run_bench(fmu, args.duration)
        alongside = _run_bench(None, args.duration)  # the built-in plant on the same host, just after
    figures = {
        "built_in_step_us": built_in, "fmu_step_us": fmu_us, "run_s": args.duration, **run,
        "built_in_run": alongside,
    }  # fmt: skip
    print(
        f"step: built-in {built_in:.1f} us, exported FMU {fmu_us:.1f} us; FMU plant {args.duration:g} s at 100 Hz: "
        f"{run['overruns']} overruns in {run['step_count']} steps, start lateness p50 {run['jitter_p50_ms']:.3f} ms, "
        f"p99 {run['jitter_p99_ms']:.3f} ms, max {run['jitter_max_ms']:.3f} ms; built-in plant just after: "
        f"{alongside['overruns']} overruns in {alongside['step_count']} steps, p50 {alongside['jitter_p50_ms']:.3f} ms, "
        f"p99 {alongside['jitter_p99_ms']:.3f} ms, max {alongside['jitter_max_ms']:.3f} ms"
    )
    record("fmu_plant", {**figures, **stamp(" ".join(["python", "benchmarks/fmu_plant.py", *sys.argv[1:]]))})


if __name__ == "__main__":
    main()
