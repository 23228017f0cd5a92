"""``hil-bench controller --external URL --map FILE``: a PLC's program, reached over OPC UA, as the bench's control step.

The tag server runs as ever (catalogue, services, watchdogs, the plant's exchange); its
control step is :class:`ExternalPlc` (``server_controller._server_external``). An asyncua client
on a thread of its own (its event loop) keeps the connection to the PLC; the cycle and it
meet in two slots that never block either:

- at its end (its publication out) each cycle offers the values of the map's input tags (the
  newest offer wins: a slow round is never queued behind) and wakes the client, which writes
  them to the PLC's input variables in one Write request (values only: no status or
  timestamps, which most PLCs refuse), scaled and typed as the map says
  (``opcua_gateway._plc_map``), in the cycle's idle time;
- the client holds the PLC's output variables as the PLC last gave them, by a subscription
  (their changes notified at the publishing interval, by default a quarter of the bench's wall
  period) or by a Read request 0.7 of a period after each write (``exchange = "read"``: the PLC
  has had most of a cycle to answer), and the heartbeat's value with them; the next cycle takes
  them as the ctrl/* tags' values, where the bench's own step would be.

So the commands a cycle sends the plant are those the PLC gave in answer to the inputs of the
cycle before, one cycle late, as on a real bench, or of the one before that when the PLC's own
scan fell late in the cycle (``hil-bench opcua-plc --sync`` scans each bench cycle). The answer
takes the PLC's scan and two messages through asyncua, 10-20 ms on the project's machine under
load: a wall period (the cycle over the time scale) not well above that makes it later still,
and the loop slower than the bench's own (README, "A PLC as the controller").

The PLC lost: its connection dropped (or refused), no answer within the map's ``timeout_s``,
or its heartbeat unchanged for the heartbeat's ``timeout_s``, all wall-clock. The cycle then
takes nothing and sends no cycle frame: the plant holds its last commands (fail-as-set) and
raises ``controller_lost``, the tag server raises ``plc_lost`` with the reason and keeps
ctrl/* as UncertainLastUsableValue. The client meanwhile tries to reach the PLC again every
``reconnect_s``, checks its variables again (a PLC reprogrammed without them stays lost, said
once on the log) and subscribes again; the first answered exchange clears the alarm.

At start (:func:`prepare_external`), before the bench goes on the network: the map is checked
(one line, exit 2), the PLC is reached (one line, exit 3 if it is not) and every node of the
map is checked there (one line, exit 2: a node the PLC lacks, not a Variable, an array, a type
that cannot carry its tag, an input the bench may not write or an output it may not read).
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Final

from asyncua import Client, ua
from asyncua.common.subscription import DataChangeEvent, StatusChangeEvent
from asyncua.common.ua_utils import data_type_to_variant_type

from opcua_gateway._endpoint import Endpoint, parse_endpoint
from opcua_gateway._plc_map import PlcMap, ValueCodec, load_plc_map, value_codec
from opcua_gateway._values import FLOAT_VARIANTS, INTEGER_VARIANTS
from protocol.catalogue import Catalogue
from protocol.datavalue import Scalar
from protocol.errors import UnknownStatusError
from protocol.status import Severity, StatusCode, from_code, is_bad, severity
from protocol.tag_table import default_catalogue
from runtime.errors import UnreachableError, UserError
from runtime.watchdog import Watchdog
from server_controller._server_external import ExternalControl, ExternalCycle

__all__ = ["ExternalPlc", "bench_status", "prepare_external"]

_log = logging.getLogger("opcua_gateway.external")
_CLOSE_S: Final = 3.0  # the wait for the client to let the PLC go at the end (s)
_ACCESS: Final = (ua.AttributeIds.NodeClass, ua.AttributeIds.DataType, ua.AttributeIds.ValueRank, ua.AttributeIds.UserAccessLevel)
_SCALAR_RANKS: Final = frozenset({-1, -2, -3})  # Scalar, Any, ScalarOrOneDimension (Part 3, 5.6.2)
# A quarter of the bench's wall period: a PLC's answer reaches the bench well before its next
# cycle, where a full period would add up to a cycle to the loop's delay (and a loop two cycles
# late oscillates: the speed governor of the reference ship at a 100 ms cycle, offline).
_PUBLISHING_SHARE: Final = 0.25
# In read mode, the outputs are read this share of the wall period after the inputs were written:
# a PLC scanning on its own clock has had most of a cycle to answer them, and the read is in
# before the bench's next cycle takes it (a read at once would return the answer to the inputs
# of the cycle before: two cycles late).
_READ_AFTER_SHARE: Final = 0.7
_SERVER_STATE: Final = ua.NodeId(ua.ObjectIds.Server_ServerStatus_State)  # read when there is nothing to write


def bench_status(code: int) -> StatusCode:
    """The bench's StatusCode of a PLC's (its flag bits ignored; a code the bench does not know by its severity)."""
    try:
        return from_code(code)
    except UnknownStatusError:
        return _BY_SEVERITY[severity(code)]


_BY_SEVERITY: Final = {Severity.GOOD: StatusCode.Good, Severity.UNCERTAIN: StatusCode.Uncertain, Severity.BAD: StatusCode.Bad}


class _Unreachable(Exception):
    """The PLC could not be reached (the reason in the message)."""


@dataclass(frozen=True)
class _Link:
    """One connection's nodes: every entry's resolved NodeId and codec."""

    inputs: tuple[ValueCodec, ...]
    input_ids: tuple[ua.NodeId, ...]
    outputs: tuple[ValueCodec, ...]
    output_ids: tuple[ua.NodeId, ...]
    heartbeat_id: ua.NodeId | None


@dataclass(frozen=True)
class _State:
    """What the client last knew, replaced whole by its loop (the cycle reads it without a lock)."""

    connected: bool
    reason: str  # why it is not connected, else ""
    answered: float | None  # monotonic time of the last exchange the PLC answered
    beat: float | None  # monotonic time the heartbeat last changed (a new connection counts as one)
    outputs: tuple[ua.DataValue | None, ...]  # each map output's DataValue as the PLC last gave it
    codecs: tuple[ValueCodec, ...]  # the outputs' codecs on this connection's nodes


class ExternalPlc(ExternalControl):
    """The PLC at ``endpoint`` as the bench's control step, through ``plc_map`` (module docstring)."""

    def __init__(self, endpoint: Endpoint, plc_map: PlcMap, cycle_time_s: float, wall_period_s: float) -> None:
        """Not yet started: :meth:`start` reaches the PLC.

        Args:
            endpoint: the PLC's OPC UA endpoint.
            plc_map: the checked map.
            cycle_time_s: the bench's cycle (s, simulated).
            wall_period_s: its wall period (s); a quarter of it is the subscription's publishing
                interval unless the map gives one.
        """
        self.cycle_time_s = cycle_time_s
        self.describe = f"external controller {endpoint.url} (map {plc_map.source}, {plc_map.exchange})"
        self._endpoint = endpoint
        self._map = plc_map
        self._period_s = wall_period_s
        self._publishing_ms = plc_map.publishing_interval_ms or wall_period_s * 1e3 * _PUBLISHING_SHARE
        self._input_paths = tuple(entry.path for entry in plc_map.inputs)
        self._offer: tuple[Scalar | None, ...] = ()  # the newest cycle's input values, for the loop
        self._state = _State(False, "not started", None, None, (), ())
        self._watchdog = Watchdog(plc_map.timeout_s, plc_map.timeout_s)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="opcua-external", daemon=True)
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._client: Client | None = None
        self._closed = False
        self._taken: list[tuple[_Raw, Scalar | StatusCode] | None] = []  # each output's last (raw, tag value): unchanged ones not converted again
        self._taken_codecs: tuple[ValueCodec, ...] = ()
        self.writes_refused = 0  # input writes the PLC answered with a Bad status

    # ------------------------------------------------------------------ the cycle's side

    def start(self) -> None:
        """Reach the PLC and check the map's nodes there, then keep exchanging on the client's thread.

        Raises:
            UnreachableError: the PLC does not answer.
            UserError: a node of the map the PLC lacks, or that does not fit its tag.
        """
        self._thread.start()
        try:
            asyncio.run_coroutine_threadsafe(self._first(), self._loop).result()
        except _Unreachable as error:
            self.close()
            raise UnreachableError(f"the PLC at {self._endpoint.url} is not reachable: {error}") from None
        except BaseException:
            self.close()
            raise

    def offer_inputs(self, value: Callable[[str], Scalar | None]) -> None:
        """The input tags' values of this cycle, for the client's next write; it is woken (ExternalControl.offer_inputs)."""
        self._offer = tuple(value(path) for path in self._input_paths)
        self._loop.call_soon_threadsafe(self._wake.set)

    def take_commands(self, take: bool) -> ExternalCycle:
        """Judge the PLC, and take its commands if ``take`` (ExternalControl.take_commands)."""
        now = time.monotonic()
        state = self._state
        reason = self._fault(state, now)
        change = self._watchdog.step(now, reason is None, state.answered)
        lost = self._watchdog.status is not StatusCode.Good
        message = self._alarm_message(change.active, reason) if change is not None else ""
        if lost or not take:
            return ExternalCycle(False, (), (), lost, change, message)
        values: list[tuple[str, Scalar]] = []
        reported: list[tuple[str, StatusCode]] = []
        if len(self._taken) != len(state.codecs) or self._taken_codecs is not state.codecs:
            self._taken, self._taken_codecs = [None] * len(state.codecs), state.codecs  # a new connection's nodes
        for i, (codec, dv) in enumerate(zip(state.codecs, state.outputs, strict=True)):
            raw = _raw(dv)
            last = self._taken[i]
            if last is not None and _same(last[0], raw):
                got = last[1]  # as last cycle: most outputs of a steady PLC, and a read of the same values
            else:
                got = _taken(codec, raw)
                self._taken[i] = (raw, got)
            if isinstance(got, StatusCode):
                reported.append((codec.entry.path, got))
            else:
                values.append((codec.entry.path, got))
        return ExternalCycle(True, tuple(values), tuple(reported), False, change, message)

    def _fault(self, state: _State, now: float) -> str | None:
        """Why the PLC is not present now, None if it is (the answer's age is the watchdog's)."""
        if not state.connected:
            return state.reason
        beat = self._map.heartbeat
        if beat is not None and state.beat is not None and now - state.beat > beat.timeout_s:
            return f"heartbeat {beat.node} unchanged for {now - state.beat:.1f} s"
        if state.answered is not None and now - state.answered > self._map.timeout_s:
            return f"no answer for {now - state.answered:.1f} s"
        return None

    def _alarm_message(self, active: bool, reason: str | None) -> str:
        """What the plc_lost alarm says."""
        url = self._endpoint.url
        if active:
            why = reason or f"no answer within {self._map.timeout_s:g} s"
            return (
                f"PLC lost at {url} ({why}): no commands to the plant, which holds its last ones (fail-as-set); "
                "ctrl/* held at their last values"
            )
        return f"PLC back at {url}: its commands taken again"

    def close(self) -> None:
        """Let the PLC go and stop the client's thread (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._thread.is_alive():
            try:
                asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(_CLOSE_S * 4)
            except Exception:  # noqa: BLE001 - the process is ending; the PLC sees the connection close
                _log.debug("the client did not stop cleanly", exc_info=True)
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(_CLOSE_S)
        if not self._thread.is_alive():
            self._loop.close()

    # ----------------------------------------------------------------- the client's loop

    async def _first(self) -> None:
        """The first connection, then the exchange task (start)."""
        client, link = await self._connect()
        self._connected(client, link)
        self._task = asyncio.create_task(self._keep(client, link))

    async def _shutdown(self) -> None:
        """Cancel the exchange, disconnect, and end what asyncua still runs, each within _CLOSE_S."""
        if self._task is not None:
            self._task.cancel()
            await asyncio.wait([self._task], timeout=_CLOSE_S)
        await self._drop(self._client)
        rest = [task for task in asyncio.all_tasks() if task is not asyncio.current_task()]
        for task in rest:
            task.cancel()
        if rest:
            await asyncio.wait(rest, timeout=_CLOSE_S)

    def _connected(self, client: Client, link: _Link) -> None:
        """A new connection in the state: answered now, the heartbeat's grace starts now."""
        self._client = client
        now = time.monotonic()
        self._state = _State(True, "", now, now, (None,) * len(link.outputs), link.outputs)

    def _lost(self, reason: str) -> None:
        """The connection is gone, for ``reason``."""
        self._state = replace(self._state, connected=False, reason=reason)

    async def _keep(self, client: Client, link: _Link) -> None:
        """Exchange over the connection; when it fails, reach the PLC again every ``reconnect_s``, until cancelled."""
        said = ""
        while True:
            try:
                await self._serve(client, link)
            except Exception as error:  # noqa: BLE001 - whatever ended the connection, the bench reaches the PLC again
                reason = f"connection lost: {_described(error)}"
                self._lost(reason)
                _log.warning("PLC at %s: %s; trying again every %g s", self._endpoint.url, reason, self._map.reconnect_s)
                said = reason
            await self._drop(client)
            while True:
                await asyncio.sleep(self._map.reconnect_s)
                try:
                    client, link = await self._connect()
                    break
                except (_Unreachable, UserError) as error:
                    reason = f"not reachable: {error}" if isinstance(error, _Unreachable) else str(error)
                    self._lost(reason)
                    if reason != said:  # said once, not every attempt
                        _log.warning("PLC at %s: %s", self._endpoint.url, reason)
                        said = reason
            _log.info("PLC at %s reached again: exchanging", self._endpoint.url)
            said = ""
            self._connected(client, link)

    async def _serve(self, client: Client, link: _Link) -> None:
        """Exchange every cycle over one connection until it fails (raises why)."""
        latest: list[ua.DataValue | None] = [None] * len(link.outputs)
        beat: list[object] = [None]  # the heartbeat's last value
        follower = None
        if self._map.exchange == "subscription":
            follower = await self._subscribe(client, link, latest, beat)
        try:
            refused: set[int] = set()
            while True:
                try:  # woken by each cycle; without one (a stalled cycle, the start) a round keeps the link checked
                    await asyncio.wait_for(self._wake.wait(), self._map.timeout_s / 3.0)
                except asyncio.TimeoutError:
                    pass
                self._wake.clear()
                if follower is not None and follower.done():
                    follower.result()  # the subscription's end: raises why
                await self._round(client, link, latest, beat, refused)
        finally:
            if follower is not None:
                follower.cancel()

    async def _round(
        self, client: Client, link: _Link, latest: list[ua.DataValue | None], beat: list[object], refused: set[int]
    ) -> None:
        """One exchange: the newest inputs written, then (read mode, most of a period later) the outputs and the heartbeat read."""
        begun = time.monotonic()
        offer = self._offer
        writes = [
            ua.WriteValue(
                NodeId=node, AttributeId=ua.AttributeIds.Value, Value=ua.DataValue(ua.Variant(codec.to_node(v), codec.variant))
            )
            for codec, node, v in zip(link.inputs, link.input_ids, offer)
            if v is not None
        ]
        if writes:
            results = await client.uaclient.write(ua.WriteParameters(NodesToWrite=writes))
            self._note_refusals(link, offer, results, refused)
        if self._map.exchange == "read":
            await asyncio.sleep(max(begun + _READ_AFTER_SHARE * self._period_s - time.monotonic(), 0.0))
            ids = (*link.output_ids, *((link.heartbeat_id,) if link.heartbeat_id is not None else ()))
            read = await client.uaclient.read(_read_values(ids))
            latest[:] = read[: len(link.outputs)]
            if link.heartbeat_id is not None:
                self._heartbeat(read[-1], beat)
        elif not writes:
            await client.uaclient.read(_read_values((_SERVER_STATE,)))  # the PLC answers: it is there
        self._state = replace(self._state, answered=time.monotonic(), outputs=tuple(latest))

    def _note_refusals(self, link: _Link, offer: Sequence[Scalar | None], results: Sequence[ua.StatusCode], refused: set[int]) -> None:
        """Count the input writes the PLC refused, and say each refused input once a connection."""
        written = [i for i, v in enumerate(offer) if v is not None]
        for index, result in zip(written, results):
            if result.is_good():
                continue
            self.writes_refused += 1
            if index not in refused:
                refused.add(index)
                entry = link.inputs[index].entry
                _log.warning("PLC at %s refused the write of %s to %s: %s", self._endpoint.url, entry.path, entry.node, result.name)

    def _heartbeat(self, dv: ua.DataValue, beat: list[object]) -> None:
        """Note the time the heartbeat's value changed."""
        value = dv.Value.Value if dv.Value is not None and (dv.StatusCode is None or dv.StatusCode.is_good()) else None
        if value is not None and value != beat[0]:
            beat[0] = value
            self._state = replace(self._state, beat=time.monotonic())

    async def _subscribe(
        self, client: Client, link: _Link, latest: list[ua.DataValue | None], beat: list[object]
    ) -> asyncio.Task[None]:
        """Subscribe to the outputs and the heartbeat; the task that follows their notifications."""
        subscription = await client.create_subscription(self._publishing_ms, None, queue_maxsize=10_000)
        ids = (*link.output_ids, *((link.heartbeat_id,) if link.heartbeat_id is not None else ()))
        handles = await subscription.subscribe_data_change(
            [client.get_node(i) for i in ids], queuesize=1, sampling_interval=self._publishing_ms
        )
        for node, handle in zip(ids, handles):
            if isinstance(handle, ua.StatusCode):
                handle.check()  # the PLC refused to monitor it: raises, the connection is dropped
        index = {node.to_string(): i for i, node in enumerate(link.output_ids)}
        heartbeat = link.heartbeat_id.to_string() if link.heartbeat_id is not None else None
        pending = [False]

        def snapshot() -> None:  # once a notification batch is in: the cycle sees it whole
            pending[0] = False
            self._state = replace(self._state, outputs=tuple(latest))

        async def follow() -> None:
            async for event in subscription:
                if isinstance(event, StatusChangeEvent):
                    status = event.notification.Status
                    if status is not None and not status.is_good():
                        raise ConnectionError(f"the PLC ended the subscription: {status.name}")
                    continue
                if not isinstance(event, DataChangeEvent):
                    continue
                key = event.node.nodeid.to_string()
                if key == heartbeat:
                    self._heartbeat(event.data.monitored_item.Value, beat)
                    continue
                position = index.get(key)
                if position is not None:
                    latest[position] = event.data.monitored_item.Value
                    if not pending[0]:
                        pending[0] = True
                        asyncio.get_running_loop().call_soon(snapshot)
            raise ConnectionError("the subscription ended")

        return asyncio.create_task(follow())

    async def _connect(self) -> tuple[Client, _Link]:
        """A connected client and the map's nodes checked on it.

        Raises:
            _Unreachable: no connection (why in the message).
            UserError: a node that does not fit the map (module docstring).
        """
        client = Client(self._endpoint.url, timeout=self._map.timeout_s)
        client.name = client.description = "ship propulsion HIL bench (controller --external)"
        try:
            await asyncio.wait_for(client.connect(), self._map.timeout_s * 2 + 1.0)
        except Exception as error:  # noqa: BLE001 - refused, timed out, or an OPC UA error: not reached
            await self._drop(client)
            raise _Unreachable(_described(error)) from None
        try:
            return client, await self._link(client)
        except UserError:
            await self._drop(client)
            raise
        except Exception as error:  # noqa: BLE001 - the connection failed under the checks
            await self._drop(client)
            raise _Unreachable(f"lost while checking the map's nodes: {_described(error)}") from None

    async def _drop(self, client: Client | None) -> None:
        """Disconnect ``client`` quietly (the connection may be gone already)."""
        if client is None:
            return
        try:
            await asyncio.wait_for(client.disconnect(), _CLOSE_S)
        except Exception:  # noqa: BLE001 - a dead connection cannot be closed politely
            try:
                client.disconnect_socket()
            except Exception:  # noqa: BLE001 - nor its socket, once its transport is gone
                pass
        if self._client is client:
            self._client = None

    async def _link(self, client: Client) -> _Link:
        """Resolve every node of the map on the connected PLC and check each fits its entry."""
        plc_map = self._map
        namespaces = await client.get_namespace_array()
        entries = (*plc_map.inputs, *plc_map.outputs)
        ids = [self._resolved(entry.node_id, entry.where, namespaces) for entry in entries]
        beat = plc_map.heartbeat
        if beat is not None:
            ids.append(self._resolved(beat.node_id, "plc.heartbeat", namespaces))
        read = await client.uaclient.read(
            ua.ReadParameters(NodesToRead=[ua.ReadValueId(NodeId=i, AttributeId=a) for i in ids for a in _ACCESS])
        )
        attributes = [read[k : k + len(_ACCESS)] for k in range(0, len(read), len(_ACCESS))]
        codecs = []
        for n, (entry, node, got) in enumerate(zip(entries, ids, attributes)):
            variant = await self._variant(client, node, entry.node, entry.where, got)
            access = got[3].Value.Value if got[3].Value is not None else 0
            writes = n < len(plc_map.inputs)
            need, verb = (ua.AccessLevel.CurrentWrite, "write") if writes else (ua.AccessLevel.CurrentRead, "read")
            if not (access or 0) & (1 << need):
                raise plc_map.error(f"{entry.where}: the PLC does not let the bench {verb} node {entry.node} (its UserAccessLevel)")
            try:
                codecs.append(value_codec(entry, variant))
            except ValueError as error:
                raise plc_map.error(str(error)) from None
        heartbeat_id = None
        if beat is not None:
            variant = await self._variant(client, ids[-1], beat.node, "plc.heartbeat", attributes[-1])
            if variant not in _HEARTBEAT_VARIANTS:
                raise plc_map.error(f"plc.heartbeat: node {beat.node} is a {variant.name}; a heartbeat is a number or a Boolean")
            heartbeat_id = ids[-1]
        n_in = len(plc_map.inputs)
        return _Link(tuple(codecs[:n_in]), tuple(ids[:n_in]), tuple(codecs[n_in:]), tuple(ids[n_in:len(entries)]), heartbeat_id)

    def _resolved(self, node_id: ua.NodeId, where: str, namespaces: Sequence[str]) -> ua.NodeId:
        """A NodeId of the map with its namespace URI (nsu=) turned into this PLC's index."""
        uri = getattr(node_id, "NamespaceUri", None)
        if not uri:
            return ua.NodeId(node_id.Identifier, node_id.NamespaceIndex, node_id.NodeIdType)
        if uri not in namespaces:
            raise self._map.error(f"{where}: the PLC has no namespace {uri!r} (it has {', '.join(namespaces)})")
        return ua.NodeId(node_id.Identifier, namespaces.index(uri), node_id.NodeIdType)

    async def _variant(self, client: Client, node: ua.NodeId, text: str, where: str, got: Sequence[ua.DataValue]) -> ua.VariantType:
        """The variant type of a checked scalar Variable (UserError if it is none)."""
        plc_map = self._map
        node_class, data_type, rank = (dv.Value.Value if dv.Value is not None else None for dv in got[:3])
        status = got[0].StatusCode
        if status is not None and not status.is_good():
            raise plc_map.error(f"{where}: the PLC has no node {text} ({status.name})")
        if node_class != ua.NodeClass.Variable:
            name = ua.NodeClass(node_class).name if node_class in ua.NodeClass._value2member_map_ else node_class
            raise plc_map.error(f"{where}: node {text} is not a Variable (its NodeClass is {name})")
        if rank not in _SCALAR_RANKS:
            raise plc_map.error(f"{where}: node {text} is an array (ValueRank {rank}); the bench exchanges scalars")
        if isinstance(data_type, ua.NodeId) and data_type.NamespaceIndex == 0 and isinstance(data_type.Identifier, int):
            if 1 <= data_type.Identifier <= 12:  # Boolean .. String: the built-in types themselves
                return ua.VariantType(data_type.Identifier)
        variant = await data_type_to_variant_type(client.get_node(data_type))
        if variant is ua.VariantType.Variant:  # an abstract type (Number, BaseDataType): what the node holds now
            current = await client.get_node(node).read_data_value()
            if current.Value is not None and current.Value.VariantType is not ua.VariantType.Null:
                variant = current.Value.VariantType
        return variant


