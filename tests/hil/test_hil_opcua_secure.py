"""hil-bench opcua-server --secure against a secure bench, through asyncua's client and tools.

Real processes on loopback: a controller in secure mode (TLS, access control) and a gateway
with --secure on the same make-certs directory; each OPC UA exchange is a client session of
its own. The users: alice (operator) and bob (observer) by password, carol (operator) and
dave (observer) by X.509 certificate; mallory's certificate and a client application
certificate come from another bench's CA.
"""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from asyncua import Client, ua
from asyncua.crypto import security_policies
from support import CLI, DEADLINE_S, bench_process, free_port, opcua_serving, wait_for_server, wait_until

from protocol.certs import make_certs, opcua_user_certificate
from protocol.session import make_config, open_session

_START_S = 60.0  # the gateway's start (asyncua's import, the browse, the address space): seconds on a loaded machine

POLICIES = [name for name in ("Basic256Sha256", "Aes128Sha256RsaOaep", "Aes256Sha256RsaPss")
            if hasattr(security_policies, f"SecurityPolicy{name}")]
PASSWORDS = {"alice": ("operator", "alice-pw"), "bob": ("observer", "bob-pw")}


@dataclass(frozen=True)
class Gateway:
    """The secure gateway under test."""

    url: str
    certs: Path  # the bench's make-certs directory
    other: Path  # another bench's
    endpoint: str  # the controller's zenoh endpoint
    bench: str


def _add_password_user(certs: Path, name: str, role: str, password: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*CLI, "opcua-user", str(certs), name, "--role", role], input=f"{password}\n",
        capture_output=True, text=True, timeout=60,
    )


def _client(gateway: Gateway, policy: str = "Basic256Sha256", *, app: Path | None = None) -> Client:
    """A client to the gateway whose secure channel uses ``policy`` and the application certificate in ``app``."""
    client = Client(gateway.url, timeout=DEADLINE_S)
    client._bench_security = (policy, app or gateway.certs)  # type: ignore[attr-defined]
    return client


async def _open(client: Client, *, user: str | None = None, password: str | None = None, cert: Path | None = None) -> Client:
    policy, app = client._bench_security  # type: ignore[attr-defined]
    if user is not None:
        client.set_user(user)
        client.set_password(password or "")
    if cert is not None:
        await client.load_client_certificate(str(cert))
        await client.load_private_key(str(cert.with_name(f"{cert.stem}-key.pem")))
    await client.set_security(
        getattr(security_policies, f"SecurityPolicy{policy}"), str(app / "opcua-client.pem"),
        str(app / "opcua-client-key.pem"), mode=ua.MessageSecurityMode.SignAndEncrypt,
    )
    await client.connect()
    return client


async def _read_write(client: Client, value: float) -> tuple[float, str]:
    """Read op/lever, then write ``value`` to it: the value read and the write's StatusCode name."""
    node = client.get_node(ua.NodeId("op/lever", 2))
    before = await node.read_value()
    try:
        await node.write_value(ua.DataValue(ua.Variant(value, ua.VariantType.Double)))
        status = "Good"
    except ua.UaStatusCodeError as error:
        status = type(error).__name__
    finally:
        await client.disconnect()
    return before, status


def _refusal(coroutine) -> str:  # noqa: ANN001 (a coroutine)
    """The StatusCode name a refused connection raised."""
    async def attempt() -> str:
        try:
            await coroutine
        except ua.UaStatusCodeError as error:
            return type(error).__name__
        return "connected"
    return asyncio.run(attempt())


def _bench_lever(gateway: Gateway) -> float:
    from protocol.datavalue import decode
    from protocol.keys import tag_key

    config = make_config("operator", listen=(), connect=(gateway.endpoint,), secure=gateway.certs, bench=gateway.bench)
    with open_session(config) as session:
        assert wait_for_server(session, gateway.bench)
        replies = [r.ok for r in session.get(tag_key("op/lever", bench=gateway.bench), timeout=DEADLINE_S) if r.ok]
    return decode(replies[0].payload).value  # type: ignore[return-value]



