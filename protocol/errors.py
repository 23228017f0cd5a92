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

:func:`plain_reason` says what pydantic refused in the bench's words ("must be above 0", "not a
number"), not pydantic's ("Input should be greater than 0", "Value error, ...").
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any, Final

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
    "plain_reason",
]

_PLAIN: Final = {
    "greater_than": "must be above {gt}",
    "greater_than_equal": "must be at least {ge}",
    "less_than": "must be below {lt}",
    "less_than_equal": "must be at most {le}",
    "missing": "missing",
    "extra_forbidden": "not a known key",
    "float_parsing": "not a number",
    "float_type": "not a number",
    "int_parsing": "not a whole number",
    "int_type": "not a whole number",
    "int_from_float": "not a whole number",
    "bool_parsing": "not true or false",
    "bool_type": "not true or false",
    "string_type": "not text",
    "literal_error": "must be {expected}",
    "enum": "must be {expected}",
    "string_too_long": "longer than {max_length} characters",
    "string_too_short": "shorter than {min_length} characters",
    "too_long": "more than {max_length} items",
    "too_short": "fewer than {min_length} items",
    "finite_number": "not a finite number",
    "dict_type": "not an object (a table)",
    "list_type": "not a list",
    "tuple_type": "not a list",
}
"""pydantic's error types (``ValidationError.errors()[i]["type"]``) in the bench's words, with their context."""


def plain_reason(detail: Mapping[str, Any]) -> str:
    """What one pydantic error detail says, in plain words: ``must be above 0``, ``not a number``, a validator's own message.

    Args:
        detail: one item of ``ValidationError.errors()``.
    """
    kind, context = detail.get("type"), detail.get("ctx") or {}
    if kind in ("value_error", "assertion_error") and "error" in context:
        return str(context["error"])
    template = _PLAIN.get(str(kind))
    if template is not None:
        try:
            shown = {key: f"{value:g}" if isinstance(value, float) else value for key, value in context.items()}
            return template.format(**shown)
        except (KeyError, ValueError):
            pass
    return re.sub(r"^(Value error|Assertion failed), ", "", str(detail.get("msg", ""))).replace("Input should", "should")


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
