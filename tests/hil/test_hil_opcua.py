"""hil-bench opcua-server against a running bench (controller and plant processes), through asyncua's client and tools.

Real processes and sessions on loopback: the module's bench and one gateway serve every test;
each OPC UA exchange is an asyncua client session of its own. Waits poll with a deadline.
"""

from __future__ import annotations

import asyncio
import shutil
import socket
import subprocess
import sys
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path
from typing import TypeVar

import pytest
from asyncua import Client, ua
from support import CLI, DEADLINE_S, bench_process, free_port, opcua_serving

from opcua_gateway._values import ua_time
from protocol.status import StatusCode
from protocol.tag_table import default_catalogue

pytestmark = pytest.mark.long(32)  # s, its tests together: scheduled first (tests/conftest.py)

_START_S = 60.0  # the gateway's start (asyncua's import, the browse, the address space): seconds on a loaded machine

CATALOGUE = default_catalogue()
_T = TypeVar("_T")


def _run(coroutine: Callable[[Client], Awaitable[_T]], url: str) -> _T:
    """Run ``coroutine(client)`` in one asyncua client session to ``url``."""

    async def session() -> _T:
        async with Client(url, timeout=DEADLINE_S) as client:
            return await coroutine(client)

    return asyncio.run(session())


def _node(client: Client, path: str):  # noqa: ANN202 (asyncua's Node)
    return client.get_node(ua.NodeId(path, 2))


