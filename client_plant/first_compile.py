"""The real-time plant's first compilation on two cores: its steps in a child process, the rest here.

numba compiles one function at a time under one lock, so a cold cache costs the sum of every
kernel's compilation. The bulk of the plant's is its steps (``client_plant.plant.plant_steps``,
the whole ship's step written into it); they compile in a child (``python -m
client_plant.first_compile [SHIP] STEP``) while this process makes the start state and the ship
lists, and the stepper's own call then loads them from numba's cache. Measured beside the
controller's compile, as ``hil-bench up`` runs the two: the plant ready in 22-27 s; alone, one
piece after the other in one process, its steps took 5 s, the start state 3.5 s, the ship
lists 1.5 s and the stepper's own call 2.5 s (benchmarks/README.md, section 7). A
child that fails changes nothing: this process compiles what it finds missing, as it would
have alone.
"""

from __future__ import annotations

import sys
from pathlib import Path

from client_plant.config import load_plant_config
from client_plant.plant import PlantParams, plant_params
from client_plant.stepper import PlantStepper, compile_lists, compile_steps, make_stepper, rest_state
from runtime.signals import bind_to_parent
from runtime.spawn import beside

__all__ = ["first_stepper"]


def first_stepper(params: PlantParams, ship: Path | None) -> PlantStepper:
    """The compiled stepper from rest for ``params`` (of ``ship`` at its step), its steps compiled in a child meanwhile."""
    with beside(__name__, *([str(ship)] if ship is not None else []), repr(params.step)):
        state = rest_state(params)
        compile_lists(params, state)
    return make_stepper("compiled", params, state)


def _main(args: list[str]) -> None:
    """The child: the steps of the ship file ``args[0]`` (none: the default ship) at the step ``args[-1]`` (s)."""
    ship = Path(args[0]) if len(args) == 2 else None
    compile_steps(plant_params(load_plant_config(ship, float(args[-1]))))


if __name__ == "__main__":
    bind_to_parent()
    _main(sys.argv[1:])
