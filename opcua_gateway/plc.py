"""``hil-bench opcua-plc``: a demo PLC serving OPC UA, whose program is the ship's propulsion control, for ``controller --external``.

What a yard's automation would be on the bench, without one: an OPC UA server (asyncua, security
policy None, anonymous, loopback by default) holding a PLC-like variable set, and a cyclic
program scanning it on its own clock. It lets a user try the external mode, and it is the test
fixture of that mode. Its map is :data:`DEMO_MAP` (``hil-bench opcua-plc --print-map``).

Variables (namespace ``urn:ship-propulsion-hil-bench:demo-plc``, string NodeIds
``DemoPLC.<folder>.<name>``), in the units a PLC program works in, so that the map's scaling has
work to do:

- ``Inputs`` (written by the bench): ``Lever`` Int16, a Siemens-style analog word (-27648 ..
  27648 for -100 .. +100 %), ``Mode`` Int16, ``Adaptive`` Boolean, ``DeltaRpm`` and ``Nth``
  Double (rpm), ``DeltaPhi`` Double (P/D), ``PlantAlive`` Boolean, ``BenchCycle`` UInt32, and per
  side (``Port``, ``Stbd``) ``ShaftSpeed`` and ``EngineSpeed`` (rev/s), ``Pitch`` (P/D),
  ``EngineTorque`` and ``ShaftTorque`` (N m), all Double;
- ``Outputs`` (read by the bench): ``Logic`` Int16 and per side ``Logic`` and ``SelectedPid``
  Int16, ``EngineSignal`` (0 .. 1) and ``PitchCommand`` (-1 .. 1) Double, fractions,
  ``ShaftSpeedSetpoint`` (rev/s), ``PitchSetpoint`` and ``PitchReduction`` (P/D) Double, and
  ``LeverRamped`` Float (%); each BadWaitingForInitialData until the program's first step;
- ``Heartbeat`` UInt16, +1 every scan while the program runs (wrapping), ``ScanCount`` and
  ``Overruns`` UInt32, ``CycleTime`` Double (s, simulated), and ``Run`` Boolean, writable: false puts the PLC in STOP
  (no scans, outputs and heartbeat frozen), as a PLC's mode switch does.

The program, each scan of ``--cycle`` simulated seconds (default the ship file's
``automation.cycle_time_s``; wall period the cycle over ``--time-scale``, on the PLC's own clock,
or with ``--sync`` once each time the bench writes its cycle count, ``Inputs.BenchCycle``: a PLC
isochronous with the bench, whose answer to a cycle's inputs is always in for the next): the paper's scheme
through the project's own blocks (``server_controller.ship_controller.ShipController``, compiled
as the bench's controller is), stepped by the cycle time with the inputs' lever, mode and
measurements, its tuning set from the inputs when they change. Like the bench's own controller
it holds its outputs (its integrators frozen) while the plant is not alive (``PlantAlive``),
while a measurement was never written, or while the bench has written nothing for 0.5 s (its
own watchdog of the bench). A restart is a cold start: the controller at lever 0 (no retentive
memory).
"""

from __future__ import annotations

import asyncio
import functools
import logging
import math
import signal
import sys
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Final, NamedTuple

import numpy as np
from asyncua import Server, ua

from opcua_gateway._endpoint import Endpoint, is_loopback, parse_endpoint
from opcua_gateway.server import start_listening
from protocol.catalogue import SIDES
from runtime.errors import UserError
from runtime.kernel_cache import compiled_with_notice
from runtime.pacing import DEFAULT_MAX_LAG_S, CollectorClock, OverrunLog, settle_garbage_collector
from server_controller.config import AutomationConfig
from server_controller.shaftline import ShaftlineOutputs, ShaftMeasurements
from server_controller.ship_controller import ShipController, compiles_first, make_controller

