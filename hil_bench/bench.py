"""The HIL bench's processes: the two roles, the router and make-certs (the tag tools are ``hil_bench.tools``).

Roles: ``controller_main`` runs the tag server, ``plant_main`` the real-time plant, each in
the foreground until SIGINT or SIGTERM, after which it closes its session and logs a
one-line summary (cycles or steps, overruns, start-lateness percentiles). ``up``, which
starts them together with the panel, is ``hil_bench.up``.

Every command that joins the network takes a ``protocol.session.Network``: the zenoh mode
(peer, or client of a router), a secure directory (``--secure``) and a site's zenoh file
(``--config``); ``up`` hands the same flags to its children.
"""

from __future__ import annotations

import logging
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypeVar

import zenoh
from pydantic import BaseModel, ValidationError

from runtime.errors import UserError, describe_validation_error
from runtime.role_log import file_handler
from runtime.signals import interruptible, stop_on_signals
from protocol.errors import ProtocolError
from protocol.keys import DEFAULT_BENCH
from protocol.session import Network, endpoints_of, open_session, zenoh_reason

__all__ = ["controller_main", "make_certs_main", "plant_main", "router_main"]

_Prepared = TypeVar("_Prepared")  # what a role makes before it goes on the network (its model, its code)


# ------------------------------------------------------------------------------- roles


def controller_main(
    *,
    bench: str = DEFAULT_BENCH,
    listen: str | None = None,
    connect: Sequence[str] = (),
    ship: Path | None = None,
    time_scale: float = 1.0,
    cycle: float | None = None,
    retain: Path | None = None,
    field_timeout: float | None = None,
    field_lost: float | None = None,
    rt_priority: int | None = None,
    spin: float = 0.0,
    network: Network | None = None,
    model: str = "compiled",
    log_file: Path | None = None,
    external: str | None = None,
    plc_map: Path | None = None,
) -> int:
    """Run the tag server until SIGINT/SIGTERM; 0 on a clean stop.

    ``listen`` None: the default endpoint (tcp/127.0.0.1:7447, tls/ in secure mode) or the
    zenoh file's; ``connect`` empty: none, or the zenoh file's. ``log_file``: the log lines go
    there (``runtime.role_log``'s format) instead of stderr. ``external``: the URL of a PLC
    whose program is the control step, through the map ``plc_map`` (``opcua_gateway.external``).

    Raises:
        UserError: ``external`` without ``plc_map`` or the other way round.
    """
    from server_controller.tag_server import TagServerConfig, describe_stats, prepare_controller, run_tag_server

    config = _validated(
        TagServerConfig,
        bench=bench,
        listen=(listen,) if listen else None,
        connect=tuple(connect) or None,
        ship=ship,
        time_scale=time_scale,
        cycle_time_s=cycle,
        retain=retain,
        field_timeout_s=field_timeout,
        field_lost_s=field_lost,
        rt_priority=rt_priority,
        spin_s=spin,
        network=network,
        model=model,
    )
    if (external is None) != (plc_map is None):
        raise UserError("--external URL and --map FILE go together: the PLC, and which of its variables is which tag")
    make_external = None
    if external is not None and plc_map is not None:
        from opcua_gateway.external import prepare_external

        scale = config.time_scale  # type: ignore[attr-defined]
        make_external = lambda automation: prepare_external(external, plc_map, automation.cycle_time_s, scale)  # noqa: E731

    return _run_role(
        "controller",
        lambda: prepare_controller(config, make_external),  # type: ignore[arg-type]
        lambda stop, prepared: describe_stats(run_tag_server(config, stop, prepared)),  # type: ignore[arg-type]
        log_file,
    )


def router_main(
    *, listen: Sequence[str] = (), connect: Sequence[str] = (), network: Network | None = None, bench: str = DEFAULT_BENCH
) -> int:
    """Run a zenoh router (a Python session in router mode) until SIGINT/SIGTERM; 0 on a clean stop.

    Benches, panels and loggers on several hosts meet through it: each connects to the router,
    and the router forwards between them. ``connect`` links it to other routers. ``listen``
    empty: tcp/127.0.0.1:7448 (tls/ in secure mode) or the zenoh file's. In secure mode its
    rights are on ``bench``'s keys.
    """
    net = network or Network()
    shown = ", ".join(listen) or "the default endpoint"
    try:
        config = net.config(
            "router", mode="router", listen=tuple(listen) or None, connect=tuple(connect) or None, bench=bench
        )
        shown = ", ".join(endpoints_of(config, "listen")) or "no endpoint"
        with stop_on_signals() as stop, open_session(config):
            secure = " (secure: TLS, mutual authentication)" if net.secure else ""
            print(f"hil-bench router: listening on {shown}{secure}; Ctrl-C stops it", file=sys.stderr, flush=True)
            stop.wait()
    except ProtocolError as error:
        raise UserError(str(error)) from None
    except zenoh.ZError as error:
        raise UserError(f"cannot start the router on {shown}: {zenoh_reason(error)}") from None
    return 0


