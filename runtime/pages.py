"""Memory for large arrays written once: ordinary pages, where numpy would ask for huge ones.

numpy advises transparent huge pages on every array of 4 MiB or more. An offline batch's
records are hundreds of MiB, written once and read once; on this project's VM the kernel's
making fresh huge pages for them cost a process's first batches 0.3-1.0 s of system CPU,
where 4 KiB pages, which malloc then reuses from one batch to the next, cost a tenth of that
(benchmarks/README.md section 7). On a machine without transparent huge pages the advice
is not given and the arrays are ``np.empty``'s.
"""

from __future__ import annotations

import ctypes
import mmap
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["HAS_HUGE_PAGES", "fresh_rows"]

HAS_HUGE_PAGES = sys.platform == "linux" and Path("/sys/kernel/mm/transparent_hugepage/enabled").exists()
"""Whether this kernel has transparent huge pages, and so the advice to take."""


def _libc_madvise() -> Callable[[int, int, int], int] | None:
    """libc's ``madvise(addr, length, advice)`` where huge pages can be advised against, else None."""
    if not HAS_HUGE_PAGES or not hasattr(mmap, "MADV_NOHUGEPAGE"):
        return None
    madvise = ctypes.CDLL(None, use_errno=True).madvise
    madvise.argtypes, madvise.restype = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int], ctypes.c_int
    return madvise


_MADVISE = _libc_madvise()


def fresh_rows(shape: tuple[int, ...]) -> np.ndarray:
    """``np.empty(shape)`` of float64, advised to the kernel never to back it with huge pages."""
    rows = np.empty(shape)
    if _MADVISE is not None and rows.nbytes:
        start = -(-rows.ctypes.data // mmap.PAGESIZE) * mmap.PAGESIZE  # from its first whole page, as numpy advises
        _MADVISE(start, rows.ctypes.data + rows.nbytes - start, mmap.MADV_NOHUGEPAGE)  # advice: a refusal changes nothing
    return rows
