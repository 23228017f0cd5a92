"""numpy's semantics on scalars, for the models written once: NaN propagates as numpy's does.

``np.minimum``, ``np.maximum``, ``np.clip`` and ``np.sign`` keep a NaN; Python's ``min`` and
``max`` give one argument or the other depending on their order. A failed sensor or a bad
input then shows up the same in the compiled code and in the source run uncompiled. Shared by
the controller's blocks and the plant's models (which never import each other).
"""

from __future__ import annotations

import math

from runtime.jit import kernel

__all__ = ["clip", "maximum", "minimum", "sign"]


@kernel
def minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats (NaN if either is NaN)."""
    if math.isnan(a):
        return a
    if math.isnan(b):
        return b
    return a if a < b else b


@kernel
def maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats (NaN if either is NaN)."""
    if math.isnan(a):
        return a
    if math.isnan(b):
        return b
    return a if a > b else b


@kernel
def clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of a float: ``min(max(x, lo), hi)``, NaN kept."""
    return minimum(maximum(x, lo), hi)


@kernel
def sign(x: float) -> float:
    """``np.sign`` of a float: -1.0, 0.0, 1.0, or NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x
