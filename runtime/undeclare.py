"""The zenoh entities a process declared, undeclared on its way out, whichever are already gone."""

from __future__ import annotations

import contextlib
from collections.abc import Iterable
from typing import Any

import zenoh

__all__ = ["undeclare_all"]


def undeclare_all(entities: Iterable[Any]) -> None:
    """Undeclare each publisher, subscriber, queryable or token in turn, whatever the others do.

    One already gone with its session raises ``zenoh.ZError``, one whose channel another
    thread still blocks on ``RuntimeError`` (zenoh-python's "Already borrowed"); either is
    passed over, for the session's close to take.
    """
    for entity in entities:
        with contextlib.suppress(zenoh.ZError, RuntimeError):
            entity.undeclare()