def plant_main(
    *,
    bench: str = DEFAULT_BENCH,
    connect: str | None = None,
    ship: Path | None = None,
    time_scale: float = 1.0,
    step: float | None = None,
    command_timeout: float | None = None,
    command_lost: float | None = None,
    rt_priority: int | None = None,
    spin: float = 0.0,
    network: Network | None = None,
    model: str = "compiled",
    fmu: Path | None = None,
    fmu_map: Path | None = None,
    route_wait: float | None = None,
    log_file: Path | None = None,
) -> int:
    """Run the real-time plant until SIGINT/SIGTERM; 0 on a clean stop.

    ``connect`` None: the controller's default endpoint (tls/ in secure mode) or the zenoh file's.
    ``log_file``: the log lines go there (``runtime.role_log``'s format) instead of stderr.
    """
    from client_plant.runner import PlantRunnerConfig, describe_stats, prepare_plant, run_plant

    config = _validated(
        PlantRunnerConfig,
        bench=bench,
        connect=(connect,) if connect else None,
        ship=ship,
        time_scale=time_scale,
        step_s=step,
        command_timeout_s=command_timeout,
        command_lost_s=command_lost,
        rt_priority=rt_priority,
        spin_s=spin,
        network=network,
        model=model,
        fmu=fmu,
        fmu_map=fmu_map,
        route_wait_s=route_wait,
    )
    return _run_role(
        "plant",
        lambda: prepare_plant(config),  # type: ignore[arg-type]
        lambda stop, prepared: describe_stats(run_plant(config, stop, prepared)),  # type: ignore[arg-type]
        log_file,
    )


def make_certs_main(
    directory: Path,
    *,
    hosts: Sequence[str] | None = None,
    days: int = 825,
    force: bool = False,
    kind: str = "all",
    bench: str = DEFAULT_BENCH,
) -> int:
    """Create the CA and a certificate per role of ``bench`` in ``directory`` (``kind`` "opcua": only the OPC UA ones, from its CA)."""
    from protocol.certs import DEFAULT_HOSTS, make_certs, make_opcua_certs

    named = list(dict.fromkeys([*DEFAULT_HOSTS, *(hosts or ())]))
    try:
        if kind == "opcua":
            issued = make_opcua_certs(directory, named, valid_days=days)
        else:
            issued = make_certs(directory, named, valid_days=days, force=force, bench=bench)
    except ProtocolError as error:
        raise UserError(str(error)) from None
    except OSError as error:
        raise UserError(f"cannot write to {directory}: {error.strerror}") from None
    names = ", ".join(path.name for path in issued.files)
    print(f"hil-bench make-certs: wrote {names} to {issued.directory}")
    print(f"  hosts named in every certificate: {', '.join(issued.hosts)}; valid until {issued.not_after:%Y-%m-%d}")
    print(f"  copy {issued.directory} without ca.key to each bench host and add --secure {issued.directory}")
    return 0


def _validated(config_class: type[BaseModel], /, **values: object) -> BaseModel:
    """A role's config from the command-line values; an invalid one is a UserError."""
    try:
        return config_class(**{k: v for k, v in values.items() if v is not None})
    except ValidationError as error:
        raise UserError(describe_validation_error(error)) from None


def _run_role(
    role: str,
    prepare: Callable[[], _Prepared],
    run: Callable[[threading.Event, _Prepared], str],
    log_file: Path | None = None,
) -> int:
    """Prepare a role, run it until SIGINT/SIGTERM (its log lines prefixed, or in ``log_file``), log ``run``'s summary; 0.

    ``prepare`` (the ship loaded, kernels compiled: up to some 15 s on a cold cache) runs before
    the signals are taken over, so that Ctrl-C stops it at once (KeyboardInterrupt, exit 130)
    instead of being noticed only when the compile is over.
    """
    log = _role_logging(role, log_file)
    with interruptible():
        prepared = prepare()
    with stop_on_signals() as stop:
        summary = run(stop, prepared)
    log.info("stopped: %s", summary)
    return 0


def _role_logging(role: str, log_file: Path | None = None) -> logging.Logger:
    """The role's log lines to stderr, prefixed with the role; or to ``log_file``, each with its time and level."""
    handler: logging.Handler
    if log_file is None:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter(f"hil-bench {role}: %(message)s"))
    else:
        try:
            handler = file_handler(log_file)
        except OSError as error:
            raise UserError(f"--log-file {log_file}: {error.strerror}") from None
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.INFO)
    return logging.getLogger(f"hil_bench.{role}")
