"""The key layout of the bench, its builders and parsers (DESIGN.md, "Key layout").

=========================================  ======================================================
key                                        what
=========================================  ======================================================
``hil/<bench>/tag/<path>``                 the server's DataValue of tag ``<path>``; queryable
                                           (``get``, wildcards allowed) is the Read service
``hil/<bench>/write/<path>``               Write service: ``put`` (cyclic) or ``get`` with a
                                           payload (acknowledged)
``hil/<bench>/browse``                     queryable: the catalogue's node descriptors
``hil/<bench>/event/<kind>``               alarms, logic transitions, rejected writes, trips
``hil/<bench>/alive/<role>``               liveliness token of each process
``hil/<bench>/fault``                      queryable of the plant: fault injection (protocol.faults)
``hil/<bench>/frame/<group>``              one cycle's DataValues of a group in one message
                                           (protocol.frame; the server publishes ``ctrl``), and
                                           ``frame/plant``: each write batch of the plant as the
                                           server takes it, its field/* and diag/plant/* values
                                           at the plant's rate
``hil/<bench>/writes``                     Write service for many tags in one ``put`` (the
                                           plant's step; protocol.frame)
=========================================  ======================================================

A bench id is one chunk of ``[A-Za-z0-9_.-]`` (1 to 64 characters, starting with a letter or
digit), so that it can never be a wildcard (``*``), a zenoh verbatim chunk (``@``), a
sub-chunk wildcard (``$*``), a selector (``?``) or a fragment (``#``), nor contain ``/``.
A tag path is 1 to 16 chunks of ``[A-Za-z0-9_.-]`` joined by ``/``, at most 200 characters
(ours: the longest default path has 30). A pattern for reads, subscriptions and catalogue
matching may also use the zenoh wildcard chunks ``*`` (exactly one chunk) and ``**`` (any
number of chunks, none included); a write names exactly one tag, so it takes no wildcard.
"""

from __future__ import annotations

import re
from typing import Final, Literal, NamedTuple, get_args

import zenoh

from protocol.errors import KeyLayoutError

__all__ = [
    "DEFAULT_BENCH",
    "KEY_ROOT",
    "MAX_TAG_PATH_LENGTH",
    "PATTERN_SYNTAX",
    "KeyKind",
    "ParsedKey",
    "alive_key",
    "alive_pattern",
    "browse_key",
    "event_key",
    "event_pattern",
    "fault_key",
    "frame_key",
    "parse_key",
    "tag_key",
    "tag_path_from_key",
    "tag_pattern",
    "validate_bench_id",
    "validate_pattern",
    "validate_tag_path",
    "write_key",
    "write_path_from_key",
    "write_pattern",
    "writes_key",
]

PATTERN_SYNTAX: Final = (
    "a pattern is a tag path whose chunks may be * (one chunk: op/* is op/lever but not op/tuning/n_th) "
    "or ** (any chunks: op/** is every op/ tag, **/pitch every pitch)"
)
"""What a tag pattern is, in the words the tools say it."""

KEY_ROOT: Final = "hil"
DEFAULT_BENCH: Final = "bench"
MAX_TAG_PATH_LENGTH: Final = 200
_MAX_CHUNKS: Final = 16

KeyKind = Literal["tag", "write", "browse", "event", "alive", "frame", "writes"]
_WITHOUT_PATH: Final = frozenset(("browse", "writes"))
_KINDS: Final[frozenset[str]] = frozenset(get_args(KeyKind))

_BENCH_RE: Final = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
_CHUNK_RE: Final = re.compile(r"[A-Za-z0-9_.-]+")
_WILDCARDS: Final = frozenset(("*", "**"))


class ParsedKey(NamedTuple):
    """A key of the layout taken apart: bench id, kind, and the rest (tag path, event kind or role)."""

    bench: str
    kind: KeyKind
    rest: str


def validate_bench_id(bench: str) -> str:
    """The bench id unchanged if it is one clean key chunk.

    Raises:
        KeyLayoutError: empty, too long, or with a character outside ``[A-Za-z0-9_.-]``
            (``/``, ``*``, ``$``, ``#``, ``?``, ``@``, spaces, ...).
    """
    if not isinstance(bench, str) or not _BENCH_RE.fullmatch(bench):
        raise KeyLayoutError(
            f"invalid bench id {bench!r}: use 1-64 characters of [A-Za-z0-9_.-], starting with a letter "
            "or digit (no '/', '*', '$', '#', '?', '@' or spaces)"
        )
    return bench


def validate_tag_path(path: str) -> str:
    """The tag path unchanged if it names exactly one tag (no wildcard).

    Raises:
        KeyLayoutError: empty, too long, too deep, an empty chunk, a wildcard, or a character
            outside ``[A-Za-z0-9_.-]``.
    """
    for chunk in _chunks(path, "tag path"):
        if not _CHUNK_RE.fullmatch(chunk):
            detail = "a write names one tag: no wildcard" if "*" in chunk else "use [A-Za-z0-9_.-]"
            raise KeyLayoutError(f"invalid chunk {chunk!r} in tag path {path!r}: {detail}")
    return path


def validate_pattern(pattern: str) -> str:
    """The tag-path pattern in zenoh's canonical form (``**/*`` becomes ``*/**``, ...).

    Raises:
        KeyLayoutError: as validate_tag_path, except that ``*`` and ``**`` chunks are allowed.
    """
    for chunk in _chunks(pattern, "pattern"):
        if chunk not in _WILDCARDS and not _CHUNK_RE.fullmatch(chunk):
            raise KeyLayoutError(
                f"invalid chunk {chunk!r} in pattern {pattern!r}: use [A-Za-z0-9_.-], '*' or '**' as a whole chunk"
            )
    return str(zenoh.KeyExpr.autocanonize(pattern))


