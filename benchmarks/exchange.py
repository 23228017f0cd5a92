"""Exchange latency: the controller publishes a cycle, the plant holds that cycle's command set; zenoh against OPC UA.

Both transports carry the same 68 tags at the same rates, one after the other in one run:

- **zenoh (ours)**: the real ``hil-bench controller`` (50 ms cycle) and ``hil-bench plant``
  (38 field writes every 10 ms) on loopback. A probe subscribes to the cycle frame
  ``frame/ctrl`` as the plant does, and to the 17 ``ctrl/**`` tags as the panel does, and
  stamps each sample as it arrives (a callback on zenoh's own thread, where the plant's
  RingChannel is filled).
- **OPC UA (asyncua)**: an asyncua server process holds the same 68 variables and, every 50
  ms, writes the 17 ctrl/* values of the cycle (stamped with one source timestamp), then the
  other 51; the client in this process writes the 38 field values every 10 ms (one Write
  request) and subscribes to the ctrl/* variables with a publishing interval of 0, asyncua's
  fastest: a data change is published at once.

Latency of a cycle: the arrival of the last of its four commands (``ctrl/<side>/engine_signal``
and ``ctrl/<side>/pitch_command``: in zenoh the frame; also given for all 17 ctrl/* tags on
their own keys) minus the time the controller produced them (their server timestamp in zenoh, their source timestamp in OPC UA;
one machine clock). The control step itself is before that instant in both.

Also measured, for the floor under both: a bare zenoh put of 2 kB every 50 ms from another
process to a callback here, no bench code on either side (the machine's wake-up and
loopback costs, which neither transport can go below).

Needs asyncua (``pip install ".[bench]"``). Prints the figures and merges them into
benchmarks/results.json. Not a test. Run: python benchmarks/exchange.py [--cycles 600]
"""

from __future__ import annotations

import argparse
import asyncio
import math
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from datetime import datetime, timezone
from typing import Any

import zenoh

from _common import CLI, free_port, percentile, record, stamp
from protocol.catalogue import SIDES
from protocol.tag_table import default_catalogue
from protocol.datavalue import decode, encode_write_request
from protocol.frame import decode_frame
from protocol.keys import frame_key, tag_pattern, write_key
from runtime.pacing import enter_real_time
from protocol.session import make_config, open_session
from protocol.status import StatusCode

COMMANDS = tuple(f"ctrl/{side}/{name}" for side in SIDES for name in ("engine_signal", "pitch_command"))
CYCLE_S = 0.05
STEP_S = 0.01
_UA_TYPES = {"Boolean": "Boolean", "Int32": "Int32", "UInt32": "UInt32", "Double": "Double", "String": "String"}


def _figures(latencies_s: list[float]) -> dict[str, float]:
    ms = [x * 1e3 for x in latencies_s]
    return {
        "cycles": len(ms),
        "p50_ms": round(percentile(ms, 0.5), 3),
        "p99_ms": round(percentile(ms, 0.99), 3),
        "max_ms": round(max(ms), 3),
    }


def _cycle_latencies(arrivals: dict[Any, dict[str, float]], produced: dict[Any, float], paths: tuple[str, ...]) -> list[float]:
    """Per cycle holding every one of ``paths``: the last arrival minus the production time."""
    return [max(got[p] for p in paths) - produced[c] for c, got in arrivals.items() if all(p in got for p in paths)]


# ------------------------------------------------------------------------------------------ zenoh


