"""The panel's live link to a bench: subscriptions drained on the panel's timer, writes in a worker thread.

On an open zenoh session, :class:`BenchLink` declares

- a subscriber on ``hil/<bench>/tag/**`` into a ``RingChannel`` (zenoh drops the oldest if the
  panel ever falls behind: the panel shows the latest values, not a record; the tag logger
  is the record), read with ``try_recv`` by :meth:`BenchLink.drain`;
- a subscriber on the plant frame ``hil/<bench>/frame/plant`` (protocol.frame), also into a
  RingChannel: the plant's field/* and diag/plant/* values at the plant's rate, as the logger
  and the gateway see them; the cycle's samples of those tags that only repeat a framed
  value are left out (``protocol.frame.CycleRepeats``, counted as superseded), the others
  (a status the cycle decides: the plant lost) kept, each tag's samples in time order;
- a subscriber on ``hil/<bench>/event/**`` and a liveliness subscriber on
  ``hil/<bench>/alive/*`` (with history, so the roles already up are seen at once), both
  into RingChannels;
- writes carry the identity attachment ``{"role": "operator", "client": "panel-<pid>-<n>"}``
  (protocol.roles), so that the server's ``write_rejected`` events about this panel's own
  writes are recognised (``EventSample.own``) and not shown twice;
- its own liveliness token ``hil/<bench>/alive/operator`` (a reference is kept: zenoh
  undeclares a token that is garbage collected).

Nothing here blocks the panel's event loop: ``drain`` only empties channels and decodes; the
browse query (retried every second until a server answers) runs in a thread of its own, and
the acknowledged writes run one after the other in a single worker thread, so that lever
steps reach the server in the order they were pressed. Each write waits (up to
``match_timeout_s``) until a Write queryable matches its key before the first ``get``, as a
``get`` sent before the declarations have propagated would find no queryable. Outcomes:
the reply's StatusCode (an ok or an error reply, both ``{"status", "message"}``),
BadServerNotConnected if no server matched, BadTimeout if none replied in time,
BadDecodingError if the reply did not decode.
"""

from __future__ import annotations

import itertools
import json
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Collection, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Final

import zenoh

from dashboard_tui.source import Batch, EventSample, PresenceChange, TagSample, WriteOutcome
from dashboard_tui.taglog import browse_once
from protocol.catalogue import Catalogue
from protocol.tag_table import default_catalogue
from protocol.datavalue import JSON_ENCODING, DataValue, Scalar, decode, decode_write_reply, encode_write_request
from protocol.errors import DecodeError, EncodeError, KeyLayoutError
from protocol.faults import FaultReply, FaultRequest, decode_fault_reply
from protocol.frame import PLANT_FRAME, CycleRepeats, decode_frame, is_plant_path
from protocol.keys import (
    DEFAULT_BENCH,
    alive_key,
    alive_pattern,
    browse_key,
    event_pattern,
    fault_key,
    frame_key,
    parse_key,
    tag_pattern,
    write_key,
)
from protocol.roles import encode_identity
from protocol.session import zenoh_reason
from protocol.status import StatusCode
from runtime.undeclare import undeclare_all

__all__ = ["DEFAULT_RING", "BenchLink"]

# 16384 samples: the bench publishes ~70 tags at 20 Hz (1 400/s, 14 000/s at time scale 10);
# the panel drains 5-10 times a second, so the ring holds a second or more of backlog.
DEFAULT_RING: Final = 16_384
_FRAME_RING: Final = 1_024  # plant frames: 10 s of the default 10 ms step, 1 s at 1 ms
_EVENT_RING: Final = 1_024
_ALIVE_RING: Final = 64
_BROWSE_RETRY_S: Final = 1.0
_MAX_DRAIN: Final = 100_000  # one drain never loops longer than this many samples
_LINKS: Final = itertools.count(1)  # tells apart two links of one process in client ids


