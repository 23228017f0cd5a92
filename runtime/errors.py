"""User-facing errors of the command line.

Tree:
    UserError            a mistake of the user's: bad option, file or value; one line, exit 2
    └── UnreachableError the bench (or a router) cannot be reached; exit 3
"""

from __future__ import annotations

from pydantic import ValidationError

from protocol.errors import plain_reason

__all__ = ["UserError", "UnreachableError", "describe_validation_error"]


class UserError(Exception):
    """A mistake of the user's, reported as one line without a traceback."""

    exit_code = 2


class UnreachableError(UserError):
    """The bench or a router could not be reached."""

    exit_code = 3


def describe_validation_error(err: ValidationError, prefix: str = "") -> str:
    """One line naming each invalid field of a pydantic error, e.g. `plant.hull.lpp: ...`."""
    parts = []
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"] if x != "__root__")
        name = f"{prefix}.{loc}" if prefix and loc else (prefix or loc)
        parts.append(f"{name}: {plain_reason(e)}" if name else plain_reason(e))
    return "; ".join(parts)
