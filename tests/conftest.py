"""Test-session set-up shared by every package's tests."""

from protocol.kernel_cache import refresh_kernel_caches

# A kernel test may run a kernel whose callee in another file changed since numba cached it.
refresh_kernel_caches(
    (
        "client_plant._kernel_prime_mover",
        "client_plant.kernel",
        "server_controller._kernel_blocks",
        "server_controller.kernel",
        "offline.compiled",
    )
)



def pytest_sessionstart(session: object) -> None:
    """Load (or compile) the plant's step and the controller's cycle for the reference ship.

    The bench processes the tests start load these kernels from numba's cache: compiled here
    once, no process spends its start-up compiling them (some 14 s on a cold cache).
    """
    from client_plant.plant import PlantParams
    from client_plant.runner import rest_state
    from client_plant.stepper import CompiledStepper
    from offline.shipfile import load_ship
    from server_controller.compiled_controller import make_controller

    ship = load_ship()
    params = PlantParams.from_configs([ship.plant])
    CompiledStepper(params, rest_state(params))
    make_controller("compiled", ship.automation)
