"""Sub-commands of the real-time HIL bench: controller, plant, up, and the tag client tools.

Argument parsing only; the work is in ``hil_bench.bench`` (the processes) and ``hil_bench.tools`` (the tag tools). Shared connection flags are
added in one place (``_add_bench``, ``_add_connect``), as zenoh-python's examples do.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hil_bench.up import default_log_path
from runtime.switch import import_models_as
from protocol.keys import DEFAULT_BENCH, PATTERN_SYNTAX
from protocol.session import DEFAULT_CONTROLLER_ENDPOINT, DEFAULT_ROUTER_ENDPOINT, Network

__all__ = ["add_bench_commands", "add_network", "keep_count", "network_of", "size_bytes"]

# Ours: the bench logs about 2.2 GB an hour (4,600 rows a second of some 130 bytes, measured, the
# plant's field values at its rate included); parts of 100 MiB (under 3 minutes) and the newest 30
# of them bound a forgotten `up` to 3 GiB, about an hour and a half.
_UP_LOG_MAX_BYTES = 100 * 1024**2
_UP_LOG_KEEP = 30
_DEFAULT_TIMEOUT_S = 3.0  # the tools' wait for the server (s); hil_bench.tools.DEFAULT_TIMEOUT_S
_DEFAULT_OPCUA_ENDPOINT = "opc.tcp://127.0.0.1:4840"  # opcua_gateway.DEFAULT_ENDPOINT, without importing asyncua here
_DEFAULT_PLC_ENDPOINT = "opc.tcp://127.0.0.1:4841"  # opcua_gateway.plc.DEFAULT_PLC_ENDPOINT


def _controller(args: argparse.Namespace) -> int:
    import_models_as(args.model)  # before hil_bench.bench imports the controller's models
    from hil_bench.bench import controller_main

    return controller_main(
        bench=args.bench,
        listen=args.listen,
        connect=args.connect or (),
        ship=args.ship,
        time_scale=args.time_scale,
        cycle=args.cycle,
        retain=args.retain,
        field_timeout=args.field_timeout,
        field_lost=args.field_lost,
        rt_priority=args.rt_priority,
        spin=args.spin_ms / 1e3,
        network=network_of(args),
        model=args.model,
        log_file=args.log_file,
        external=args.external,
        plc_map=args.map,
    )


def _plant(args: argparse.Namespace) -> int:
    import_models_as(args.model)  # before hil_bench.bench imports the plant's models
    from hil_bench.bench import plant_main

    return plant_main(
        bench=args.bench,
        connect=args.connect,
        ship=args.ship,
        time_scale=args.time_scale,
        step=args.step,
        command_timeout=args.command_timeout,
        command_lost=args.command_lost,
        rt_priority=args.rt_priority,
        spin=args.spin_ms / 1e3,
        network=network_of(args),
        model=args.model,
        fmu=args.fmu,
        fmu_map=args.map,
        route_wait=args.route_wait,
        log_file=args.log_file,
    )


def _up(args: argparse.Namespace) -> int:
    from hil_bench.up import up_main

    log = None if args.no_log else (args.log or default_log_path(args.bench))
    return up_main(
        panel=not args.no_panel,
        bench=args.bench,
        listen=args.listen,
        ship=args.ship,
        time_scale=args.time_scale,
        log=log,
        network=network_of(args),
        fmu=args.fmu,
        fmu_map=args.map,
        log_max_bytes=args.log_max_bytes,
        log_keep=args.log_keep,
    )


def _router(args: argparse.Namespace) -> int:
    from hil_bench.bench import router_main

    return router_main(
        listen=args.listen or (), connect=args.connect or (), network=network_of(args), bench=args.bench
    )


def _tags(args: argparse.Namespace) -> int:
    from hil_bench.tools import tags_main

    return tags_main(
        args.pattern, bench=args.bench, connect=args.connect, timeout=args.timeout, network=network_of(args)
    )


def _read(args: argparse.Namespace) -> int:
    from hil_bench.tools import read_main

    return read_main(
        args.pattern, bench=args.bench, connect=args.connect, timeout=args.timeout, network=network_of(args)
    )


def _write(args: argparse.Namespace) -> int:
    from hil_bench.tools import write_main

    return write_main(
        args.tag, args.value, bench=args.bench, connect=args.connect, timeout=args.timeout, network=network_of(args)
    )


def _watch(args: argparse.Namespace) -> int:
    from hil_bench.tools import watch_main

    return watch_main(
        args.pattern,
        bench=args.bench,
        connect=args.connect,
        timeout=args.timeout,
        count=args.count,
        network=network_of(args),
        cycle=args.cycle,
    )


def _fault(args: argparse.Namespace) -> int:
    from hil_bench.tools import fault_main

    return fault_main(
        args.words, bench=args.bench, connect=args.connect, timeout=args.timeout, network=network_of(args)
    )


def _opcua_server(args: argparse.Namespace) -> int:
    from opcua_gateway.server import gateway_main

    return gateway_main(
        endpoint=args.endpoint,
        bench=args.bench,
        connect=args.connect,
        timeout=args.timeout,
        network=network_of(args),
    )


def _opcua_plc(args: argparse.Namespace) -> int:
    if args.print_map:
        from opcua_gateway.plc import print_map

        return print_map()
    import_models_as(args.model)  # before the demo PLC imports the controller's models
    from opcua_gateway.plc import plc_main

    return plc_main(
        endpoint=args.endpoint, ship=args.ship, cycle=args.cycle, time_scale=args.time_scale, model=args.model, sync=args.sync
    )


def _opcua_user(args: argparse.Namespace) -> int:
    from opcua_gateway._users import opcua_user_main

    return opcua_user_main(args.directory, args.name, role=args.role, certificate=args.certificate)


def _make_certs(args: argparse.Namespace) -> int:
    from hil_bench.bench import make_certs_main

    return make_certs_main(
        args.directory, hosts=args.host or None, days=args.days, force=args.force, kind=args.kind, bench=args.bench
    )


def size_bytes(text: str) -> int:
    """A size in bytes, with an optional k, M or G suffix (powers of 1024), at least 1 KiB (argparse type)."""
    units = {"k": 1024, "m": 1024**2, "g": 1024**3}
    number, factor = (text[:-1], units[text[-1].lower()]) if text and text[-1].lower() in units else (text, 1)
    try:
        value = int(float(number) * factor)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a size such as 50M") from None
    if value < 1024:
        raise argparse.ArgumentTypeError(f"{text!r}: the size limit must be at least 1k")
    return value


def keep_count(text: str) -> int | None:
    """How many parts of a rotated log to keep: a whole number from 1, or 0 for all (None) (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of files") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text}: keep 1 file or more, or 0 for all")
    return value or None