def _zenoh(cycles: int, rt: tuple[str, ...]) -> dict[str, Any]:
    """Run the real controller and plant; measure ``cycles`` cycles at a probe subscribed like the plant."""
    endpoint, bench = f"tcp/127.0.0.1:{free_port()}", "exchange"
    procs = [
        subprocess.Popen([*CLI, "controller", "--listen", endpoint, "--bench", bench, *rt], stderr=subprocess.DEVNULL),
    ]
    time.sleep(1.0)
    procs.append(subprocess.Popen([*CLI, "plant", "--connect", endpoint, "--bench", bench, *rt], stderr=subprocess.DEVNULL))
    frames: list[tuple[float, bytes]] = []
    tags: list[tuple[float, str, bytes]] = []
    done = threading.Event()
    ctrl_paths = tuple(p for p in default_catalogue() if p.startswith("ctrl/"))

    def on_frame(sample: zenoh.Sample) -> None:
        frames.append((time.time(), sample.payload.to_bytes()))
        if len(frames) >= cycles + 40:
            done.set()

    def on_tag(sample: zenoh.Sample) -> None:
        tags.append((time.time(), str(sample.key_expr), sample.payload.to_bytes()))

    try:
        with open_session(make_config("operator", listen=(), connect=(endpoint,))) as session:
            time.sleep(3.0)  # the plant connected and the controller stepping
            session.put(write_key("op/lever", bench=bench), encode_write_request(50.0))
            # On zenoh's own thread, where the plant's RingChannel is filled: the instant the plant
            # holds the frame (a plain callback would add a hop to a Python thread of its own).
            subs = [
                session.declare_subscriber(frame_key("ctrl", bench=bench), zenoh.handlers.Callback(on_frame, indirect=False)),
                session.declare_subscriber(tag_pattern("ctrl/**", bench=bench), zenoh.handlers.Callback(on_tag, indirect=False)),
            ]
            done.wait(timeout=cycles * CYCLE_S * 3 + 30)
            for sub in subs:
                sub.undeclare()
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in procs:
            p.wait(timeout=10)
    frame_arrivals: dict[int, dict[str, float]] = {}
    produced: dict[int, float] = {}
    for arrived, payload in frames:
        frame = decode_frame(payload)
        first = frame[COMMANDS[0]]
        if first.status is StatusCode.Good:  # a held cycle republishes old values: no new commands
            frame_arrivals[first.seq] = {path: arrived for path in frame}
            produced[first.seq] = first.server_ts
    tag_arrivals: dict[int, dict[str, float]] = defaultdict(dict)
    prefix = f"hil/{bench}/tag/"
    for arrived, key, payload in tags:
        dv = decode(payload)
        if dv.seq in produced:
            tag_arrivals[dv.seq][key.removeprefix(prefix)] = arrived
    return {
        "commands": _figures(_cycle_latencies(_trimmed(frame_arrivals), produced, COMMANDS)),
        "all_ctrl": _figures(_cycle_latencies(_trimmed(tag_arrivals), produced, ctrl_paths)),
    }


def _trimmed(arrivals: dict[Any, dict[str, float]]) -> dict[Any, dict[str, float]]:
    """Without the first 20 cycles (warm-up) and the last 5 (cut short at the end)."""
    return dict(list(arrivals.items())[20:-5])


_FLOOR_PUBLISHER = """
import sys, time, zenoh
from protocol.session import make_config, open_session
with open_session(make_config("controller", listen=(sys.argv[1],), connect=())) as s:
    pub = s.declare_publisher("bench/floor", express=True, priority=zenoh.Priority.REAL_TIME)
    time.sleep(2.0)
    deadline = time.monotonic()
    for _ in range(int(sys.argv[2])):
        deadline += float(sys.argv[3])
        time.sleep(max(deadline - time.monotonic(), 0.0))
        pub.put(repr(time.time()).encode().ljust(2000))
"""


