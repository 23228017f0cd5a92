"""The tag server's field intake: the plant's write batches taken as they arrive, not at the next cycle.

The plant writes a batch every step (``hil/<bench>/writes``, protocol.frame: 100 Hz at the
default 10 ms step, 1 kHz at 1 ms) while the control cycle runs at 20 Hz. A thread of its own
blocks on the batches' RingChannel and, for each batch, as soon as it has arrived:

1. judges it (``judge``: the server's ``server_controller._server_writes.BatchJudge``, the
   verdicts of ``judge_batch``, which the cycle applied before);
2. stamps the accepted plant values with the server's time (``server_ts``: the server holds
   them from that instant) and the batch's own zenoh timestamp as their source time, and
   publishes them on ``hil/<bench>/frame/plant`` as one plant frame (protocol.frame): every
   field/* and diag/plant/* value the plant exchanged, at the plant's rate, with its source
   timestamp, each tag's ``seq`` counting the values the server took of it;
3. hands the verdicts to the cycle (:meth:`FieldIntake.take`), which applies them to the
   address space in arrival order, counts the rejected ones and publishes their events, as it
   did when it judged the batches itself. The per-tag keys ``hil/<bench>/tag/field/...`` keep
   the cycle's values, so a client that wants only those still has them.

Nothing the cycle owns is touched here: the intake keeps its own counters and hands over
immutable tuples through a bounded deque (``deque.append`` and ``popleft`` are atomic).

Where the milliseconds went (benchmarks/field_exchange.py): judged by the cycle, a batch waited
up to a whole cycle (50 ms) before the server took it; judged here, on arrival, the server
holds it some 0.2 ms after the transport delivers it (the judging of its ~31 entries, their
checks worked out once for the plant's set of tags). The GIL is not in the way: the cycle's
pure-Python stretches are short (the control step is compiled and every put releases the GIL),
and a switch interval of 0.2 ms instead of CPython's 5 ms changed nothing measurable. The tail
beyond that is the scheduler's: on a busy 2-core host each of the wake-ups in the chain (the
plant's zenoh thread, the server's, this thread) may wait for a core for milliseconds, which
SCHED_FIFO (``--rt-priority``) removes. A share of the wall clock bounds the intake's work
(``budget``, counted in the thread's CPU time): a flood of batches beyond it waits in the ring,
whose oldest zenoh drops, so the cycle keeps its time whatever arrives.

Stopping: a blocked ``recv`` holds the channel, which cannot be undeclared meanwhile, so
:meth:`FieldIntake.close` wakes the thread with a put on the batch key delivered inside the
server's own session only (``Locality.SESSION_LOCAL``), then joins it and undeclares.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Final, NamedTuple

import zenoh

from protocol.datavalue import JSON_ENCODING, Scalar, encode_fields
from protocol.errors import EncodeError
from protocol.frame import PLANT_FRAME, encode_frame, is_plant_path
from protocol.keys import frame_key, writes_key
from protocol.status import StatusCode, is_bad
from runtime.undeclare import undeclare_all
from server_controller._server_writes import WriteVerdict

__all__ = ["FieldIntake", "TakenBatch", "source_time"]

_log = logging.getLogger(__name__)

# Ours: 256 batches, five cycles of a 1 kHz plant; each a list of some 40 verdicts (~4 kB).
_HANDOFF: Final = 256
_WAKE: Final = b"{}"  # the payload of the local put that wakes the thread at close


class TakenBatch(NamedTuple):
    """A batch as the intake took it: its verdicts, the writer's time and the server's."""

    verdicts: list[WriteVerdict]
    source_ts: float  # unix s: the batch's zenoh timestamp (the plant's step), else its arrival
    server_ts: float  # unix s: when the server held its values (judged)


class FieldIntake:
    """The plant's write batches judged on arrival, republished as the plant frame, queued for the cycle."""

    def __init__(
        self,
        session: zenoh.Session,
        bench: str,
        judge: Callable[[zenoh.Sample], list[WriteVerdict]],
        *,
        ring: int,
        budget: float,
        clock: Callable[[], float] = time.time,
    ) -> None:
        """Declare the batch subscriber (a RingChannel of ``ring`` batches) and the plant frame's publisher.

        Args:
            session: the tag server's open session.
            bench: the bench id.
            judge: the verdicts on one batch sample, in its order.
            ring: batches held by zenoh while the intake is busy; beyond, the oldest go.
            budget: the share of a core the intake may spend judging (0 to 1): its thread's CPU
                time per second of wall clock.
            clock: the server's unix clock (s), for ``server_ts``.
        """
        self._session = session
        self._judge = judge
        self._clock = clock
        self._budget = budget
        self._key = writes_key(bench=bench)
        self._batches = session.declare_subscriber(self._key, zenoh.handlers.RingChannel(ring))
        # DROP: a slow subscriber never stalls the intake. Not express: while a link stalls, the frames
        # queue up in zenoh's batch of 64 kB (some fifty of them) rather than each taking one of the
        # priority's two batches, which a stall of 20 ms filled (frames were lost on a busy host)
        self._frame_pub = session.declare_publisher(
            frame_key(PLANT_FRAME, bench=bench),
            encoding=JSON_ENCODING,
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME,
        )
        self._handoff: deque[TakenBatch] = deque(maxlen=_HANDOFF)
        self._seq: dict[str, int] = {}  # values taken per plant tag (the plant frame's seq)
        self._last: dict[str, Scalar] = {}  # each plant tag's last value, shown with an Uncertain report
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Start the intake thread (once)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="field-intake", daemon=True)
            self._thread.start()

    def take(self) -> TakenBatch | None:
        """The oldest batch the cycle has not applied yet, None if there is none (the cycle's side)."""
        return self._handoff.popleft() if self._handoff else None

    def close(self) -> None:
        """Stop the thread (woken by a put inside this session only), then undeclare the subscriber and publisher."""
        self._stopping.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            with contextlib.suppress(zenoh.ZError):  # the session is already closed: so is the channel, and recv returns
                self._session.put(self._key, _WAKE, allowed_destination=zenoh.Locality.SESSION_LOCAL)
            thread.join(timeout=5.0)
        undeclare_all((self._batches, self._frame_pub))

    # ------------------------------------------------------------------ the thread

    def _run(self) -> None:
        """Take batches until closed; never more CPU time than the budget's share of the wall clock."""
        credit, refilled = 0.0, time.monotonic()
        cap = 0.05 * self._budget  # at most 50 ms of work saved up: no long burst after an idle spell
        while not self._stopping.is_set():
            try:
                sample = self._batches.recv()
            except zenoh.ZError:
                return  # the channel has closed
            if self._stopping.is_set():
                return
            credit, refilled = _refilled(credit, refilled, self._budget, cap)
            if credit < 0.0:  # over budget: let the cycle have the GIL; the ring keeps the newest meanwhile
                self._stopping.wait(-credit / self._budget)
                credit, refilled = _refilled(credit, refilled, self._budget, cap)
            began = time.thread_time()
            self._intake(sample)
            # the work alone, in this thread's CPU time: a busy host that preempts the thread, or
            # the cycle holding the GIL, costs the budget nothing (counted in wall time, they made
            # the intake wait while the ring dropped the plant's batches)
            credit -= time.thread_time() - began

    def _intake(self, sample: zenoh.Sample) -> None:
        """Judge one batch, publish its plant values as a frame, then hand the verdicts over."""
        source_ts = source_time(sample, self._clock())
        verdicts = self._judge(sample)
        held = self._clock()
        entries = self._entries(verdicts, source_ts, held)
        if entries and self._frame_pub.matching_status.matching:  # nobody listening: nothing encoded twice
            self._frame_pub.put(encode_frame(entries))  # the values leave first; the cycle takes them when it runs
        self._handoff.append(TakenBatch(verdicts, source_ts, held))

    def _entries(self, verdicts: list[WriteVerdict], source_ts: float, held: float) -> list[tuple[str, bytes]]:
        """The accepted plant values of a batch as encoded DataValues, each tag's seq advanced."""
        entries: list[tuple[str, bytes]] = []
        seq, last = self._seq, self._last
        for verdict in verdicts:
            path = verdict.path
            if not verdict.accepted or path is None or not is_plant_path(path):
                continue
            n = seq[path] = seq.get(path, 0) + 1
            status, value = StatusCode.Good, verdict.value
            if verdict.reported is not None:  # a failed sensor: its status, its last value unless Bad
                status, value = verdict.reported, None if is_bad(verdict.reported) else last.get(path)
            elif value is not None:
                last[path] = value
            try:
                entries.append((path, encode_fields(value, status, source_ts, held, n)))
            except EncodeError as error:  # a judged value always encodes; never let the thread die of one
                _log.warning("plant frame: %s left out: %s", path, error)
        return entries


def _refilled(credit: float, since: float, budget: float, cap: float) -> tuple[float, float]:
    """The intake's credit of work (s) grown by ``budget`` s a second since ``since``, at most ``cap``; and now."""
    now = time.monotonic()
    return min(credit + (now - since) * budget, cap), now


def source_time(sample: zenoh.Sample, now: float) -> float:
    """The writer's zenoh timestamp of a sample (unix s), ``now`` if it carries none."""
    stamp = sample.timestamp
    return stamp.get_time_as_ntp64().as_secs_f64() if stamp is not None else now