def network_of(args: argparse.Namespace) -> Network:
    """The --mode, --secure, --config and --insecure of a command."""
    return Network(
        secure=args.secure, config_file=args.config, mode=getattr(args, "mode", "peer"), insecure=args.insecure
    )


def add_network(p: argparse.ArgumentParser, *, client: bool = True) -> None:
    """--secure, --config and --insecure (and --mode unless ``client`` is False), for commands that join a bench's network."""
    if client:
        p.add_argument(
            "--mode",
            choices=("peer", "client"),
            default="peer",
            help="zenoh mode: peer (default), or client to reach the bench through a router (routers forward "
            "for clients, not between peers)",
        )
    p.add_argument(
        "--secure",
        type=Path,
        default=None,
        metavar="DIR",
        help="secure mode: TLS with mutual authentication and rights by certificate, from a make-certs DIR",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="a zenoh JSON5 configuration merged over the bench's defaults (a site's own network)",
    )
    p.add_argument(
        "--insecure",
        action="store_true",
        help="without --secure, listen beyond loopback anyway: plain mode has no authentication, whoever reaches "
        "the port may read and drive the bench",
    )


def _add_client(p: argparse.ArgumentParser) -> None:
    """The options of every client of a running bench: --bench, the network (--connect and friends), --timeout."""
    _add_bench(p)
    _add_connect(p)
    _add_timeout(p)


def _add_bench(p: argparse.ArgumentParser) -> None:
    """--bench, shared by every bench command."""
    p.add_argument("--bench", default=DEFAULT_BENCH, metavar="ID", help=f"bench id (default {DEFAULT_BENCH})")