@pytest.fixture(scope="module")
def gateway(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Gateway]:
    """A secure controller and a secure opcua-server on free ports, with the users of the module docstring."""
    root = tmp_path_factory.mktemp("opcua-secure")
    certs, other = root / "certs", root / "other"
    endpoint, bench = f"tls/127.0.0.1:{free_port()}", f"s{free_port()}"
    make_certs(certs, bench=bench)
    make_certs(other, bench=bench)
    for name, (role, password) in PASSWORDS.items():
        added = _add_password_user(certs, name, role, password)
        assert added.returncode == 0 and f"added {name}" in added.stdout, added.stderr
    opcua_user_certificate(certs, "carol", "operator")
    opcua_user_certificate(certs, "dave", "observer")
    opcua_user_certificate(other, "mallory", "operator")
    url = f"opc.tcp://127.0.0.1:{free_port()}"
    controller_args = ["controller", "--listen", endpoint, "--bench", bench, "--secure", str(certs)]
    gateway_args = ["opcua-server", "--endpoint", url, "--connect", endpoint, "--bench", bench, "--secure", str(certs)]
    with bench_process(controller_args, root / "controller.log") as controller:
        config = make_config("operator", listen=(), connect=(endpoint,), secure=certs, bench=bench)
        with open_session(config) as session:
            assert wait_for_server(session, bench), (root / "controller.log").read_text()
        with bench_process(gateway_args, root / "opcua-server.log") as child:
            assert wait_until(lambda: child.poll() is not None or opcua_serving(url), _START_S), (root / "opcua-server.log").read_text()
            assert child.poll() is None and controller.poll() is None, (root / "opcua-server.log").read_text()
            yield Gateway(url, certs, other, endpoint, bench)


def test_only_encrypted_endpoints_and_named_users_are_offered(gateway: Gateway) -> None:
    endpoints = asyncio.run(Client(gateway.url, timeout=DEADLINE_S).connect_and_get_server_endpoints())
    assert {e.SecurityPolicyUri for e in endpoints} == {getattr(security_policies, f"SecurityPolicy{p}").URI for p in POLICIES}
    assert {e.SecurityMode for e in endpoints} == {ua.MessageSecurityMode.SignAndEncrypt}
    tokens = {t.TokenType for e in endpoints for t in e.UserIdentityTokens}
    assert tokens == {ua.UserTokenType.UserName, ua.UserTokenType.Certificate}


@pytest.mark.parametrize("policy", POLICIES)
def test_an_operator_reads_and_writes_op_lever(gateway: Gateway, policy: str) -> None:
    value = 10.0 + POLICIES.index(policy)
    _, status = asyncio.run(_read_write_as(gateway, policy, value, user="alice", password="alice-pw"))
    assert status == "Good"
    assert wait_until(lambda: _bench_lever(gateway) == value)


def test_an_observer_reads_but_its_write_is_denied(gateway: Gateway) -> None:
    before = _bench_lever(gateway)
    read, status = asyncio.run(_read_write_as(gateway, "Basic256Sha256", before + 7.0, user="bob", password="bob-pw"))
    assert read == before and status == "BadUserAccessDenied"
    assert _bench_lever(gateway) == before


async def _user_access_levels(client: Client, paths: tuple[str, ...]) -> list[int]:
    """The UserAccessLevel of each of ``paths`` as this session reads it."""
    try:
        return [
            (await client.get_node(ua.NodeId(path, 2)).read_attribute(ua.AttributeIds.UserAccessLevel)).Value.Value
            for path in paths
        ]
    finally:
        await client.disconnect()


@pytest.mark.parametrize(
    ("identity", "levels"),
    [
        ({"user": "alice", "password": "alice-pw"}, [3, 1, 1]),  # an operator: op/* read and write
        ({"user": "bob", "password": "bob-pw"}, [1, 1, 1]),  # an observer: op/* read-only too
        ({"cert": "carol"}, [3, 1, 1]),
        ({"cert": "dave"}, [1, 1, 1]),
    ],
    ids=["operator", "observer", "operator by certificate", "observer by certificate"],
)
def test_each_session_reads_the_user_access_level_of_its_role(gateway: Gateway, identity: dict, levels: list[int]) -> None:
    if "cert" in identity:
        identity = {"cert": gateway.certs / f"opcua-users/{identity['cert']}.pem"}
    paths = ("op/lever", "field/ship/speed", "ctrl/logic")
    assert asyncio.run(_levels(gateway, identity, paths)) == levels


async def _levels(gateway: Gateway, identity: dict, paths: tuple[str, ...]) -> list[int]:
    return await _user_access_levels(await _open(_client(gateway), **identity), paths)


