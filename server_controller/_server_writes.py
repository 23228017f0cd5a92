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

from protocol.catalogue import Catalogue, PlainBounds, checked_write, plain_bounds, write_access
from protocol.datavalue import Payload, Scalar, decode_write_request
from protocol.frame import decode_write_values
from protocol.errors import DecodeError, KeyLayoutError
from protocol.keys import write_path_from_key
from protocol.roles import WriterIdentity
from protocol.status import StatusCode

__all__ = ["BatchJudge", "WriteVerdict", "judge_batch", "judge_write"]

IdentityDecoder = Callable[[bytes | None], WriterIdentity]
_PLANS: Final = 64  # ours: batch shapes kept per server; the plant has one, a tool writing a few tags some more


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
    if catalogue.get(path) is None:
        return _rejected(key, path, StatusCode.BadNodeIdUnknown, f"no tag {path!r} in the catalogue", writer)
    if writer is None:
        return _rejected(key, path, StatusCode.BadIdentityTokenInvalid, bad_identity, None)
    if payload is None:
        return _rejected(key, path, StatusCode.BadDecodingError, 'a write needs the payload {"value": ...}', writer)
    try:
        request = decode_write_request(payload)
    except DecodeError as error:
        return _rejected(key, path, error.status, str(error), writer)
    return _judge_entry(catalogue, key, path, request.value, request.status, writer, read_only)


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
    taken = _batch_writes(catalogue, key, payload, attachment, identity)
    if isinstance(taken, WriteVerdict):
        return [taken]
    writer, writes = taken
    return [_judge_entry(catalogue, key, path, value, reported, writer, read_only) for path, value, reported in writes]


class BatchJudge:
    """``judge_batch`` on one server, each batch's checks worked out once per writer and set of tags.

    The plant writes the same tags every step (100 to 1,000 batches a second): which of them
    its role may write, and each one's type and range (``protocol.catalogue.plain_bounds``),
    are taken from the catalogue once, and a value of the tag's type within them is Good at
    once. Anything else is judged as ``judge_batch`` judges it, and the verdicts are the same
    (a property test holds them equal).
    """

    def __init__(self, catalogue: Catalogue, *, identity: IdentityDecoder, read_only: frozenset[str] = frozenset()) -> None:
        """A judge over ``catalogue`` for ``identity``'s writers, refusing ``read_only`` paths live."""
        self._catalogue = catalogue
        self._identity = identity
        self._read_only = read_only
        self._plans: dict[tuple[str, tuple[str, ...]], tuple[PlainBounds | None, ...]] = {}

    def __call__(self, key: str, payload: Payload | None, attachment: bytes | None) -> list[WriteVerdict]:
        """The verdicts on a write batch put on ``key``, one per entry, in its order (``judge_batch``'s)."""
        taken = _batch_writes(self._catalogue, key, payload, attachment, self._identity)
        if isinstance(taken, WriteVerdict):
            return [taken]
        writer, writes = taken
        plan = self._plan(writer.role, tuple(path for path, _, _ in writes))
        verdicts: list[WriteVerdict] = []
        good, made = StatusCode.Good, tuple.__new__  # a Good verdict made as a tuple: 0.36 us, not the constructor's 0.75
        for (path, value, reported), bounds in zip(writes, plan):
            if bounds is not None and reported is None and type(value) is bounds[0] and bounds[1] <= value <= bounds[2]:  # type: ignore[operator]
                verdicts.append(made(WriteVerdict, (key, path, good, "", value, writer, None)))
            else:
                verdicts.append(_judge_entry(self._catalogue, key, path, value, reported, writer, self._read_only))
        return verdicts

    @property
    def shapes(self) -> int:
        """How many batch shapes (a writer's role and its tags) have their checks worked out now: never more than 64."""
        return len(self._plans)

    def _plan(self, role: str, paths: tuple[str, ...]) -> tuple[PlainBounds | None, ...]:
        """Each path's bounds for a plain value of ``role``'s, None where the entry needs the full judgement."""
        plan = self._plans.get((role, paths))
        if plan is None:
            plan = tuple(self._bounds(role, path) for path in paths)
            if len(self._plans) >= _PLANS:  # a writer that varies its batches: start afresh, never grow
                self._plans.clear()
            self._plans[role, paths] = plan
        return plan

    def _bounds(self, role: str, path: str) -> PlainBounds | None:
        """The bounds of a tag ``role`` may write now, None if it may not (or is no tag)."""
        descriptor = self._catalogue.get(path)
        if descriptor is None or path in self._read_only or write_access(descriptor, role) is not StatusCode.Good:
            return None
        return plain_bounds(descriptor)


def _batch_writes(
    catalogue: Catalogue, key: str, payload: Payload | None, attachment: bytes | None, identity: IdentityDecoder
) -> tuple[WriterIdentity, list[tuple[str, Scalar | None, StatusCode | None]]] | WriteVerdict:
    """A batch's writer and its ``(path, value, status)`` writes, or the one verdict refusing the batch whole."""
    try:
        writer = identity(attachment)
    except DecodeError as error:
        return WriteVerdict(key, None, StatusCode.BadIdentityTokenInvalid, str(error), None, None)
    if payload is None:
        return WriteVerdict(key, None, StatusCode.BadDecodingError, "a write batch needs a payload", None, writer)
    try:
        return writer, decode_write_values(payload, max_entries=len(catalogue))
    except DecodeError as error:
        return WriteVerdict(key, None, error.status, str(error), None, writer)


def _judge_entry(
    catalogue: Catalogue,
    key: str,
    path: str,
    value: Scalar | None,
    reported: StatusCode | None,
    writer: WriterIdentity,
    read_only: frozenset[str],
) -> WriteVerdict:
    """The verdict on one decoded write, a batch's entry or a single one (steps 2, 5 and 6 of the module docstring)."""
    descriptor = catalogue.get(path)
    if descriptor is None:
        return _rejected(key, path[:200], StatusCode.BadNodeIdUnknown, f"no tag {path[:200]!r} in the catalogue", writer)
    if path in read_only:
        return _rejected(key, path, StatusCode.BadNotWritable, f"{path} cannot be changed while running", writer)
    if reported is not None and reported is not StatusCode.Good:
        # a reported quality (a failed sensor): the plant's, on its own tags, with a null value
        if writer.role != "plant" or descriptor.access != "plant":
            message = f"only the plant reports a status, and only on its own tags; {writer.role!r} wrote {path}"
            return _rejected(key, path, StatusCode.BadUserAccessDenied, message, writer)
        if value is not None:  # an Uncertain value with its quality: the value still has to fit the tag
            return _rejected(key, path, StatusCode.BadTypeMismatch, f"{path}: a reported status takes a null value", writer)
        return WriteVerdict(key, path, StatusCode.Good, "", None, writer, reported)
    status, canonical = checked_write(descriptor, value, writer.role)
    if status is not StatusCode.Good:
        why = _REASONS.get(status, "{path}: " + status.description)  # a one-line reason for check_write's rejection
        return _rejected(key, path, status, why.format(path=path, value=value, role=writer.role), writer)
    return WriteVerdict(key, path, StatusCode.Good, "", canonical, writer)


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