def _add_connect(p: argparse.ArgumentParser) -> None:
    """--connect and --timeout, shared by the plant and the client tools."""
    p.add_argument(
        "--connect",
        default=None,
        metavar="ENDPOINT",
        help=f"the controller's zenoh endpoint (default {DEFAULT_CONTROLLER_ENDPOINT}, tls/ with --secure)",
    )
    add_network(p)


def _add_timeout(p: argparse.ArgumentParser) -> None:
    """--timeout of the client tools."""
    p.add_argument(
        "--timeout",
        type=float,
        default=_DEFAULT_TIMEOUT_S,
        metavar="S",
        help=f"seconds to wait for the server (default {_DEFAULT_TIMEOUT_S:g})",
    )


def _add_watchdog(p: argparse.ArgumentParser, name: str, what: str, stale: float, lost: float) -> None:
    """The watchdog's two timeouts of a role (runtime.watchdog), wall-clock seconds."""
    p.add_argument(
        f"--{name}-timeout",
        type=float,
        default=None,
        metavar="S",
        help=f"{what} older than S are stale: alarm, outputs held (default {stale:g})",
    )
    p.add_argument(
        f"--{name}-lost",
        type=float,
        default=None,
        metavar="S",
        help=f"{what} older than S are lost, BadNoCommunication (default {lost:g})",
    )


_MAX_TIME_SCALE = 1000.0  # the roles' bound (TagServerConfig, PlantRunnerConfig)


def _time_scale(text: str) -> float:
    """A --time-scale K: a number above 0, at most 1000 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 < value <= _MAX_TIME_SCALE:
        raise argparse.ArgumentTypeError(
            f"{text} is not a time scale: K simulated seconds per wall second, above 0 and at most "
            f"{_MAX_TIME_SCALE:g} (1: the wall clock's pace)"
        )
    return value


def _add_run(p: argparse.ArgumentParser) -> None:
    """--ship and --time-scale, shared by the roles and up."""
    p.add_argument(
        "--ship",
        type=Path,
        default=None,
        metavar="SHIP",
        help="a ship file (TOML), or an installed ship by name (hil-bench ships lists them); default: frigate",
    )
    p.add_argument(
        "--time-scale",
        type=_time_scale,
        default=1.0,
        metavar="K",
        help="run K times faster than the wall clock (simulated steps unchanged; default 1)",
    )


def _add_fmu(p: argparse.ArgumentParser) -> None:
    """--fmu and --map: a co-simulation FMU as the plant's model (client_plant.fmu_plant)."""
    p.add_argument(
        "--fmu", type=Path, default=None, metavar="MODEL.fmu",
        help="step this FMI 2.0/3.0 co-simulation FMU (fmpy) in place of the built-in ship model",
    )
    p.add_argument(
        "--map", type=Path, default=None, metavar="MAP.toml",
        help="with --fmu: which FMU input takes which ctrl/* command, which output feeds which field/* tag",
    )


def _add_model(p: argparse.ArgumentParser, default: str, what: str) -> None:
    """--model, for the two cyclic roles: the compiled kernel or the numpy reference."""
    p.add_argument("--model", choices=("compiled", "numpy"), default=default, help=what)


def _add_log_file(p: argparse.ArgumentParser) -> None:
    """--log-file, for the two cyclic roles (what `up` gives them while its panel has the terminal)."""
    p.add_argument(
        "--log-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="append the log lines to FILE, each with its UTC time and level, instead of writing them to stderr",
    )


def _add_rt_priority(p: argparse.ArgumentParser) -> None:
    """--rt-priority, for the two cyclic roles."""
    p.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="N",
        help="run the loop under SCHED_FIFO at priority N (1-99) with memory locked; needs root or CAP_SYS_NICE",
    )


_MAX_SPIN_MS = 5.0  # runtime.process.ProcessConfig.spin_s's bound, in the flag's unit


