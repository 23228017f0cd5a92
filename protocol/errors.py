"""The exceptions of the protocol package: one base class, a small typed tree.

Tree::

    ProtocolError                      base of everything this package raises
    ├── DecodeError (ValueError)       bytes from the wire are not a valid message;
    │                                  ``.status`` is the StatusCode to answer with
    │                                  (BadDecodingError, or BadEncodingLimitsExceeded
    │                                  for an oversized payload)
    ├── EncodeError (ValueError)       a value cannot be put on the wire (a non-finite
    │                                  float, a string that is not valid Unicode)
    ├── UnknownStatusError (ValueError)  a name or number that is not a StatusCode here
    ├── KeyLayoutError (ValueError)    a bench id, tag path, pattern or key that breaks
    │                                  the key layout
    ├── CatalogueError                 a catalogue that cannot be built or queried
    │   └── UnknownTagError (KeyError) lookup of a path the catalogue does not hold
    ├── ZenohConfigError (ValueError)  arguments that make no valid zenoh configuration
    │                                  (role, mode, endpoint, lease, config file)
    └── SessionError (ConnectionError) zenoh refused to open a session (port in use,
                                       unreachable router in client mode, ...)

``ProtocolError`` and ``UnknownStatusError`` live in ``protocol._error_base``, which ``protocol.status``
raises from without importing this module; they are re-exported here.

The builtin second bases let callers that do not know this package still catch the
errors sensibly (``except ValueError``), as python-control's ``ControlArgument`` does.
"""

from __future__ import annotations

from protocol._error_base import ProtocolError, UnknownStatusError
from protocol.status import StatusCode

__all__ = [
    "CatalogueError",
    "DecodeError",
    "EncodeError",
    "KeyLayoutError",
    "ProtocolError",
    "SessionError",
    "UnknownStatusError",
    "UnknownTagError",
    "ZenohConfigError",
]


class DecodeError(ProtocolError, ValueError):
    """Bytes received from the wire are not a valid message of the contract.

    Attributes:
        status: the StatusCode a server answers with when it rejects the message.
    """

    def __init__(self, message: str, status: StatusCode = StatusCode.BadDecodingError) -> None:
        """Keep the message and the StatusCode that reports this failure."""
        super().__init__(message)
        self.status: StatusCode = status


class EncodeError(ProtocolError, ValueError):
    """A value cannot be encoded into the contract's JSON (it would not be valid JSON)."""


class KeyLayoutError(ProtocolError, ValueError):
    """A bench id, tag path, pattern or key expression outside the key layout."""


class CatalogueError(ProtocolError):
    """A tag catalogue that cannot be built or queried as asked."""


class UnknownTagError(CatalogueError, KeyError):
    """Lookup of a tag path that is not in the catalogue."""

    def __str__(self) -> str:
        """Show the message plainly (KeyError would show its repr)."""
        return str(self.args[0]) if self.args else ""


class ZenohConfigError(ProtocolError, ValueError):
    """Arguments from which no valid zenoh configuration can be built."""


class SessionError(ProtocolError, ConnectionError):
    """Zenoh refused to open a session with the given configuration."""
