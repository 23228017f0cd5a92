"""Test-session set-up shared by every package's tests."""

import compileall
import sys
from pathlib import Path

import pytest
from hypothesis import settings

import offline.compiled  # noqa: F401  # refreshes the cache stamps of every model module at import
from client_plant.stepper import KERNEL_MODULES as PLANT_KERNELS
from runtime.kernel_cache import refresh_kernel_caches
from server_controller.ship_controller import KERNEL_MODULES as CONTROLLER_KERNELS

# A test may call a model's function straight from its module, before any stepper or controller
# refreshed its cache: a callee changed in another file since numba cached the caller would
# then run stale. Every group the code names is refreshed here, before anything is compiled.
refresh_kernel_caches(PLANT_KERNELS)
refresh_kernel_caches(CONTROLLER_KERNELS)

# No wall-clock limit on an example: hypothesis's default 200 ms fails a test whose first call
# compiles, or one that a loaded machine slows, though what it asserts holds.
settings.register_profile("bench", deadline=None)
settings.load_profile("bench")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files marked ``long`` first, longest first; the rest after them in their own order.

    pytest-xdist's workers take a file at a time in collection order (``--no-loadscope-reorder``;
    its default order puts the files of most tests first, which left a file of a few tests of a
    minute each to one worker at the end while the other stood idle). Longest first, each file
    to the worker free next, the two workers end within about the longest unmarked file.
    """

    seconds: dict[Path, float] = {}  # a file's longest mark, so that a mark on one test moves its whole file
    for item in items:
        mark = item.get_closest_marker("long")
        seconds[item.path] = max(seconds.get(item.path, 0.0), float(mark.args[0]) if mark is not None else 0.0)
    items.sort(key=lambda item: -seconds[item.path])  # stable: a file's tests stay together and in order


def pytest_sessionstart(session: pytest.Session) -> None:
    """Load (or compile) the plant's step, the controller's cycle and the offline driver for the reference ship.

    The bench processes the tests start, and the tests themselves, load this code from numba's
    cache: compiled here once, before pytest-xdist starts its workers (this runs in the process
    that starts them; a worker skips it), so that no two compile it at once. On a cold cache the
    plant's step and the controller's cycle compile in two processes at once, as a user's
    first run does (``offline.first_compile``).
    """
    if hasattr(session.config, "workerinput"):
        return
    _write_bytecode()
    from client_plant.plant import plant_params
    from client_plant.runner import rest_state
    from client_plant.stepper import make_stepper
    from offline.compiled import KERNEL_MODULES
    from offline.first_compile import compile_sides
    from offline.manoeuvres import crash_stop, run_manoeuvres
    from offline.shipfile import load_ship
    from runtime.jit import COMPILED
    from runtime.kernel_cache import kernels_cached
    from server_controller.ship_controller import make_controller

    model = "compiled" if COMPILED else "numpy"
    ship = load_ship()
    if COMPILED and not kernels_cached(KERNEL_MODULES, "offline.compiled"):
        compile_sides(ship)
    make_controller(model, ship.automation)
    params = plant_params(ship.plant)
    make_stepper(model, params, rest_state(params))
    if COMPILED:
        run_manoeuvres([ship.plant], [ship.automation], [crash_stop(max_duration_s=0.5)])


def _write_bytecode() -> None:
    """Write the project's bytecode once, where a host sets PYTHONDONTWRITEBYTECODE (as the project's machine does).

    Python still reads bytecode it may not write: without this, each of the suite's 330-odd bench
    and tool processes compiled the project's modules from source again, about 0.1 s of CPU
    each (an editable install writes none). 0.5 s here, once.
    """
    if sys.dont_write_bytecode:
        for package in Path(__file__).resolve().parent.parent.glob("*/__init__.py"):
            compileall.compile_dir(package.parent, quiet=1)
