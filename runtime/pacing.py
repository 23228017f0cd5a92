"""Pacing of a fixed cycle to the monotonic clock, with overrun and jitter statistics.

Shared by the controller's control cycle and the plant's fixed step (the two roles never
import each other; this runtime piece of the contract lives here, beside the zenoh config).

Cycle k is due at the absolute deadline ``t_k = t_0 + k T`` (T the wall period: the cycle
time divided by the time scale), never at "last start + T", so lateness does not
accumulate into drift. A cycle is an overrun when its work ends after ``t_{k+1}``; the next
cycle then starts at once, late, and the schedule catches up. If the loop falls behind by
more than ``max_lag_s`` (a stopped process, a long stall) the schedule is re-anchored at the
present instead of racing through every missed cycle (ours: after a long stop a burst of
catch-up cycles would apply stale inputs at many times the intended rate).

A pacer may wake ``spin_s`` before each deadline and wait out the rest on the clock itself.
An idle core takes 0.1-0.5 ms to wake a sleeping thread on a virtual machine, and that is
most of a cycle start's lateness; a thread already running at the deadline starts within
microseconds. The price is that share of a core (0.3 ms of a 10 ms step: 3 %), so it is a
choice of the role's configuration, off by default here.

The clock and the sleep are injected, so the pacing is tested with a fake clock.
"""

from __future__ import annotations

import ctypes
import gc
import logging
import os
import threading
import time
from collections.abc import Callable
from typing import Final

from protocol.errors import ProtocolError
from runtime.errors import UserError

import numpy as np

__all__ = [
    "CollectorClock",
    "JitterWindow",
    "OverrunLog",
    "Pacer",
    "Sleep",
    "check_spin",
    "enter_real_time",
    "sleep_unless",
    "settle_garbage_collector",
]

# sleep(seconds) -> False when the loop must stop (e.g. ``sleep_unless(stop)``).
Sleep = Callable[[float], bool]


def sleep_unless(stop: threading.Event) -> Sleep:
    """A ``Sleep`` that waits on ``stop``: False, at once, when it is set."""
    return lambda seconds: not stop.wait(seconds)

DEFAULT_WINDOW: Final = 1000  # ours: 50 s of 20 Hz cycles, enough samples for a stable p99
# Ours: 2 s of wall clock. The controller and the plant are coupled only through the wall
# clock, so time skipped by one of them is a lasting offset between the two, while catching
# up restores their alignment; stalls of 0.2-0.5 s were seen on the shared 2-core machine
# under load, and only a process stopped on purpose (SIGSTOP, a debugger) lags for longer.
DEFAULT_MAX_LAG_S: Final = 2.0


class JitterWindow:
    """The lateness (s) of the last ``size`` cycle starts, and its percentiles."""

    def __init__(self, size: int = DEFAULT_WINDOW) -> None:
        """An empty window holding at most ``size`` samples."""
        if size < 1:
            raise ValueError(f"a jitter window needs at least one sample, got {size}")
        self._samples = np.zeros(size)
        self._count = 0

    def add(self, lateness_s: float) -> None:
        """Record one cycle start's lateness (s) on its deadline, overwriting the oldest."""
        self._samples[self._count % self._samples.size] = lateness_s
        self._count += 1

    @property
    def count(self) -> int:
        """Samples recorded since the start (not only those in the window)."""
        return self._count

    def stats(self) -> tuple[float, float, float]:
        """(p50, p99, max) of the lateness in the window (s); zeros while empty."""
        filled = self._samples[: min(self._count, self._samples.size)]
        if filled.size == 0:
            return 0.0, 0.0, 0.0
        p50, p99 = np.percentile(filled, (50.0, 99.0))
        return float(p50), float(p99), float(filled.max())


class Pacer:
    """Absolute deadlines ``t_k = t_0 + k T`` on a monotonic clock; overruns and jitter counted.

    Use: ``start()`` once, then per cycle ``wait(sleep)`` (False: stop), the work, ``done()``.
    """

    def __init__(
        self,
        period_s: float,
        *,
        clock: Callable[[], float] = time.monotonic,
        window: int = DEFAULT_WINDOW,
        max_lag_s: float = DEFAULT_MAX_LAG_S,
        spin_s: float = 0.0,
    ) -> None:
        """A pacer of wall period ``period_s`` (s) on ``clock`` (s, monotonic), waking ``spin_s`` (s) early to spin."""
        if not period_s > 0.0:
            raise ValueError(f"the period must be positive, got {period_s} s")
        if not 0.0 <= spin_s < period_s:
            raise ValueError(f"the spin before a deadline must be at least 0 and shorter than the period ({period_s} s), got {spin_s} s")
        self._period = float(period_s)
        self._spin = float(spin_s)
        self._clock = clock
        self._max_lag = max(float(max_lag_s), self._period)
        self.jitter = JitterWindow(window)
        self._t0 = 0.0
        self._k = 0
        self.overruns = 0
        self.resyncs = 0
        self.last_exec_s = 0.0
        self.last_lateness_s = 0.0
        self._began = 0.0

    @property
    def period_s(self) -> float:
        """The wall period T (s)."""
        return self._period

    @property
    def deadline(self) -> float:
        """The due time of the current cycle on the clock (s)."""
        return self._t0 + self._k * self._period

    def start(self) -> None:
        """Anchor the schedule: cycle 0 is due now."""
        self._t0 = self._clock()
        self._k = 0

    def wait(self, sleep: Sleep) -> bool:
        """Sleep until the current cycle's deadline (the last ``spin_s`` of it on the clock) and record its lateness.

        Returns:
            False if ``sleep`` reports that the loop must stop, else True.
        """
        due = self.deadline
        # A late cycle still asks the sleep (for 0 s): a loop that is always behind must see a stop.
        if not sleep(max(due - self._spin - self._clock(), 0.0)):
            return False
        now = self._clock()
        while now < due:  # at most spin_s, plus an early wake-up's share
            now = self._clock()
        self._began = now
        self.last_lateness_s = max(self._began - due, 0.0)
        self.jitter.add(self.last_lateness_s)
        return True

    def done(self) -> None:
        """End the current cycle: count an overrun if it ended after the next deadline."""
        end = self._clock()
        self.last_exec_s = end - self._began
        self._k += 1
        behind = end - self.deadline
        if behind > 0.0:
            self.overruns += 1
        if behind > self._max_lag:
            self._t0, self._k = end, 0
            self.resyncs += 1