def _zenoh_floor(cycles: int) -> dict[str, float]:
    """The bare transport at the same rate: one 2 kB put every 50 ms, from another process to a callback here."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    arrivals: list[float] = []
    with subprocess.Popen([sys.executable, "-c", _FLOOR_PUBLISHER, endpoint, str(cycles + 40), str(CYCLE_S)]) as pub:
        time.sleep(1.0)
        with open_session(make_config("plant", listen=(), connect=(endpoint,))) as session:
            sub = session.declare_subscriber(
                "bench/floor",
                zenoh.handlers.Callback(lambda s: arrivals.append(time.time() - float(s.payload.to_bytes())), indirect=False),
            )
            pub.wait(timeout=cycles * CYCLE_S * 2 + 30)
            sub.undeclare()
    return _figures(arrivals[20:])


# ------------------------------------------------------------------------------------------ OPC UA


def _ua_value(data_type: str, cycle: int, index: int) -> Any:
    """A value of the tag's type that changes every cycle (so every write is a data change)."""
    if data_type == "Boolean":
        return (cycle + index) % 2 == 0
    if data_type in ("Int32", "UInt32"):
        return (cycle + index) % 1000
    if data_type == "String":
        return f"v{cycle}"
    return float(cycle % 1000) + index * 1e-3


async def _ua_serve(port: int) -> None:
    """The OPC UA server: the catalogue's 68 variables, the controller's writes every 50 ms."""
    from asyncua import Server, ua

    catalogue = default_catalogue()
    server = Server()
    await server.init()
    server.set_endpoint(f"opc.tcp://127.0.0.1:{port}/bench/")
    server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
    ns = await server.register_namespace("urn:ship-propulsion-hil-bench")
    nodes: list[tuple[str, ua.NodeId, ua.VariantType]] = []
    for path, d in catalogue.items():
        vtype = getattr(ua.VariantType, _UA_TYPES[d.data_type])
        var = await server.nodes.objects.add_variable(ua.NodeId(path, ns), path, ua.Variant(_ua_value(d.data_type, 0, 0), vtype))
        await var.set_writable()
        nodes.append((path, var.nodeid, vtype))
    order = sorted(nodes, key=lambda n: not n[0].startswith("ctrl/"))  # ctrl/* first, as our server does
    async with server:
        deadline, cycle = time.monotonic(), 0
        while True:
            deadline += CYCLE_S
            await asyncio.sleep(max(deadline - time.monotonic(), 0.0))
            cycle += 1
            produced = datetime.now(timezone.utc)
            for i, (path, nodeid, vtype) in enumerate(order):
                if path.startswith("field/"):
                    continue  # the plant's
                value = _ua_value(catalogue[path].data_type, cycle, i)
                dv = ua.DataValue(ua.Variant(value, vtype), SourceTimestamp=produced, ServerTimestamp=produced)
                await server.write_attribute_value(nodeid, dv)


class _Handler:
    """Stamps every data change as it arrives."""

    def __init__(self) -> None:
        self.raw: list[tuple[float, str, float]] = []

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        source = data.monitored_item.Value.SourceTimestamp
        self.raw.append((time.time(), node.nodeid.Identifier, source.replace(tzinfo=timezone.utc).timestamp()))


