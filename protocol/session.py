"""The one place where a zenoh configuration is built, and a session opener that always closes.

Every process of the bench gets its configuration from :func:`make_config`:

- peer mode by default (``client`` and ``router`` on request);
- multicast scouting off, explicit endpoints only, loopback by default; in plain mode
  (no ``secure``) listening beyond loopback only with ``insecure`` (``--insecure``): plain
  mode has no authentication;
- gossip scouting on, so that peers that connect to the controller learn each other's
  listen endpoints from it and connect directly: the peer mesh forms;
- the controller listens on ``tcp/127.0.0.1:7447``; every other peer listens on
  ``tcp/127.0.0.1:0`` (a loopback port the OS picks) and connects to the controller;
- link lease 1000 ms with 4 keep-alives per lease, so a hung peer is dropped (its
  liveliness token deleted) within about a second; zenoh's default is 10 s;
- shared memory off (a race under CPU load is reported upstream, zenoh issue 2628; the
  payloads here are small anyway);
- HLC timestamping off: a DataValue carries its own source and server timestamps.

Port 0 and the mesh, found by experiment with zenoh 1.10.2 on loopback: a peer listening
on ``tcp/127.0.0.1:0`` advertises the port the OS actually bound, not 0, and third peers
connect to it through gossip. With a controller on a fixed port and two peers connecting to
it, each peer saw the other two right after ``zenoh.open`` returned and all three received
each other's publications (tests/protocol/test_protocol_session.py). So no free port has
to be picked for the non-controller peers. A peer that listens on nothing still joins the
mesh as long as the others listen: it dials the endpoints it hears of through gossip.
A peer whose controller is not up yet opens anyway (about 0.5 s) and connects once the
controller appears; after a controller restart the peers were back within 0.1 s (retry
period capped at 1 s below). Opening a peer can take up to about 0.5 s while it dials the
peers gossip told it of.

Liveliness, measured: a closed session's tokens are deleted at once (TCP closes); a hung
peer (SIGSTOP) is dropped 1.0 s after it stops with the 1000 ms lease (3.0 s with 3000 ms).
Keep a reference to a LivelinessToken: zenoh-python undeclares it as soon as it is garbage
collected. Several processes may hold ``alive/<role>`` at once (two panels): subscribers see
one PUT and the DELETE only when the last of them goes.

With ``config_file`` (a zenoh JSON5 file, ``--config``), the file is merged over these
defaults: what it sets wins over them (endpoints, lease, interfaces, its own TLS or user and
password), and the arguments given to make_config win over the file. It may not change the
mode, turn multicast scouting on, or, with ``secure`` (``--secure``, protocol.security),
touch the TLS, authentication and access-control keys: each is refused with the reason.
Under ``secure`` the whole TLS and authentication configuration is the bench's alone: any key
of ``transport/link/tls`` (the ``*_base64`` variants included, which zenoh's own view of the
configuration does not show) or of ``transport/auth`` set by the file is refused, and every
endpoint the file lists is checked as a command-line one is, so that no ``#`` or ``?`` part
(zenoh's per-endpoint configuration, e.g. ``#root_ca_certificate_base64=...``) can add a
trusted CA or a certificate of its own.
"""

from __future__ import annotations

import ipaddress
import json
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal, get_args

import zenoh

from protocol.errors import KeyLayoutError, SessionError, ZenohConfigError
from protocol.keys import DEFAULT_BENCH, validate_bench_id
from protocol.roles import ROLES
from protocol.security import secure_files, secure_settings

__all__ = [
    "CONFIG_ROLES",
    "DEFAULT_CONTROLLER_ENDPOINT",
    "DEFAULT_CONTROLLER_PORT",
    "DEFAULT_HOST",
    "DEFAULT_KEEP_ALIVE",
    "DEFAULT_LEASE_MS",
    "DEFAULT_ROUTER_ENDPOINT",
    "DEFAULT_ROUTER_PORT",
    "EPHEMERAL_LISTEN_ENDPOINT",
    "Mode",
    "Network",
    "as_tls",
    "default_connect",
    "default_listen",
    "endpoints_of",
    "make_config",
    "open_session",
    "validate_endpoint",
    "zenoh_reason",
]