async def _eventually(check: Callable[[], Awaitable[bool]], timeout: float = DEADLINE_S) -> bool:
    """Poll ``check`` until it holds or ``timeout`` (s) passes."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not await check():
        if loop.time() > deadline:
            return False
        await asyncio.sleep(0.02)
    return True



@pytest.fixture(scope="module")
def gateway(hil, tmp_path_factory) -> Iterator[tuple[str, object]]:
    """A bench (controller and plant) and an opcua-server serving it on a free port: the URL and the bench."""
    logs = tmp_path_factory.mktemp("opcua")
    with hil.running_bench(logs, with_plant=True) as bench:
        url = f"opc.tcp://127.0.0.1:{free_port()}"
        args = ["opcua-server", "--endpoint", url, "--connect", bench.endpoint, "--bench", bench.bench]
        with bench_process(args, logs / "opcua-server.log") as child:
            assert hil.wait_until(lambda: child.poll() is not None or opcua_serving(url), _START_S), (logs / "opcua-server.log").read_text()
            assert child.poll() is None, (logs / "opcua-server.log").read_text()
            yield url, bench


def test_every_tag_is_at_its_browse_path_with_its_unit_range_and_description(gateway) -> None:
    url, _ = gateway

    async def browse(client: Client) -> None:
        objects = client.nodes.objects
        groups = {(await child.read_browse_name()).Name for child in await objects.get_children()}
        assert {"op", "ctrl", "field", "diag"} <= groups
        for path, descriptor in CATALOGUE.items():
            node = await objects.get_child([f"2:{chunk}" for chunk in path.split("/")])
            assert node.nodeid == ua.NodeId(path, 2)
            assert (await node.read_data_type()) == ua.NodeId(getattr(ua.ObjectIds, descriptor.data_type))
            assert (await node.read_description()).Text == descriptor.description
        speed = await objects.get_child(["2:field", "2:ship", "2:speed"])
        units = await (await speed.get_child("0:EngineeringUnits")).read_value()
        span = await (await speed.get_child("0:EURange")).read_value()
        assert (units.DisplayName.Text, units.Description.Text) == ("kn", "knot")
        assert (span.Low, span.High) == CATALOGUE["field/ship/speed"].eu_range
        lever = _node(client, "op/lever")
        assert (await lever.read_attribute(ua.AttributeIds.UserAccessLevel)).Value.Value == 3  # read and write
        assert (await _node(client, "ctrl/logic").read_attribute(ua.AttributeIds.AccessLevel)).Value.Value == 1

    _run(browse, url)


def test_a_read_gives_the_bench_datavalue_with_its_status_and_timestamps(hil, gateway) -> None:
    url, bench = gateway
    with hil.operator_session(bench.endpoint) as session:
        assert hil.wait_for_server(session, bench.bench)
        expected = hil.read(session, bench.bench, "op/rudder")  # no test writes it: its DataValue stays

    async def read(client: Client) -> ua.DataValue:
        return await _node(client, "op/rudder").read_data_value(raise_on_bad_status=False)

    got = _run(read, url)
    assert got.Value.Value == expected.value and got.StatusCode.value == int(expected.status)
    assert got.SourceTimestamp == ua_time(expected.source_ts)
    assert got.ServerTimestamp == ua_time(expected.server_ts)


class _Changes:
    """A subscription handler that keeps every data change."""

    def __init__(self) -> None:
        self.values: list[object] = []

    def datachange_notification(self, node: object, value: object, data: object) -> None:
        self.values.append(value)


@pytest.mark.parametrize("publishing_ms", [50.0, 250.0])
def test_a_subscription_receives_the_bench_changes(gateway, publishing_ms: float) -> None:
    url, _ = gateway

    async def subscribe(client: Client) -> list[object]:
        changes = _Changes()
        subscription = await client.create_subscription(publishing_ms, changes)
        await subscription.subscribe_data_change(_node(client, "diag/ctrl/cycle_count"), sampling_interval=publishing_ms)
        assert await _eventually(lambda: _true(len(changes.values) >= 3))
        await subscription.delete()
        return changes.values

    counts = _run(subscribe, url)
    assert all(isinstance(n, int) for n in counts) and counts == sorted(counts) and len(set(counts)) == len(counts)


async def _true(value: bool) -> bool:
    return value


def test_a_monitored_item_at_the_plant_s_step_sees_every_step_of_the_plant(gateway) -> None:
    url, _ = gateway

    async def subscribe(client: Client) -> list[object]:
        changes = _Changes()
        subscription = await client.create_subscription(10.0, changes)
        node = _node(client, "diag/plant/step_count")
        await subscription.subscribe_data_change(node, sampling_interval=10.0, queuesize=1000)
        assert await _eventually(lambda: _true(len(changes.values) >= 150))
        await subscription.delete()
        return changes.values

    steps = _run(subscribe, url)[5:150]  # past the first notification (the value the item found)
    strides = [b - a for a, b in zip(steps, steps[1:])]
    assert min(strides) >= 1  # each step once, in order: the cycle's republication of a framed value is not shown again
    # The plant frame's rate: step after step, where the cycle's republication alone would stride
    # by five (50 ms over 10 ms). A host too loaded to keep up loses frames on the way, by design
    # (zenoh's DROP, the gateway's backlog), and leaves some strides longer; not the most of them.
    assert strides.count(1) > len(strides) / 2, strides


class _Events:
    """A subscription handler that keeps every event."""

    def __init__(self) -> None:
        self.events: list[object] = []

    def event_notification(self, event: object) -> None:
        self.events.append(event)


def test_a_bench_event_is_an_opc_ua_event_of_the_server_with_the_panel_s_line(gateway) -> None:
    url, _ = gateway

    async def refused_write(client: Client) -> list[object]:
        handler = _Events()
        subscription = await client.create_subscription(50.0, handler)
        await subscription.subscribe_events(client.nodes.server, ua.ObjectIds.BaseEventType)
        with pytest.raises(ua.UaStatusCodeError):
            await _node(client, "op/lever").write_value(ua.DataValue(ua.Variant(500.0, ua.VariantType.Double)))

        def rejected() -> list[object]:
            return [e for e in handler.events if getattr(e, "SourceName", None) == "write_rejected"]

        assert await _eventually(lambda: _true(bool(rejected())))
        await subscription.delete()
        return rejected()

    event = _run(refused_write, url)[0]
    assert event.Message.Text.startswith("write rejected: op/lever BadOutOfRange by operator")
    assert event.Severity == 500  # a warning, as the panel lists it
    assert event.SourceNode == ua.NodeId(ua.ObjectIds.Server)


def test_a_good_write_reaches_the_bench_and_comes_back_to_subscribers(hil, gateway) -> None:
    url, bench = gateway

    async def write(client: Client) -> list[object]:
        changes = _Changes()
        subscription = await client.create_subscription(50.0, changes)
        lever = _node(client, "op/lever")
        await subscription.subscribe_data_change(lever)
        await lever.write_attribute(ua.AttributeIds.Value, ua.DataValue(ua.Variant(12.5, ua.VariantType.Double)))
        assert await _eventually(lambda: _true(12.5 in changes.values))
        await subscription.delete()
        return changes.values

    _run(write, url)
    with hil.operator_session(bench.endpoint) as session:
        assert hil.wait_for_server(session, bench.bench)
        assert hil.read(session, bench.bench, "op/lever").value == 12.5


@pytest.mark.parametrize(
    ("path", "variant", "expected"),
    [
        ("op/lever", ua.Variant(500.0, ua.VariantType.Double), StatusCode.BadOutOfRange),
        ("ctrl/logic", ua.Variant(1, ua.VariantType.Int32), StatusCode.BadNotWritable),
        ("field/ship/speed", ua.Variant(3.0, ua.VariantType.Double), StatusCode.BadUserAccessDenied),
        ("op/lever", ua.Variant("full ahead", ua.VariantType.String), StatusCode.BadTypeMismatch),
        ("op/adaptive", ua.Variant(1, ua.VariantType.Int32), StatusCode.BadTypeMismatch),
    ],
)
def test_a_refused_write_is_answered_with_the_bench_status_code(gateway, path: str, variant: ua.Variant, expected: StatusCode) -> None:
    url, _ = gateway

    async def write(client: Client) -> int:
        with pytest.raises(ua.UaStatusCodeError) as refused:
            await _node(client, path).write_attribute(ua.AttributeIds.Value, ua.DataValue(variant))
        return refused.value.code

    assert _run(write, url) == int(expected)


def _tool(name: str) -> str:
    """The path of one of asyncua's command-line tools, installed beside this interpreter."""
    found = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    assert found, f"asyncua's {name} is not installed"
    return found


