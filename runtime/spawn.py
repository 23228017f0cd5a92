"""How a bench process starts a Python child of its own: on this process's code, whatever the working directory holds.

``python -m`` puts the working directory first on the child's path: started in a checkout, or
in a directory with a folder named like one of our packages, a child would run that code
instead, and compile it into another numba cache. ``-P`` (Python 3.11) leaves the working
directory out, and ``PYTHONPATH`` names the directory this process's packages came from: an
installed copy, an editable one, or a source tree run without installing.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from runtime.signals import PARENT_ENV

__all__ = ["beside", "child_command", "child_env"]

_ROOT = str(Path(__file__).resolve().parents[1])  # the directory holding runtime/ and its sibling packages


def child_command(module: str, *args: str) -> list[str]:
    """The command that runs ``python -m module args`` on this process's interpreter and code."""
    return [sys.executable, "-P", "-m", module, *args]


def child_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """This process's environment for such a child, the packages' directory first on its path, and ``extra``."""
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": _ROOT if not path else _ROOT + os.pathsep + path, **(extra or {})}


@contextmanager
def beside(module: str, *args: str) -> Iterator[subprocess.Popen[bytes]]:
    """``python -m module args`` running beside the block, bound to this process; waited for at the block's end.

    The child is silent and binds itself to this process (``runtime.signals.bind_to_parent``):
    a Ctrl-C that ends this process mid-block ends it too, and a block that raises kills it.
    """
    child = subprocess.Popen(
        child_command(module, *args), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, env=child_env({PARENT_ENV: str(os.getpid())}),
    )  # fmt: skip
    try:
        yield child
        child.wait()
    finally:
        if child.poll() is None:  # the block failed, or was interrupted
            child.kill()
            child.wait()
