"""``hil-bench opcua-server``: the bench as an OPC UA server (asyncua), a gateway for SCADA and generic clients.

The gateway joins a bench as a zenoh operator client, browses its catalogue and serves it as
an OPC UA address space (``opcua_gateway._address_space``): a folder per group, a Variable per
tag at ``ns=<ns>;s=<path>``. Every DataValue the bench publishes on ``hil/<bench>/tag/**``
becomes the Variable's value with its StatusCode and both timestamps, unchanged
(``opcua_gateway._values``); the plant's field/* and diag/plant/* values come at the plant's
rate, from the plant frame ``hil/<bench>/frame/plant`` (protocol.frame), the cycle's
republications of them that only repeat a framed value left out (``CycleRepeats``), so a
monitored item sampling at the plant's step sees every step; asyncua then serves reads and
subscriptions from the address space at the intervals each client asks. The bench's alarms
and events, the lines of the panel's alarm list, are OPC UA events of the Server object
(``opcua_gateway._events``). A client's write of a tag goes to the bench as an
acknowledged write (``protocol.datavalue``), and the bench's StatusCode is the OPC UA
result: the gateway judges nothing that the bench judges. The new value shows once the bench
publishes it.

``--secure DIR`` (``opcua_gateway._secure``): the gateway's zenoh session is the bench's secure
one (TLS, an operator's certificate), and its OPC UA endpoints are encrypted ones with named
users: an operator's write is forwarded, an observer's is BadUserAccessDenied at the gateway.

I/O is here alone: the zenoh session (``_bench_link``), asyncua's server, the event loop.
The zenoh callback only queues each sample for the loop; one task applies them in order.
"""

from __future__ import annotations

import asyncio
import errno
import functools
import logging
import signal
import socket
import sys
import time
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass
from typing import Final

import zenoh
from asyncua import Server, ua
from asyncua.common.callback import CallbackType
from asyncua.crypto.permission_rules import User, UserRole
from asyncua.server.address_space import AddressSpace, AttributeService

from opcua_gateway._address_space import NAMESPACE_URI, address_space_items, tag_node_id
from runtime.browse import browse_catalogue
from opcua_gateway._bench_link import (
    Sample,
    acknowledged_write,
    presence_forwarder,
    read_every_tag,
    role_forwarder,
    sample_forwarder,
)
from opcua_gateway._events import BenchEvents
from opcua_gateway._endpoint import DEFAULT_ENDPOINT, Endpoint, is_loopback, parse_endpoint
from opcua_gateway._secure import (
    SECURE_POLICIES,
    SecureSetup,
    load_secure,
    may_write,
    secure_internal_server,
    user_access_level,
    validate_client_certificate,
)
from opcua_gateway._values import WAITING, communication_lost, ua_datavalue, ua_status, ua_time, write_request_value
from protocol.catalogue import Catalogue
from protocol.datavalue import DataValue, decode
from protocol.frame import PLANT_FRAME, CycleRepeats, decode_frame, is_plant_path
from protocol.errors import DecodeError, ProtocolError, SessionError
from protocol.keys import DEFAULT_BENCH, alive_key, alive_pattern, event_pattern, frame_key, tag_path_from_key, tag_pattern
from protocol.roles import encode_identity
from protocol.session import Network, endpoints_of, open_session
from protocol.status import StatusCode
from runtime.errors import UnreachableError, UserError
from runtime.undeclare import undeclare_all

__all__ = ["DEFAULT_ENDPOINT", "DEFAULT_TIMEOUT_S", "GatewayOptions", "gateway_main", "start_listening"]

DEFAULT_TIMEOUT_S: Final = 3.0  # the wait for the bench's browse and for a write's acknowledgement (s)
# Ours: 500 samples, a quarter of a second of the bench's ~2,000 a second (100 plant frames, the
# cycle's 68 tags 20 times); beyond, the gateway is behind and skips plant frames to catch up.
_MAX_BACKLOG: Final = 500
_log = logging.getLogger("opcua_gateway")