def test_x509_users_have_the_role_their_certificate_names(gateway: Gateway) -> None:
    _, written = asyncio.run(_read_write_as(gateway, "Basic256Sha256", 21.0, cert=gateway.certs / "opcua-users/carol.pem"))
    assert written == "Good" and wait_until(lambda: _bench_lever(gateway) == 21.0)
    _, denied = asyncio.run(_read_write_as(gateway, "Basic256Sha256", 22.0, cert=gateway.certs / "opcua-users/dave.pem"))
    assert denied == "BadUserAccessDenied" and _bench_lever(gateway) == 21.0


async def _read_write_as(gateway: Gateway, policy: str, value: float, **identity: object) -> tuple[float, str]:
    return await _read_write(await _open(_client(gateway, policy), **identity), value)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("identity", "refused"),
    [
        ({}, "BadIdentityTokenRejected"),  # anonymous
        ({"user": "alice", "password": "wrong"}, "BadUserAccessDenied"),
        ({"user": "nobody", "password": "alice-pw"}, "BadUserAccessDenied"),
        ({"user": "bob", "password": ""}, "BadUserAccessDenied"),
    ],
)
def test_anonymous_a_wrong_password_and_an_unknown_user_are_refused(gateway: Gateway, identity: dict, refused: str) -> None:
    assert _refusal(_open(_client(gateway), **identity)) == refused


def test_a_user_certificate_of_another_ca_is_refused(gateway: Gateway) -> None:
    assert _refusal(_open(_client(gateway), cert=gateway.other / "opcua-users/mallory.pem")) == "BadUserAccessDenied"


def test_a_client_application_certificate_of_another_ca_is_refused(gateway: Gateway) -> None:
    client = _client(gateway, app=gateway.other)
    assert _refusal(_open(client, user="alice", password="alice-pw")) == "BadCertificateUntrusted"


def test_a_session_forced_over_a_channel_without_security_is_refused(gateway: Gateway) -> None:
    """asyncua's server opens a None channel for discovery; activating a session over it must fail."""

    async def forced() -> None:
        client = Client(gateway.url, timeout=DEADLINE_S)
        await client.connect_socket()
        try:
            await client.send_hello()
            await client.open_secure_channel()
            create = ua.CreateSessionParameters(
                ClientDescription=ua.ApplicationDescription(ApplicationUri="urn:forced", ApplicationType=ua.ApplicationType.Client),
                EndpointUrl=gateway.url, SessionName="forced", ClientNonce=os.urandom(32), RequestedSessionTimeout=60000,
            )
            await client.uaclient.create_session(create)
            token = ua.UserNameIdentityToken(PolicyId="username", UserName="alice", Password=b"alice-pw")
            await client.uaclient.activate_session(
                ua.ActivateSessionParameters(UserIdentityToken=token, LocaleIds=["en"], ClientSignature=ua.SignatureData())
            )
        finally:
            client.disconnect_socket()

    assert _refusal(forced()) == "BadSecurityModeRejected"


def _tool(name: str, gateway: Gateway, *args: str) -> subprocess.CompletedProcess[str]:
    """One of asyncua's command-line tools, as a user runs it, with the bench's client certificate."""
    security = f"Basic256Sha256,SignAndEncrypt,{gateway.certs}/opcua-client.pem,{gateway.certs}/opcua-client-key.pem"
    tool = Path(sys.executable).with_name(name)
    return subprocess.run(
        [str(tool), "-u", gateway.url, "-n", "ns=2;s=op/lever", "--security", security, *args],
        capture_output=True, text=True, timeout=60,
    )


def test_asyncua_tools_read_and_write_with_security_and_a_user(gateway: Gateway) -> None:
    written = _tool("uawrite", gateway, "--user", "alice", "--password", "alice-pw", "-t", "double", "42")
    assert written.returncode == 0 and "Bad" not in written.stdout + written.stderr, written.stdout + written.stderr
    assert wait_until(lambda: _bench_lever(gateway) == 42.0)
    read = _tool("uaread", gateway, "--user", "bob", "--password", "bob-pw")
    assert read.returncode == 0 and read.stdout.strip() == "42.0", read.stdout + read.stderr
    denied = _tool("uawrite", gateway, "--user", "bob", "--password", "bob-pw", "-t", "double", "5")
    assert "BadUserAccessDenied" in denied.stdout + denied.stderr
    assert _bench_lever(gateway) == 42.0