class BenchLink:
    """A live bench as a panel Source: drained channels, a browse thread, one write worker."""

    read_only = False

    def __init__(
        self,
        session: zenoh.Session,
        bench: str = DEFAULT_BENCH,
        *,
        connect: Sequence[str] | None = None,
        ring: int = DEFAULT_RING,
        every_sample: Collection[str] | None = None,
        write_timeout_s: float = 2.0,
        match_timeout_s: float = 1.0,
        clock: Callable[[], float] = time.time,
    ) -> None:
        """Declare the subscriptions and the token on ``session`` and start asking for the catalogue.

        Args:
            session: an open zenoh session; the caller closes it after :meth:`close`.
            bench: the bench id.
            connect: the endpoints the session connects to, for the description only.
            ring: capacity of the tag samples' ring channel.
            every_sample: the tag paths of which every sample is decoded and handed over; of
                the others only the newest of each drain (None: every sample of every tag).
            write_timeout_s: how long an acknowledged write waits for its reply (s).
            match_timeout_s: how long a first write waits for a server to match (s).
            clock: the wall clock (unix s).
        """
        self._session = session
        self._bench = bench
        self._clock = clock
        self._write_timeout_s = write_timeout_s
        self._match_timeout_s = match_timeout_s
        where = ", ".join(connect) if connect else "the default endpoint"
        self._description = f"bench {bench!r} via {where}"
        self._stop = threading.Event()
        self._cancel = zenoh.CancellationToken()
        self._outcomes: deque[WriteOutcome] = deque()  # appended by the worker, popped by drain
        self._catalogue: Catalogue | None = None
        self._catalogue_delivered = False
        self._queriers: dict[str, Any] = {}
        self.client_id = f"panel-{os.getpid()}-{next(_LINKS)}"
        self._identity = encode_identity("operator", self.client_id)
        self._tag_prefix = f"hil/{bench}/tag/"
        self._every_sample = None if every_sample is None else frozenset(every_sample)
        self._tags = session.declare_subscriber(tag_pattern("**", bench=bench), zenoh.handlers.RingChannel(ring))
        self._frames = session.declare_subscriber(
            frame_key(PLANT_FRAME, bench=bench), zenoh.handlers.RingChannel(_FRAME_RING)
        )
        self._repeats = CycleRepeats()
        self._events = session.declare_subscriber(
            event_pattern("**", bench=bench), zenoh.handlers.RingChannel(_EVENT_RING)
        )
        self._alive = session.liveliness().declare_subscriber(
            alive_pattern(bench=bench), zenoh.handlers.RingChannel(_ALIVE_RING), history=True
        )
        self._token = session.liveliness().declare_token(alive_key("operator", bench=bench))
        # Queriers of the operator's tags declared now, so that they are matched by the time a
        # key is pressed: a fresh querier takes a moment (measured up to a few 100 ms) to match.
        for path, descriptor in default_catalogue().items():
            if descriptor.access == "operator":
                self._querier(path)
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="panel-write")
        self._browser = threading.Thread(target=self._run_browse, name="panel-browse", daemon=True)
        self._browser.start()
        self._closed = False

    @property
    def description(self) -> str:
        """Which bench, through which endpoints."""
        return self._description

    def now(self) -> float:
        """Wall time (unix s)."""
        return self._clock()

    # ---------------------------------------------------------------------- drain

    def drain(self) -> Batch:
        """Everything received since the last drain: decoded tags, events, liveliness, write outcomes."""
        tags, superseded = self._drain_tags()
        catalogue = None
        if self._catalogue is not None and not self._catalogue_delivered:
            self._catalogue_delivered = True
            catalogue = self._catalogue
        return Batch(
            tags=tags,
            events=self._drain_events(),
            presence=self._drain_presence(),
            writes=self._drain_outcomes(),
            catalogue=catalogue,
            superseded=superseded,
        )

    def _drain_tags(self) -> tuple[list[TagSample], int]:
        """Decode the tag samples and plant frames waiting in the rings (of the tags not in every_sample, the newest only)."""
        now = self._clock()
        prefix, cut = self._tag_prefix, len(self._tag_prefix)
        raw: list[tuple[str, Any]] = []  # a payload to decode, or a plant tag's sample already decoded
        cycle: list[TagSample] = []  # the cycle's samples of plant tags
        for _ in range(_MAX_DRAIN):
            sample = self._tags.try_recv()
            if sample is None:
                break
            key = str(sample.key_expr)
            if not key.startswith(prefix):
                continue
            path = key[cut:]
            if is_plant_path(path):
                cycle.append(_decoded(path, sample.payload, now))
            else:
                raw.append((path, sample.payload))
        # The frames after the tags: a frame goes out before the cycle that republishes its values,
        # so the frame of every cycle sample drained above is in its ring by now.
        framed = self._drain_frames()
        plant = [(dv.source_ts, 0, path, TagSample(path, dv, now)) for path, dv in framed]
        repeats = 0
        for tag in cycle:
            if tag.value is not None and self._repeats.is_repeat(tag.path, tag.value):
                repeats += 1  # the cycle's republication of a value a frame brought
            else:
                plant.append((tag.value.source_ts if tag.value is not None else 0.0, 1, tag.path, tag))
        plant.sort(key=lambda item: item[:2])  # each plant tag's samples in time order, a frame's before the cycle's
        raw += [(path, tag) for _, _, path, tag in plant]
        keep = self._every_sample
        newest = {path: i for i, (path, _) in enumerate(raw)} if keep is not None else {}
        out: list[TagSample] = []
        for i, (path, payload) in enumerate(raw):
            if keep is not None and path not in keep and newest[path] != i:
                continue  # a newer sample of this tag follows in the same drain
            out.append(payload if isinstance(payload, TagSample) else _decoded(path, payload, now))
        return out, len(raw) - len(out) + repeats

    def _drain_frames(self) -> list[tuple[str, DataValue]]:
        """The plant tags' values of the plant frames waiting, in arrival order; each noted for the cycle's repeats."""
        values: list[tuple[str, DataValue]] = []
        for _ in range(_MAX_DRAIN):
            sample = self._frames.try_recv()
            if sample is None:
                break
            try:
                frame = decode_frame(sample.payload)
            except DecodeError:
                continue  # not the server's frame: the per-tag keys still carry the cycle's values
            for path, dv in frame.items():
                if is_plant_path(path):
                    self._repeats.framed(path, dv)
                    values.append((path, dv))
        return values

    def _drain_events(self) -> list[EventSample]:
        """The events waiting in their ring, with their JSON objects parsed."""
        now = self._clock()
        out: list[EventSample] = []
        while (sample := self._events.try_recv()) is not None:
            text = sample.payload.to_bytes().decode("utf-8", "replace")
            payload = _json_object(text)
            own = payload is not None and payload.get("client") == self.client_id
            out.append(EventSample(_event_kind(str(sample.key_expr)), payload, text, now, own))
        return out

    def _drain_presence(self) -> list[PresenceChange]:
        """Liveliness tokens that appeared or went."""
        now = self._clock()
        out: list[PresenceChange] = []
        while (sample := self._alive.try_recv()) is not None:
            role = str(sample.key_expr).rsplit("/", 1)[-1]
            out.append(PresenceChange(role, sample.kind == zenoh.SampleKind.PUT, now))
        return out

    def _drain_outcomes(self) -> list[WriteOutcome]:
        """Write outcomes the worker has produced."""
        out: list[WriteOutcome] = []
        while self._outcomes:
            out.append(self._outcomes.popleft())
        return out

    # ---------------------------------------------------------------------- write

    def write(self, path: str, value: Scalar) -> None:
        """Queue an acknowledged write; its outcome comes in a later drain."""
        if self._closed:
            return
        self._writer.submit(self._write, path, value)

    def _write(self, path: str, value: Scalar) -> None:
        """The worker: one acknowledged write, its outcome queued for drain."""
        try:
            status, message = self._acknowledged_write(path, value)
        except (KeyLayoutError, EncodeError) as error:
            status, message = StatusCode.BadInvalidArgument, str(error)
        except zenoh.ZError as error:
            status, message = StatusCode.BadCommunicationError, zenoh_reason(error)
        self._outcomes.append(WriteOutcome(path, value, status, message, self._clock()))

    def _acknowledged_write(self, path: str, value: Scalar) -> tuple[StatusCode, str]:
        """Send the get with ``{"value": ...}`` and read the StatusCode of the first reply."""
        querier = self._querier(path)
        if not self._wait_matching(querier):
            return StatusCode.BadServerNotConnected, "no tag server answers writes on this bench"
        replies = querier.get(payload=encode_write_request(value), encoding=JSON_ENCODING, attachment=self._identity)
        for reply in replies:
            answer = reply.ok.payload if reply.ok is not None else reply.err.payload
            try:
                decoded = decode_write_reply(answer)
            except DecodeError as error:
                return StatusCode.BadDecodingError, f"reply not understood: {error}"
            return decoded.status, decoded.message
        return StatusCode.BadTimeout, f"no reply within {self._write_timeout_s:g} s"

    def fault(self, request: FaultRequest) -> Future[FaultReply]:
        """Send a fault request to the plant (protocol.faults) on the write worker; its reply as a future."""
        return self._writer.submit(self._fault, request)

    def _fault(self, request: FaultRequest) -> FaultReply:
        """The worker: one fault request, answered by the plant or said unanswered."""
        try:
            replies = list(
                self._session.get(
                    fault_key(bench=self._bench), payload=request.model_dump_json(), timeout=self._write_timeout_s
                )
            )
        except zenoh.ZError as error:
            return FaultReply(status=StatusCode.BadCommunicationError, message=zenoh_reason(error)[:1024])
        for reply in replies:
            if reply.ok is not None:
                try:
                    return decode_fault_reply(reply.ok.payload)
                except DecodeError as error:
                    return FaultReply(status=StatusCode.BadDecodingError, message=f"reply not understood: {error}")
        return FaultReply(status=StatusCode.BadServerNotConnected, message="no plant answers fault requests")

    def _querier(self, path: str) -> Any:
        """The querier of a write key, declared once."""
        querier = self._queriers.get(path)
        if querier is None:
            querier = self._session.declare_querier(write_key(path, bench=self._bench), timeout=self._write_timeout_s)
            self._queriers[path] = querier
        return querier

    def _wait_matching(self, querier: Any) -> bool:
        """Wait until a queryable matches the querier's key, at most match_timeout_s."""
        matched = threading.Event()
        if querier.matching_status.matching:
            return True
        listener = querier.declare_matching_listener(lambda status: matched.set() if status.matching else None)
        try:
            # The status may have changed between the first check and the listener's declaration.
            return querier.matching_status.matching or matched.wait(self._match_timeout_s)
        finally:
            listener.undeclare()

    # --------------------------------------------------------------------- browse

    def _run_browse(self) -> None:
        """Ask for the catalogue until a server answers."""
        key = browse_key(bench=self._bench)
        while not self._stop.is_set():
            catalogue = browse_once(self._session, key, _BROWSE_RETRY_S, self._cancel)
            if catalogue is not None:
                self._catalogue = catalogue
                return
            self._stop.wait(_BROWSE_RETRY_S)

    # ---------------------------------------------------------------------- close

    def close(self) -> None:
        """Stop the threads, then undeclare everything (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._cancel.cancel()  # type: ignore[no-untyped-call]  # zenoh's stub leaves cancel() unannotated
        self._writer.shutdown(wait=True, cancel_futures=True)
        self._browser.join()
        undeclare_all((*self._queriers.values(), self._tags, self._frames, self._events, self._alive, self._token))
        self._queriers.clear()

    def __enter__(self) -> BenchLink:
        """The link itself."""
        return self

    def __exit__(self, *_exc: object) -> None:
        """Close on every way out."""
        self.close()


def _decoded(path: str, payload: Any, now: float) -> TagSample:
    """A tag sample decoded, or with the reason it does not decode."""
    try:
        return TagSample(path, decode(payload), now)
    except DecodeError as error:
        return TagSample(path, None, now, str(error))


def _event_kind(key: str) -> str:
    """The ``<kind>`` of an ``hil/<bench>/event/<kind>`` key (the key itself if it is not one)."""
    try:
        parsed = parse_key(key)
    except KeyLayoutError:
        return key
    return parsed.rest if parsed.kind == "event" else key


def _json_object(text: str) -> dict[str, Any] | None:
    """The JSON object in ``text``, or None if it is not one."""
    try:
        value = json.loads(text)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None
