"""How a bench process starts a Python child of its own: on this process's code, whatever the working directory holds.

``python -m`` puts the working directory first on the child's path: started in a checkout, or
in a directory with a folder named like one of our packages, a child would run that code
instead, and compile it into another numba cache. ``-P`` (Python 3.11) leaves the working
directory out, and ``PYTHONPATH`` names the directory this process's packages came from: an
installed copy, an editable one, or a source tree run without installing.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path

__all__ = ["child_command", "child_env"]

_ROOT = str(Path(__file__).resolve().parents[1])  # the directory holding runtime/ and its sibling packages


def child_command(module: str, *args: str) -> list[str]:
    """The command that runs ``python -m module args`` on this process's interpreter and code."""
    return [sys.executable, "-P", "-m", module, *args]


def child_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """This process's environment for such a child, the packages' directory first on its path, and ``extra``."""
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": _ROOT if not path else _ROOT + os.pathsep + path, **(extra or {})}
