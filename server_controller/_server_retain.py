"""The controller's retentive memory, as a PLC keeps it: a small JSON file rewritten once a second.

A controller started with ``retain`` reloads the operator's settings (op/*), the governor
signals it last sent and each side's logic and setpoints, so that after a crash and a
restart it takes over the commands the plant holds without a jump and takes an adaptive
logic under way up again (ControlTask.restart). While one is under way the file is
rewritten every cycle, so that the setpoints it holds are the last ones. A file older than ``max_age_s`` is ignored:
a lever remembered from long ago must never drive the ship. A file that cannot be read, or
values that do not fit their tags, are ignored with a warning; nothing here stops the server.

File: ``{"time": <unix s>, "values": {"op/lever": -100.0, ..., "ctrl/port/engine_signal": 43.0}}``,
written to a temporary file and renamed over the old one, so a crash never leaves half a file.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path

from protocol.catalogue import Catalogue, check_value
from protocol.datavalue import Scalar
from protocol.status import StatusCode
from server_controller._server_control import RETAINED_LOGIC, RETAINED_OP, RETAINED_SIGNALS

__all__ = ["load_retained", "save_retained"]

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
