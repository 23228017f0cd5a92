"""Test-session set-up shared by every package's tests."""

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


def pytest_sessionstart(session: object) -> None:
    """Load (or compile) the plant's step and the controller's cycle for the reference ship.

    The bench processes the tests start load this code from numba's cache: compiled here once,
    no process spends its start-up compiling it.
    """
    from client_plant.plant import plant_params
    from client_plant.runner import rest_state
    from client_plant.stepper import make_stepper
    from offline.shipfile import load_ship
    from runtime.jit import COMPILED
    from server_controller.ship_controller import make_controller

    model = "compiled" if COMPILED else "numpy"
    ship = load_ship()
    make_controller(model, ship.automation)
    params = plant_params(ship.plant)
    make_stepper(model, params, rest_state(params))
