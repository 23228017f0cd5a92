"""Test-session set-up shared by every package's tests."""

from client_plant._kernel_cache import refresh_kernel_caches

# A kernel test may run a kernel whose callee in another file changed since numba cached it.
refresh_kernel_caches()
