"""The one switch between the compiled models and the same source run by Python.

Every model and control block is a plain function over scalars, NamedTuples and arrays,
decorated with ``kernel``. Compiled (the default) it is numba's machine code, cached on disk
beside its module; with ``HIL_BENCH_PURE=1`` in the environment when the models are imported,
``kernel`` leaves each function as written, the readable reference to step through in a
debugger, and the tests run a subset that way so that the two cannot part.

Compiled with numba's ``error_model="numpy"``: a division by zero gives inf or NaN as numpy
does (as the uncompiled code does on numpy floats), not an exception, and the divisions lose
their checks. A batch is a loop over ships calling the same functions; ``ship_list`` holds one
NamedTuple per ship in the container that loop can index and update in place (numba's typed
list compiled, a plain list uncompiled).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterable
from typing import Any, ContextManager, TypeVar

from runtime.switch import PURE_ENV

__all__ = [
    "COMPILED", "MODELS", "PURE_ENV", "borrowing_kernel", "check_model", "dynamic_schedule",
    "inline_kernel", "kernel", "list_get", "list_set", "parallel_kernel", "prange", "ship_list",
]

COMPILED: bool = os.environ.get(PURE_ENV, "") not in ("1", "true", "yes")
"""Whether ``kernel`` compiles (read once, at import)."""

MODELS = ("compiled", "numpy")
"""The models' code by name: compiled (the default), or the same source run by Python and numpy (``HIL_BENCH_PURE=1``)."""

_F = TypeVar("_F", bound=Callable[..., Any])

if COMPILED:
    import numba
    from numba.typed import List as _List

    from runtime.numba_inline import skip_site_copies

    skip_site_copies()  # before anything compiles: the inliner's redundant copies were half the plant's cold compile

    _njit = numba.njit(cache=True, error_model="numpy")
    _njit_parallel = numba.njit(cache=True, error_model="numpy", parallel=True)
    _njit_inline = numba.njit(cache=True, error_model="numpy", inline="always")
    # numba's own option: no reference counting in the function's body (see ``borrowing_kernel``).
    _njit_borrowing = numba.njit(cache=True, error_model="numpy", _nrt=False)
    prange = numba.prange
else:
    _List = list  # type: ignore[assignment,misc]
    prange = range


def kernel(fn: _F) -> _F:
    """``fn`` compiled by numba (cached), or ``fn`` itself with ``HIL_BENCH_PURE=1``."""
    return _njit(fn) if COMPILED else fn  # type: ignore[no-any-return]


def inline_kernel(fn: _F) -> _F:
    """As ``kernel``, written by numba into each compiled caller instead of called (a block inside a cycle)."""
    return _njit_inline(fn) if COMPILED else fn  # type: ignore[no-any-return]


def borrowing_kernel(fn: _F) -> _F:
    """As ``kernel``, without reference counting: for a step that only reads and writes arrays its caller holds.

    A compiled call otherwise counts a reference on every array its arguments hold, at its
    start and again at its end, and on every view and copy of a NamedTuple holding arrays that
    an inlined block makes: atomic adds that took a third of the compiled code's time in a batch. The caller holds
    every array for the whole call, so the counts change nothing. numba refuses to compile such
    a function if it makes an array or returns one.
    """
    return _njit_borrowing(fn) if COMPILED else fn  # type: ignore[no-any-return]


def dynamic_schedule() -> ContextManager[Any]:
    """Within it, a ``prange`` hands its iterations to numba's threads one at a time as each is free.

    numba's default splits them evenly among the threads up front: on a machine whose other
    load stalls one thread, the others then wait for it at the loop's end.
    """
    return numba.parallel_chunksize(1) if COMPILED else contextlib.nullcontext()


def parallel_kernel(fn: _F) -> _F:
    """As ``kernel``, its ``prange`` loops shared among threads when compiled."""
    return _njit_parallel(fn) if COMPILED else fn  # type: ignore[no-any-return]


def check_model(model: str, role: str) -> None:
    """Refuse a ``model`` other than the one this process imported the models as (``role``, "plant" or "controller", in the message).

    Raises:
        ValueError: an unknown model name, or one this process's models were not imported as.
    """
    if model not in MODELS:
        raise ValueError(f"unknown {role} model {model!r}; expected one of {', '.join(MODELS)}")
    if (model == "compiled") != COMPILED:
        raise ValueError(
            f"{role} model {model!r} asked for, but this process imported the models "
            f"{'compiled' if COMPILED else 'uncompiled'} ({PURE_ENV}={'' if COMPILED else '1'})"
        )


# A typed list's methods called from Python compile for its item type in every process (about
# a second); called from these cached kernels they load with them.


@kernel
def _list_of(item: Any) -> Any:
    """A new list holding ``item``."""
    out = _List()
    out.append(item)
    return out


@kernel
def _append(items: Any, item: Any) -> None:
    """``items.append(item)``."""
    items.append(item)


@kernel
def list_get(items: Any, b: int) -> Any:
    """``items[b]`` of a ship list."""
    return items[b]


@kernel
def list_set(items: Any, b: int, item: Any) -> None:
    """``items[b] = item`` in a ship list (an item of the list's own type)."""
    items[b] = item


def ship_list(items: Iterable[Any]) -> Any:
    """One NamedTuple per ship, in the list a kernel indexes and updates in place (at least one item).

    Raises:
        ValueError: no item.
    """
    values = list(items)
    if not values:
        raise ValueError("a ship list needs at least one ship")
    out = _list_of(values[0])
    for v in values[1:]:
        _append(out, v)
    return out
