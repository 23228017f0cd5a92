"""The gateway's side of the bench (zenoh I/O): read every tag, the tag stream, the acknowledged write (the browse: runtime.browse).

Blocking calls of one zenoh session, run by the server off its event loop
(``asyncio.to_thread``); the tag stream reaches the loop through ``sample_forwarder``, whose
callback only hands the key and the payload's bytes over (zenoh-python has no asyncio API,
and a callback must not block).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import zenoh

from protocol.datavalue import Scalar, decode_write_reply, encode_write_request
from protocol.errors import DecodeError, ProtocolError
from protocol.keys import tag_pattern, write_key
from protocol.status import StatusCode

__all__ = ["Sample", "acknowledged_write", "presence_forwarder", "read_every_tag", "role_forwarder", "sample_forwarder"]

Sample = tuple[str, bytes]  # a tag sample's key and payload, as the loop takes it


def read_every_tag(session: zenoh.Session, bench: str, timeout: float) -> list[Sample]:
    """The current DataValue of every tag (the Read service, ``tag/**``), as samples."""
    replies = session.get(tag_pattern("**", bench=bench), timeout=timeout)
    return [(str(r.ok.key_expr), r.ok.payload.to_bytes()) for r in replies if r.ok is not None]


def acknowledged_write(
    session: zenoh.Session, bench: str, path: str, value: Scalar, identity: bytes, timeout: float, *, secure: bool
) -> StatusCode:
    """The bench's StatusCode of an acknowledged write of ``value`` to ``path`` by ``identity`` (an attachment).

    No reply is BadUserAccessDenied in secure mode (the network's access control drops a
    write it refuses, protocol.security) and BadTimeout on plain TCP.
    """
    try:
        key = write_key(path, bench=bench)
        payload = encode_write_request(value)
    except ProtocolError:
        return StatusCode.BadTypeMismatch  # a value the bench's JSON cannot carry (a non-finite number)
    replies = list(session.get(key, payload=payload, attachment=identity, timeout=timeout))
    if not replies:
        return StatusCode.BadUserAccessDenied if secure else StatusCode.BadTimeout
    reply = replies[0]
    answer = reply.ok.payload if reply.ok is not None else reply.err.payload  # type: ignore[union-attr]
    try:
        return decode_write_reply(answer).status
    except DecodeError:
        return StatusCode.BadDecodingError


def sample_forwarder(loop: asyncio.AbstractEventLoop, inbox: asyncio.Queue[Sample]) -> Callable[[zenoh.Sample], None]:
    """A subscriber callback that hands each sample's key and bytes to ``inbox`` on ``loop``."""

    def forward(sample: zenoh.Sample) -> None:
        try:
            loop.call_soon_threadsafe(inbox.put_nowait, (str(sample.key_expr), sample.payload.to_bytes()))
        except RuntimeError:  # the loop has closed: the gateway is stopping
            pass

    return forward


def presence_forwarder(loop: asyncio.AbstractEventLoop, inbox: asyncio.Queue[bool]) -> Callable[[zenoh.Sample], None]:
    """A liveliness callback that hands ``inbox`` on ``loop`` True when a token appears and False when it goes."""

    def forward(sample: zenoh.Sample) -> None:
        try:
            loop.call_soon_threadsafe(inbox.put_nowait, sample.kind == zenoh.SampleKind.PUT)
        except RuntimeError:  # the loop has closed: the gateway is stopping
            pass

    return forward


def role_forwarder(loop: asyncio.AbstractEventLoop, inbox: asyncio.Queue[tuple[str, bool]]) -> Callable[[zenoh.Sample], None]:
    """A liveliness callback that hands ``inbox`` on ``loop`` the role of each token (``alive/<role>``) and whether it appeared."""

    def forward(sample: zenoh.Sample) -> None:
        try:
            loop.call_soon_threadsafe(inbox.put_nowait, (str(sample.key_expr).rsplit("/", 1)[-1], sample.kind == zenoh.SampleKind.PUT))
        except RuntimeError:  # the loop has closed: the gateway is stopping
            pass

    return forward
