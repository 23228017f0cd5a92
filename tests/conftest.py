"""Test-session set-up shared by every package's tests."""

from runtime.kernel_cache import refresh_kernel_caches
from server_controller.ship_controller import KERNEL_MODULES as CONTROLLER_KERNELS

# A kernel test may call a kernel straight from its module, before any stepper or controller
# refreshed its cache: a callee changed in another file since numba cached the caller would
# then run stale. Every group the code names is refreshed here, before anything is compiled.
refresh_kernel_caches(CONTROLLER_KERNELS)
try:  # the plant's modules, while they are being written once (a part may not import yet)
    from client_plant.kernel import KERNEL_MODULES as PLANT_KERNELS

    refresh_kernel_caches(PLANT_KERNELS)
    import offline.compiled  # noqa: F401  # refreshes its own group at import
except Exception:  # noqa: BLE001
    PLANT_KERNELS = ()


def pytest_sessionstart(session: object) -> None:
    """Load (or compile) the plant's step and the controller's cycle for the reference ship.

    The bench processes the tests start load these kernels from numba's cache: compiled here
    once, no process spends its start-up compiling them (some 14 s on a cold cache).
    """
    from offline.shipfile import load_ship
    from runtime.jit import COMPILED
    from server_controller.ship_controller import make_controller

    ship = load_ship()
    make_controller("compiled" if COMPILED else "numpy", ship.automation)
    try:
        from client_plant.plant import PlantParams
        from client_plant.runner import rest_state
        from client_plant.stepper import CompiledStepper

        params = PlantParams.from_configs([ship.plant])
        CompiledStepper(params, rest_state(params))
    except Exception:  # noqa: BLE001
        pass
