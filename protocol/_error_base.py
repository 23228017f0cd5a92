"""The base of the protocol package's exceptions, apart so that ``protocol.status`` can raise one without a cycle.

``protocol.errors`` holds the tree and re-exports these; import them from there.
"""

from __future__ import annotations

__all__ = ["ProtocolError", "UnknownStatusError"]


class ProtocolError(Exception):
    """Base class of every exception raised by the protocol package."""


class UnknownStatusError(ProtocolError, ValueError):
    """A StatusCode name or number that this package does not define."""
