"""The roles' log files followed by the panel: what the controller and the plant say, in the events pane.

``hil-bench up`` gives its panel the log file of each role it starts (``--role-log
plant=FILE``): while the panel has the terminal, the roles write there (``runtime.role_log``),
never over the panel. :class:`RoleLogTail` reads the lines the files gain, in a thread of its
own (the panel's event loop never waits on a file), and hands them over on
:meth:`RoleLogTail.drain`, each with its role and the time it was read. A file that does not
exist yet is looked for again; one that shrank (written anew) is read from its start.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from runtime.role_log import RoleLine, parse_role_line

__all__ = ["RoleLogLine", "RoleLogTail", "parse_role_log_option"]

_POLL_S: Final = 0.2  # as often as the panel refreshes
_MAX_READ: Final = 1 << 20  # at most 1 MiB a file a poll: a runaway role cannot stall the panel
_MAX_LINE: Final = 2_000  # characters of a line kept for the events pane


@dataclass(frozen=True)
class RoleLogLine:
    """A line a role wrote to its log file."""

    role: str
    time: float  # when the panel read it (unix s)
    line: RoleLine


class _Followed:
    """One file being followed: where reading stopped, and a line not yet ended."""

    def __init__(self, role: str, path: Path) -> None:
        self.role = role
        self.path = path
        self.offset = 0
        self.partial = b""

    def read(self) -> list[str]:
        """The complete lines the file gained since the last read."""
        try:
            with self.path.open("rb") as f:
                size = f.seek(0, 2)
                if size < self.offset:  # written anew
                    self.offset, self.partial = 0, b""
                f.seek(self.offset)
                data = f.read(_MAX_READ)
        except OSError:
            return []  # not there yet, or gone: looked for again on the next poll
        self.offset += len(data)
        *lines, self.partial = (self.partial + data).split(b"\n")
        return [line.decode("utf-8", "replace")[:_MAX_LINE] for line in lines if line.strip()]


class RoleLogTail:
    """Follows the roles' log files in a thread; :meth:`drain` hands over the new lines."""

    def __init__(
        self, files: Mapping[str, Path], *, poll_s: float = _POLL_S, clock: Callable[[], float] = time.time
    ) -> None:
        """Follow ``files`` (role to path); nothing is read until :meth:`start`.

        Args:
            files: each role's log file.
            poll_s: how often the files are looked at (s).
            clock: the wall clock the lines are dated with (unix s).
        """
        self.roles: tuple[str, ...] = tuple(files)
        self._followed = [_Followed(role, Path(path)) for role, path in files.items()]
        self._poll_s = poll_s
        self._clock = clock
        self._lines: deque[RoleLogLine] = deque()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="panel-role-logs", daemon=True)

    def start(self) -> None:
        """Start following."""
        self._thread.start()

    def poll(self) -> None:
        """Read every file once (the thread's step; tests call it directly)."""
        for followed in self._followed:
            now = self._clock()
            for text in followed.read():
                self._lines.append(RoleLogLine(followed.role, now, parse_role_line(text)))

    def drain(self) -> list[RoleLogLine]:
        """The lines read since the last drain, in order."""
        out: list[RoleLogLine] = []
        while self._lines:
            out.append(self._lines.popleft())
        return out

    def _run(self) -> None:
        while not self._stop.wait(self._poll_s):
            self.poll()

    def close(self) -> None:
        """Stop following (safe to call twice, or without a start)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()


def parse_role_log_option(text: str) -> tuple[str, Path]:
    """A ``ROLE=FILE`` of ``--role-log``: the role and its file.

    Raises:
        ValueError: no ``=``, or an empty role or file.
    """
    role, sep, path = text.partition("=")
    if not sep or not role.strip() or not path.strip():
        raise ValueError(f"{text!r} is not ROLE=FILE, e.g. plant=logs/run.plant.log")
    return role.strip(), Path(path.strip())
