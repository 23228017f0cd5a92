"""Keep numba's on-disk cache of compiled kernels consistent with their sources.

numba's ``cache=True`` keys a cached function on its own file only: when a kernel calls a
function of another file (``client_plant.kernel.plant_step`` calls the prime-mover kernel, the
offline driver calls both sides), a change there leaves the caller's cached machine code
running the old callee. So a process hashes the sources of the group of kernel modules it runs
(callers and callees, named by the package that owns them: ``client_plant.kernel.KERNEL_MODULES``,
``server_controller.kernel.KERNEL_MODULES``, ``offline.compiled.KERNEL_MODULES``), and when the
hash differs from the one the group stored beside the cache, the group's cache files are dropped
before any is loaded (numba loads them at a kernel's first call); numba then compiles afresh.

Here, with the process infrastructure both sides share (as ``protocol.pacing``): it imports none
of the kernel modules, and knows them only by the names its callers pass.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from importlib.util import find_spec
from pathlib import Path

__all__ = ["kernels_cached", "refresh_kernel_caches"]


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


def _stamp_name(modules: Sequence[str]) -> str:
    """One stamp file per group, so that two groups sharing a cache directory keep their own."""
    return f"kernels-{hashlib.sha256(' '.join(sorted(modules)).encode()).hexdigest()[:12]}.sha256"


def refresh_kernel_caches(modules: Sequence[str]) -> bool:
    """Drop the numba cache files of ``modules`` if any of their sources changed since the group last looked.

    Returns:
        True where cache files were dropped. A cache directory that cannot be written is left
        alone (numba then keeps its cache elsewhere, or compiles in memory).
    """
    sources = [_source(m) for m in modules]
    digest, stamp_name = _digest(sources), _stamp_name(modules)
    dropped = False
    for cache in sorted({s.parent / "__pycache__" for s in sources}):
        stamp = cache / stamp_name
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


def kernels_cached(modules: Sequence[str], entry: str) -> bool:
    """Whether the compiled code of ``entry`` (one of ``modules``) is in numba's cache beside it, stale caches dropped first.

    False means the next call compiles first (seconds to tens of seconds, once), or that the
    cache lives where numba keeps it when the package cannot be written.
    """
    refresh_kernel_caches(modules)
    source = _source(entry)
    return any((source.parent / "__pycache__").glob(f"{source.stem}.*.nbi"))
