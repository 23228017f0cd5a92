"""The HIL bench's tag tools: browse, read, write, watch and fault, as an operator, in the manner of asyncua's uals / uaread / uawrite / uasubscribe.

Each first browses the server (``hil/<bench>/browse``, waiting for a matching queryable before
its get): no reply within the timeout means the bench is not reachable, an UnreachableError
(one line, exit 3). ``write`` is the acknowledged write: it prints the StatusCode and exits 1 on
a Bad one; ``read`` exits 1 when the server refuses the request (no such tag); ``watch`` prints
one line per sample until Ctrl-C or ``count`` samples: the plant's field/* and diag/plant/*
values at the plant's rate, as the server takes them (the plant frame, protocol.frame), the
other tags at the cycle's; with ``cycle`` only the cycle's values, as published on the tags'
own keys. Every command that joins the network
takes a ``protocol.session.Network`` (zenoh mode, secure directory, site zenoh file). Every
zenoh session is closed on every way out (``with`` blocks).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from datetime import datetime, timezone
from typing import Final, TextIO

import zenoh

from runtime.browse import QUERY_OPTIONS, browse_catalogue, server_replies, server_zid, wait_for
from runtime.errors import UnreachableError, UserError
from runtime.signals import stop_on_signals
from protocol.catalogue import Catalogue, TagDescriptor, format_number
from protocol.datavalue import DataValue, Scalar, decode, decode_write_reply, encode_write_request
from protocol.errors import DecodeError, ProtocolError, SessionError
from protocol.faults import decode_fault_reply, parse_fault_command
from protocol.frame import PLANT_FRAME, PLANT_GROUPS, CycleRepeats, decode_frame, is_plant_path
from protocol.keys import (
    DEFAULT_BENCH,
    PATTERN_SYNTAX,
    fault_key,
    frame_key,
    tag_path_from_key,
    tag_pattern,
    validate_pattern,
    write_key,
)
from protocol.security import common_name
from protocol.session import Network, endpoints_of, open_session
from protocol.status import StatusCode, is_good

__all__ = [
    "DEFAULT_TIMEOUT_S",
    "fault_main",
    "format_table",
    "parse_value",
    "read_main",
    "tags_main",
    "watch_main",
    "write_main",
]

DEFAULT_TIMEOUT_S: Final = 3.0  # ours: a loopback server answers in under a millisecond; opening takes ~0.5 s
_WATCH_POLL_S: Final = 0.005  # watch's pause between empty polls (s), so Ctrl-C is seen at once


def tags_main(
    pattern: str = "**",
    *,
    bench: str = DEFAULT_BENCH,
    connect: str | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
    network: Network | None = None,
    out: TextIO | None = None,
) -> int:
    """Browse: print a table of the tags matching ``pattern`` (path, type, access, unit, range)."""
    with _tool_session(connect, network, bench) as (session, where, server):
        catalogue = _browse(session, bench, where, timeout, server)
    descriptors = _matching(catalogue, pattern)
    print(format_table(descriptors), file=out or sys.stdout)
    _say_matched(catalogue, pattern, descriptors)
    return 0


def read_main(
    pattern: str,
    *,
    bench: str = DEFAULT_BENCH,
    connect: str | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
    network: Network | None = None,
    out: TextIO | None = None,
) -> int:
    """Read: one line per tag matching ``pattern``: path, value and unit, status, source time.

    Returns:
        0, or 1 if the server refused the read (no such tag).
    """
    key = _checked(tag_pattern, pattern, bench)
    with _tool_session(connect, network, bench) as (session, where, server):
        catalogue = _browse(session, bench, where, timeout, server)
        if _is_pattern(pattern):  # a wildcard matching nothing is a mistake; one path is the server's to answer
            _say_matched(catalogue, pattern, _matching(catalogue, pattern), narrow_only=True)
        replies = server_replies(session.get(key, timeout=timeout, **QUERY_OPTIONS), server(), f"the read of {pattern!r}")
    code = 0
    lines: list[tuple[int, str]] = []
    order = {path: i for i, path in enumerate(catalogue)}
    for reply in replies:
        if reply.ok is None:
            code = 1
            print(_refusal(reply.err.payload if reply.err is not None else None), file=sys.stderr)
            continue
        path = tag_path_from_key(reply.ok.key_expr, bench=bench)
        dv = decode(reply.ok.payload)
        if dv.status is StatusCode.BadNodeIdUnknown:
            code = 1
            print(f"no tag {path!r} on this bench{_suggestion(catalogue, path)}", file=sys.stderr)
        lines.append((order.get(path, len(order)), _format_sample(path, dv, catalogue.get(path))))
    for _, line in sorted(lines):
        print(line, file=out or sys.stdout)
    if not replies:
        raise UnreachableError(f"no reply to the read of {pattern!r} within {timeout:g} s")
    return code


def write_main(
    tag: str,
    value: str,
    *,
    bench: str = DEFAULT_BENCH,
    connect: str | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
    network: Network | None = None,
    out: TextIO | None = None,
) -> int:
    """Acknowledged write of ``value`` to ``tag``: print the StatusCode (and why); 1 if it is Bad."""
    key = _checked(write_key, tag, bench)
    with _tool_session(connect, network, bench) as (session, where, server):
        catalogue = _browse(session, bench, where, timeout, server)
        payload = encode_write_request(parse_value(value, catalogue.get(tag)))
        replies = server_replies(
            session.get(key, payload=payload, timeout=timeout, **QUERY_OPTIONS), server(), f"the write of {tag}"
        )
    if not replies and network is not None and network.secure is not None:
        # the server answered the browse a moment ago: in secure mode, silence is access control
        print(f"BadUserAccessDenied: the network refused the write: the panel certificate may not write {tag}")
        return 1
    if not replies:
        raise UnreachableError(f"no reply to the write of {tag} within {timeout:g} s")
    reply = replies[0]
    result = reply.ok.payload if reply.ok is not None else reply.err.payload  # type: ignore[union-attr]
    try:
        answer = decode_write_reply(result)
    except DecodeError as error:
        raise UserError(f"the server's reply is not a write reply: {error}") from None
    message = f": {answer.message}" if answer.message else ""
    print(f"{answer.status.name}{message}", file=out or sys.stdout)
    return 0 if is_good(answer.status) else 1


def watch_main(
    pattern: str = "**",
    *,
    bench: str = DEFAULT_BENCH,
    connect: str | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
    network: Network | None = None,
    count: int | None = None,
    out: TextIO | None = None,
    cycle: bool = False,
) -> int:
    """Subscribe to the tags matching ``pattern``: one line per sample until Ctrl-C or ``count`` samples.

    The plant's tags at the plant's rate (the plant frame), unless ``cycle``: then every tag
    at the cycle's, from its own key only.
    """
    key = _checked(tag_pattern, pattern, bench)
    wanted = zenoh.KeyExpr(validate_pattern(pattern))
    with stop_on_signals() as stop, _tool_session(connect, network, bench) as (session, where, server):
        catalogue = _browse(session, bench, where, timeout, server)
        _say_matched(catalogue, pattern, _matching(catalogue, pattern), watching=True)
        subscriber = session.declare_subscriber(key, zenoh.handlers.FifoChannel(4096))
        plant_rate = not cycle and any(wanted.intersects(zenoh.KeyExpr(g + "**")) for g in PLANT_GROUPS)
        frames = session.declare_subscriber(frame_key(PLANT_FRAME, bench=bench), zenoh.handlers.FifoChannel(1024)) if plant_rate else None
        repeats = CycleRepeats()
        try:
            seen = 0
            while not stop.is_set() and (count is None or seen < count):
                sample = subscriber.try_recv()
                samples = _frame_samples(frames, wanted, repeats) if frames is not None else []
                if sample is not None:
                    path = tag_path_from_key(sample.key_expr, bench=bench)
                    dv = decode(sample.payload)
                    if not (frames is not None and is_plant_path(path) and repeats.is_repeat(path, dv)):
                        samples.append((path, dv))
                if sample is None and not samples:
                    stop.wait(_WATCH_POLL_S)
                    continue
                for path, dv in samples[: None if count is None else count - seen]:
                    try:
                        print(_format_sample(path, dv, catalogue.get(path)), file=out or sys.stdout, flush=True)
                    except BrokenPipeError:  # the reader went away (`watch ... | head`): a normal end
                        _silence_stdout()
                        return 0
                    seen += 1
        finally:
            subscriber.undeclare()
            if frames is not None:
                frames.undeclare()
    return 0


def _frame_samples(frames: zenoh.Subscriber, wanted: zenoh.KeyExpr, repeats: CycleRepeats) -> list[tuple[str, DataValue]]:
    """The values of the plant frames waiting whose tags match ``wanted``; each noted for the cycle's repeats.

    All of them, before the next tag sample is looked at: a frame goes out before the cycle
    that republishes its values, so the frame of that sample is waiting by then.
    """
    out: list[tuple[str, DataValue]] = []
    while (sample := frames.try_recv()) is not None:
        try:
            frame = decode_frame(sample.payload)
        except DecodeError:
            continue  # not the server's frame: the tags' own keys still carry the cycle's values
        for path, dv in frame.items():
            if is_plant_path(path):
                repeats.framed(path, dv)
                if wanted.intersects(zenoh.KeyExpr(path)):
                    out.append((path, dv))
    return out


def fault_main(
    words: Sequence[str],
    *,
    bench: str = DEFAULT_BENCH,
    connect: str | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
    network: Network | None = None,
    out: TextIO | None = None,
) -> int:
    """Fault injection: send a fault command to the plant; print its StatusCode and the active faults.

    Returns:
        0 if the plant took it, 1 if it refused (the StatusCode says why).

    Raises:
        UserError: a malformed command (before any network).
        UnreachableError: no plant answered within ``timeout``.
    """
    try:
        request = parse_fault_command(words)
        key = fault_key(bench=bench)
    except ProtocolError as error:
        raise UserError(str(error)) from None
    with _tool_session(connect, network, bench) as (session, where, server):
        querier = session.declare_querier(key, timeout=timeout)
        try:
            if not wait_for(lambda: bool(querier.matching_status.matching), timeout):
                raise UnreachableError(f"no plant of bench {bench!r} answers fault requests at {where}")
            replies = [r.ok for r in querier.get(payload=request.model_dump_json()) if r.ok is not None]
        finally:
            querier.undeclare()
    if not replies:
        raise UnreachableError(f"no reply from the plant of bench {bench!r} within {timeout:g} s")
    try:
        reply = decode_fault_reply(replies[0].payload)
    except DecodeError as error:
        raise UserError(f"the plant's reply is not a fault reply: {error}") from None
    stream = out or sys.stdout
    print(f"{reply.status.name}: {reply.message}" if reply.message else reply.status.name, file=stream)
    for fault in reply.active:
        print(f"  active: {fault.describe()}", file=stream)
    return 0 if is_good(reply.status) else 1


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not fail again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def parse_value(text: str, descriptor: TagDescriptor | None) -> Scalar:
    """A command-line value as JSON: ``50`` a number, ``true`` a boolean, an enumeration's name its index.

    Text that is not a JSON scalar is sent as a string, for the server to judge.
    """
    if descriptor is not None and descriptor.enum_strings and text in descriptor.enum_strings:
        return descriptor.enum_strings.index(text)
    try:
        value = json.loads(text)
    except ValueError:
        return text
    return value if isinstance(value, (bool, int, float, str)) else text


def format_table(descriptors: Sequence[TagDescriptor]) -> str:
    """The browse table: path, type, access, unit and EU range (or the enumeration's names)."""
    rows = [("PATH", "TYPE", "ACCESS", "UNIT", "RANGE")]
    for d in descriptors:
        if d.enum_strings:
            span = "|".join(d.enum_strings)
        elif d.eu_range is not None:
            span = f"{d.eu_range[0]:g} .. {d.eu_range[1]:g}"
        else:
            span = "-"
        rows.append((d.path, d.data_type, d.access, d.unit, span))
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    return "\n".join(
        "  ".join([*(cell.ljust(width) for cell, width in zip(row[:4], widths)), row[4]]).rstrip() for row in rows
    )


def _format_sample(path: str, dv: DataValue, descriptor: TagDescriptor | None) -> str:
    """One line: path, value and unit (an enumeration's name), status, source time, seq."""
    value: object = "null" if dv.value is None else dv.value
    if descriptor is not None and isinstance(dv.value, float):
        value = format_number(dv.value, descriptor.unit)  # in the tag's unit, at its precision
    if descriptor is not None and descriptor.enum_strings and isinstance(dv.value, int):
        names = descriptor.enum_strings
        value = names[dv.value] if 0 <= dv.value < len(names) else dv.value
    unit = f" {descriptor.unit}" if descriptor is not None and descriptor.unit != "1" and dv.value is not None else ""
    when = datetime.fromtimestamp(dv.source_ts, tz=timezone.utc).isoformat(timespec="milliseconds")
    return f"{path}  {value}{unit}  {dv.status.name}  {when}  seq {dv.seq}"


def _refusal(payload: zenoh.ZBytes | None) -> str:
    """The one line of a refused request's error reply."""
    try:
        answer = decode_write_reply(payload) if payload is not None else None
    except DecodeError:
        answer = None
    if answer is None:
        return "the server refused the request"
    return f"{answer.status.name}: {answer.message}" if answer.message else answer.status.name


_SHOWN: Final = 4  # tags named in a suggestion or a summary


def _is_pattern(pattern: str) -> bool:
    """Whether a path has a wildcard chunk."""
    return any(chunk in ("*", "**") for chunk in pattern.split("/"))


def _matching(catalogue: Catalogue, pattern: str) -> tuple[TagDescriptor, ...]:
    """The tags a pattern matches; none is a UserError that says what a pattern is and what might be meant."""
    descriptors = _match(catalogue, pattern)
    if not descriptors:
        raise UserError(f"no tag matches {pattern!r}{_suggestion(catalogue, pattern)}; {PATTERN_SYNTAX}")
    return descriptors


def _suggestion(catalogue: Catalogue, pattern: str) -> str:
    """`` (did you mean op/lever?)``: the tags whose paths hold every word of the pattern, or nothing."""
    words = [chunk.lower() for chunk in pattern.split("/") if chunk not in ("*", "**")]
    close = [path for path in catalogue if words and all(word in path.lower() for word in words)]
    close.sort(key=lambda path: not set(words) <= set(path.lower().split("/")))  # whole chunks first: op/lever for lever
    if not close:
        return ""
    more = f" or {len(close) - _SHOWN} more" if len(close) > _SHOWN else ""
    return f" (did you mean {', '.join(close[:_SHOWN])}{more}?)"


def _say_matched(
    catalogue: Catalogue, pattern: str, matched: Sequence[TagDescriptor], *, watching: bool = False, narrow_only: bool = False
) -> None:
    """On stderr (stdout stays the data): what the pattern matched, and the tags a ``*`` left out that ``**`` takes.

    ``watching``: name the tags (watch prints nothing until a sample comes); ``narrow_only``:
    say nothing unless a ``*`` left some out.
    """
    wider = "/".join("**" if chunk == "*" else chunk for chunk in pattern.split("/"))
    left_out = [d.path for d in _match(catalogue, wider) if d not in matched] if wider != pattern else []
    if narrow_only and not left_out:
        return
    count = f"{len(matched)} tag{'s' if len(matched) != 1 else ''}"
    if watching:
        names = ", ".join(d.path for d in matched[:_SHOWN]) + (", ..." if len(matched) > _SHOWN else "")
        line = f"watching {count} of {pattern!r}: {names}"
    else:
        line = f"{count} match {pattern!r}"
    if left_out:
        examples = ", ".join(left_out[:2]) + (", ..." if len(left_out) > 2 else "")
        line += f"; * is one chunk: {wider!r} also takes {len(left_out)} more ({examples})"
    print(line, file=sys.stderr)


def _match(catalogue: Catalogue, pattern: str) -> tuple[TagDescriptor, ...]:
    """The descriptors matching a pattern; a malformed pattern is a UserError."""
    try:
        return catalogue.match(pattern)
    except ProtocolError as error:
        raise UserError(str(error)) from None


def _checked(build: object, path: str, bench: str) -> str:
    """A key built from the user's path and bench id; a malformed one is a UserError."""
    try:
        return build(path, bench=bench)  # type: ignore[operator, no-any-return]
    except ProtocolError as error:
        raise UserError(str(error)) from None


@contextmanager
def _tool_session(
    connect: str | None, network: Network | None, bench: str
) -> Iterator[tuple[zenoh.Session, str, Callable[[], str | None]]]:
    """An operator's session that dials ``connect`` (None: the default) and listens on nothing; where; and
    what tells the server's zenoh id (runtime.browse.server_zid), whose replies alone the tools take."""
    net = network or Network()
    try:
        config = net.config("operator", listen=(), connect=(connect,) if connect else None, bench=bench)
        dialled = endpoints_of(config, "connect")
        where = ", ".join(dialled) or "no endpoint"
        controller = common_name("controller", bench) if net.secure is not None else None
        with open_session(config) as session:
            yield session, where, lambda: server_zid(session, dialled, controller)
    except SessionError as error:  # a client whose router is not up fails at once
        raise UnreachableError(str(error)) from None
    except ProtocolError as error:
        raise UserError(str(error)) from None


def _browse(
    session: zenoh.Session, bench: str, connect: str, timeout: float, server: Callable[[], str | None]
) -> Catalogue:
    """The server's catalogue, once its browse queryable is seen (its reply alone taken).

    Raises:
        UnreachableError: no browse queryable, or no reply, within ``timeout`` (s).
    """
    try:
        return browse_catalogue(session, bench, connect, timeout, server)
    except ProtocolError as error:
        raise UserError(str(error)) from None


# ------------------------------------------------------------------------------ common