Mode = Literal["peer", "client", "router"]
_MODES: Final = frozenset(get_args(Mode))

CONFIG_ROLES: Final[tuple[str, ...]] = (*ROLES, "router")  # "router": the `hil-bench router` process

DEFAULT_HOST: Final = "127.0.0.1"  # loopback only unless an endpoint says otherwise
DEFAULT_CONTROLLER_PORT: Final = 7447  # zenoh's customary port (zenohd listens there)
# Ours: a router on the controller's host must not take the controller's port.
DEFAULT_ROUTER_PORT: Final = 7448
DEFAULT_CONTROLLER_ENDPOINT: Final = f"tcp/{DEFAULT_HOST}:{DEFAULT_CONTROLLER_PORT}"
DEFAULT_ROUTER_ENDPOINT: Final = f"tcp/{DEFAULT_HOST}:{DEFAULT_ROUTER_PORT}"
EPHEMERAL_LISTEN_ENDPOINT: Final = f"tcp/{DEFAULT_HOST}:0"

# A 1 s watchdog needs a dead link noticed within about a second: zenoh closes a link
# after one lease without traffic, and sends keep-alives lease/keep_alive apart
# (DEFAULT_CONFIG.json5, transport/link/tx; 4 per lease as zenoh's default).
DEFAULT_LEASE_MS: Final = 1000
DEFAULT_KEEP_ALIVE: Final = 4
_LEASE_LIMITS_MS: Final = (100, 3_600_000)  # below 100 ms keep-alives would flood; above, no watchdog

# Reconnection to a vanished endpoint: zenoh's default backoff grows to 4 s; cap it at the
# lease so a restarted controller is found again within about a second.
_RETRY_INIT_MS: Final = 250
_RETRY_MAX_MS: Final = DEFAULT_LEASE_MS
_RETRY_FACTOR: Final = 2.0  # zenoh's default growth of the retry period

_PROTOCOLS: Final = ("tcp", "tls", "udp", "quic")
_ENDPOINT_RE: Final = re.compile(
    r"(?P<proto>[a-z]+)/(?:\[(?P<ipv6>[0-9A-Fa-f:.]+)\]|(?P<host>[A-Za-z0-9.-]+)):(?P<port>[0-9]{1,5})"
)
_HOSTNAME_RE: Final = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)(\.(?!-)[A-Za-z0-9-]{1,63}(?<!-))*")


def validate_endpoint(endpoint: str) -> str:
    """The endpoint unchanged if it is a zenoh locator ``<proto>/<host>:<port>``.

    ``proto`` is tcp, tls, udp or quic; ``host`` an IPv4 address, a bracketed IPv6 address
    (``tcp/[::1]:7447``) or a host name; ``port`` 0 to 65535 (0: the OS picks, listen only).

    Raises:
        ZenohConfigError: anything else, with what was expected.
    """
    match = _ENDPOINT_RE.fullmatch(endpoint) if isinstance(endpoint, str) else None
    if match is None:
        raise ZenohConfigError(
            f"invalid endpoint {endpoint!r}: expected a zenoh locator <proto>/<host>:<port>, "
            "e.g. tcp/127.0.0.1:7447 or tls/[::1]:7447"
        )
    if match["proto"] not in _PROTOCOLS:
        raise ZenohConfigError(f"invalid endpoint {endpoint!r}: protocol must be one of {', '.join(_PROTOCOLS)}")
    if int(match["port"]) > 65535:
        raise ZenohConfigError(f"invalid endpoint {endpoint!r}: port must be 0 to 65535")
    _check_host(endpoint, match["ipv6"], match["host"])
    return endpoint


