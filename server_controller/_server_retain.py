"""The controller's retentive memory, as a PLC keeps it: a small JSON file, its newest values always.

A controller started with ``retain`` reloads the operator's settings (op/*), the governor
signals it last sent and each side's logic and setpoints, so that after a crash and a
restart it takes over the commands the plant holds without a jump and takes an adaptive
logic under way up again (ControlTask.restart). The cycle offers its values every cycle to a
``RetainWriter``, whose thread writes the newest it has, so the file is never more than one
write behind the commands the plant holds and the cycle never waits on the disk (a write
takes 0.1-1 ms here; once a second, as before, left a signal that moves 0.3 % a cycle up to
6 % away from the one held, and the restart jumped). A file older than ``max_age_s`` is ignored:
a lever remembered from long ago must never drive the ship. A file that cannot be read, or
values that do not fit their tags, are ignored with a warning; nothing here stops the server.

File: ``{"time": <unix s>, "owner": "<bench> <ship>", "values": {"op/lever": -100.0, ...,
"ctrl/port/engine_signal": 43.0}}``, written to a new temporary file beside it (created for the
write, never a link someone left there) and renamed over the old one, so a crash never leaves
half a file. The owner is the bench id and the ship file's identity (``ships.ship_identity``):
another bench's file, or one of another ship, is not taken however fresh. The file is read only
if it is at most ``MAX_FILE_BYTES`` (about 1 kB is written) and parses as the object above.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import tempfile
import threading
from collections.abc import Mapping
from pathlib import Path

from protocol.catalogue import Catalogue, check_value
from protocol.datavalue import Scalar
from protocol.status import StatusCode
from server_controller._server_control import RETAINED

__all__ = ["MAX_FILE_BYTES", "RetainWriter", "load_retained", "save_retained"]

MAX_FILE_BYTES = 64 * 1024  # bytes, the largest retain file read; about 1 kB is written

_log = logging.getLogger(__name__)


def _read(path: Path) -> dict[str, object]:
    """The retain file's object; ValueError (with the reason) if it is too large or not the file's shape."""
    if path.stat().st_size > MAX_FILE_BYTES:
        raise ValueError(f"larger than {MAX_FILE_BYTES} bytes")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except RecursionError:
        raise ValueError("nested deeper than a retain file is") from None
    if not isinstance(data, dict) or not isinstance(data.get("values"), dict):
        raise ValueError("not a retain file's object")
    return data


def load_retained(path: Path, catalogue: Catalogue, now: float, max_age_s: float, owner: str = "") -> dict[str, Scalar]:
    """The retained values in ``path`` if it is recent, valid and ``owner``'s; {} otherwise (a warning says why)."""
    if not path.exists():
        return {}
    try:
        data = _read(path)
        saved, values = float(data["time"]), dict(data["values"])  # type: ignore[arg-type, call-overload]
    except (OSError, ValueError, KeyError, TypeError) as error:
        _log.warning("retain file %s not used: %s", path, error)
        return {}
    if owner and data.get("owner") != owner:
        _log.warning("retain file %s not used: written by %r, not by %r", path, data.get("owner"), owner)
        return {}
    age = now - saved
    if not 0.0 <= age <= max_age_s:
        _log.warning("retain file %s not used: %.0f s old (at most %.0f s)", path, age, max_age_s)
        return {}
    kept = {}
    for tag in RETAINED:
        value = values.get(tag)
        descriptor = catalogue.get(tag)
        if value is not None and descriptor is not None and check_value(descriptor, value) is StatusCode.Good:
            kept[tag] = value
    _log.info("retain file %s: %d values from %.1f s ago", path, len(kept), age)
    return kept


def save_retained(path: Path, values: Mapping[str, Scalar], now: float, owner: str = "") -> None:
    """Write the retained values atomically through a new temporary file; an error is logged, not raised (the cycle goes on)."""
    text = json.dumps({"time": now, "owner": owner, "values": dict(values)})
    temporary = None
    try:
        # mkstemp creates the file (O_EXCL): a link planted at a fixed .tmp name is never followed.
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
        try:
            file = os.fdopen(handle, "w", encoding="utf-8")
        except BaseException:
            os.close(handle)  # no file object took the descriptor: it is still ours to close
            raise
        with file:
            file.write(text)
        os.replace(temporary, path)
    except OSError as error:
        _log.warning("retain file %s not written: %s", path, error.strerror)
        if temporary is not None:
            with contextlib.suppress(OSError):
                os.unlink(temporary)


class RetainWriter:
    """Writes the newest values offered to the retain file from a thread of its own; older offers not yet written are skipped."""

    def __init__(self, path: Path, owner: str = "") -> None:
        """Start the writer thread for ``path``, its files marked as ``owner``'s (bench and ship)."""
        self._path = path
        self._owner = owner
        self._wake = threading.Condition()
        self._pending: tuple[dict[str, Scalar], float] | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="retain-writer", daemon=True)
        self._thread.start()

    def offer(self, values: Mapping[str, Scalar], now: float) -> None:
        """The values to keep now (unix s ``now``); returns at once."""
        with self._wake:
            self._pending = (dict(values), now)
            self._wake.notify()

    def close(self) -> None:
        """Write what is still pending, then stop the thread."""
        with self._wake:
            self._closed = True
            self._wake.notify()
        self._thread.join()

    def _run(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._closed:
                    self._wake.wait()
                pending, self._pending = self._pending, None
                closed = self._closed
            if pending is not None:
                save_retained(self._path, *pending, owner=self._owner)
            if closed and pending is None:
                return