_HEARTBEAT_VARIANTS: Final = frozenset({ua.VariantType.Boolean, *INTEGER_VARIANTS, *FLOAT_VARIANTS})


_Raw = tuple[object, int] | None  # an output's value and status word as the PLC gave it; None: nothing yet


def _raw(dv: ua.DataValue | None) -> _Raw:
    """A DataValue's value and status word."""
    if dv is None:
        return None
    return (dv.Value.Value if dv.Value is not None else None, dv.StatusCode.value if dv.StatusCode is not None else 0)


def _same(a: _Raw, b: _Raw) -> bool:
    """The same value (of the same type: 1, 1.0 and True are not) and status."""
    return a == b and (a is None or b is None or type(a[0]) is type(b[0]))


def _taken(codec: ValueCodec, raw: _Raw) -> Scalar | StatusCode:
    """An output's tag value from its node's (value, status word), or the StatusCode why there is none."""
    if raw is None:
        return StatusCode.BadWaitingForInitialData  # nothing from the PLC yet on this connection
    value, code = raw
    status = StatusCode.Good if code == 0 else bench_status(code)
    return status if is_bad(status) else codec.to_tag(value)


def _read_values(ids: Sequence[ua.NodeId]) -> ua.ReadParameters:
    """A Read request of the Value of ``ids``."""
    return ua.ReadParameters(NodesToRead=[ua.ReadValueId(NodeId=i, AttributeId=ua.AttributeIds.Value) for i in ids])