def default_listen(role: str, mode: Mode = "peer", *, secure: bool = False) -> tuple[str, ...]:
    """The endpoints a process of ``role`` listens on when none are given (TLS ones if ``secure``)."""
    if mode == "client":
        return ()  # a zenoh client accepts no connections
    if role == "router":
        endpoints: tuple[str, ...] = (DEFAULT_ROUTER_ENDPOINT,)
    elif role == "controller":
        endpoints = (DEFAULT_CONTROLLER_ENDPOINT,)
    else:
        endpoints = (EPHEMERAL_LISTEN_ENDPOINT,)
    return tuple(map(as_tls, endpoints)) if secure else endpoints


def default_connect(role: str, *, secure: bool = False) -> tuple[str, ...]:
    """The endpoints a process of ``role`` connects to when none are given (TLS ones if ``secure``)."""
    endpoints = () if role in ("controller", "router") else (DEFAULT_CONTROLLER_ENDPOINT,)
    return tuple(map(as_tls, endpoints)) if secure else endpoints


def as_tls(endpoint: str) -> str:
    """``endpoint`` with the protocol tls: where a default tcp endpoint stands in secure mode."""
    return "tls/" + endpoint.partition("/")[2]


def make_config(
    role: str,
    *,
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    mode: Mode = "peer",
    lease_ms: int | None = None,
    keep_alive: int | None = None,
    config_file: str | Path | None = None,
    secure: str | Path | None = None,
    bench: str = DEFAULT_BENCH,
    insecure: bool = False,
) -> zenoh.Config:
    """The zenoh configuration of a bench process.

    Precedence, lowest first: this module's defaults, then ``config_file``, then the
    arguments given here (not None). A few keys no file may change: the mode, multicast
    scouting (always off), and in secure mode the TLS and access-control settings.

    Args:
        role: operator, plant, controller, logger or router; picks the default endpoints
            and, in secure mode, the certificate.
        listen: endpoints to listen on; None for the role's default (default_listen), ``()``
            for none.
        connect: endpoints to connect to; None for the role's default (the controller's
            endpoint, or none for the controller and the router), ``()`` for none.
        mode: zenoh mode: peer (default), client (connects only) or router.
        lease_ms: link lease (ms): a peer silent for this long is dropped; None for 1000.
        keep_alive: keep-alive messages per lease; None for 4.
        config_file: a zenoh JSON5 file merged over the defaults (a site's own network).
        secure: a directory made by ``hil-bench make-certs``: TLS with mutual
            authentication and access control by certificate (protocol.security).
        bench: the bench id whose keys secure mode's rights are granted on (``hil/<bench>/...``).
        insecure: without ``secure``, allow listening beyond loopback (plain mode has no
            authentication: whoever reaches the port may drive the ship); refused otherwise.

    Returns:
        A zenoh.Config ready for open_session.

    Raises:
        ZenohConfigError: an unknown role or mode, an invalid endpoint (a non-TLS one in
            secure mode), a lease out of range, a listening client, a missing certificate,
            or a config file that zenoh cannot read or that sets a key it may not.
    """
    if role not in CONFIG_ROLES:
        raise ZenohConfigError(f"unknown role {role!r}: expected one of {', '.join(CONFIG_ROLES)}")
    if mode not in _MODES:
        raise ZenohConfigError(f"unknown zenoh mode {mode!r}: expected peer, client or router")
    is_secure = secure is not None
    defaults: dict[str, object] = {
        "listen/endpoints": list(default_listen(role, mode, secure=is_secure)),
        "connect/endpoints": list(default_connect(role, secure=is_secure)),
        "connect/retry": {
            "period_init_ms": _RETRY_INIT_MS,
            "period_max_ms": _RETRY_MAX_MS,
            "period_increase_factor": _RETRY_FACTOR,
        },
        "scouting/gossip/enabled": True,
        "transport/link/tx/lease": DEFAULT_LEASE_MS,
        "transport/link/tx/keep_alive": DEFAULT_KEEP_ALIVE,
        "transport/shared_memory/enabled": False,
        "timestamping/enabled": False,
    }
    _check_lease(
        DEFAULT_LEASE_MS if lease_ms is None else lease_ms, DEFAULT_KEEP_ALIVE if keep_alive is None else keep_alive
    )
    given: dict[str, object] = {}
    if listen is not None:
        given["listen/endpoints"] = list(_endpoints(listen))
    if connect is not None:
        given["connect/endpoints"] = list(_endpoints(connect))
    if lease_ms is not None:
        given["transport/link/tx/lease"] = lease_ms
    if keep_alive is not None:
        given["transport/link/tx/keep_alive"] = keep_alive
    fixed: dict[str, object] = {"mode": mode, "scouting/multicast/enabled": False}
    if secure is not None:
        bench = _bench_id(bench)
        fixed |= secure_settings(secure_files(secure, role, bench), bench=bench)
    config = _base_config(config_file)
    if is_secure and config_file is not None:
        _check_secure_file(config)
    _merge(config, defaults, given, fixed, from_file=config_file is not None)
    _check_merged(config, mode, is_secure)
    if not is_secure and not insecure:
        _check_loopback(endpoints_of(config, "listen"))
    return config