__all__ = ["DEFAULT_PLC_ENDPOINT", "DEMO_MAP", "NAMESPACE_URI", "DemoPlc", "PlcVariable", "plc_main", "plc_variables", "print_map"]

DEFAULT_PLC_ENDPOINT: Final = "opc.tcp://127.0.0.1:4841"  # beside a gateway's 4840
NAMESPACE_URI: Final = "urn:ship-propulsion-hil-bench:demo-plc"
DEMO_MAP: Final = Path(__file__).with_name("demo_plc_map.toml")
"""The map of this PLC for ``controller --external`` (a file of the package)."""

_log = logging.getLogger("opcua_gateway.plc")
_COMPILE_S: Final = 20  # the controller's code on a cold cache (s), as the bench's controller
_INPUT_TIMEOUT_S: Final = 0.5  # no input written for longer (wall s): the bench is gone, the program holds
_LEVER_FULL: Final = 27648  # the analog word of +100 %
_SIDE_NAMES: Final = {"port": "Port", "stbd": "Stbd"}
_MEASURED: Final = ("ShaftSpeed", "Pitch", "EngineTorque", "ShaftTorque", "EngineSpeed")  # ShaftMeasurements' order


class PlcVariable(NamedTuple):
    """One variable of the demo PLC."""

    name: str  # DemoPLC.<folder>.<name>, the string NodeId
    variant: ua.VariantType
    writable: bool  # a client may write it
    description: str


def plc_variables() -> tuple[PlcVariable, ...]:
    """Every variable of the demo PLC (module docstring), inputs, outputs, then its own."""
    vt = ua.VariantType
    inputs = [
        PlcVariable("Inputs.Lever", vt.Int16, True, "Bridge lever, analog word: -27648 .. 27648 is -100 .. +100 %"),
        PlcVariable("Inputs.Mode", vt.Int16, True, "Propulsion mode: 0 cruising, 1 manoeuvring"),
        PlcVariable("Inputs.Adaptive", vt.Boolean, True, "Adaptive logics (slam start, crash stop) enabled"),
        PlcVariable("Inputs.DeltaRpm", vt.Double, True, "Slam start speed tolerance delta_rpm (rpm)"),
        PlcVariable("Inputs.Nth", vt.Double, True, "Crash stop threshold n_th (rpm)"),
        PlcVariable("Inputs.DeltaPhi", vt.Double, True, "Largest pitch reduction delta_phi (P/D)"),
        PlcVariable("Inputs.PlantAlive", vt.Boolean, True, "The bench sees its plant: the program may step"),
        PlcVariable("Inputs.BenchCycle", vt.UInt32, True, "The bench's cycle count: its life sign"),
    ]
    for side in SIDES:
        s = _SIDE_NAMES[side]
        inputs += [
            PlcVariable(f"Inputs.{s}.ShaftSpeed", vt.Double, True, f"{s} shaft speed n (rev/s)"),
            PlcVariable(f"Inputs.{s}.Pitch", vt.Double, True, f"{s} pitch phi (P/D)"),
            PlcVariable(f"Inputs.{s}.EngineTorque", vt.Double, True, f"{s} engine torque QE at the flange (N m)"),
            PlcVariable(f"Inputs.{s}.ShaftTorque", vt.Double, True, f"{s} shaft torque QS (N m)"),
            PlcVariable(f"Inputs.{s}.EngineSpeed", vt.Double, True, f"{s} engine speed (rev/s)"),
        ]
    outputs = [PlcVariable("Outputs.Logic", vt.Int16, False, "Logic in force, the most severe side's: 0 standard, 1 slam start, 2 crash stop")]
    for side in SIDES:
        s = _SIDE_NAMES[side]
        outputs += [
            PlcVariable(f"Outputs.{s}.Logic", vt.Int16, False, f"{s} logic in force"),
            PlcVariable(f"Outputs.{s}.EngineSignal", vt.Double, False, f"{s} governor signal S (0 .. 1)"),
            PlcVariable(f"Outputs.{s}.PitchCommand", vt.Double, False, f"{s} pitch command u_pitch (-1 .. 1)"),
            PlcVariable(f"Outputs.{s}.ShaftSpeedSetpoint", vt.Double, False, f"{s} shaft speed setpoint (rev/s)"),
            PlcVariable(f"Outputs.{s}.PitchSetpoint", vt.Double, False, f"{s} pitch setpoint (P/D)"),
            PlcVariable(f"Outputs.{s}.PitchReduction", vt.Double, False, f"{s} pitch reduction phi_r (P/D)"),
            PlcVariable(f"Outputs.{s}.SelectedPid", vt.Int16, False, f"{s} governor PID in force: 0 S1, 1 S2, 2 S3"),
            PlcVariable(f"Outputs.{s}.LeverRamped", vt.Float, False, f"{s} ramped lever of the speed channel (%)"),
        ]
    own = [
        PlcVariable("Heartbeat", vt.UInt16, False, "+1 every scan while the program runs"),
        PlcVariable("ScanCount", vt.UInt32, False, "Scans since the start"),
        PlcVariable("Overruns", vt.UInt32, False, "Scans that started after their deadline"),
        PlcVariable("CycleTime", vt.Double, False, "The program's cycle (s, simulated)"),
        PlcVariable("Run", vt.Boolean, True, "RUN (true) or STOP (false)"),
    ]
    return (*inputs, *outputs, *own)


