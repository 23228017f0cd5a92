"""Sub-commands of the operator's tools: panel, log, log-convert, replay."""

from __future__ import annotations

import argparse
from pathlib import Path

from hil_bench.cli_bench import add_network, keep_count, network_of, size_bytes

__all__ = ["add_panel_commands"]


def _positive_float(text: str) -> float:
    """A number > 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def _add_connection(p: argparse.ArgumentParser) -> None:
    """--bench and --connect, as every bench client takes them."""
    p.add_argument("--bench", default="bench", metavar="ID", help="bench id (default: bench)")
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable; default: the controller's)",
    )
    add_network(p)


def _panel(args: argparse.Namespace) -> int:
    from dashboard_tui.panel import run_panel

    return run_panel(
        args.bench,
        args.connect,
        args.log,
        log_max_bytes=args.log_max_bytes,
        log_keep=args.log_keep,
        refresh_hz=args.refresh,
        network=network_of(args),
        role_logs=dict(args.role_log or ()),
    )


def _role_log(text: str) -> tuple[str, Path]:
    """A --role-log ROLE=FILE (argparse type)."""
    from dashboard_tui.role_logs import parse_role_log_option

    try:
        return parse_role_log_option(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _log(args: argparse.Namespace) -> int:
    from dashboard_tui.logcli import run_logger_command

    return run_logger_command(
        out=args.out,
        bench=args.bench,
        connect=args.connect,
        pattern=args.pattern,
        duration_s=args.duration,
        max_bytes=args.max_bytes,
        keep=args.keep,
        events=not args.no_events,
        plant_frames=not args.no_plant_frames,
        network=network_of(args),
    )


def _log_convert(args: argparse.Namespace) -> int:
    from dashboard_tui.convert import run_convert_command

    return run_convert_command(args.files, args.wide, time_base=args.time, resolution_s=args.resolution)


def _replay(args: argparse.Namespace) -> int:
    from dashboard_tui.panel import run_replay

    return run_replay(args.file, args.speed, refresh_hz=args.refresh)


def add_panel_commands(sub: argparse._SubParsersAction) -> None:
    """Register panel, log, log-convert and replay on the top-level sub-parser."""
    p = sub.add_parser(
        "panel",
        help="the operator panel of a running bench (lever, trends, tags, alarms)",
        description="Terminal operator panel: telegraph lever, mode, trends, live tag table, alarms and events, "
        "tuning editor. Keys are listed at the bottom of the screen.",
    )
    _add_connection(p)
    p.add_argument("--log", type=Path, default=None, metavar="FILE", help="also log every exchanged tag to this CSV")
    p.add_argument(
        "--log-max-bytes", type=size_bytes, default=None, metavar="SIZE", help="rotate the log past SIZE (e.g. 50M)"
    )
    p.add_argument(
        "--log-keep", type=keep_count, default=None, metavar="N",
        help="keep the newest N parts of a rotated log, removing the oldest (default: all)",
    )
    p.add_argument("--refresh", type=_positive_float, default=5.0, metavar="HZ", help="screen refresh rate (default 5)")
    p.add_argument(
        "--role-log",
        type=_role_log,
        action="append",
        default=None,
        metavar="ROLE=FILE",
        help="follow a role's log file (a controller or plant started with --log-file): its lines in the events "
        "pane, its start in the header (repeatable; up gives its panel both)",
    )
    p.set_defaults(handler=_panel)

    p = sub.add_parser(
        "log",
        help="log every exchanged tag and event of a bench to a long CSV (headless)",
        description="Record every DataValue published on hil/<bench>/tag/**, every field/* and diag/plant/* value "
        "of the plant frames at the plant's rate (rows keyed hil/<bench>/frame/plant/<path>), and the events and "
        "liveliness changes, to a CSV with the columns recv_time,key,value,status,source_ts,server_ts,seq, plus a "
        "side file FILE.meta.json. Stops after --duration or on SIGINT/SIGTERM, with every row flushed.",
    )
    _add_connection(p)
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="CSV file to write")
    p.add_argument("--duration", type=_positive_float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--pattern", default="**", metavar="P", help="tag path pattern, zenoh wildcards (default **)")
    p.add_argument("--max-bytes", type=size_bytes, default=None, metavar="SIZE", help="rotate past SIZE (e.g. 50M)")
    p.add_argument(
        "--keep", type=keep_count, default=None, metavar="N",
        help="keep the newest N parts of a rotated log, removing the oldest (default: all)",
    )
    p.add_argument("--no-events", action="store_true", help="log tag samples only")
    p.add_argument(
        "--no-plant-frames", action="store_true", help="log the cycle's tag values only, not the plant's every step"
    )
    p.set_defaults(handler=_log)

    p = sub.add_parser(
        "log-convert",
        help="turn a long tag log into a wide CSV: one column per tag",
        description="Convert a tag log to one row per distinct time and one column per tag path, each tag's "
        "latest value held until it changes (sample and hold). Rotated parts may be given in order.",
    )
    p.add_argument("files", type=Path, nargs="+", metavar="FILE", help="tag log CSV(s), in order")
    p.add_argument("--wide", type=Path, required=True, metavar="OUT", help="wide CSV to write")
    p.add_argument(
        "--time",
        choices=("source", "recv", "server"),
        default="source",
        help="time axis: the values' source timestamps (default), the logger's receive times, or server timestamps",
    )
    p.add_argument(
        "--resolution",
        type=_positive_float,
        default=0.001,
        metavar="S",
        help="times closer than this are one row (s, default 0.001)",
    )
    p.set_defaults(handler=_log_convert)

    p = sub.add_parser(
        "replay",
        help="play a tag log back into the panel, read-only",
        description="Show a recorded tag log in the operator panel at --speed times real time. Writes are disabled.",
    )
    p.add_argument("file", type=Path, metavar="FILE", help="tag log CSV (the first part if rotated)")
    p.add_argument("--speed", type=_positive_float, default=1.0, metavar="X", help="playback speed (default 1)")
    p.add_argument("--refresh", type=_positive_float, default=5.0, metavar="HZ", help="screen refresh rate (default 5)")
    p.set_defaults(handler=_replay)