def _check_loopback(listen: Sequence[str]) -> None:
    """Refuse a plain-mode endpoint that listens beyond loopback (no --insecure given)."""
    for endpoint in listen:
        match = _ENDPOINT_RE.match(endpoint)
        host = (match["ipv6"] or match["host"]) if match is not None else None
        if host is None or not _is_loopback(host):
            raise ZenohConfigError(
                f"plain mode has no authentication: listening on {endpoint} lets whoever reaches it drive the "
                "ship; use --secure DIR, or --insecure to listen beyond loopback anyway"
            )


def _is_loopback(host: str) -> bool:
    """True for localhost, 127.0.0.0/8 and ::1."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name other than localhost


def _merge(
    config: zenoh.Config,
    defaults: dict[str, object],
    given: dict[str, object],
    fixed: dict[str, object],
    *,
    from_file: bool,
) -> None:
    """Insert the defaults the file left alone, then the given arguments, then the fixed keys."""
    pristine = zenoh.Config()
    set_by_file = {key for key in (*defaults, *fixed) if from_file and _json(config, key) != _json(pristine, key)}
    for key in set_by_file & fixed.keys():
        if json.loads(_json(config, key)) != fixed[key]:
            raise ZenohConfigError(f"the zenoh config file may not set {key}: {_FIXED_WHY.get(key, _SECURE_WHY)}")
    for key, value in defaults.items():
        if key not in set_by_file:
            _insert(config, key, value)
    for settings in (given, fixed):
        for key, value in settings.items():
            _insert(config, key, value)


# Every TLS key zenoh 1.10 reads (zenoh's DEFAULT_CONFIG.json5, transport/link/tls), the
# base64 variants of the certificates and keys included: get_json of the whole object leaves
# them out, so each is asked for by name.
_TLS_KEYS: Final = (
    "root_ca_certificate",
    "root_ca_certificate_base64",
    "listen_private_key",
    "listen_private_key_base64",
    "listen_certificate",
    "listen_certificate_base64",
    "enable_mtls",
    "connect_private_key",
    "connect_private_key_base64",
    "connect_certificate",
    "connect_certificate_base64",
    "verify_name_on_connect",
    "close_link_on_expiration",
    "so_sndbuf",
    "so_rcvbuf",
)
_SECURE_FILE_KEYS: Final = (*(f"transport/link/tls/{key}" for key in _TLS_KEYS), "transport/auth")


def _check_secure_file(config: zenoh.Config) -> None:
    """Refuse a file that, under --secure, sets any TLS or authentication key or gives an endpoint with options."""
    pristine = zenoh.Config()
    for key in _SECURE_FILE_KEYS:
        if _json(config, key) != _json(pristine, key):
            raise ZenohConfigError(f"the zenoh config file may not set {key}: {_SECURE_WHY}")
    for which in ("listen", "connect"):
        value = json.loads(_json(config, f"{which}/endpoints"))
        listed = [e for mode_list in value.values() for e in (mode_list or [])] if isinstance(value, dict) else value
        for endpoint in listed or []:
            try:
                validate_endpoint(endpoint)
            except ZenohConfigError as error:
                raise ZenohConfigError(
                    f"the zenoh config file's {which} endpoints under --secure: {error} (no #/? options: "
                    "--secure sets the TLS configuration)"
                ) from None


_FIXED_WHY: Final = {
    "mode": "the command decides whether it runs as a peer, client or router",
    "scouting/multicast/enabled": "the bench keeps multicast scouting off; give endpoints instead",
}
_SECURE_WHY: Final = "--secure sets it (TLS, authentication and access control); drop it from the file or drop --secure"


def _check_merged(config: zenoh.Config, mode: Mode, secure: bool) -> None:
    """Refuse merged endpoints that cannot work: a listening client, port 0 to dial, plain links when secure."""
    listen = _mode_endpoints(json.loads(_json(config, "listen/endpoints")), mode)
    connect = _mode_endpoints(json.loads(_json(config, "connect/endpoints")), mode)
    if mode == "client" and listen:
        raise ZenohConfigError("a zenoh client cannot listen: give no listen endpoints in client mode")
    if any(endpoint.endswith(":0") for endpoint in connect):
        raise ZenohConfigError("cannot connect to port 0: give the port the peer listens on")
    plain = [endpoint for endpoint in (*listen, *connect) if not endpoint.startswith("tls/")]
    if secure and plain:
        raise ZenohConfigError(
            f"secure mode speaks TLS only: {plain[0]} is not a tls/ endpoint (use {as_tls(plain[0])})"
        )
    _check_lease(
        json.loads(_json(config, "transport/link/tx/lease")), json.loads(_json(config, "transport/link/tx/keep_alive"))
    )


def endpoints_of(config: zenoh.Config, which: Literal["listen", "connect"]) -> tuple[str, ...]:
    """The endpoints a built configuration listens on or connects to (after any file's merge)."""
    mode = json.loads(_json(config, "mode")) or "peer"
    return tuple(_mode_endpoints(json.loads(_json(config, f"{which}/endpoints")), mode))


def _mode_endpoints(value: object, mode: Mode) -> list[str]:
    """Endpoints of a config value: a list, or zenoh's per-mode object {"router": [...], "peer": [...]}."""
    if isinstance(value, dict):
        value = value.get(mode) or []
    return [str(endpoint) for endpoint in value] if isinstance(value, list) else []


def _json(config: zenoh.Config, key: str) -> str:
    """The JSON text of one configuration key ("null" when unset)."""
    try:
        return str(config.get_json(key))
    except zenoh.ZError:
        return "null"


@dataclass(frozen=True)
class Network:
    """What a process is told about its zenoh network beyond endpoints: secure mode and a site's file."""

    secure: Path | None = None  # a `hil-bench make-certs` directory (protocol.security)
    config_file: Path | None = None  # a zenoh JSON5 file merged over the defaults
    # "client" for a process that reaches the others through a router: zenoh 1.10 routers
    # forward for their clients, not between peers (seen across network namespaces)
    mode: Mode = "peer"
    insecure: bool = False  # plain mode listening beyond loopback allowed (--insecure)

    def config(self, role: str, **kwargs: Any) -> zenoh.Config:
        """make_config for ``role`` with this network's mode, secure directory, file and --insecure."""
        kwargs.setdefault("mode", self.mode)
        return make_config(role, secure=self.secure, config_file=self.config_file, insecure=self.insecure, **kwargs)

    def default_connect(self, role: str) -> tuple[str, ...]:
        """The endpoints ``role`` dials when none are given (TLS ones in secure mode)."""
        return default_connect(role, secure=self.secure is not None)

    def default_listen(self, role: str) -> tuple[str, ...]:
        """The endpoints ``role`` listens on when none are given (TLS ones in secure mode)."""
        return default_listen(role, self.mode, secure=self.secure is not None)


@contextmanager
def open_session(config: zenoh.Config) -> Iterator[zenoh.Session]:
    """Open a zenoh session and close it on every way out of the ``with`` block.

    Raises:
        SessionError: zenoh refused to open (e.g. the listen port is in use).
    """
    try:
        session = zenoh.open(config)
    except zenoh.ZError as error:
        reason = zenoh_reason(error)
        in_use = re.search(r"bound to (\S+?): \[.*Address already in use", reason)
        if in_use is not None:
            raise SessionError(
                f"cannot listen on {in_use[1]}: the port is in use (another bench or program listens there); "
                "pick another port with --listen"
            ) from None
        raise SessionError(f"cannot open a zenoh session: {reason}") from None
    try:
        yield session
    finally:
        session.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves close() unannotated


def zenoh_reason(error: Exception) -> str:
    """What a zenoh error says, without the Rust source locations it appends (`` at /root/.cargo/...rs:447.``): not for users."""
    return re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(error)).strip()