@dataclass(frozen=True)
class GatewayOptions:
    """What the gateway serves and how it reaches the bench."""

    endpoint: Endpoint
    bench: str = DEFAULT_BENCH
    timeout: float = DEFAULT_TIMEOUT_S  # browse and acknowledged write (s)
    secure_setup: SecureSetup | None = None  # secure mode's certificates and users; None: plain

    @property
    def secure(self) -> bool:
        """True in secure mode."""
        return self.secure_setup is not None


def gateway_main(
    *,
    endpoint: str = DEFAULT_ENDPOINT,
    bench: str = DEFAULT_BENCH,
    connect: str | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
    network: Network | None = None,
) -> int:
    """Serve a bench over OPC UA until SIGINT/SIGTERM; 0 on a clean stop.

    Raises:
        UserError: a bad endpoint URL, a port in use or an address not of this host.
        UnreachableError: no bench answered the browse within ``timeout``.
    """
    try:
        where = parse_endpoint(endpoint)
    except ValueError as error:
        raise UserError(str(error)) from None
    net = network or Network()
    setup = load_secure(net.secure) if net.secure is not None else None
    _setup_logging()
    options = GatewayOptions(where, bench, timeout, setup)
    try:
        config = net.config("operator", listen=(), connect=(connect,) if connect else None, bench=bench)
        dialled = ", ".join(endpoints_of(config, "connect")) or "no endpoint"
        with open_session(config) as session:
            catalogue = browse_catalogue(session, bench, dialled, timeout)
            return asyncio.run(_serve(session, catalogue, options))
    except SessionError as error:  # a client whose router is not up fails at once
        raise UnreachableError(str(error)) from None
    except ProtocolError as error:
        raise UserError(str(error)) from None


def _setup_logging() -> None:
    """The gateway's lines on stderr, prefixed; asyncua's own only when they are errors."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("hil-bench opcua-server: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.INFO)
    # asyncua warns of every refused write and client hiccup; the gateway says what matters
    logging.getLogger("asyncua").setLevel(logging.ERROR)


async def _serve(session: zenoh.Session, catalogue: Catalogue, options: GatewayOptions) -> int:
    """Build the address space, mirror the bench into it, listen, and wait for a stop signal."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(number, stop.set)
    server, namespace = await _build_server(options)
    mirror = _Mirror(server, catalogue, namespace, options.bench)
    await mirror.add_nodes()
    await mirror.events.start()
    writer = _TagWriter(session, options)
    server.iserver.attribute_service = _BenchAttributeService(
        server.iserver.aspace, mirror.paths, writer.write, secure=options.secure
    )
    if options.secure:  # each session's UserAccessLevel: an observer's without write
        server.subscribe_server_callback(CallbackType.PostRead, user_access_level)
    inbox: asyncio.Queue[Sample] = asyncio.Queue()
    subscriber = session.declare_subscriber(tag_pattern("**", bench=options.bench), sample_forwarder(loop, inbox))
    frames = session.declare_subscriber(frame_key(PLANT_FRAME, bench=options.bench), sample_forwarder(loop, inbox))
    bench_events: asyncio.Queue[Sample] = asyncio.Queue()
    events = session.declare_subscriber(event_pattern("**", bench=options.bench), sample_forwarder(loop, bench_events))
    roles: asyncio.Queue[tuple[str, bool]] = asyncio.Queue()
    joined = session.liveliness().declare_subscriber(alive_pattern(bench=options.bench), role_forwarder(loop, roles))
    token = session.liveliness().declare_token(alive_key("operator", bench=options.bench))
    presence: asyncio.Queue[bool] = asyncio.Queue()
    controller = session.liveliness().declare_subscriber(
        alive_key("controller", bench=options.bench), presence_forwarder(loop, presence), history=True
    )
    applier = asyncio.create_task(mirror.follow(inbox))
    announcer = asyncio.create_task(mirror.announce(bench_events, roles))
    read_all = functools.partial(asyncio.to_thread, read_every_tag, session, options.bench, options.timeout)
    watcher = asyncio.create_task(mirror.watch_server(presence, read_all))
    try:
        await mirror.take_initial(await read_all())
        await start_listening(server, options.endpoint)
        try:
            _log.info(
                "serving bench %r (%d tags, namespace %d) at %s, %s",
                options.bench, len(catalogue), namespace, options.endpoint.url, _security_said(options),
            )
            if not options.secure and not is_loopback(options.endpoint.host):
                _log.warning("%s is not loopback: whoever reaches it may write op/* without security", options.endpoint.host)
            await stop.wait()
        finally:
            await server.stop()
    finally:
        undeclare_all((subscriber, frames, events, joined, controller, token))
        applier.cancel()
        watcher.cancel()
        announcer.cancel()
    _log.info(
        "stopped: %d tag samples mirrored (%d plant frames skipped behind), %d OPC UA events, %d writes forwarded",
        mirror.applied, mirror.skipped, mirror.events.emitted, writer.forwarded,
    )
    return 0


