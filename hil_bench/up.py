"""`hil-bench up`: the controller, the plant and the operator panel (or the tag logger) as one bench that never leaves a process behind.

``up_main`` starts both roles as child processes on loopback (each in a session of its own,
so a terminal's Ctrl-C reaches only this parent) and the panel as a third child in the
foreground, on the same terminal (headless, the tag logger, in a session of its own too, its
lines on the terminal). It watches them, and on SIGINT (also the panel's, when the operator
quits it), SIGTERM, SIGHUP (the terminal closed: a window shut, an SSH link dropped, a tmux
session killed), the end of any child (it failed) or an exception of its own, it stops them
by PID, one after the other: the plant, then the panel or logger once the plant's last steps
are logged, then the controller; each SIGTERM, then SIGKILL after a grace period.

If `up` itself is killed outright (SIGKILL), nothing of it runs to stop them: each child has
its PID in ``PARENT_ENV`` and binds itself to it at start (``runtime.signals.bind_to_parent``,
Linux's parent-death signal), so the kernel sends it SIGTERM the moment `up` dies, and it stops
as on any SIGTERM, its session closed and its log flushed.
"""

from __future__ import annotations

import errno
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Final

from pydantic import ValidationError

from runtime.errors import UserError, describe_validation_error
from runtime.signals import PARENT_ENV, stop_on_signals
from runtime.spawn import child_command, child_env
from dashboard_tui.taglog import SETTLE_MOST_S
from protocol.security import CA_KEY
from protocol.errors import ProtocolError
from protocol.keys import DEFAULT_BENCH
from protocol.session import Network, validate_endpoint

__all__ = ["default_log_path", "role_log_path", "up_main"]

_GRACE_S: Final = 5.0  # ours: a child closes its zenoh session in well under a second
_POLL_S: Final = 0.2  # how often `up` looks at its children (s)
_ROLES: Final = ("controller", "plant")
_LOGGING: Final = ("panel", "logger")  # the foreground child: it writes the tag log
_STOP_ORDER: Final = ("plant", *_LOGGING, "controller")
_LISTEN_WAIT_S: Final = 120.0  # longest wait for the controller to listen before the others start anyway (s)
_LISTEN_POLL_S: Final = 0.05  # how often `up` tries the controller's port meanwhile (s)
_LAST_LINES: Final = 8  # of a role that failed, the lines of its log shown on the terminal


def default_log_path(bench: str) -> Path:
    """Where `up` logs by default: logs/<bench>-<UTC time>.csv in the working directory."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("logs") / f"{bench}-{stamp}.csv"


def role_log_path(log: Path, role: str) -> Path:
    """Where a role writes its log lines while `up`'s panel has the terminal: beside the tag log, ``<stem>.<role>.log``."""
    return log.with_name(f"{log.stem}.{role}.log")