def test_asyncua_command_line_tools_browse_write_and_read_through_the_gateway(gateway) -> None:
    url, _ = gateway
    run = lambda *args: subprocess.run(args, capture_output=True, text=True, timeout=60)  # noqa: E731
    listing = run(_tool("uals"), "-u", url, "-n", "ns=2;s=field/ship")
    assert listing.returncode == 0 and "ns=2;s=field/ship/speed" in listing.stdout
    written = run(_tool("uawrite"), "-u", url, "-p", "0:Objects,2:op,2:tuning,2:delta_rpm", "2")
    assert written.returncode == 0, written.stdout + written.stderr
    refused = run(_tool("uawrite"), "-u", url, "-n", "ns=2;s=op/lever", "500")
    assert "BadOutOfRange" in refused.stdout
    read = run(_tool("uaread"), "-u", url, "-n", "ns=2;s=op/tuning/delta_rpm")
    assert read.returncode == 0 and read.stdout.strip() == "2.0"


def _gateway_error(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, "opcua-server", *args], capture_output=True, text=True, timeout=60)


def test_a_port_in_use_is_one_line(gateway) -> None:
    _, bench = gateway
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = _gateway_error("--endpoint", f"opc.tcp://127.0.0.1:{port}", "--connect", bench.endpoint, "--bench", bench.bench)
    assert done.returncode == 2
    assert done.stderr.strip() == f"hil-bench opcua-server: error: cannot serve opc.tcp://127.0.0.1:{port}: port {port} on 127.0.0.1 is in use"


@pytest.mark.parametrize(
    ("args", "code", "says"),
    [
        (("--endpoint", "http://127.0.0.1:4840"), 2, "the scheme must be opc.tcp"),
        (("--endpoint", "opc.tcp://127.0.0.1"), 2, "give a port"),
        (("--connect", f"tcp/127.0.0.1:{free_port()}", "--timeout", "0.5"), 3, "is not reachable"),
    ],
)
def test_bad_input_is_one_line_and_a_non_zero_exit(args: tuple[str, ...], code: int, says: str) -> None:
    endpoint = () if "--endpoint" in args else ("--endpoint", f"opc.tcp://127.0.0.1:{free_port()}")
    done = _gateway_error(*args, *endpoint, "--bench", "nobody")
    assert done.returncode == code
    assert len(done.stderr.strip().splitlines()) == 1 and says in done.stderr and "Traceback" not in done.stderr


def test_values_keep_their_source_time_and_turn_uncertain_when_the_tag_server_goes(hil, tmp_path) -> None:
    with hil.running_bench(tmp_path, with_plant=False) as bench:
        url = f"opc.tcp://127.0.0.1:{free_port()}"
        args = ["opcua-server", "--endpoint", url, "--connect", bench.endpoint, "--bench", bench.bench]
        with bench_process(args, tmp_path / "opcua-server.log") as child:
            assert hil.wait_until(lambda: child.poll() is not None or opcua_serving(url), _START_S), (tmp_path / "opcua-server.log").read_text()

            async def rudder(client: Client) -> ua.DataValue:
                return await _node(client, "op/rudder").read_data_value(raise_on_bad_status=False)

            before = _run(rudder, url)
            assert before.StatusCode.value == int(StatusCode.Good)
            hil.stop_process(bench.controller)
            lost = int(StatusCode.UncertainNoCommunicationLastUsableValue)
            assert hil.wait_until(lambda: _run(rudder, url).StatusCode.value == lost)
            after = _run(rudder, url)
            assert (after.Value, after.SourceTimestamp) == (before.Value, before.SourceTimestamp)