def _security_said(options: GatewayOptions) -> str:
    """The security the endpoints offer, for the log line."""
    if options.secure_setup is None:
        return "security policy None, anonymous"
    names = ", ".join(str(policy.name).removesuffix("_SignAndEncrypt") for policy in SECURE_POLICIES)
    users = len(options.secure_setup.passwords)
    return f"SignAndEncrypt with {names}; {users} password users and the X.509 users of the bench's CA"


async def _build_server(options: GatewayOptions) -> tuple[Server, int]:
    """An asyncua server with the bench's namespace registered, not yet listening."""
    setup = options.secure_setup
    server = Server(iserver=secure_internal_server(setup)) if setup is not None else Server()
    await server.init()
    server.set_endpoint(options.endpoint.url)
    server.set_server_name(f"ship propulsion HIL bench {options.bench}")
    if setup is None:
        await server.set_application_uri(f"urn:ship-propulsion-hil-bench:opcua-server:{options.bench}")
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        server.set_identity_tokens([ua.AnonymousIdentityToken])
    else:
        # the URI a client finds in the certificate must be the one the server announces (Part 4, 5.6.2)
        await server.set_application_uri(setup.application_uri)
        await server.load_certificate(setup.certificate)
        await server.load_private_key(setup.key, format="pem")
        server.set_security_policy(list(SECURE_POLICIES))
        server.set_identity_tokens([ua.UserNameIdentityToken, ua.X509IdentityToken])
        anchors = (setup.ca, *setup.trusted)
        server.set_certificate_validator(functools.partial(validate_client_certificate, anchors=anchors))
    namespace = await server.register_namespace(NAMESPACE_URI)
    return server, namespace


async def start_listening(server: Server, endpoint: Endpoint) -> None:
    """Listen on the endpoint; a port in use or a foreign address is a UserError."""
    quiet = logging.getLogger("asyncua.server.server")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # asyncua logs a traceback before re-raising; the error below says it
    try:
        await server.start()
    except OSError as error:
        raise UserError(_listen_error(endpoint, error)) from None
    finally:
        quiet.setLevel(level)


def _listen_error(endpoint: Endpoint, error: OSError) -> str:
    """One line saying why the endpoint cannot be listened on."""
    if error.errno == errno.EADDRINUSE:
        return f"cannot serve {endpoint.url}: port {endpoint.port} on {endpoint.host} is in use"
    if error.errno == errno.EADDRNOTAVAIL:
        return f"cannot serve {endpoint.url}: {endpoint.host} is not an address of this host"
    if isinstance(error, socket.gaierror):
        return f"cannot serve {endpoint.url}: unknown host {endpoint.host!r}"
    return f"cannot serve {endpoint.url}: {error.strerror or error}"


