"""Keep numba's on-disk cache of the kernels consistent with their sources.

Here, at the bottom of the packages that hold kernels (the real-time plant and the offline
studies both load them); it names the kernel modules as strings and imports none of them.

numba's ``cache=True`` keys a cached function on its own file only: when a kernel calls a
function of another file (``client_plant.kernel.plant_step`` calls the prime-mover kernel, the
driver calls both sides), a change there leaves the caller's cached machine code running the
old callee. So the sources of every kernel module are hashed together, and when the hash
differs from the one stored beside the cache, the kernels' cache files are dropped before
anything is loaded from them; numba then compiles afresh (a few tens of seconds once).
"""

from __future__ import annotations

import hashlib
from importlib.util import find_spec
from pathlib import Path

__all__ = ["KERNEL_MODULES", "kernels_cached", "refresh_kernel_caches"]

KERNEL_MODULES = (
    "client_plant._kernel_prime_mover",
    "client_plant.kernel",
    "server_controller._kernel_blocks",
    "server_controller.kernel",
    "offline.compiled",
)
"""Every module holding numba-cached code, callers and callees alike."""

_STAMP = "kernels.sha256"  # beside the cache files, in each module's __pycache__


def _source(module: str) -> Path:
    spec = find_spec(module)
    if spec is None or spec.origin is None:
        raise ImportError(f"kernel module {module} not found")
    return Path(spec.origin)


def _digest(sources: list[Path]) -> str:
    h = hashlib.sha256()
    for path in sources:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def refresh_kernel_caches() -> bool:
    """Drop the kernels' numba cache files if any kernel source changed since they were written.

    Returns:
        True where cache files were dropped. A cache directory that cannot be written is left
        alone (numba then keeps its cache elsewhere, or compiles in memory).
    """
    sources = [_source(m) for m in KERNEL_MODULES]
    digest = _digest(sources)
    dropped = False
    for cache in sorted({s.parent / "__pycache__" for s in sources}):
        stamp = cache / _STAMP
        try:
            if stamp.is_file() and stamp.read_text().strip() == digest:
                continue
            stems = {s.stem for s in sources if s.parent / "__pycache__" == cache}
            for f in cache.glob("*.nb[ic]"):
                if f.name.split(".", 1)[0] in stems:
                    f.unlink()
                    dropped = True
            cache.mkdir(exist_ok=True)
            stamp.write_text(digest + "\n")
        except OSError:
            continue
    return dropped


def kernels_cached() -> bool:
    """Whether the offline driver's compiled code is in numba's cache beside it (stale caches dropped first).

    False means the next compiled run compiles the kernels first (some 20 s once on a small
    machine), or that the cache lives where numba keeps it when the package cannot be written.
    """
    refresh_kernel_caches()
    driver = _source("offline.compiled")
    return any((driver.parent / "__pycache__").glob(f"{driver.stem}.*.nbi"))
