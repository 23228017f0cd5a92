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

File: ``{"time": <unix s>, "values": {"op/lever": -100.0, ..., "ctrl/port/engine_signal": 43.0}}``,
written to a temporary file and renamed over the old one, so a crash never leaves half a file.
"""

from __future__ import annotations

import json
import logging
import os
import threading
from collections.abc import Mapping
from pathlib import Path

from protocol.catalogue import Catalogue, check_value
from protocol.datavalue import Scalar
from protocol.status import StatusCode
from server_controller._server_control import RETAINED_LOGIC, RETAINED_OP, RETAINED_SIGNALS

__all__ = ["RetainWriter", "load_retained", "save_retained"]

_log = logging.getLogger(__name__)


def load_retained(path: Path, catalogue: Catalogue, now: float, max_age_s: float) -> dict[str, Scalar]:
    """The retained values in ``path`` if it is recent and valid; {} otherwise (a warning says why)."""
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        saved, values = float(data["time"]), dict(data["values"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        _log.warning("retain file %s not used: %s", path, error)
        return {}
    age = now - saved
    if not 0.0 <= age <= max_age_s:
        _log.warning("retain file %s not used: %.0f s old (at most %.0f s)", path, age, max_age_s)
        return {}
    kept = {}
    for tag in (*RETAINED_OP, *RETAINED_SIGNALS, *RETAINED_LOGIC):
        value = values.get(tag)
        descriptor = catalogue.get(tag)
        if value is not None and descriptor is not None and check_value(descriptor, value) is StatusCode.Good:
            kept[tag] = value
    _log.info("retain file %s: %d values from %.1f s ago", path, len(kept), age)
    return kept


def save_retained(path: Path, values: Mapping[str, Scalar], now: float) -> None:
    """Write the retained values atomically; an error is logged, not raised (the cycle goes on)."""
    temporary = path.with_name(path.name + ".tmp")
    try:
        temporary.write_text(json.dumps({"time": now, "values": dict(values)}), encoding="utf-8")
        os.replace(temporary, path)
    except OSError as error:
        _log.warning("retain file %s not written: %s", path, error.strerror)


class RetainWriter:
    """Writes the newest values offered to the retain file from a thread of its own; older offers not yet written are skipped."""

    def __init__(self, path: Path) -> None:
        """Start the writer thread for ``path``."""
        self._path = path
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
                save_retained(self._path, *pending)
            if closed and pending is None:
                return