class _Mirror:
    """The bench's tag values in the address space: the initial read, then every published DataValue."""

    def __init__(self, server: Server, catalogue: Catalogue, namespace: int, bench: str) -> None:
        """The mirror of ``catalogue``'s tags in ``namespace`` of ``server``."""
        self._server = server
        self._catalogue = catalogue
        self._bench = bench
        self.paths: Mapping[ua.NodeId, str] = {tag_node_id(path, namespace): path for path in catalogue}
        self._nodes = {path: node for node, path in self.paths.items()}
        self._seen: set[str] = set()  # tags a published value has reached; the initial read is older
        self._last: dict[str, ua.DataValue] = {}  # each tag's value as last written, for a lost server
        self.server_lost = False  # the bench's tag server seen gone, and not back
        self.applied = 0
        self.skipped = 0  # plant frames left out while the gateway was behind
        self._namespace = namespace
        self._frame_key = frame_key(PLANT_FRAME, bench=bench)
        self._repeats = CycleRepeats()
        self.events = BenchEvents(server, self._nodes, bench)  # the bench's alarms as OPC UA events

    async def add_nodes(self) -> None:
        """Add the folders, Variables and properties, each Variable waiting for its first value."""
        results = await self._server.iserver.isession.add_nodes(address_space_items(self._catalogue, self._namespace))
        for result in results:
            result.StatusCode.check()
        for node in self._nodes.values():
            await self._server.write_attribute_value(node, WAITING)

    async def take_initial(self, samples: list[Sample]) -> None:
        """Apply the initial read's DataValues, except where a published one came first."""
        for key, payload in samples:
            await self._apply(key, payload, initial=True)

    async def follow(self, inbox: asyncio.Queue[Sample]) -> None:
        """Apply every published DataValue, in the order received, until cancelled.

        A gateway that falls behind (a busy host) skips plant frames while more than
        ``_MAX_BACKLOG`` samples wait, rather than lag ever further: the values it shows stay
        the newest, and a later frame brings every plant tag again.
        """
        while True:
            key, payload = await inbox.get()
            if key == self._frame_key and inbox.qsize() > _MAX_BACKLOG:
                if not self.skipped:
                    _log.warning("falling behind the bench: plant frames skipped while %d samples wait", inbox.qsize())
                self.skipped += 1
                continue
            await self._apply(key, payload, initial=False)
            if key == self._frame_key:
                await asyncio.sleep(0)  # a get from a queue that is never empty never yields: let the server's tasks run

    async def watch_server(self, presence: asyncio.Queue[bool], read_all: Callable[[], Awaitable[list[Sample]]]) -> None:
        """Follow the bench's tag server going and coming back (``server_presence``), until cancelled."""
        while True:
            await self.server_presence(await presence.get(), read_all)

    async def server_presence(self, present: bool, read_all: Callable[[], Awaitable[list[Sample]]]) -> None:
        """Mark every value lost when the bench's tag server goes, and read them all again when it is back."""
        if not present and not self.server_lost:
            _log.warning("the bench's tag server is gone: values are the last usable ones, Uncertain")
            self.server_lost = True
            await self._mark_lost()
        elif present and self.server_lost:
            _log.info("the bench's tag server is back")
            self.server_lost = False
            for key, payload in await read_all():
                await self._apply(key, payload, initial=False)

    async def _mark_lost(self) -> None:
        """Every tag's last value as communication_lost says."""
        now = ua_time(time.time())
        for path, last in list(self._last.items()):
            await self._write(path, communication_lost(last, now))

    async def _write(self, path: str, value: ua.DataValue) -> None:
        """Write a tag's Variable and keep the value as its last."""
        self._last[path] = value
        await self._server.write_attribute_value(self._nodes[path], value)

    async def _apply(self, key: str, payload: bytes, *, initial: bool) -> None:
        """Write one tag's DataValue (or a plant frame's values) into its Variable (a malformed one is logged and skipped)."""
        if key == self._frame_key:
            await self._apply_frame(payload)
            return
        try:
            path = tag_path_from_key(key, bench=self._bench)
            dv = decode(payload)
        except (ProtocolError, DecodeError) as error:
            _log.warning("skipped a sample on %s: %s", key, error)
            return
        if not initial and is_plant_path(path) and self._repeats.is_repeat(path, dv):
            return  # the cycle's republication of a value a plant frame brought
        # A sample the tag server sent before it went, taken after it was seen gone: its last usable value too.
        await self._put(path, dv, initial=initial, lost=self.server_lost)

    async def _apply_frame(self, payload: bytes) -> None:
        """Write the plant tags' values of a plant frame into their Variables."""
        try:
            frame = decode_frame(payload)
        except DecodeError as error:
            _log.warning("skipped a plant frame: %s", error)
            return
        for path, dv in frame.items():
            if is_plant_path(path):
                self._repeats.framed(path, dv)
                await self._put(path, dv, initial=False, lost=False)  # the plant's own: live while it runs

    async def _put(self, path: str, dv: DataValue, *, initial: bool, lost: bool) -> None:
        """Write ``dv`` into the Variable of ``path``, a last usable value where ``lost``; not an initial read older than a published one."""
        descriptor = self._catalogue.get(path)
        if descriptor is None or (initial and path in self._seen):
            return
        if not initial:
            self._seen.add(path)
        value = ua_datavalue(dv, descriptor.data_type)
        await self._write(path, communication_lost(value, ua_time(time.time())) if lost else value)
        self.applied += 1
        await self.events.tag(path, dv)

    async def announce(self, events: asyncio.Queue[Sample], roles: asyncio.Queue[tuple[str, bool]]) -> None:
        """Turn the bench's events and the roles joining or leaving into OPC UA events, until cancelled."""

        async def follow_events() -> None:
            while True:
                await self.events.bench_event(*await events.get())

        async def follow_roles() -> None:
            while True:
                await self.events.presence(*await roles.get())

        await asyncio.gather(follow_events(), follow_roles())


