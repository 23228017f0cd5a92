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
