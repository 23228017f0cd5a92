"""Which code a process runs its models as, chosen before they are imported: compiled, or as written.

Stdlib only, so that a command can choose before anything imports ``runtime.jit``, which reads
the choice once, at its import.
"""

from __future__ import annotations

import os

__all__ = ["PURE_ENV", "import_models_as"]

PURE_ENV = "HIL_BENCH_PURE"
"""The environment variable that, set to 1 before the models are imported, leaves them uncompiled (``runtime.jit``)."""


def import_models_as(model: str) -> None:
    """Have this process import the models compiled ("compiled") or as written ("numpy"); call it before they are imported."""
    if model == "numpy":
        os.environ[PURE_ENV] = "1"
    else:
        os.environ.pop(PURE_ENV, None)