class _TagWriter:
    """A client's write of a tag, forwarded to the bench as an acknowledged write by an operator."""

    def __init__(self, session: zenoh.Session, options: GatewayOptions) -> None:
        """Writes through ``session`` to ``options.bench``."""
        self._session = session
        self._options = options
        self.forwarded = 0

    async def write(self, path: str, item: ua.WriteValue, user: User) -> ua.StatusCode:
        """The OPC UA result of one WriteValue on the tag ``path``: the bench's StatusCode, or why it never went."""
        value = write_request_value(item)
        if isinstance(value, StatusCode):
            return ua_status(value)
        identity = encode_identity("operator", f"opcua-server:{user.name or 'anonymous'}"[:128])
        options = self._options
        status = await asyncio.to_thread(
            acknowledged_write, self._session, options.bench, path, value, identity, options.timeout, secure=options.secure
        )
        self.forwarded += 1
        return ua_status(status)


class _BenchAttributeService(AttributeService):
    """asyncua's Attribute service, with the writes of the bench's tags forwarded to the bench."""

    def __init__(
        self,
        aspace: AddressSpace,
        tags: Mapping[ua.NodeId, str],
        write_tag: Callable[[str, ua.WriteValue, User], Awaitable[ua.StatusCode]],
        *,
        secure: bool,
    ) -> None:
        """Writes of the nodes in ``tags`` go to ``write_tag``; every other write is asyncua's; ``secure``: observers write nothing."""
        super().__init__(aspace)
        self._tags = tags
        self._write_tag = write_tag
        self._secure = secure

    async def write(self, params: ua.WriteParameters, user: User = User(role=UserRole.Admin)) -> list[ua.StatusCode]:
        """One StatusCode per WriteValue, in order."""
        results: list[ua.StatusCode] = []
        allowed = may_write(user, secure=self._secure)
        for item in params.NodesToWrite:
            path = self._tags.get(item.NodeId)
            if not allowed:
                results.append(ua.StatusCode(ua.StatusCodes.BadUserAccessDenied))
            elif path is None:
                results.extend(await super().write(ua.WriteParameters(NodesToWrite=[item]), user))
            else:
                results.append(await self._write_tag(path, item, user))
        return results