def _check_host(endpoint: str, ipv6: str | None, host: str | None) -> None:
    """Refuse an IPv6 literal, dotted quad or host name that is not well formed."""
    try:
        if ipv6 is not None:
            ipaddress.IPv6Address(ipv6)
            return
        if host is not None and re.fullmatch(r"[0-9.]+", host):
            ipaddress.IPv4Address(host)
            return
    except ValueError:
        raise ZenohConfigError(f"invalid endpoint {endpoint!r}: not a valid IP address") from None
    if host is None or not _HOSTNAME_RE.fullmatch(host):
        raise ZenohConfigError(f"invalid endpoint {endpoint!r}: not a valid host name")


def _endpoints(endpoints: Sequence[str]) -> tuple[str, ...]:
    """Validated endpoints; a bare string is refused (it would iterate character by character)."""
    if isinstance(endpoints, str):
        raise ZenohConfigError(f"endpoints must be a sequence of strings, got the string {endpoints!r}")
    return tuple(validate_endpoint(endpoint) for endpoint in endpoints)


def _bench_id(bench: str) -> str:
    """A valid bench id, else a ZenohConfigError naming it."""
    try:
        return validate_bench_id(bench)
    except KeyLayoutError as error:
        raise ZenohConfigError(str(error)) from None


def _check_lease(lease_ms: int, keep_alive: int) -> None:
    """Refuse leases and keep-alive counts that defeat the watchdog or flood the link."""
    low, high = _LEASE_LIMITS_MS
    if isinstance(lease_ms, bool) or not isinstance(lease_ms, int) or not low <= lease_ms <= high:
        raise ZenohConfigError(f"lease_ms must be an integer in [{low}, {high}] ms, got {lease_ms!r}")
    if isinstance(keep_alive, bool) or not isinstance(keep_alive, int) or not 1 <= keep_alive <= 16:
        raise ZenohConfigError(f"keep_alive must be an integer in [1, 16] per lease, got {keep_alive!r}")


def _base_config(config_file: str | Path | None) -> zenoh.Config:
    """zenoh's defaults, or the given JSON5 file."""
    if config_file is None:
        return zenoh.Config()
    path = Path(config_file)
    if not path.is_file():
        raise ZenohConfigError(f"zenoh config file {str(path)!r} does not exist")
    try:
        return zenoh.Config.from_file(path)
    except zenoh.ZError as error:
        raise ZenohConfigError(f"cannot read zenoh config file {str(path)!r}: {zenoh_reason(error)}") from None


def _insert(config: zenoh.Config, key: str, value: object) -> None:
    """Set one configuration key from a Python value (zenoh takes JSON5 text)."""
    try:
        config.insert_json5(key, json.dumps(value))
    except zenoh.ZError as error:
        raise ZenohConfigError(f"zenoh refused {key} = {value!r}: {zenoh_reason(error)}") from None
