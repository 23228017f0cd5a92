"""The bench's catalogue read over the network, as every client of a bench first does, and the server's replies told from others'.

A client browses the tag server's queryable (``hil/<bench>/browse``) once it is seen, so that
"no reply" means the bench is not reachable rather than "asked too early". Shared by the tag
tools and the OPC UA gateway; here, beside the user errors it raises, because ``protocol``
holds the contract alone.

Only the server's reply counts. Anyone may declare a queryable on the bench's keys in plain
mode (a foreign one on ``write/op/lever`` answered ``hil-bench write`` with a forged refusal,
3 times of 3), so a client asks with ``QueryTarget.ALL_COMPLETE`` (the server's queryables
are complete: a foreign one that is not is not even asked) and no consolidation (zenoh's
would keep one reply per key, possibly the foreign one), and keeps only the replies whose
replier is the server (:func:`server_zid`: in secure mode the node whose link authenticated
with the controller's certificate; in plain mode the node at the endpoint the client
dialled, unless that is a router). When the server cannot be told (a router between) and several nodes answered, none
is taken (:class:`ForeignReplyError`). A foreign replier that declares itself complete is so
still ignored when the client dials the controller itself; plain mode has no authentication
beyond that.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Final

import zenoh

from protocol.catalogue import Catalogue, decode_browse
from protocol.errors import DecodeError
from protocol.keys import browse_key
from runtime.errors import UnreachableError, UserError

__all__ = ["QUERY_OPTIONS", "ForeignReplyError", "browse_catalogue", "server_replies", "server_zid", "wait_for"]

QUERY_OPTIONS: Final = {"target": zenoh.QueryTarget.ALL_COMPLETE, "consolidation": zenoh.ConsolidationMode.NONE}
"""How a client asks the server: every complete queryable, every reply (module docstring)."""


class ForeignReplyError(UnreachableError):
    """Several zenoh nodes answered a query and none can be told to be the bench's server."""

_POLL_S = 0.01  # between polls of a condition: short against every timeout of the tools


def wait_for(predicate: Callable[[], bool], timeout: float) -> bool:
    """Poll ``predicate`` until it holds (True) or ``timeout`` (s) passes (False)."""
    deadline = time.monotonic() + timeout
    pause = threading.Event()  # never set: a bounded pause between polls
    while not predicate():
        if time.monotonic() >= deadline:
            return False
        pause.wait(_POLL_S)
    return True


def server_zid(session: zenoh.Session, dialled: Sequence[str], common_name: str | None = None) -> str | None:
    """The zenoh id of the bench's server as this session sees it, None if no link of the session goes to it.

    Args:
        dialled: the endpoints the session connects to (the controller's, as the tools dial it).
        common_name: in secure mode, the CN of the controller's certificate: its link says who it is.
    """
    routers = {str(t.zid) for t in session.info.transports() if t.whatami == zenoh.WhatAmI.ROUTER}
    for link in session.info.links():
        if link.auth_identifier == common_name if common_name is not None else link.dst in dialled:
            zid = str(link.zid)
            return None if zid in routers else zid  # a router dialled forwards the server's replies
    return None


def server_replies(replies: Iterable[zenoh.Reply], server: str | None, what: str) -> list[zenoh.Reply]:
    """The replies of ``server`` (a zenoh id) among ``replies``; with ``server`` None, all of them if one node gave them.

    Raises:
        ForeignReplyError: ``server`` is None and several nodes answered; ``what`` names the query.
    """
    replies = list(replies)
    repliers = [_replier(reply) for reply in replies]
    if server is not None:
        return [reply for reply, replier in zip(replies, repliers, strict=True) if replier == server]
    if len(set(repliers)) > 1:
        raise ForeignReplyError(
            f"{len(set(repliers))} zenoh nodes answered {what} and none can be told to be the bench's controller "
            "(something else answers on the bench's keys): connect to the controller's endpoint directly"
        )
    return replies


def _replier(reply: zenoh.Reply) -> str | None:
    """The zenoh id of the node that sent a reply (None if zenoh does not say)."""
    replier = reply.replier_id
    return str(replier.zid) if replier is not None else None


def browse_catalogue(
    session: zenoh.Session, bench: str, where: str, timeout: float, server: Callable[[], str | None] | None = None
) -> Catalogue:
    """The bench's catalogue, once its browse queryable is seen.

    ``server``: gives the server's zenoh id (``server_zid``) once it answered; None takes any
    single node's reply.

    Raises:
        UnreachableError: no browse queryable, or no reply, within ``timeout`` (s); ``where`` names the endpoint.
        ForeignReplyError: several nodes answered and none is known to be the server.
        UserError: a reply that is not a valid catalogue.
        ProtocolError: ``bench`` is not a valid bench id.
    """
    querier = session.declare_querier(browse_key(bench=bench), timeout=timeout, **QUERY_OPTIONS)
    try:
        if wait_for(lambda: bool(querier.matching_status.matching), timeout):
            replies = list(querier.get())
            for reply in server_replies(replies, server() if server is not None else None, "the browse"):
                if reply.ok is not None:
                    try:
                        return decode_browse(reply.ok.payload)
                    except DecodeError as error:
                        raise UserError(f"the bench's browse reply is not valid: {error}") from None
    finally:
        querier.undeclare()
    raise UnreachableError(f"bench {bench!r} is not reachable at {where}: no browse reply within {timeout:g} s")
