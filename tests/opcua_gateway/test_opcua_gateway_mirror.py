"""The gateway's mirror of the bench's values, on a real asyncua server (not listening): what a lost tag server leaves.

The tag server's samples and its going arrive on two zenoh subscribers, each followed by a task
of its own: a sample the server sent before it went may be taken after it was seen gone.
"""

from __future__ import annotations

import asyncio
import time

import pytest
from asyncua import Server, ua

from opcua_gateway._address_space import NAMESPACE_URI
from opcua_gateway.server import _Mirror
from protocol.datavalue import DataValue, encode
from protocol.frame import PLANT_FRAME, encode_frame
from protocol.keys import frame_key, tag_key
from protocol.status import StatusCode
from protocol.tag_table import default_catalogue

BENCH = "mirror"
USABLE_LOST = int(StatusCode.UncertainNoCommunicationLastUsableValue)


def _sample(path: str, value: float, source_ts: float) -> tuple[str, bytes]:
    dv = DataValue(value=value, status=StatusCode.Good, source_ts=source_ts, server_ts=source_ts, seq=1)
    return tag_key(path, bench=BENCH), encode(dv)


def _frame(path: str, value: float, source_ts: float) -> tuple[str, bytes]:
    _, payload = _sample(path, value, source_ts)
    return frame_key(PLANT_FRAME, bench=BENCH), encode_frame([(path, payload)])


async def _no_read() -> list[tuple[str, bytes]]:
    raise AssertionError("the tag server is not back: nothing is read again")


async def _mirrored(steps) -> dict[str, ua.DataValue]:
    """Run ``steps(mirror)`` on a mirror of the default catalogue; each tag's DataValue after it."""
    server = Server()
    await server.init()
    namespace = await server.register_namespace(NAMESPACE_URI)
    mirror = _Mirror(server, default_catalogue(), namespace, BENCH)
    await mirror.add_nodes()
    await mirror.events.start()
    await steps(mirror)
    return {path: await server.get_node(node).read_data_value(raise_on_bad_status=False) for node, path in mirror.paths.items()}


def test_a_sample_the_server_sent_before_it_went_is_taken_as_its_last_usable_value() -> None:
    sent = time.time() - 1.0

    async def steps(mirror: _Mirror) -> None:
        await mirror._apply(*_sample("op/rudder", 5.0, sent), initial=False)
        await mirror.server_presence(False, _no_read)
        await mirror._apply(*_sample("op/rudder", 7.0, sent + 0.05), initial=False)  # queued behind the going

    rudder = asyncio.run(_mirrored(steps))["op/rudder"]
    assert rudder.StatusCode.value == USABLE_LOST
    assert rudder.Value.Value == 7.0 and rudder.SourceTimestamp.timestamp() == pytest.approx(sent + 0.05, abs=1e-6)  # its own, to the microsecond


def test_the_plants_own_frames_stay_live_while_the_tag_server_is_gone() -> None:
    now = time.time()

    async def steps(mirror: _Mirror) -> None:
        await mirror.server_presence(False, _no_read)
        await mirror._apply(*_frame("field/ship/speed", 12.5, now), initial=False)

    speed = asyncio.run(_mirrored(steps))["field/ship/speed"]
    assert speed.StatusCode.value == int(StatusCode.Good) and speed.Value.Value == 12.5


def test_the_servers_samples_are_good_again_once_it_is_back() -> None:
    sent = time.time() - 1.0

    async def read_again() -> list[tuple[str, bytes]]:
        return [_sample("op/rudder", 3.0, sent + 1.0)]

    async def steps(mirror: _Mirror) -> None:
        await mirror._apply(*_sample("op/rudder", 5.0, sent), initial=False)
        await mirror.server_presence(False, _no_read)
        await mirror.server_presence(True, read_again)
        await mirror._apply(*_sample("op/lever", 20.0, sent + 1.1), initial=False)

    values = asyncio.run(_mirrored(steps))
    assert (values["op/rudder"].StatusCode.value, values["op/rudder"].Value.Value) == (int(StatusCode.Good), 3.0)
    assert (values["op/lever"].StatusCode.value, values["op/lever"].Value.Value) == (int(StatusCode.Good), 20.0)
