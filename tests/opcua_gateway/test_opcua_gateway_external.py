"""The external controller's link against a small OPC UA server in this process: no zenoh, no tag server.

The cycle's two calls (take_commands, offer_inputs) driven by the test at a fast pace: values
scaled both ways, a PLC's Bad status and an out-of-range value reported, the heartbeat's stall,
the server gone and back. Timeouts of a few hundred milliseconds; waits poll with a deadline.
"""

from __future__ import annotations

import asyncio
import textwrap
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from asyncua import Server, ua
from support import free_port

from opcua_gateway._plc_map import load_plc_map
from opcua_gateway.external import ExternalPlc, prepare_external
from protocol.status import StatusCode
from protocol.tag_table import default_catalogue
from runtime.errors import UnreachableError, UserError
from server_controller._server_external import ExternalCycle

pytestmark = pytest.mark.long(33)  # s, its tests together: scheduled first (tests/conftest.py)

URI = "urn:test:plc"
_VARIABLES = {
    "Lever": (ua.VariantType.Int16, 0),
    "Alive": (ua.VariantType.Boolean, False),
    "PortSignal": (ua.VariantType.Double, 0.0),
    "PortPitch": (ua.VariantType.Float, 0.0),
    "StbdSignal": (ua.VariantType.Double, 0.0),
    "StbdPitch": (ua.VariantType.Double, 0.0),
    "Logic": (ua.VariantType.Int16, 0),
    "Beat": (ua.VariantType.UInt16, 0),
}
MAP = f"""
[plc]
exchange = "{{exchange}}"
timeout_s = 0.4
reconnect_s = 0.2

[plc.heartbeat]
node = "nsu={URI};s=Beat"
timeout_s = 0.4

[[input]]
tag = "op/lever"
node = "nsu={URI};s=Lever"
range = [-27648, 27648]

[[input]]
tag = "diag/ctrl/plant_alive"
node = "nsu={URI};s=Alive"

[[output]]
tag = "ctrl/port/engine_signal"
node = "nsu={URI};s=PortSignal"
unit = "1"

[[output]]
tag = "ctrl/port/pitch_command"
node = "nsu={URI};s=PortPitch"
unit = "1"

[[output]]
tag = "ctrl/stbd/engine_signal"
node = "nsu={URI};s=StbdSignal"
unit = "1"

[[output]]
tag = "ctrl/stbd/pitch_command"
node = "nsu={URI};s=StbdPitch"
unit = "1"

[[output]]
tag = "ctrl/logic"
node = "nsu={URI};s=Logic"
"""


class _Plc:
    """A small OPC UA server on a thread of its own: the variables above, the inputs writable."""

    def __init__(self, url: str) -> None:
        self.url = url
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._thread.start()
        self._server: Server | None = None
        self._ns = 0

    def _call(self, coroutine):  # noqa: ANN001, ANN202
        return asyncio.run_coroutine_threadsafe(coroutine, self._loop).result(60.0)  # asyncua's address space: seconds on a busy host

    def start(self) -> None:
        self._call(self._start())

    async def _start(self) -> None:
        server = Server()
        await server.init()
        server.set_endpoint(self.url)
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        self._ns = await server.register_namespace(URI)
        for name, (variant, initial) in _VARIABLES.items():
            node = await server.nodes.objects.add_variable(ua.NodeId(name, self._ns), name, initial, variant)
            if name in ("Lever", "Alive"):
                await node.set_writable()
        await server.start()
        self._server = server

    def stop(self) -> None:
        if self._server is not None:
            self._call(self._server.stop())
            self._server = None

    def set(self, name: str, value: object, status: int = 0) -> None:
        """The PLC's program sets a variable (with a status word)."""
        dv = ua.DataValue(ua.Variant(value, _VARIABLES[name][0]), StatusCode=ua.StatusCode(status))
        assert self._server is not None
        self._call(self._server.write_attribute_value(ua.NodeId(name, self._ns), dv))

    def get(self, name: str) -> object:
        assert self._server is not None
        return self._server.iserver.aspace.read_attribute_value(ua.NodeId(name, self._ns), ua.AttributeIds.Value).Value.Value

    def close(self) -> None:
        self.stop()
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5.0)


@pytest.fixture
def plc() -> Iterator[_Plc]:
    server = _Plc(f"opc.tcp://127.0.0.1:{free_port()}")
    server.start()
    try:
        yield server
    finally:
        server.close()


def _external(tmp_path: Path, plc: _Plc, exchange: str = "subscription") -> ExternalPlc:
    path = tmp_path / "plc.toml"
    path.write_text(textwrap.dedent(MAP.format(exchange=exchange)))
    return prepare_external(plc.url, path, 0.05, 1.0)


