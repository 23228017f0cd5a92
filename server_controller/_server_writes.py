"""The Write service's judgement of one write.

``judge_write`` is pure: from a write's key, payload and attachment it decides the
StatusCode, in this order (the first failure wins):

1. the key is not ``hil/<bench>/write/<one tag path>`` (a wildcard, another bench) ->
   BadNodeIdInvalid;
2. the path is not in the catalogue -> BadNodeIdUnknown;
3. the attachment is not a valid identity -> BadIdentityTokenInvalid;
4. the payload is missing or not ``{"value": <JSON scalar>}`` -> BadDecodingError
   (BadEncodingLimitsExceeded when oversized);
5. the tag cannot be changed live by this server (``read_only``) -> BadNotWritable;
6. ``protocol.catalogue.check_write``: BadNotWritable, BadUserAccessDenied,
   BadTypeMismatch, BadOutOfRange, or Good with the value in its canonical type.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Final, NamedTuple

from protocol.catalogue import Catalogue, TagDescriptor, checked_write
from protocol.datavalue import Payload, Scalar, decode_write_request
from protocol.frame import decode_write_values
from protocol.errors import DecodeError, KeyLayoutError
from protocol.keys import write_path_from_key
from protocol.roles import WriterIdentity
from protocol.status import StatusCode

__all__ = ["WriteVerdict", "judge_batch", "judge_write"]

IdentityDecoder = Callable[[bytes | None], WriterIdentity]


class WriteVerdict(NamedTuple):
    """What the server decided about one write: its StatusCode and, if Good, the value to apply.

    A named tuple, not a dataclass: some 200 are made a controller cycle, and a tuple is
    made in a third of the time of a frozen dataclass (0.4 against 1.2 us, measured).
    """

    key: str  # the zenoh key written to
    path: str | None  # the tag path, None if the key names no single tag
    status: StatusCode
    message: str
    value: Scalar | None  # canonical value (float for Double, int for Int32, ...) when Good
    writer: WriterIdentity | None  # None when the attachment could not be decoded
    reported: StatusCode | None = None  # the status the plant reports with the value (faults), None: Good

    @property
    def accepted(self) -> bool:
        """True if the write is Good and changes the tag."""
        return self.status is StatusCode.Good


def judge_write(
    catalogue: Catalogue,
    bench: str,
    key: str,
    payload: Payload | None,
    attachment: bytes | None,
    *,
    identity: IdentityDecoder,
    read_only: frozenset[str] = frozenset(),
    known_keys: Mapping[str, str] | None = None,
) -> WriteVerdict:
    """The StatusCode of a write (order in the module docstring) and the value to apply.

    Args:
        catalogue: the server's catalogue.
        bench: this server's bench id.
        key: the key expression written to, as a string.
        payload: the write's payload, ``{"value": ...}``; None if there was none.
        attachment: the identity attachment as bytes, None for an operator's write.
        identity: decodes an attachment (``protocol.roles.decode_identity``, possibly cached).
        read_only: tag paths this server refuses to change live (BadNotWritable).
        known_keys: write key -> tag path for the catalogue's tags, a shortcut around
            parsing the key (4 us a write, measured); other keys are parsed.

    Returns:
        The verdict, naming the writer whenever the attachment could be decoded; never raises
        for anything a client can send.
    """
    try:
        writer: WriterIdentity | None = identity(attachment)
        bad_identity = ""
    except DecodeError as error:
        writer, bad_identity = None, str(error)
    path = known_keys.get(key) if known_keys is not None else None
    if path is None:
        try:
            path = write_path_from_key(key, bench=bench)
        except KeyLayoutError as error:
            return WriteVerdict(key, None, StatusCode.BadNodeIdInvalid, str(error), None, writer)
    descriptor = catalogue.get(path)
    if descriptor is None:
        return _rejected(key, path, StatusCode.BadNodeIdUnknown, f"no tag {path!r} in the catalogue", writer)
    if writer is None:
        return _rejected(key, path, StatusCode.BadIdentityTokenInvalid, bad_identity, None)
    if payload is None:
        return _rejected(key, path, StatusCode.BadDecodingError, 'a write needs the payload {"value": ...}', writer)
    try:
        request = decode_write_request(payload)
    except DecodeError as error:
        return _rejected(key, path, error.status, str(error), writer)
    return _judge_request(key, path, descriptor, request.value, request.status, writer, read_only)


def judge_batch(
    catalogue: Catalogue,
    key: str,
    payload: Payload | None,
    attachment: bytes | None,
    *,
    identity: IdentityDecoder,
    read_only: frozenset[str] = frozenset(),
) -> list[WriteVerdict]:
    """The verdicts on a write batch (protocol.frame) put on ``key``, one per entry, in its order.

    The batch as a whole is refused with one verdict (path None) when its attachment is not
    a valid identity (BadIdentityTokenInvalid) or its payload not a batch (BadDecodingError,
    BadEncodingLimitsExceeded, BadTooManyOperations beyond one entry per catalogue tag); else each entry is judged as a write of its own, from step 2
    of the module docstring on (an entry whose key is no tag path is BadNodeIdUnknown).
    Never raises for anything a client can send.
    """
    try:
        writer = identity(attachment)
    except DecodeError as error:
        return [WriteVerdict(key, None, StatusCode.BadIdentityTokenInvalid, str(error), None, None)]
    if payload is None:
        return [WriteVerdict(key, None, StatusCode.BadDecodingError, "a write batch needs a payload", None, writer)]
    try:
        writes = decode_write_values(payload, max_entries=len(catalogue))
    except DecodeError as error:
        return [WriteVerdict(key, None, error.status, str(error), None, writer)]
    verdicts = []
    for path, value, reported in writes:
        descriptor = catalogue.get(path)
        if descriptor is None:
            verdicts.append(_rejected(key, path[:200], StatusCode.BadNodeIdUnknown, f"no tag {path[:200]!r} in the catalogue", writer))
        else:
            verdicts.append(_judge_request(key, path, descriptor, value, reported, writer, read_only))
    return verdicts


def _judge_request(
    key: str,
    path: str,
    descriptor: TagDescriptor,
    value: Scalar | None,
    reported: StatusCode | None,
    writer: WriterIdentity,
    read_only: frozenset[str],
) -> WriteVerdict:
    """Steps 5 and 6 of the module docstring for a decoded request (its value and reported status) on a catalogue tag."""
    if path in read_only:
        return _rejected(key, path, StatusCode.BadNotWritable, f"{path} cannot be changed while running", writer)
    if reported is not None and reported is not StatusCode.Good:
        return _reported(key, path, descriptor.access, value, reported, writer)
    status, canonical = checked_write(descriptor, value, writer.role)
    if status is not StatusCode.Good:
        return _rejected(key, path, status, _why(status, path, value, writer.role), writer)
    return WriteVerdict(key, path, StatusCode.Good, "", canonical, writer)


def _reported(
    key: str, path: str, access: str, value: Scalar | None, reported: StatusCode, writer: WriterIdentity
) -> WriteVerdict:
    """A write that reports a quality (a failed sensor): the plant's, on its own tags, with a null value if Bad."""
    if writer.role != "plant" or access != "plant":
        message = f"only the plant reports a status, and only on its own tags; {writer.role!r} wrote {path}"
        return _rejected(key, path, StatusCode.BadUserAccessDenied, message, writer)
    if value is not None:  # an Uncertain value with its quality: the value still has to fit the tag
        return _rejected(key, path, StatusCode.BadTypeMismatch, f"{path}: a reported status takes a null value", writer)
    return WriteVerdict(key, path, StatusCode.Good, "", None, writer, reported)


def _rejected(
    key: str, path: str, status: StatusCode, message: str, writer: WriterIdentity | None
) -> WriteVerdict:
    """A verdict that changes nothing."""
    return WriteVerdict(key, path, status, message, None, writer)


_REASONS: Final = {
    StatusCode.BadNotWritable: "{path} is written by the controller only",
    StatusCode.BadUserAccessDenied: "role {role!r} may not write {path}",
    StatusCode.BadTypeMismatch: "{value!r} is not of the data type of {path}",
    StatusCode.BadOutOfRange: "{value!r} is outside the range of {path}",
}


def _why(status: StatusCode, path: str, value: object, role: str) -> str:
    """A one-line reason for a check_write rejection."""
    template = _REASONS.get(status, "{path}: " + status.description)
    return template.format(path=path, value=value, role=role)