_ZERO: Final = {ua.VariantType.Boolean: False, ua.VariantType.Float: 0.0, ua.VariantType.Double: 0.0}


def _waiting() -> ua.DataValue:
    """A variable's value before anything was written or computed."""
    return ua.DataValue(ua.Variant(None, ua.VariantType.Null), StatusCode=ua.StatusCode(ua.StatusCodes.BadWaitingForInitialData))


@dataclass
class _Scan:
    """The program's state between scans."""

    count: int = 0
    stepped: int = 0  # scans that stepped the controller
    overruns: int = 0
    heartbeat: int = 0
    last_input: float = -math.inf  # monotonic time an input was last written
    tuning: tuple[object, ...] = ()  # the tuning inputs last applied


class DemoPlc:
    """The demo PLC's address space and program on an asyncua server (module docstring)."""

    def __init__(self, server: Server, namespace: int, controller: ShipController, cycle_time_s: float) -> None:
        """The program of ``controller`` on the variables of ``namespace`` (added by :meth:`add_variables`)."""
        self._server = server
        self._aspace = server.iserver.aspace
        self._ns = namespace
        self._controller = controller
        self._cycle = cycle_time_s
        self._variables = {v.name: v for v in plc_variables()}
        self._ids = {name: ua.NodeId(f"DemoPLC.{name}", namespace) for name in self._variables}
        self._seen: dict[str, ua.DataValue] = {}  # each input's DataValue at the last scan
        self._received: set[str] = set()  # inputs written at least once
        self.scan = _Scan()

    async def add_variables(self) -> None:
        """The folders and variables, outputs waiting for the first step."""
        objects = self._server.nodes.objects
        root = await objects.add_folder(ua.NodeId("DemoPLC", self._ns), ua.QualifiedName("DemoPLC", self._ns))
        folders = {"": root}
        for name, variable in self._variables.items():
            *path, leaf = name.split(".")
            parent = root
            for depth in range(1, len(path) + 1):
                key = ".".join(path[:depth])
                if key not in folders:
                    folders[key] = await parent.add_folder(ua.NodeId(f"DemoPLC.{key}", self._ns), ua.QualifiedName(path[depth - 1], self._ns))
                parent = folders[key]
            initial = _ZERO.get(variable.variant, 0)
            node = await parent.add_variable(self._ids[name], ua.QualifiedName(leaf, self._ns), initial, variable.variant)
            await node.write_attribute(ua.AttributeIds.Description, ua.DataValue(ua.Variant(ua.LocalizedText(variable.description))))
            if variable.writable:
                await node.set_writable()
        for name in self._variables:
            if name.startswith(("Inputs.", "Outputs.")):
                await self._server.write_attribute_value(self._ids[name], _waiting())
        await self._write("Run", True)
        await self._write("CycleTime", self._cycle)
        await self._write("Heartbeat", 0)
        await self._write("ScanCount", 0)
        await self._write("Overruns", 0)
        self._seen = {name: self._read(name) for name in self._variables if name.startswith("Inputs.")}

    def _read(self, name: str) -> ua.DataValue:
        """A variable's DataValue, from the address space."""
        return self._aspace.read_attribute_value(self._ids[name], ua.AttributeIds.Value)

    def _value(self, name: str) -> object:
        """A variable's value, None if it has none."""
        dv = self._read(name)
        return dv.Value.Value if dv.Value is not None else None

    async def _write(self, name: str, value: object, stamp: datetime | None = None) -> None:
        """Set a variable (the program's own write, not a client's)."""
        variant = self._variables[name].variant
        when = datetime.now(timezone.utc) if stamp is None else stamp
        dv = ua.DataValue(ua.Variant(value, variant), SourceTimestamp=when, ServerTimestamp=when)
        await self._server.write_attribute_value(self._ids[name], dv)

    async def run(self, period_s: float, stop: asyncio.Event) -> None:
        """Scan every ``period_s`` wall seconds, on absolute deadlines, until ``stop``.

        A late scan is followed by the ones due at once, so that the program keeps its scans a
        simulated second as the bench keeps its cycles (``runtime.pacing.Pacer``); only beyond
        ``DEFAULT_MAX_LAG_S`` behind does it start again from now.
        """
        loop = asyncio.get_running_loop()
        settle_garbage_collector()  # the address space's 10^5 objects never traversed again: no stall of a scan
        deadline = loop.time()
        explain = OverrunLog()
        with CollectorClock() as collector:
            while not stop.is_set():
                started, collected = loop.time(), collector.spent_s
                await self.scan_once()
                deadline += period_s
                delay = deadline - loop.time()
                if delay < 0.0:  # late: the next scans run at once until the schedule is kept again, as the bench's
                    self.scan.overruns += 1
                    said = (
                        f"overrun at scan {self.scan.count}: {1e3 * -delay:.1f} ms late, the scan ran "
                        f"{1e3 * (loop.time() - started):.1f} ms of a {1e3 * period_s:.4g} ms period "
                        f"(garbage collector {1e3 * (collector.spent_s - collected):.1f} ms of it)"
                    )
                    if (line := explain.note(loop.time(), said)) is not None:
                        _log.warning("%s", line)
                    if -delay > max(DEFAULT_MAX_LAG_S, period_s):  # far behind: start again from now rather than race
                        deadline = loop.time()
                    delay = 0.0
                try:
                    await asyncio.wait_for(stop.wait(), delay)
                except asyncio.TimeoutError:
                    pass

    async def run_synchronous(self, stop: asyncio.Event) -> None:
        """Scan once each time the bench's cycle count (``Inputs.BenchCycle``) changes, until ``stop``: isochronous with the bench."""
        settle_garbage_collector()
        tick = asyncio.Event()
        last: list[object] = [None]

        async def on_cycle(_handle: int, dv: ua.DataValue) -> None:  # in the bench's Write, before the scan
            value = dv.Value.Value if dv.Value is not None else None
            if value is not None and value != last[0]:
                last[0] = value
                tick.set()

        status, handle = self._aspace.add_datachange_callback(self._ids["Inputs.BenchCycle"], ua.AttributeIds.Value, on_cycle)
        status.check()
        try:
            while not stop.is_set():
                waiting = [asyncio.ensure_future(tick.wait()), asyncio.ensure_future(stop.wait())]
                await asyncio.wait(waiting, return_when=asyncio.FIRST_COMPLETED)
                for task in waiting:
                    task.cancel()
                if tick.is_set() and not stop.is_set():
                    tick.clear()
                    await self.scan_once()
        finally:
            self._aspace.delete_datachange_callback(handle)

    async def scan_once(self) -> None:
        """One scan of the program (module docstring)."""
        now = time.monotonic()
        for name, before in self._seen.items():
            dv = self._read(name)
            if dv is not before:  # a client wrote it since the last scan
                self._seen[name] = dv
                self._last_written(name, dv, now)
        if self._value("Run") is not True:
            return
        scan = self.scan
        scan.count += 1
        scan.heartbeat = (scan.heartbeat + 1) % 65536
        stamp = datetime.now(timezone.utc)
        meas = self._measurements()
        alive = self._value("Inputs.PlantAlive") is True and now - scan.last_input < _INPUT_TIMEOUT_S
        if alive and meas is not None:
            self._apply_tuning()
            lever = float(self._number("Inputs.Lever", 0)) * 100.0 / _LEVER_FULL
            mode = int(self._number("Inputs.Mode", 0))
            out = self._controller.step(self._cycle, np.asarray([lever]), np.asarray([mode]), meas)
            await self._put_outputs(out, stamp)
            scan.stepped += 1
        await self._write("Heartbeat", scan.heartbeat, stamp)
        await self._write("ScanCount", scan.count % 2**32, stamp)
        await self._write("Overruns", scan.overruns % 2**32, stamp)

    def _last_written(self, name: str, dv: ua.DataValue, now: float) -> None:
        """Note a client's write of an input."""
        if dv.Value is not None and dv.Value.Value is not None:
            self._received.add(name)
            self.scan.last_input = now

    def _number(self, name: str, default: float) -> float:
        """An input's number, ``default`` if never written."""
        value = self._value(name) if name in self._received else None
        return float(value) if isinstance(value, (int, float)) else default

    def _measurements(self) -> ShaftMeasurements | None:
        """The measurements (SI, (1, 2)), None while one was never written."""
        columns = []
        for quantity in _MEASURED:
            names = [f"Inputs.{_SIDE_NAMES[side]}.{quantity}" for side in SIDES]
            if any(name not in self._received for name in names):
                return None
            columns.append(np.asarray([[float(self._value(name)) for name in names]]))  # type: ignore[arg-type]
        return ShaftMeasurements(*columns)

    def _apply_tuning(self) -> None:
        """Hand the controller the tuning inputs that changed (between two steps, as the bench does)."""
        names = ("Inputs.DeltaRpm", "Inputs.Nth", "Inputs.DeltaPhi", "Inputs.Adaptive")
        values = tuple(self._value(n) if n in self._received else None for n in names)
        if values == self.scan.tuning:
            return
        delta_rpm, n_th, delta_phi, adaptive = values
        self._controller.set_tuning(
            delta_rpm=float(delta_rpm) if isinstance(delta_rpm, (int, float)) else None,
            threshold_rpm=float(n_th) if isinstance(n_th, (int, float)) else None,
            delta_phi=float(delta_phi) if isinstance(delta_phi, (int, float)) else None,
            adaptive=adaptive if isinstance(adaptive, bool) else None,
        )
        self.scan.tuning = values

    async def _put_outputs(self, out: ShaftlineOutputs, stamp: datetime) -> None:
        """The step's outputs on the output variables (SI, the PLC's units)."""
        logic = [int(v) for v in out.logic[0].tolist()]
        await self._write("Outputs.Logic", max(logic), stamp)
        for i, side in enumerate(SIDES):
            s = f"Outputs.{_SIDE_NAMES[side]}"
            await self._write(f"{s}.Logic", logic[i], stamp)
            await self._write(f"{s}.EngineSignal", float(out.engine_signal[0, i]), stamp)
            await self._write(f"{s}.PitchCommand", float(out.pitch_command[0, i]), stamp)
            await self._write(f"{s}.ShaftSpeedSetpoint", float(out.shaft_speed_setpoint[0, i]), stamp)
            await self._write(f"{s}.PitchSetpoint", float(out.pitch_setpoint[0, i]), stamp)
            await self._write(f"{s}.PitchReduction", float(out.pitch_reduction[0, i]), stamp)
            await self._write(f"{s}.SelectedPid", int(out.selected[0, i]), stamp)
            await self._write(f"{s}.LeverRamped", float(out.lever_speed_ramped[0, i]), stamp)


