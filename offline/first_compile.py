"""The offline run's first compilation on two cores: the plant's step here, the rest in a child process.

numba compiles one function at a time under one lock, so a cold cache costs the sum of every
kernel's compilation. The offline driver calls the plant's step and the controller's cycle as
kernels of their own (``client_plant.plant.plant_steps``, ``server_controller.shaftline.shaftline_step``),
each cached on disk by its own module: compiled at once in two processes (the plant's step, its
ship lists and its steady state here; the controller's cycle and its set-up in a child: 11-14 s
each on an empty cache, measured one after the other), they are then loaded from that cache
when the driver is compiled on them, here, after both.

The work is shared only where numba keeps a cache both processes read; without one the child's
compilation is lost and this process compiles what it needs, as it would have alone. A child
that fails changes nothing either.
"""

from __future__ import annotations

import logging
import math
import time

from rich.console import Console

from client_plant import plant as P
from client_plant.stepper import compile_lists, compile_steps
from offline.compiled import KERNEL_MODULES
from offline.manoeuvres import steady_point
from offline.shipfile import ShipFile, load_ship
from runtime.kernel_cache import kernels_cached
from runtime.signals import bind_to_parent
from runtime.spawn import beside
from server_controller.ship_controller import make_controller

__all__ = ["compile_first_run", "compile_plant", "compile_rest", "compile_sides"]

_log = logging.getLogger(__name__)


def compile_plant(ship: ShipFile) -> None:
    """The plant's kernels, compiled (or loaded) in this process: its step, ship lists and steady state."""
    p = P.plant_params(ship.plant)
    compile_lists(p, compile_steps(p))
    P.initial_state(p, 1.0, 1.0, math.nan)  # the steady state's solver


def compile_rest(ship: ShipFile) -> None:
    """The rest, compiled (or loaded) in a child: the controller's cycle and set-up."""
    controller = make_controller("compiled", ship.automation)  # one scratch cycle: the cycle's kernels
    steady_point(controller.params, 0.0, 0)


def compile_sides(ship: ShipFile | None = None) -> float:
    """The kernels compiled in two processes at once, the plant's step here and the rest in a child; the wall time taken (s)."""
    started = time.monotonic()
    # On this process's code (runtime.spawn), so that it compiles the code this process will load.
    with beside(__name__) as child:
        compile_plant(ship if ship is not None else load_ship())
    if child.returncode != 0:
        _log.debug("the compilation in a child process ended with %s", child.returncode)
    return time.monotonic() - started


def compile_first_run(ship: ShipFile | None = None) -> None:
    """Where the offline kernels are not in numba's cache: say so on stderr, and compile both sides at once (for ``ship``'s plant)."""
    if kernels_cached(KERNEL_MODULES, "offline.compiled"):
        return
    console = Console(stderr=True)
    console.print("compiling the models: first run only, about 20 s on two cores; cached after")  # 16-22 s, 2026-12-25
    wall = compile_sides(ship)
    console.print(f"compiled the plant and the controller in {wall:.0f} s; the run's own driver next")


if __name__ == "__main__":
    bind_to_parent()
    compile_rest(load_ship())
