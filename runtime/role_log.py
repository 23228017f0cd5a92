"""A role's log file: what the controller and the plant say while `up`'s panel has the terminal.

Under ``hil-bench up`` with its panel, the controller and the plant write their log lines to a
file each (``--log-file``), never to the terminal the panel draws on; the panel follows the
files and shows the lines in its events pane, and their start (the kernels compiling) in its
header. One line a record, ``<ISO 8601 UTC time> <LEVEL> <message>``::

    2026-12-24T01:07:11.123Z INFO plant present
    2026-12-24T01:07:19.804Z WARNING overrun at step 812: started 3.10 ms late, ...

Whatever else lands in the file (it is the role's stdout and stderr too: a traceback, the
one-line ``hil-bench plant: error: ...`` of a refused start) is read as a line without a time
or a level.

The start of a role, told in these lines (``runtime.kernel_cache.compiled_with_notice`` writes
them): ``compiling the plant's kernels: ...``, then every few seconds ``compiling the plant's
kernels: N functions compiled in T s``, then ``compiled the plant's kernels in T s``.
:func:`parse_compile_notice` reads them back.
"""

from __future__ import annotations

import calendar
import logging
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Final

__all__ = [
    "COMPILED",
    "COMPILING",
    "COMPILING_PROGRESS",
    "CompileNotice",
    "RoleLine",
    "file_handler",
    "parse_compile_notice",
    "parse_role_line",
]

COMPILING: Final = "compiling the {role}'s kernels: first run only, about {about_s} s; cached after (Ctrl-C stops)"
COMPILING_PROGRESS: Final = "compiling the {role}'s kernels: {functions} functions compiled in {elapsed_s:.0f} s"
COMPILED: Final = "compiled the {role}'s kernels in {elapsed_s:.1f} s"

_LINE: Final = re.compile(
    r"^(?P<time>\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z) (?P<level>DEBUG|INFO|WARNING|ERROR|CRITICAL) (?P<text>.*)$"
)
_PREFIX: Final = re.compile(r"^hil-bench [a-z-]+: ")
_NOTICES: Final = (
    ("compiling", re.compile(r"^compiling the (?P<role>\w+)'s kernels: first run only, about (?P<about>\d+) s")),
    ("progress", re.compile(r"^compiling the (?P<role>\w+)'s kernels: (?P<functions>\d+) functions compiled in (?P<s>[\d.]+) s")),
    ("compiled", re.compile(r"^compiled the (?P<role>\w+)'s kernels in (?P<s>[\d.]+) s")),
)


class _UtcFormatter(logging.Formatter):
    """``<ISO 8601 UTC time to the ms>Z <LEVEL> <message>``."""

    converter = time.gmtime

    def format(self, record: logging.LogRecord) -> str:
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", self.converter(record.created))
        return f"{stamp}.{int(record.msecs):03d}Z {record.levelname} {record.getMessage()}"


def file_handler(path: Path) -> logging.Handler:
    """A logging handler appending a role's records to ``path`` in this module's line format.

    Raises:
        OSError: the file cannot be opened for appending.
    """
    handler = logging.FileHandler(path, mode="a", encoding="utf-8")
    handler.setFormatter(_UtcFormatter())
    return handler


@dataclass(frozen=True)
class RoleLine:
    """One line of a role's log file."""

    level: int | None  # logging's level, None for a line not written by the role's logger
    text: str  # the message, without the time, the level or a ``hil-bench <role>: `` prefix
    time: float | None = None  # when it was written (unix s), None for a line without a time


def parse_role_line(line: str) -> RoleLine:
    """The level and the message of one line of a role's log file (any line: stray output has no level)."""
    line = line.rstrip("\r\n")
    match = _LINE.match(line)
    if match is None:
        return RoleLine(None, _PREFIX.sub("", line, count=1))
    stamp = calendar.timegm(time.strptime(match["time"][:19], "%Y-%m-%dT%H:%M:%S")) + int(match["time"][20:23]) / 1e3
    return RoleLine(logging.getLevelName(match["level"]), _PREFIX.sub("", match["text"], count=1), stamp)


@dataclass(frozen=True)
class CompileNotice:
    """A role saying how its kernels' compile goes."""

    role: str
    phase: str  # "compiling" (started), "progress" or "compiled"
    functions: int | None = None  # compiled so far (progress)
    elapsed_s: float | None = None  # since the compile started (progress, compiled)
    about_s: int | None = None  # what the role expects it to take (compiling)


def parse_compile_notice(text: str) -> CompileNotice | None:
    """The compile notice in a role's message, or None if it is not one."""
    for phase, pattern in _NOTICES:
        match = pattern.match(text)
        if match is None:
            continue
        groups = match.groupdict()
        return CompileNotice(
            role=groups["role"],
            phase=phase,
            functions=int(groups["functions"]) if "functions" in groups else None,
            elapsed_s=float(groups["s"]) if "s" in groups else None,
            about_s=int(groups["about"]) if "about" in groups else None,
        )
    return None