def up_main(
    *,
    panel: bool = True,
    bench: str = DEFAULT_BENCH,
    listen: str | None = None,
    ship: Path | None = None,
    time_scale: float = 1.0,
    log: Path | None = None,
    network: Network | None = None,
    fmu: Path | None = None,
    fmu_map: Path | None = None,
    role_logs: Path | None = None,
    log_max_bytes: int | None = None,
    log_keep: int | None = None,
) -> int:
    """Controller and plant as child processes, the panel in the foreground; stop all on exit.

    The panel (or, headless, the tag logger) is a child too, on the same terminal: quitting
    the panel stops the bench. With ``log`` every exchanged tag goes to that CSV. With the
    panel, the roles write their output to ``role_log_path(role_logs or log, role)`` (never
    over the panel), and the panel shows their lines in its events pane. ``log_max_bytes`` and
    ``log_keep``: the tag log's rotation (size of a part, parts kept; None: no limit).

    Returns:
        0 after a stop by signal or by quitting the panel, 1 if a role ended by itself or the
        panel (or the logger) with an error.
    """
    net = network or Network()
    listen = listen or net.default_listen("controller")[0]
    connect = _loopback_of(listen)
    _check_network(net, bench, listen)
    _check_roles(bench, listen, connect, ship, time_scale, net)
    _check_port_free(listen)
    if net.secure is not None and (net.secure / CA_KEY).exists():
        _say(
            f"hil-bench up: warning: {net.secure / CA_KEY} is in the secure directory: whoever can read it can "
            "issue a certificate of any role; keep the CA's key off the bench's hosts (make-certs: copy the "
            "directory without it)"
        )
    plant_args = _fmu_args(fmu, fmu_map)  # checked before anything starts
    common = ["--bench", bench, "--time-scale", repr(float(time_scale))]
    net_args = _network_args(net)
    if ship is not None:
        common += ["--ship", str(ship)]
    cli = child_command("hil_bench.cli")  # up's own code, not a tree in the working directory
    commands = {
        "controller": [*cli, "controller", "--listen", listen, *common, *net_args],
        "plant": [*cli, "plant", "--connect", connect, *common, *plant_args, *net_args],
    }
    log_args: list[str] = []
    files = {role: role_log_path(role_logs or log or default_log_path(bench), role) for role in _ROLES} if panel else {}
    for directory in {path.parent for path in (log, *files.values()) if path is not None}:
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise UserError(f"cannot create the log directory {directory}: {err.strerror}") from None
    _say(f"hil-bench up: bench {bench!r} on {listen}; Ctrl-C stops it")
    if log is not None:
        rotation = _rotation_text(log_max_bytes, log_keep)
        _say(f"hil-bench up: logging every exchanged tag to {log}{rotation}")
        log_args = ["--log", str(log)]
    children: dict[str, subprocess.Popen[bytes]] = {}
    foreground = None
    sizes = [] if log_max_bytes is None else [str(log_max_bytes)]
    keeps = [] if log_keep is None else [str(log_keep)]
    if panel:
        followed = [f"--role-log={role}={path}" for role, path in files.items()]
        rotate = [*(["--log-max-bytes", *sizes] if sizes else []), *(["--log-keep", *keeps] if keeps else [])]
        command = [*cli, "panel", "--bench", bench, "--connect", connect, *log_args, *rotate, *followed, *net_args]
        foreground = ("panel", command)
    elif log is not None:
        rotate = [*(["--max-bytes", *sizes] if sizes else []), *(["--keep", *keeps] if keeps else [])]
        command = [*cli, "log", "--out", str(log), "--bench", bench, "--connect", connect, *rotate, *net_args]
        foreground = ("logger", command)
    # the logger in a session of its own, as the roles: a terminal's Ctrl-C reaches `up` alone,
    # which stops the plant before it; the panel keeps the terminal and asks `up` on its quit
    detached = foreground is not None and foreground[0] == "logger"
    env = child_env({PARENT_ENV: str(os.getpid())})  # each child stops when this process dies
    first_run = _roles_compile_first()
    with stop_on_signals(extra=(signal.SIGHUP,)) as stop:
        try:
            # The controller first, and the others once it listens: a peer that finds no
            # listener retries on a backoff (up to 1 s), and a logger started with the
            # controller missed the plant's first 0.6 s of frames. Not on a first run, where
            # both roles compile for tens of seconds: then all start at once, so that the two
            # compile side by side and the panel shows it from the first second.
            children["controller"] = _start_role(commands["controller"], files.get("controller"), env)
            if not first_run:
                _wait_listening(connect, children["controller"], stop)
            if foreground is not None:
                # the panel keeps the terminal: same session, so it gets the keyboard
                children[foreground[0]] = subprocess.Popen(
                    foreground[1], env=env, start_new_session=detached, stdin=subprocess.DEVNULL if detached else None
                )
            children["plant"] = _start_role(commands["plant"], files.get("plant"), env)
            ended = _watch_children(children, stop)
        finally:
            _stop_children(children)
    if log is not None:
        _say(f"hil-bench up: tag log written to {log}")
    if files:
        _say(f"hil-bench up: the roles' output is in {', '.join(str(path) for path in files.values())}")
    if ended is None or (panel and ended == ("panel", 0)):
        return 0
    _say(f"hil-bench up: the {ended[0]} ended with code {ended[1]}; stopped the bench")
    if ended[0] in files:
        _say_last_lines(ended[0], files[ended[0]])
    return 1