def _cycles(external: ExternalPlc, tags: dict[str, object], until: Callable[[ExternalCycle], bool], plc: _Plc | None = None,
            timeout: float = 10.0) -> ExternalCycle:
    """Run cycles of 20 ms (the heartbeat beating if ``plc``) until a cycle satisfies ``until``."""
    deadline = time.monotonic() + timeout
    beat = 0
    while time.monotonic() < deadline:
        if plc is not None:
            beat += 1
            plc.set("Beat", beat % 65536)
        cycle = external.take_commands(True)
        external.offer_inputs(tags.get)  # type: ignore[arg-type]
        if until(cycle):
            return cycle
        time.sleep(0.02)
    raise AssertionError("no such cycle in time")


@pytest.mark.parametrize("exchange", ["subscription", "read"])
def test_values_go_both_ways_scaled_and_a_plcs_bad_status_is_reported(tmp_path: Path, plc: _Plc, exchange: str) -> None:
    external = _external(tmp_path, plc, exchange)
    try:
        plc.set("PortSignal", 0.42)
        plc.set("StbdSignal", 0.5, status=0x808C0000)  # BadSensorFailure
        plc.set("Logic", 7)  # no such logic: outside the tag's range
        tags = {"op/lever": 50.0, "diag/ctrl/plant_alive": True}
        bad = {"ctrl/stbd/engine_signal": StatusCode.BadSensorFailure, "ctrl/logic": StatusCode.BadOutOfRange}

        def both_ways(c: ExternalCycle) -> bool:
            # the three changes may come in two notifications; the inputs' write is the client's, a
            # cycle or more after the offer
            commands = dict(c.values).get("ctrl/port/engine_signal") == pytest.approx(42.0) and dict(c.reported) == bad
            return commands and plc.get("Lever") == 13824 and plc.get("Alive") is True  # 50 % of the analog word's span

        cycle = _cycles(external, tags, both_ways, plc)
        assert cycle.taken and not cycle.lost
        assert dict(cycle.values) == {"ctrl/port/engine_signal": pytest.approx(42.0), "ctrl/port/pitch_command": 0.0, "ctrl/stbd/pitch_command": 0.0}
        held = external.take_commands(False)
        assert not held.taken and held.values == () and not held.lost
    finally:
        external.close()


def test_a_stalled_heartbeat_loses_the_plc_and_its_beat_brings_it_back(tmp_path: Path, plc: _Plc) -> None:
    external = _external(tmp_path, plc)
    try:
        tags = {"op/lever": 0.0, "diag/ctrl/plant_alive": False}
        _cycles(external, tags, lambda c: c.taken, plc)
        lost = _cycles(external, tags, lambda c: c.change is not None)  # no beat any more
        assert lost.lost and lost.change is not None and lost.change.active
        assert "heartbeat nsu=urn:test:plc;s=Beat unchanged for" in lost.message and "fail-as-set" in lost.message
        back = _cycles(external, tags, lambda c: c.change is not None, plc)
        assert not back.lost and back.change is not None and not back.change.active and "taken again" in back.message
    finally:
        external.close()


def test_the_plc_gone_is_lost_and_reached_again_when_back(tmp_path: Path, plc: _Plc) -> None:
    external = _external(tmp_path, plc, "read")
    try:
        tags = {"op/lever": 10.0, "diag/ctrl/plant_alive": True}
        _cycles(external, tags, lambda c: c.taken, plc)
        plc.stop()
        lost = _cycles(external, tags, lambda c: c.lost)
        assert not lost.taken and lost.values == ()
        plc.start()  # the same endpoint, a new server: its nodes checked again
        plc.set("PortSignal", 0.3)
        back = _cycles(external, tags, lambda c: not c.lost and dict(c.values).get("ctrl/port/engine_signal") == pytest.approx(30.0), plc)
        assert back.taken
    finally:
        external.close()


def test_a_plc_not_there_is_unreachable_and_a_node_it_lacks_is_the_maps_mistake(tmp_path: Path, plc: _Plc) -> None:
    path = tmp_path / "plc.toml"
    path.write_text(textwrap.dedent(MAP.format(exchange="read")))
    with pytest.raises(UnreachableError, match="is not reachable: connection refused"):
        prepare_external(f"opc.tcp://127.0.0.1:{free_port()}", path, 0.05, 1.0)
    path.write_text(textwrap.dedent(MAP.format(exchange="read")).replace("s=Logic", "s=Logik"))
    with pytest.raises(UserError, match=r"output 5 \(ctrl/logic\): the PLC has no node nsu=urn:test:plc;s=Logik \(BadNodeIdUnknown\)"):
        prepare_external(plc.url, path, 0.05, 1.0)
    with pytest.raises(UserError, match="--external: invalid OPC UA endpoint"):
        prepare_external("http://127.0.0.1:4841", path, 0.05, 1.0)
    assert load_plc_map(path, default_catalogue()).heartbeat is not None