def tag_key(path: str, *, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/tag/<path>``: where the server publishes tag ``path``."""
    return _key(bench, "tag", validate_tag_path(path))


def tag_pattern(pattern: str = "**", *, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/tag/<pattern>``: a subscription or read of the tags matching ``pattern``."""
    return _key(bench, "tag", validate_pattern(pattern))


def write_key(path: str, *, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/write/<path>``: where a client writes tag ``path`` (no wildcard)."""
    return _key(bench, "write", validate_tag_path(path))


def write_pattern(pattern: str = "**", *, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/write/<pattern>``: the server's subscriber and queryable for writes."""
    return _key(bench, "write", validate_pattern(pattern))


def browse_key(*, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/browse``: the queryable answering with the catalogue."""
    return f"{KEY_ROOT}/{validate_bench_id(bench)}/browse"


def fault_key(*, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/fault``: the plant's queryable for fault injection (protocol.faults)."""
    return f"{KEY_ROOT}/{validate_bench_id(bench)}/fault"


def writes_key(*, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/writes``: a ``put`` of many tags' writes at once (protocol.frame.encode_write_batch)."""
    return f"{KEY_ROOT}/{validate_bench_id(bench)}/writes"


def frame_key(group: str, *, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/frame/<group>``: the cycle frame of a group of tags (protocol.frame), e.g. ``ctrl``."""
    return _key(bench, "frame", validate_tag_path(group))


def event_key(kind: str, *, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/event/<kind>``: where events of ``kind`` (a path, e.g. ``write_rejected``) go."""
    return _key(bench, "event", validate_tag_path(kind))


def event_pattern(pattern: str = "**", *, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/event/<pattern>``: a subscription to events."""
    return _key(bench, "event", validate_pattern(pattern))


def alive_key(role: str, *, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/alive/<role>``: the liveliness token of a process of ``role`` (one chunk)."""
    if not isinstance(role, str) or not _CHUNK_RE.fullmatch(role):
        raise KeyLayoutError(f"invalid role {role!r} for a liveliness key: one chunk of [A-Za-z0-9_.-]")
    return _key(bench, "alive", role)


def alive_pattern(*, bench: str = DEFAULT_BENCH) -> str:
    """``hil/<bench>/alive/*``: a liveliness subscription to every process of the bench."""
    return _key(bench, "alive", "*")


def parse_key(key: str | zenoh.KeyExpr) -> ParsedKey:
    """Take a concrete key of the layout apart.

    Args:
        key: a key such as ``sample.key_expr`` or ``"hil/bench/tag/op/lever"``.

    Raises:
        KeyLayoutError: the key is not ``hil/<bench>/<kind>[/<rest>]`` with a known kind and
            valid parts.
    """
    text = str(key)
    parts = text.split("/", 3)
    if len(parts) < 3 or parts[0] != KEY_ROOT or parts[2] not in _KINDS:
        raise KeyLayoutError(f"key {text!r} is not hil/<bench>/<tag|write|browse|event|alive|frame|writes>/...")
    bench, kind = validate_bench_id(parts[1]), parts[2]
    rest = parts[3] if len(parts) == 4 else ""
    if (kind in _WITHOUT_PATH) != (rest == ""):
        raise KeyLayoutError(f"key {text!r}: browse and writes take no path, every other kind needs one")
    if rest:
        validate_tag_path(rest)
    return ParsedKey(bench, kind, rest)  # type: ignore[arg-type]


def tag_path_from_key(key: str | zenoh.KeyExpr, *, bench: str = DEFAULT_BENCH) -> str:
    """The tag path of a ``hil/<bench>/tag/<path>`` key of this bench.

    Raises:
        KeyLayoutError: not a tag key, or of another bench.
    """
    return _path_of(key, "tag", bench)


def write_path_from_key(key: str | zenoh.KeyExpr, *, bench: str = DEFAULT_BENCH) -> str:
    """The tag path of a ``hil/<bench>/write/<path>`` key of this bench.

    Raises:
        KeyLayoutError: not a write key, or of another bench.
    """
    return _path_of(key, "write", bench)


def _key(bench: str, kind: KeyKind, rest: str) -> str:
    """Join the parts of a key; ``rest`` is already validated."""
    return f"{KEY_ROOT}/{validate_bench_id(bench)}/{kind}/{rest}"


def _path_of(key: str | zenoh.KeyExpr, kind: KeyKind, bench: str) -> str:
    """The rest of a parsed key after checking its kind and bench."""
    parsed = parse_key(key)
    if parsed.kind != kind or parsed.bench != bench:
        raise KeyLayoutError(f"key {str(key)!r} is not a {kind} key of bench {bench!r}")
    return parsed.rest


def _chunks(path: str, what: str) -> list[str]:
    """The chunks of a path, after the checks common to paths and patterns."""
    if not isinstance(path, str) or not path:
        raise KeyLayoutError(f"a {what} must be a non-empty string, got {path!r}")
    if len(path) > MAX_TAG_PATH_LENGTH:
        raise KeyLayoutError(f"{what} of {len(path)} characters exceeds {MAX_TAG_PATH_LENGTH}")
    chunks = path.split("/")
    if len(chunks) > _MAX_CHUNKS:
        raise KeyLayoutError(f"{what} {path!r} has {len(chunks)} chunks, more than {_MAX_CHUNKS}")
    if "" in chunks:
        raise KeyLayoutError(f"{what} {path!r} has an empty chunk (leading, trailing or double '/')")
    return chunks
