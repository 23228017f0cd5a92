"""``hil-bench log``: the headless tag logger as a process of its own, stopped by time or by a signal.

The process opens a zenoh session (role ``logger``, connecting to the controller's endpoint
unless told otherwise), runs a :class:`dashboard_tui.taglog.TagLogger` and waits. It stops
after ``--duration`` seconds, or on SIGTERM, SIGINT or SIGHUP: the signal only sets an event;
the main thread then stops the logger, which undeclares the subscribers, writes and flushes
every queued row and finishes the side file, and the process exits with status 0. A child of
`up`, which stops the plant before it, first logs the frames of the plant's last steps still
on their way (``TagLogger.settle``). The last line on stderr sums up the run (rows per kind,
drops, files).
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from pydantic import ValidationError

from dashboard_tui.taglog import LoggerConfig, LoggerStats, TagLogger
from runtime.errors import UserError, describe_validation_error
from runtime.signals import parent_of, stop_on_signals
from protocol.errors import ProtocolError
from protocol.session import Network, endpoints_of, open_session

__all__ = ["run_logger", "run_logger_command"]

_log = logging.getLogger(__name__)


def run_logger(
    config: LoggerConfig,
    stop: threading.Event,
    duration_s: float | None = None,
    *,
    network: Network | None = None,
    settle: bool = False,
) -> LoggerStats:
    """Log until ``stop`` is set or ``duration_s`` (s) has passed; the final statistics.

    ``network``: zenoh mode, secure directory and site file (protocol.session.Network).
    ``settle``: then log on until the plant frames go quiet (``TagLogger.settle``), as a child
    of `up`, which stops the plant first.

    Raises:
        UserError: a session zenoh refuses to open, or a bad secure directory or zenoh file.
    """
    try:
        zenoh_config = (network or Network()).config("logger", connect=config.connect or None, bench=config.bench)
        endpoints = endpoints_of(zenoh_config, "connect")
        config = config.model_copy(update={"connect": endpoints})  # the side file records what was dialled
        with open_session(zenoh_config) as session:
            with TagLogger(session, config) as logger:
                _log.info("logging bench %r (%s) to %s", config.bench, ", ".join(endpoints), config.out)
                stop.wait(duration_s)
                if settle:
                    logger.settle()
                return logger.stop()
    except ProtocolError as error:
        raise UserError(str(error)) from None


def run_logger_command(
    *,
    out: Path,
    bench: str = "bench",
    connect: Sequence[str] | None = None,
    pattern: str = "**",
    duration_s: float | None = None,
    max_bytes: int | None = None,
    keep: int | None = None,
    events: bool = True,
    network: Network | None = None,
    plant_frames: bool = True,
) -> int:
    """The ``hil-bench log`` command: validate, log until the duration or a signal, report; the exit code.

    Raises:
        UserError: an invalid option (bench id, pattern, endpoint) or an unwritable output.
    """
    logging.basicConfig(level=logging.INFO, format="hil-bench log: %(message)s", stream=sys.stderr)
    endpoints = tuple(connect) if connect else ()  # none given: the default, or the zenoh file's
    try:
        config = LoggerConfig(
            out=out, bench=bench, pattern=pattern, events=events, max_bytes=max_bytes, keep=keep, connect=endpoints,
            plant_frames=plant_frames,
        )
    except ValidationError as error:
        raise UserError(describe_validation_error(error)) from None
    if out.exists() and out.is_dir():
        raise UserError(f"--out {out}: is a directory")
    # SIGHUP too: on a terminal that closes, it finishes its log as on any stop.
    with stop_on_signals(extra=(signal.SIGHUP,)) as stop:
        try:
            stats = run_logger(config, stop, duration_s, network=network, settle=parent_of() is not None)
        except OSError as error:
            raise UserError(f"--out {out}: {error.strerror}") from None
    try:
        print(f"hil-bench log: {stats.describe()}", file=sys.stderr)
    except OSError:
        pass  # the terminal is gone (SIGHUP): nobody to tell, the log is written
    return 0