async def _ua_client(port: int, cycles: int) -> dict[str, Any]:
    """The plant's side: field writes every 10 ms, a subscription to ctrl/*; measured ``cycles`` cycles."""
    from asyncua import Client, ua

    catalogue = default_catalogue()
    client = Client(f"opc.tcp://127.0.0.1:{port}/bench/")
    for _ in range(50):
        try:
            await client.connect()
            break
        except (OSError, asyncio.TimeoutError):
            await asyncio.sleep(0.2)
    else:
        raise RuntimeError("the OPC UA server did not come up")
    try:
        ns = await client.get_namespace_index("urn:ship-propulsion-hil-bench")
        field = [p for p, d in catalogue.items() if p.startswith("field/")]
        field_nodes = [client.get_node(ua.NodeId(p, ns)) for p in field]
        ctrl = [p for p in catalogue if p.startswith("ctrl/")]
        handler = _Handler()
        sub = await client.create_subscription(0, handler)
        await sub.subscribe_data_change([client.get_node(ua.NodeId(p, ns)) for p in ctrl], sampling_interval=0)
        vtypes = [getattr(ua.VariantType, _UA_TYPES[catalogue[p].data_type]) for p in field]
        deadline, step = time.monotonic(), 0
        end = time.monotonic() + (cycles + 40) * CYCLE_S
        while time.monotonic() < end:
            deadline += STEP_S
            await asyncio.sleep(max(deadline - time.monotonic(), 0.0))
            step += 1
            values = [ua.DataValue(ua.Variant(_ua_value(catalogue[p].data_type, step, i), vt)) for i, (p, vt) in enumerate(zip(field, vtypes))]
            await client.write_values(field_nodes, values)
        await sub.delete()
    finally:
        await client.disconnect()
    arrivals: dict[float, dict[str, float]] = defaultdict(dict)
    for arrived, path, source in handler.raw:
        arrivals[source][path] = arrived
    arrivals = _trimmed(arrivals)
    produced = {c: c for c in arrivals}
    return {
        "commands": _figures(_cycle_latencies(arrivals, produced, COMMANDS)),
        "all_ctrl": _figures(_cycle_latencies(arrivals, produced, tuple(ctrl))),
    }


def _opcua(cycles: int) -> dict[str, Any]:
    port = free_port()
    server = subprocess.Popen([sys.executable, __file__, "--opcua-server", str(port)], stderr=subprocess.DEVNULL)
    try:
        return asyncio.run(_ua_client(port, cycles))
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


def main() -> None:
    """Measure both transports, print and record the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=600, help="cycles measured per transport (50 ms each)")
    parser.add_argument("--opcua-server", type=int, metavar="PORT", help=argparse.SUPPRESS)
    parser.add_argument(
        "--rt-priority", type=int, default=None, metavar="N",
        help="every process of both sides under SCHED_FIFO N (the OPC UA server and client inherit it from here)",
    )
    args = parser.parse_args()
    if args.opcua_server is not None:
        try:
            asyncio.run(_ua_serve(args.opcua_server))
        except KeyboardInterrupt:
            pass
        return
    try:
        import asyncua  # noqa: F401
    except ImportError:
        sys.exit('exchange: asyncua is not installed; pip install ".[bench]"')
    rt: tuple[str, ...] = ()
    if args.rt_priority:
        enter_real_time(args.rt_priority)  # the probe too, before its session
        rt = ("--rt-priority", str(args.rt_priority))
    figures = {"zenoh": _zenoh(args.cycles, rt), "opcua_asyncua": _opcua(args.cycles)}
    floor = _zenoh_floor(args.cycles)
    ratio = figures["opcua_asyncua"]["commands"]["p99_ms"] / figures["zenoh"]["commands"]["p99_ms"]
    for name, f in figures.items():
        for what, g in f.items():
            print(f"{name:14s} {what:9s} {g['cycles']:5d} cycles: p50 {g['p50_ms']:7.3f} ms  p99 {g['p99_ms']:7.3f} ms  max {g['max_ms']:7.3f} ms")
    print(f"OPC UA p99 / zenoh p99 (commands): {ratio:.1f}x")
    print(f"bare zenoh put -> callback, 2 kB every 50 ms: p50 {floor['p50_ms']:.3f} ms  p99 {floor['p99_ms']:.3f} ms")
    figures["zenoh_floor_bare_put"] = floor
    figures["p50_ratio_commands"] = round(figures["opcua_asyncua"]["commands"]["p50_ms"] / figures["zenoh"]["commands"]["p50_ms"], 1)
    figures["p99_ratio_commands"] = round(ratio, 1) if math.isfinite(ratio) else None
    flag = f" --rt-priority {args.rt_priority}" if args.rt_priority else ""
    record("exchange" + ("_rt" if args.rt_priority else ""), {**stamp(f"python benchmarks/exchange.py --cycles {args.cycles}{flag}"), **figures})


if __name__ == "__main__":
    main()