def plc_main(
    *,
    endpoint: str = DEFAULT_PLC_ENDPOINT,
    ship: Path | None = None,
    cycle: float | None = None,
    time_scale: float = 1.0,
    model: str = "compiled",
    sync: bool = False,
) -> int:
    """Serve the demo PLC and run its program until SIGINT/SIGTERM; 0 on a clean stop.

    ``sync``: a scan each bench cycle (``DemoPlc.run_synchronous``) instead of on its own clock.

    Raises:
        UserError: a bad endpoint, ship file, cycle or time scale, or a port in use.
    """
    from server_controller.tag_server import load_automation

    try:
        where = parse_endpoint(endpoint)
    except ValueError as error:
        raise UserError(str(error)) from None
    if not 0.0 < time_scale <= 1000.0:
        raise UserError(f"--time-scale {time_scale:g}: give a number above 0, at most 1000")
    automation = load_automation(ship, cycle)
    _setup_logging()
    make = functools.partial(make_controller, model, automation)  # type: ignore[arg-type]
    controller = compiled_with_notice(_log, "demo PLC", _COMPILE_S, make) if compiles_first(model) else make()
    return asyncio.run(_serve(where, automation, controller, time_scale, sync))


def _setup_logging() -> None:
    """The PLC's lines on stderr, prefixed; asyncua's own only when critical."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("hil-bench opcua-plc: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.INFO)
    logging.getLogger("asyncua").setLevel(logging.CRITICAL)


async def _serve(where: Endpoint, automation: AutomationConfig, controller: ShipController, time_scale: float, sync: bool) -> int:
    """Build the server, listen, scan until a stop signal."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(number, stop.set)
    server = Server()
    await server.init()
    server.set_endpoint(where.url)
    server.set_server_name("ship propulsion HIL bench: demo PLC")
    await server.set_application_uri("urn:ship-propulsion-hil-bench:opcua-plc")
    server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
    server.set_identity_tokens([ua.AnonymousIdentityToken])
    namespace = await server.register_namespace(NAMESPACE_URI)
    plc = DemoPlc(server, namespace, controller, automation.cycle_time_s)
    await plc.add_variables()
    await start_listening(server, where)
    period = automation.cycle_time_s / time_scale
    clock = "once per bench cycle (Inputs.BenchCycle)" if sync else f"on its own clock (wall {period * 1e3:.4g} ms)"
    try:
        _log.info(
            "serving at %s (namespace %s, index %d): the ship's propulsion control, scan %.4g ms %s; "
            "its map: hil-bench opcua-plc --print-map",
            where.url, NAMESPACE_URI, namespace, automation.cycle_time_s * 1e3, clock,
        )
        if not is_loopback(where.host):
            _log.warning("%s is not loopback: whoever reaches it may write the PLC's inputs", where.host)
        await (plc.run_synchronous(stop) if sync else plc.run(period, stop))
    finally:
        await server.stop()
    scan = plc.scan
    _log.info("stopped: %d scans, %d stepped the controller, %d overruns", scan.count, scan.stepped, scan.overruns)
    return 0


def print_map() -> int:
    """Write the demo PLC's map to stdout; 0."""
    sys.stdout.write(DEMO_MAP.read_text())
    return 0