def _start_role(command: list[str], log_file: Path | None, env: dict[str, str]) -> subprocess.Popen[bytes]:
    """A role in a session of its own; with ``log_file``, its log lines and all its output go there, not to the terminal."""
    if log_file is None:
        return subprocess.Popen(command, start_new_session=True, env=env, stdin=subprocess.DEVNULL)
    try:
        log_file.write_bytes(b"")  # a new run's log starts empty, as its tag log does
        # Appending, as the role's own handler does: its stray output (a traceback) never writes over a line.
        with log_file.open("ab") as output:
            return subprocess.Popen(
                [*command, "--log-file", str(log_file)],
                start_new_session=True,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=output,
                stderr=output,
            )
    except OSError as err:
        raise UserError(f"cannot write the role's log {log_file}: {err.strerror}") from None


def _say_last_lines(role: str, log_file: Path) -> None:
    """The last lines of a role's log on the terminal: why it ended, where the panel had hidden it."""
    try:
        lines = log_file.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return
    if lines:
        _say(f"hil-bench up: the last lines of {log_file}:")
        for line in lines[-_LAST_LINES:]:
            _say(f"  {line}")


def _rotation_text(max_bytes: int | None, keep: int | None) -> str:
    """How the tag log is bounded, for up's banner."""
    if max_bytes is None:
        return " (one file, no size limit: about 2.2 GB an hour)"
    part = f"{max_bytes / 1024**2:g} MiB" if max_bytes >= 1024**2 else f"{max_bytes} bytes"
    kept = "every part kept" if keep is None else f"the newest {keep} kept"
    return f" (a new part past {part}, {kept})"


def _fmu_args(fmu: Path | None, fmu_map: Path | None) -> list[str]:
    """The plant's --fmu and --map, the FMU and its map checked here first (client_plant.fmu_plant.check_fmu)."""
    if fmu is None:
        if fmu_map is not None:
            raise UserError("--map is the map of an FMU plant: give --fmu MODEL.fmu with it")
        return []
    if fmu_map is None:
        raise UserError("--fmu needs --map FILE: which FMU input takes which command, which output feeds which tag")
    try:
        from client_plant.fmu_plant import check_fmu
    except ImportError as error:  # fmpy is the [fmi] extra
        raise UserError(f"--fmu needs fmpy ({error}); pip install 'ship-propulsion-hil-bench[fmi]'") from None
    check_fmu(fmu, fmu_map)
    return ["--fmu", str(fmu), "--map", str(fmu_map)]


def _say(line: str) -> None:
    """A line on stderr, unless the terminal is gone (SIGHUP): then there is nobody to tell."""
    try:
        print(line, file=sys.stderr, flush=True)
    except OSError:
        pass


def _watch_children(children: dict[str, subprocess.Popen[bytes]], stop: threading.Event) -> tuple[str, int] | None:
    """Wait until ``stop`` is set (None) or a child ends (its role and exit code)."""
    while not stop.wait(_POLL_S):
        for role, child in children.items():
            code = child.poll()
            if code is not None:
                # A terminal's Ctrl-C or hang-up reaches the foreground child and this process
                # together; the child may be seen gone before the signal is: the signal wins.
                return None if stop.wait(_POLL_S) else (role, code)
    return None


def _wait_listening(connect: str, controller: subprocess.Popen[bytes], stop: threading.Event) -> None:
    """Return once the controller accepts TCP on ``connect`` (tcp and tls), has ended, or ``stop`` is set.

    Past ``_LISTEN_WAIT_S`` (a cold first start compiles for some 45 s) the others start anyway:
    they find the controller when it comes, as they would on their own.
    """
    proto, _, address = connect.partition("/")
    if proto not in ("tcp", "tls"):
        return  # no TCP listener to probe: the peers' retry finds it
    host, _, port = address.rpartition(":")
    deadline = time.monotonic() + _LISTEN_WAIT_S
    while controller.poll() is None and time.monotonic() < deadline:
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=_POLL_S):
                return
        except OSError:
            if stop.wait(_LISTEN_POLL_S):
                return


