"""The tag log's CSV file being written, with its header, the next part past a size, the newest parts kept."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

from dashboard_tui.log_format import LOG_COLUMNS, csv_line, part_path

__all__ = ["RotatingCsv"]


class RotatingCsv:
    """The CSV file being written, its header, its size, and the switch to the next part."""

    def __init__(self, out: Path, max_bytes: int | None, keep: int | None = None) -> None:
        """Open the first part, truncating it, and write the header.

        Args:
            out: the first part's path; the next are ``<stem>.1<suffix>``, ``<stem>.2<suffix>``, ...
            max_bytes: the size past which the next part is opened (bytes); None: never.
            keep: how many parts are kept, the current one included: opening one more removes
                the oldest (None: every part is kept).
        """
        self._out = out
        self._max_bytes = max_bytes
        self._keep = keep
        self._index = 0
        self.parts: list[Path] = []
        self.removed: list[Path] = []  # the oldest parts, removed to keep ``keep``
        self._open()

    def _open(self) -> None:
        """Open part ``_index`` and write its header."""
        path = part_path(self._out, self._index)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = path.open("wb")
        self._size = 0
        self.parts.append(path)
        while self._keep is not None and len(self.parts) > self._keep:
            oldest = self.parts.pop(0)
            oldest.unlink(missing_ok=True)
            self.removed.append(oldest)
        self._write_line(LOG_COLUMNS)
        self._file.flush()  # a log file is never seen without its header

    def _write_line(self, fields: Sequence[str]) -> int:
        """Write one CSV line; its size in bytes."""
        data = csv_line(fields).encode("utf-8")
        self._file.write(data)
        self._size += len(data)
        return len(data)

    def write_lines(self, lines: Iterable[str]) -> bool:
        """Write CSV lines, switching to a new part whenever the current one passes max_bytes; True if it did.

        The lines go to the file in one write per part, not one per line.
        """
        rotated = False
        pending: list[bytes] = []
        for line in lines:
            data = line.encode("utf-8")
            pending.append(data)
            self._size += len(data)
            if self._max_bytes is not None and self._size > self._max_bytes:
                self._file.write(b"".join(pending))
                pending.clear()
                self._file.close()
                self._index += 1
                self._open()
                rotated = True
        self._file.write(b"".join(pending))
        return rotated

    def flush(self) -> None:
        """Hand everything written to the operating system."""
        self._file.flush()

    def close(self) -> None:
        """Flush and close the current part."""
        self._file.flush()
        self._file.close()