def _described(error: BaseException) -> str:
    """An exception in a few words, for the log and the alarm."""
    if isinstance(error, asyncio.TimeoutError):
        return "no answer in time"
    if isinstance(error, ConnectionRefusedError):
        return "connection refused"
    text = str(error).strip() or type(error).__name__
    return text if len(text) < 200 else text[:197] + "..."


def prepare_external(
    url: str, map_path: Path, cycle_time_s: float, time_scale: float, catalogue: Catalogue | None = None
) -> ExternalPlc:
    """The PLC at ``url`` reached and checked against the map in ``map_path`` (module docstring), exchanging.

    Args:
        url: the PLC's endpoint, ``opc.tcp://HOST:PORT``.
        map_path: the map (TOML).
        cycle_time_s: the bench's cycle (s, simulated).
        time_scale: simulated seconds per wall second.
        catalogue: the bench's tags; None for the bench's own.

    Raises:
        UserError: a bad URL, a bad map, or a node of the map that does not fit the PLC's.
        UnreachableError: the PLC does not answer.
    """
    try:
        endpoint = parse_endpoint(url)
    except ValueError as error:
        raise UserError(f"--external: {error}") from None
    plc_map = load_plc_map(map_path, catalogue if catalogue is not None else default_catalogue())
    # asyncua says every refused request and dropped connection at length; the bench says what matters
    logging.getLogger("asyncua").setLevel(logging.CRITICAL)
    plc = ExternalPlc(endpoint, plc_map, cycle_time_s, cycle_time_s / time_scale)
    plc.start()
    _log.info("PLC at %s reached: %d inputs, %d outputs, %s", endpoint.url, len(plc_map.inputs), len(plc_map.outputs), _said(plc_map))
    return plc


def _said(plc_map: PlcMap) -> str:
    """The exchange and the heartbeat, for the log."""
    beat = f"heartbeat {plc_map.heartbeat.node}" if plc_map.heartbeat is not None else "no heartbeat"
    return f"commands by {plc_map.exchange}, {beat}, lost after {plc_map.timeout_s:g} s"