def _stop_children(children: dict[str, subprocess.Popen[bytes]]) -> None:
    """Stop the children one by one by PID: the plant, the panel or logger, the controller.

    Each gets SIGTERM and its grace, then SIGKILL. The plant goes first and is waited for, so
    that the logger (or the panel's) still takes the frames of its last steps, which it logs
    before it stops (``TagLogger.settle``); the server, through which they come, goes last.
    """
    for role in sorted(children, key=_STOP_ORDER.index):
        child = children[role]
        if child.poll() is None:
            child.terminate()
        try:
            child.wait(_GRACE_S + (SETTLE_MOST_S if role in _LOGGING else 0.0))
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def _network_args(net: Network) -> list[str]:
    """The command-line flags that give a child process the same network settings."""
    args: list[str] = []
    if net.secure is not None:
        args += ["--secure", str(net.secure)]
    if net.config_file is not None:
        args += ["--config", str(net.config_file)]
    if net.insecure:
        args.append("--insecure")
    return args


def _check_network(net: Network, bench: str, listen: str) -> None:
    """Refuse a bad secure directory (or another bench's), zenoh file or plain listen beyond loopback
    before any child starts (one line, not four)."""
    try:
        for role in ("controller", "plant", "operator"):
            net.config(role, listen=(listen,) if role == "controller" else (), connect=(), bench=bench)
    except ProtocolError as error:
        raise UserError(str(error)) from None


def _check_roles(bench: str, listen: str, connect: str, ship: Path | None, time_scale: float, net: Network) -> None:
    """Refuse what the controller or the plant would refuse (the bench id, the time scale, the ship file) before anything starts.

    Each role checks it too, but only once started, each in its own words and after `up` has
    made its log files: here it is one line and nothing is left behind.
    """
    from client_plant.runner import PlantRunnerConfig, load_plant_config
    from server_controller.tag_server import TagServerConfig, load_automation

    try:
        TagServerConfig(bench=bench, listen=(listen,), ship=ship, time_scale=time_scale, network=net)
        PlantRunnerConfig(bench=bench, connect=(connect,), ship=ship, time_scale=time_scale, network=net)
    except ValidationError as error:
        raise UserError(describe_validation_error(error)) from None
    load_automation(ship)
    load_plant_config(ship)


def _roles_compile_first() -> bool:
    """Whether the controller or the plant compiles its kernels before it starts (not in numba's cache)."""
    from client_plant.stepper import compiles_first as plant_compiles_first
    from server_controller.ship_controller import compiles_first as controller_compiles_first

    return controller_compiles_first() or plant_compiles_first()


def _check_port_free(listen: str) -> None:
    """Refuse a listen endpoint whose TCP port is taken, naming it and how to pick another.

    The controller would fail on it too, with zenoh's words and after its kernels loaded.
    """
    proto, _, address = listen.partition("/")
    if proto not in ("tcp", "tls"):
        return  # zenoh's other links: the controller says it
    host, _, port = address.rpartition(":")
    host = host.strip("[]")
    try:
        infos = socket.getaddrinfo(host, int(port), type=socket.SOCK_STREAM)
    except (OSError, ValueError):
        return  # not resolvable here: the controller says it
    family, kind, _, _, where = infos[0]
    with socket.socket(family, kind) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as zenoh's listener: a TIME_WAIT port is free
        try:
            probe.bind(where)
        except OSError as error:
            if error.errno == errno.EADDRINUSE:
                raise UserError(
                    f"{listen} is in use: another bench (or program) listens on port {port}; run this one on "
                    f"another port with --listen {proto}/{address.rpartition(':')[0]}:PORT and its own id with --bench ID"
                ) from None
            if error.errno == errno.EADDRNOTAVAIL:
                raise UserError(f"--listen {listen}: {host} is not an address of this host") from None


def _loopback_of(listen: str) -> str:
    """The endpoint the plant dials for a controller listening on ``listen`` (0.0.0.0 -> 127.0.0.1)."""
    try:
        validate_endpoint(listen)
    except ProtocolError as error:
        raise UserError(str(error)) from None
    proto, _, address = listen.partition("/")
    host, _, port = address.rpartition(":")
    if port == "0":
        raise UserError(f"--listen {listen}: give a fixed port, the plant must know where to connect")
    if host in ("0.0.0.0", "[::]"):
        host = "127.0.0.1" if host == "0.0.0.0" else "[::1]"
    return f"{proto}/{host}:{port}"