def check_spin(spin_s: float, period_s: float) -> None:
    """Refuse a spin before each deadline that would take half the wall period or more of a core.

    Raises:
        UserError: ``spin_s`` (s) is negative, or at least half of ``period_s`` (s).
    """
    if not 0.0 <= spin_s < 0.5 * period_s:
        raise UserError(
            f"a spin of {spin_s * 1e3:.4g} ms before each deadline needs a wall period over twice as long, "
            f"and this one is {period_s * 1e3:.4g} ms: give a shorter --spin-ms, a longer step or a smaller time scale"
        )


def settle_garbage_collector() -> int:
    """Collect once, then freeze every object alive into the collector's permanent generation; how many.

    Called once before a cyclic loop starts: the objects of the start-up (modules, the
    catalogue, the model's parameters, zenoh's declarations: some 10^5) are then never
    traversed again, so a full collection during the loop walks only what the loop itself
    made and no longer stalls a cycle by milliseconds (CPython's ``gc.freeze``, made for
    this). Collections keep running as usual for the objects created after.
    """
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


class CollectorClock:
    """The time the cyclic garbage collector has spent, summed over its runs (a ``gc.callbacks`` hook).

    Use ``with CollectorClock() as gc_clock:`` around a loop and read ``spent_s`` before and after
    a cycle: the difference is what the collector took of it, which tells a stall of the
    collector from one of the scheduler when a cycle overruns.
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        """Nothing spent yet; ``clock`` (s) times the runs."""
        self._clock = clock
        self._began = 0.0
        self.spent_s = 0.0
        self.longest_s = 0.0

    def __call__(self, phase: str, _info: dict[str, int]) -> None:
        """The hook: ``start`` and ``stop`` of each collection."""
        if phase == "start":
            self._began = self._clock()
            return
        took = self._clock() - self._began
        self.spent_s += took
        self.longest_s = max(self.longest_s, took)

    def __enter__(self) -> CollectorClock:
        """Hooked into the collector."""
        gc.callbacks.append(self)
        return self

    def __exit__(self, *_exc: object) -> None:
        """Unhooked."""
        gc.callbacks.remove(self)


class OverrunLog:
    """Rate limit for the lines that explain overruns: at most one every ``interval_s``, counting the ones held back."""

    def __init__(self, interval_s: float = 1.0) -> None:
        """Nothing said yet; lines at most every ``interval_s`` (s) of the clock passed to ``note``."""
        self._interval = interval_s
        self._last = -float("inf")
        self._held = 0

    def note(self, now: float, text: str) -> str | None:
        """The line to log for an overrun described by ``text`` at ``now`` (s), or None to hold it back."""
        if now - self._last < self._interval:
            self._held += 1
            return None
        line = text if not self._held else f"{text} (and {self._held} more since the last line)"
        self._last, self._held = now, 0
        return line


_MCL_CURRENT_AND_FUTURE: Final = 1 | 2  # mlockall(2): the pages mapped now and every page mapped later


def enter_real_time(priority: int, log: logging.Logger | None = None) -> bool:
    """Run the calling thread, and every thread it starts from now on, under SCHED_FIFO at ``priority``; lock the memory.

    What a real-time Linux bench does for its cyclic tasks (as cyclictest -p does): the
    cycle then pre-empts every ordinary process, and no page fault stalls it. Call it before
    the zenoh session opens, so that zenoh's threads inherit the policy. The kernel's RT
    throttling (by default 95 % of each second) keeps a runaway loop from locking the machine.

    Args:
        priority: the SCHED_FIFO priority, 1 to 99.
        log: a role's log, told the priority taken and whether the memory is locked (info).

    Returns:
        True if the memory could be locked too (it needs a large enough RLIMIT_MEMLOCK).

    Raises:
        ProtocolError: the priority is outside 1-99, or SCHED_FIFO is refused (it needs root
            or CAP_SYS_NICE).
    """
    if not 1 <= priority <= 99:
        raise ProtocolError(f"a real-time priority is 1 to 99, got {priority}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise ProtocolError(
            f"real-time priority {priority} refused: SCHED_FIFO needs root or CAP_SYS_NICE "
            "(e.g. sudo setcap cap_sys_nice+ep on the Python interpreter), or run without --rt-priority"
        ) from None
    except (AttributeError, OSError) as error:
        raise ProtocolError(f"real-time priority {priority} refused: {error}") from None
    try:
        locked = ctypes.CDLL(None, use_errno=True).mlockall(_MCL_CURRENT_AND_FUTURE) == 0
    except (OSError, AttributeError):
        locked = False
    if log is not None:
        log.info("real time: SCHED_FIFO priority %d, memory %s", priority, "locked" if locked else "not locked")
    return locked
