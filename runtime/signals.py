"""How the bench's processes take signals: a stop event, an interruptible start-up, and a child bound to `up`.

``stop_on_signals`` turns SIGINT and SIGTERM (and whichever others a caller names, SIGHUP for
``up``) into a ``threading.Event`` that a loop waits on. ``interruptible`` lets Ctrl-C and
SIGTERM end a start-up (a kernel compile) at once. ``bind_to_parent`` makes a process that `up`
started stop by itself when `up` goes, however it went: Linux's parent-death signal
(``prctl(PR_SET_PDEATHSIG, SIGTERM)``) delivers SIGTERM the moment the parent dies, also of a
SIGKILL that left it no time to stop its children, and the child then stops as on any
SIGTERM (its session closed, its log flushed).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from types import FrameType
from typing import Final

__all__ = ["PARENT_ENV", "bind_to_parent", "interruptible", "parent_of", "quiet_unraisable", "stop_on_signals"]

_SWALLOWED_GRACE_S: Final = 2.0  # after a signal, time for its exception to unwind and exit (s)
PARENT_ENV: Final = "HIL_BENCH_PARENT_PID"  # set by `up` in its children's environment: the PID to outlive never
_PR_SET_PDEATHSIG: Final = 1  # linux/prctl.h


def parent_of(environ: dict[str, str] | os._Environ[str] = os.environ) -> int | None:
    """The PID of the `up` that started this process (``PARENT_ENV``), None when run on its own."""
    named = environ.get(PARENT_ENV, "")
    return int(named) if named.isdigit() else None


def bind_to_parent(environ: dict[str, str] | os._Environ[str] = os.environ) -> bool:
    """SIGTERM to this process when the parent named by ``PARENT_ENV`` dies; False when none is named.

    Raises:
        SystemExit: the parent is gone already (it died before the binding took): exit 143
            at once, as the SIGTERM it would have sent.
        OSError: the kernel refused the binding (not Linux).
    """
    named = parent_of(environ)
    if named is None:
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        errno = ctypes.get_errno()
        raise OSError(errno, f"prctl(PR_SET_PDEATHSIG): {os.strerror(errno)}")
    if os.getppid() != named:  # reparented: the parent died between our fork and the prctl
        raise SystemExit(128 + signal.SIGTERM)
    return True


@contextmanager
def interruptible() -> Iterator[None]:
    """SIGINT (KeyboardInterrupt, exit 130) and SIGTERM (exit 143) end the process at once while the block runs.

    Set whatever the parent left them as: a process started in the background of a script
    inherits SIGINT ignored, and would otherwise sit out a whole compile and then run on.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {
        signal.SIGINT: signal.signal(signal.SIGINT, _interrupt),
        signal.SIGTERM: signal.signal(signal.SIGTERM, _exit_on_sigterm),
    }
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _interrupt(_signum: int, _frame: FrameType | None) -> None:
    """SIGINT: KeyboardInterrupt (exit 130), through the ``finally`` blocks on the way; exit 130 regardless if it is swallowed."""
    _exit_unless_gone(128 + signal.SIGINT)
    raise KeyboardInterrupt


def _exit_on_sigterm(_signum: int, _frame: FrameType | None) -> None:
    """SIGTERM as the shell reports it: exit 143 (128 + 15), through the ``finally`` blocks on the way; regardless if swallowed."""
    _exit_unless_gone(128 + signal.SIGTERM)
    raise SystemExit(128 + signal.SIGTERM)


def _exit_unless_gone(code: int) -> None:
    """Exit with ``code`` after a grace, should the process still be running then; the exit's noise unshown.

    A signal's exception raised while numba compiles may land in one of llvmlite's ctypes
    callbacks, which print it and carry on: the compile, and the run after it, would go on as if
    no signal had come. The exception that does unwind ends the process within the grace, and
    this thread (a daemon) with it. Either way llvmlite's objects left half-built print
    "Exception ignored" tracebacks as they go: nothing of the user's, not shown.
    """
    quiet_unraisable()
    timer = threading.Timer(_SWALLOWED_GRACE_S, os._exit, args=(code,))
    timer.daemon = True
    timer.start()


def quiet_unraisable() -> None:
    """From now on, an unraisable exception is not shown: the process is ending on a signal, and llvmlite's half-built objects print as they go."""
    sys.unraisablehook = _quiet


def _quiet(_unraisable: object) -> None:
    """An unraisable exception once the process is ending on a signal: not shown."""


@contextmanager
def stop_on_signals(extra: Sequence[signal.Signals] = ()) -> Iterator[threading.Event]:
    """An event set by SIGINT, SIGTERM or one of ``extra`` while the block runs (the previous handlers come back after).

    The handlers themselves do nothing: the signal's byte lands on a wakeup pipe
    (``signal.set_wakeup_fd``) and a thread of our own sets the event. Setting it from the
    handler would deadlock when the signal arrives while the main thread holds the event's
    lock, inside its own ``stop.wait(...)`` (seen: a plant hung on SIGTERM).
    """
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop  # signals reach the main thread only; the caller sets the event itself
        return
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    watcher = threading.Thread(target=_set_on_wakeup, args=(read_end, stop), name="signal-watch", daemon=True)
    watcher.start()
    previous_fd = signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    previous = {sig: signal.signal(sig, _ignore) for sig in (signal.SIGINT, signal.SIGTERM, *extra)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        signal.set_wakeup_fd(previous_fd)
        os.close(write_end)  # the watcher reads end-of-file and returns
        watcher.join()
        os.close(read_end)


def _ignore(_signum: int, _frame: FrameType | None) -> None:
    """A Python-level handler that does nothing: the wakeup pipe carries the signal."""


def _set_on_wakeup(read_end: int, stop: threading.Event) -> None:
    """Set ``stop`` for every signal byte on the wakeup pipe, until the pipe is closed."""
    while os.read(read_end, 64):
        stop.set()
