"""numba's inliner without its two copies of a callee's IR made for one call site: the inlined models compile up to twice as fast.

numba writes an ``inline="always"`` function into its caller (the ``InlineInlinables`` pass,
``InlineWorker.inline_function``) by running its untyped pipeline on the callee afresh for that
call site, which inlines the callee's own callees the same way; then ``InlineWorker.inline_ir``
deep-copies the result twice: once to change it into the caller, once to return it unchanged,
a copy that pass throws away. A model written as a tree of small inlined functions (a plant
step inlines its sides, each side the prime mover, its governor and fuel map...) copies the IR
of every subtree at every level, and those copies were half the cold compile (a sampling
profile of the plant's steps: 35 % of the samples in ``copy_ir``'s ``deepcopy``). The IR is
that call site's own, so neither copy is needed (numba issue 8989; numba-cuda pull request 689
drops them there): ``skip_site_copies`` has the pass's ``inline_function`` run ``inline_ir``
with its deep copies left out. Any other caller of ``inline_ir`` (the typed ``InlineOverloads``
pass, which reuses a cached IR) copies as before, and the first IR that ``inline_function``
returns, which no caller in numba reads, is the changed one.

The machine code is the same: the copies were identical to what they copied. Applied only to
the numba release whose two methods it was read against (the digest of their source); on any
other numba the inliner is left as it is, and compiles as before, more slowly. The compiled
code's behaviour is the tests' (every behaviour test runs on code compiled this way).
"""

from __future__ import annotations

import copy
import hashlib
import inspect
from typing import Any

from numba.core import inline_closurecall

__all__ = ["CHECKED_SOURCE", "inliner_checked", "skip_site_copies"]

CHECKED_SOURCE = {
    "inline_ir": "26fd2b7600c9d9295c925c2dd4d498929ef6ae43c09bf285298255527da5362b",
    "inline_function": "1b53f183258e659da3c7dd47a5cd6dfb342016a03e20a079fb24f469d7c6d1e1",
}
"""SHA-256 of the source of each ``InlineWorker`` method this module relies on (numba 0.68.1)."""


class _SiteCopy:
    """The ``copy`` module as ``inline_closurecall`` sees it: ``deepcopy`` gives its argument back while the IR is a call site's own."""

    def __init__(self) -> None:
        self.own = False  # set only around inline_ir on a fresh callee IR

    def deepcopy(self, x: Any, memo: dict[int, Any] | None = None) -> Any:
        """``copy.deepcopy``, or ``x`` itself while ``own``."""
        return x if self.own else copy.deepcopy(x, memo)

    def __getattr__(self, name: str) -> Any:
        return getattr(copy, name)


def inliner_checked(worker: type = inline_closurecall.InlineWorker) -> bool:
    """Whether ``worker``'s ``inline_ir`` and ``inline_function`` are the source this module was read against."""
    for name, digest in CHECKED_SOURCE.items():
        try:
            source = inspect.getsource(getattr(worker, name))
        except (AttributeError, OSError, TypeError):
            return False
        if hashlib.sha256(source.encode()).hexdigest() != digest:
            return False
    return True


def skip_site_copies() -> bool:
    """Leave out the inliner's copies of a callee IR made for its call site; whether they are left out (idempotent).

    False, and numba untouched, where its inliner is not the one checked (``inliner_checked``).
    """
    worker = inline_closurecall.InlineWorker
    if getattr(worker, "_site_copies_skipped", False):
        return True
    if not inliner_checked(worker):
        return False
    site_copy = _SiteCopy()

    def inline_function(self: Any, caller_ir: Any, block: Any, i: int, function: Any, arg_typs: Any = None) -> Any:
        callee_ir = self.run_untyped_passes(function)  # made for this call site alone
        site_copy.own = True  # numba compiles under one lock: no other inline_ir runs meanwhile
        try:
            return self.inline_ir(caller_ir, block, i, callee_ir, function.__code__.co_freevars, arg_typs=arg_typs)
        finally:
            site_copy.own = False

    inline_function.__doc__ = worker.inline_function.__doc__
    inline_closurecall.copy = site_copy  # type: ignore[assignment]  # copy_ir in inline_ir is its only user there
    worker.inline_function = inline_function
    worker._site_copies_skipped = True
    return True
