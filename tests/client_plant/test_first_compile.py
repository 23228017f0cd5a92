"""client_plant.first_compile: a plant prepared on a cold cache, its steps compiled in a child meanwhile, steps as one prepared warm."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.long(28)  # s, its tests together: scheduled first (tests/conftest.py)

# Prepares the plant as `hil-bench plant` does, notes what this process compiled, then 50 steps.
_STEPS = """
import json
import numpy as np
from numba.core import event
from client_plant.plant import PlantInputs
from client_plant.runner import PlantRunnerConfig, prepare_plant
from client_plant.stepper import compiles_first

compiled = []

class Compiled(event.Listener):
    def on_start(self, e):
        compiled.append(e.data["dispatcher"].py_func.__qualname__)

    def on_end(self, e):
        pass

event.register("numba:compile", Compiled())
first = compiles_first()
model = prepare_plant(PlantRunnerConfig()).model
inputs = PlantInputs(np.array([[0.8, 0.6]]), np.array([[0.4, 0.7]]), np.array([0.1]))
for _ in range(50):
    out = model.step(inputs)
print(json.dumps({"first": first, "compiled": compiled, "last": [np.asarray(v).tolist() for v in out]}))
"""


def _prepared(env: dict[str, str]) -> dict[str, object]:
    done = subprocess.run([sys.executable, "-c", _STEPS], capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_plant_prepared_on_a_cold_cache_compiles_its_steps_beside_and_steps_as_one_prepared_warm(tmp_path: Path) -> None:
    cold = _prepared({**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)})  # a cache of its own: the first run's path
    warm = _prepared(dict(os.environ))  # the test session's cache, compiled by tests/conftest.py
    assert cold["first"] is True and warm["first"] is False
    assert "plant_steps" not in cold["compiled"]  # the bulk came from the child, through the cache
    assert "plants_step" in cold["compiled"] and warm["compiled"] == []
    assert cold["last"] == warm["last"]