def _spin_ms(text: str) -> float:
    """A --spin-ms value: 0 to 5 ms."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of milliseconds: {text!r}") from None
    if not 0.0 <= value <= _MAX_SPIN_MS:
        raise argparse.ArgumentTypeError(f"{text} ms is outside 0 to {_MAX_SPIN_MS:g} ms")
    return value


def _add_spin(p: argparse.ArgumentParser, default_ms: float) -> None:
    """--spin-ms, for the two cyclic roles."""
    p.add_argument(
        "--spin-ms",
        type=_spin_ms,
        default=default_ms,
        metavar="MS",
        help=f"wake MS ms before each cycle's deadline and wait out the rest on the clock: the cycle then starts "
        f"within microseconds instead of an idle core's 0.1-0.5 ms wake-up; costs that share of a core "
        f"(0 to 5, less than half the wall period; default {default_ms:g})",
    )


def add_bench_commands(sub: argparse._SubParsersAction) -> None:
    """Register the bench commands on the top-level sub-parser."""
    p = sub.add_parser("controller", help="the tag server: address space, services and the control cycle")
    _add_bench(p)
    p.add_argument(
        "--listen",
        default=None,
        metavar="ENDPOINT",
        help=f"zenoh endpoint to listen on (default {DEFAULT_CONTROLLER_ENDPOINT}, tls/ with --secure)",
    )
    p.add_argument(
        "--connect", action="append", metavar="ENDPOINT", help="zenoh endpoint to connect to, e.g. a router"
    )
    add_network(p)
    _add_run(p)
    p.add_argument("--cycle", type=float, default=None, metavar="S", help="control cycle time (s); default: ship file")
    p.add_argument(
        "--retain",
        type=Path,
        default=None,
        metavar="FILE",
        help="retentive memory: keep op/*, the governor signals and each side's logic in FILE, and on a restart "
        "within 60 s take over the commands the plant holds without a jump and an adaptive logic under way",
    )
    _add_watchdog(p, "field", "field data", 0.5, 3.0)
    _add_rt_priority(p)
    _add_spin(p, 0.0)
    _add_model(
        p, "compiled",
        "the controller's code: compiled (default; some 35 us a cycle, loaded from numba's cache in about a second) "
        "or the same source run uncompiled by Python and numpy (the readable reference, about 1 ms a cycle)",
    )
    _add_log_file(p)
    p.add_argument(
        "--external",
        default=None,
        metavar="URL",
        help="the control step is a PLC's program, an OPC UA server at opc.tcp://HOST:PORT: each cycle the bench "
        "writes the map's inputs to it and takes its outputs as ctrl/* (needs --map; try hil-bench opcua-plc)",
    )
    p.add_argument(
        "--map",
        type=Path,
        default=None,
        metavar="FILE",
        help="with --external: the TOML map of which PLC variable is which tag, and its scaling "
        "(hil-bench opcua-plc --print-map gives the demo PLC's)",
    )
    p.set_defaults(handler=_controller)

    p = sub.add_parser("plant", help="the real-time plant, a client of the tag server")
    _add_bench(p)
    _add_connect(p)
    _add_run(p)
    p.add_argument("--step", type=float, default=None, metavar="S", help="fixed physics step (s); default: ship file")
    _add_watchdog(p, "command", "commands", 0.5, 3.0)
    p.add_argument(
        "--route-wait",
        type=float,
        default=None,
        metavar="S",
        help="the first step waits up to S for the tag server to take the writes, so none is lost (default 2)",
    )
    _add_rt_priority(p)
    _add_spin(p, 0.0)
    _add_model(
        p, "compiled",
        "the plant's code: compiled (default, some 10 us a step) or the same source run uncompiled by Python "
        "(the readable reference, too slow for the real time)",
    )
    _add_fmu(p)
    _add_log_file(p)
    p.set_defaults(handler=_plant)

    p = sub.add_parser("router", help="a zenoh router, for benches, panels and loggers on several hosts")
    _add_bench(p)  # secure mode grants its rights on this bench's keys
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default {DEFAULT_ROUTER_ENDPOINT}, tls/ with --secure)",
    )
    p.add_argument("--connect", action="append", metavar="ENDPOINT", help="another router to link to, repeatable")
    add_network(p, client=False)
    p.set_defaults(handler=_router)

    p = sub.add_parser(
        "make-certs",
        help="create a CA and a certificate per role (controller, plant, panel, logger, router, opcua) for --secure",
        description="Write DIR/ca.pem, DIR/ca.key and DIR/<role>.pem|.key. Copy DIR without ca.key to every "
        "host of the bench and give --secure DIR to every command there. Every --host the bench is reached at "
        "must be named (the dialling side checks it).",
    )
    p.add_argument("directory", type=Path, metavar="DIR", help="directory to write the files to")
    p.add_argument(
        "--host",
        action="append",
        metavar="HOST",
        help="an IP address or DNS name a bench process is reached at, repeatable (loopback is always named)",
    )
    p.add_argument(
        "--bench",
        default=DEFAULT_BENCH,
        metavar="ID",
        help=f"the bench the certificates are for (default {DEFAULT_BENCH}): their rights are on its keys only, so "
        "one CA may serve several benches without either controlling the other",
    )
    p.add_argument("--days", type=int, default=825, metavar="N", help="validity in days (default 825)")
    p.add_argument("--force", action="store_true", help="replace the certificates already in DIR")
    p.add_argument(
        "--kind",
        choices=("all", "opcua"),
        default="all",
        help="all (default): the CA, every role's and the OPC UA certificates; opcua: only the OPC UA server's "
        "and client's (RSA, for opcua-server --secure), issued by the CA already in DIR",
    )
    p.set_defaults(handler=_make_certs)

    p = sub.add_parser("up", help="controller and real-time plant as child processes on loopback")
    _add_bench(p)
    p.add_argument("--no-panel", action="store_true", help="run headless, without the operator panel")
    p.add_argument(
        "--log",
        type=Path,
        default=None,
        metavar="FILE",
        help="tag log CSV of every exchanged tag (default: logs/<bench>-<UTC time>.csv)",
    )
    p.add_argument("--no-log", action="store_true", help="do not log the exchanged tags")
    p.add_argument(
        "--log-max-bytes",
        type=size_bytes,
        default=_UP_LOG_MAX_BYTES,
        metavar="SIZE",
        help="rotate the tag log past SIZE (e.g. 50M; default 100M, under 3 minutes of the bench)",
    )
    p.add_argument(
        "--log-keep",
        type=keep_count,
        default=_UP_LOG_KEEP,
        metavar="N",
        help=f"keep the newest N parts, removing the oldest (0: all; default {_UP_LOG_KEEP}: 3G, about 1.5 hours)",
    )
    p.add_argument(
        "--listen",
        default=None,
        metavar="ENDPOINT",
        help=f"the controller's endpoint (default {DEFAULT_CONTROLLER_ENDPOINT}, tls/ with --secure)",
    )
    add_network(p, client=False)
    _add_run(p)
    _add_fmu(p)
    p.set_defaults(handler=_up)

    tools = (
        ("tags", "browse: the tags matching PATTERN with type, access, unit and range", _tags),
        ("read", "read the current value of TAG, or of every tag matching PATTERN", _read),
        ("watch", "subscribe: one line per sample of the tags matching PATTERN", _watch),
    )
    for name, help_text, handler in tools:
        p = sub.add_parser(name, help=help_text)
        if name == "read":
            p.add_argument("pattern", metavar="TAG|PATTERN", help=f"a tag path, or a pattern: {PATTERN_SYNTAX}")
        else:
            p.add_argument(
                "pattern", nargs="?", default="**", metavar="PATTERN", help=f"default ** (every tag); {PATTERN_SYNTAX}"
            )
        if name == "watch":
            p.add_argument("--count", type=int, default=None, metavar="N", help="stop after N samples")
            p.add_argument(
                "--cycle",
                action="store_true",
                help="the cycle's values only (the tags' own keys); default: field/* and diag/plant/* at the plant's rate",
            )
        _add_client(p)
        p.set_defaults(handler=handler)

    p = sub.add_parser(
        "fault",
        help="inject a fault at the plant's field I/O: freeze, bias, bad, cut, delay; clear; list",
        description="Faults act in the plant, as a failing transmitter or link would. "
        "freeze TAG: the value sticks. bias TAG X: X (in the tag's unit) is added. bad TAG: the tag reports "
        "BadSensorFailure. cut SIDE: port or stbd stops writing its field tags and taking its commands. "
        "delay MS: every field write and command is held MS ms. clear [KIND [TARGET]]: clear faults. "
        "list: show them. TAG is a field/* path, e.g. field/port/shaft_speed.",
    )
    p.add_argument("words", nargs="+", metavar="FAULT", help="e.g. bias field/port/shaft_speed 5, or clear")
    _add_client(p)
    p.set_defaults(handler=_fault)

    p = sub.add_parser(
        "opcua-server",
        help="the bench as an OPC UA server: its catalogue as an address space, for SCADA and OPC UA clients",
        description="Join a bench as a zenoh client and serve its tags over OPC UA (asyncua): a folder per group, "
        "a Variable per tag at ns=2;s=<path> (browse path = tag path) with its unit, range and description; "
        "values keep the bench's StatusCode and timestamps; a write is the bench's acknowledged write and answered "
        "with its StatusCode. With --secure DIR: SignAndEncrypt endpoints only (Basic256Sha256 and the Aes policies), "
        "users by password or X.509 certificate (hil-bench opcua-user), operators write op/*, observers only read. "
        "Runs until Ctrl-C or SIGTERM.",
    )
    p.add_argument(
        "--endpoint",
        default=_DEFAULT_OPCUA_ENDPOINT,
        metavar="URL",
        help=f"OPC UA endpoint to serve, opc.tcp://HOST:PORT (default {_DEFAULT_OPCUA_ENDPOINT})",
    )
    _add_client(p)
    p.set_defaults(handler=_opcua_server)

    p = sub.add_parser(
        "opcua-plc",
        help="a demo PLC serving OPC UA whose program is the ship's propulsion control, for controller --external",
        description="An OPC UA server (security None, anonymous) with a PLC's variable set (inputs, outputs, "
        "heartbeat, a RUN/STOP switch) and a cyclic program on it: the paper's scheme through the bench's own "
        "controller blocks, stepped by the cycle time. Its map: --print-map. Runs until Ctrl-C or SIGTERM.",
    )
    p.add_argument(
        "--endpoint",
        default=_DEFAULT_PLC_ENDPOINT,
        metavar="URL",
        help=f"OPC UA endpoint to serve, opc.tcp://HOST:PORT (default {_DEFAULT_PLC_ENDPOINT})",
    )
    _add_run(p)
    p.add_argument("--cycle", type=float, default=None, metavar="S", help="the program's scan (s, simulated); default: ship file")
    _add_model(p, "compiled", "the program's code: compiled (default) or the same source run uncompiled")
    p.add_argument(
        "--sync",
        action="store_true",
        help="scan once per bench cycle, when the bench writes its cycle count (Inputs.BenchCycle, which the "
        "map must write, as --print-map's does), instead of on the PLC's own clock: isochronous with the bench",
    )
    p.add_argument("--print-map", action="store_true", help="print the map of this PLC for controller --external, and exit")
    p.set_defaults(handler=_opcua_plc)

    p = sub.add_parser(
        "opcua-user",
        help="add or replace a user of opcua-server --secure: a password (stored as a salted hash) or an X.509 certificate",
        description="With a password (asked twice on a terminal, else the first line of stdin): a line in "
        "DIR/opcua-users/passwords. With --certificate: DIR/opcua-users/NAME.pem|.key, signed by the CA in DIR "
        "(needs ca.key). An operator reads and writes op/*, an observer only reads.",
    )
    p.add_argument("directory", type=Path, metavar="DIR", help="the make-certs directory opcua-server --secure is given")
    p.add_argument("name", metavar="NAME", help="user name: letters, digits, '-', '_', '.'")
    p.add_argument("--role", choices=("operator", "observer"), required=True, help="the bench role of the user")
    p.add_argument("--certificate", action="store_true", help="issue an X.509 user certificate instead of a password")
    p.set_defaults(handler=_opcua_user)

    p = sub.add_parser("write", help="acknowledged write of VALUE to TAG; prints the StatusCode")
    p.add_argument("tag", metavar="TAG", help="tag path, e.g. op/lever")
    p.add_argument("value", metavar="VALUE", help="JSON value (50, true, \"text\") or an enumeration's name")
    _add_client(p)
    p.set_defaults(handler=_write)
