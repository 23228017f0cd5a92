"""make_config and open_session, with real zenoh sessions on loopback (no mocks)."""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from support import wait_until
import zenoh

from protocol.catalogue import check_write
from protocol.tag_table import default_catalogue
from protocol.datavalue import (
    JSON_ENCODING,
    decode_write_reply,
    decode_write_request,
    encode_write_reply,
    encode_write_request,
)
from protocol.errors import DecodeError, SessionError, ZenohConfigError
from protocol.keys import alive_key, alive_pattern, tag_key, tag_pattern, write_key, write_path_from_key, write_pattern
from protocol.roles import decode_identity, encode_identity
from protocol.session import (
    DEFAULT_CONTROLLER_ENDPOINT,
    EPHEMERAL_LISTEN_ENDPOINT,
    make_config,
    open_session,
    validate_endpoint,
    zenoh_reason,
)
from protocol.status import StatusCode

OpenPeer = Callable[..., zenoh.Session]
DEADLINE_S = 5.0  # generous: the mesh forms in milliseconds on loopback
ZENOH_DEFAULT_LEASE_S = 10.0  # zenoh's own link lease (DEFAULT_CONFIG.json5, transport/link/tx/lease)


def _setting(config: zenoh.Config, key: str) -> object:
    return json.loads(config.get_json(key))


def _key_collector(inbox: queue.Queue[str]) -> Callable[[zenoh.Sample], None]:
    """A subscriber callback that hands each sample's key to ``inbox`` (the test thread reads it)."""

    def collect(sample: zenoh.Sample) -> None:
        inbox.put(str(sample.key_expr))

    return collect


# --- make_config ---------------------------------------------------------------------


def test_config_is_peer_with_multicast_off_and_the_given_endpoints(controller_endpoint: str) -> None:
    config = make_config("plant", listen=["tcp/127.0.0.1:0"], connect=[controller_endpoint])
    assert _setting(config, "mode") == "peer"
    assert _setting(config, "scouting/multicast/enabled") is False
    assert _setting(config, "scouting/gossip/enabled") is True
    assert _setting(config, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert _setting(config, "connect/endpoints") == [controller_endpoint]
    assert _setting(config, "transport/link/tx/lease") == 1000
    assert _setting(config, "transport/link/tx/keep_alive") == 4
    assert _setting(config, "transport/shared_memory/enabled") is False


@pytest.mark.parametrize(
    ("role", "listen", "connect"),
    [
        ("controller", [DEFAULT_CONTROLLER_ENDPOINT], []),
        ("plant", [EPHEMERAL_LISTEN_ENDPOINT], [DEFAULT_CONTROLLER_ENDPOINT]),
        ("operator", [EPHEMERAL_LISTEN_ENDPOINT], [DEFAULT_CONTROLLER_ENDPOINT]),
        ("logger", [EPHEMERAL_LISTEN_ENDPOINT], [DEFAULT_CONTROLLER_ENDPOINT]),
    ],
)
def test_default_endpoints_are_loopback_and_meet_at_the_controller(
    role: str, listen: list[str], connect: list[str]
) -> None:
    config = make_config(role)
    assert _setting(config, "listen/endpoints") == listen
    assert _setting(config, "connect/endpoints") == connect
    assert all("127.0.0.1" in endpoint for endpoint in listen + connect)


def test_client_mode_listens_nowhere() -> None:
    config = make_config("operator", mode="client")
    assert _setting(config, "mode") == "client"
    assert _setting(config, "listen/endpoints") == []
    with pytest.raises(ZenohConfigError, match="client cannot listen"):
        make_config("operator", mode="client", listen=["tcp/127.0.0.1:0"])


def test_config_file_supplies_what_make_config_does_not_set(tmp_path: Path) -> None:
    path = tmp_path / "zenoh.json5"
    path.write_text("{ queries_default_timeout: 1234 }")
    config = make_config("plant", config_file=path)
    assert _setting(config, "queries_default_timeout") == 1234
    assert _setting(config, "scouting/multicast/enabled") is False
    assert _setting(config, "transport/link/tx/lease") == 1000


def test_config_file_wins_over_the_defaults_and_arguments_win_over_the_file(tmp_path: Path) -> None:
    path = tmp_path / "site.json5"
    path.write_text(
        '{ listen: { endpoints: ["tcp/127.0.0.1:17001"] }, connect: { endpoints: ["tcp/127.0.0.1:17002"] },'
        " transport: { link: { tx: { lease: 3000 } } } }"
    )
    from_file = make_config("plant", config_file=path)
    assert _setting(from_file, "listen/endpoints") == ["tcp/127.0.0.1:17001"]
    assert _setting(from_file, "connect/endpoints") == ["tcp/127.0.0.1:17002"]
    assert _setting(from_file, "transport/link/tx/lease") == 3000
    given = make_config("plant", config_file=path, connect=["tcp/127.0.0.1:17003"], lease_ms=2000)
    assert _setting(given, "connect/endpoints") == ["tcp/127.0.0.1:17003"]
    assert _setting(given, "transport/link/tx/lease") == 2000
    assert _setting(given, "listen/endpoints") == ["tcp/127.0.0.1:17001"]


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("{ scouting: { multicast: { enabled: true } } }", "scouting/multicast/enabled"),
        ('{ mode: "router" }', "mode"),
        ("{ transport: { link: { tx: { lease: 5 } } } }", "lease_ms"),
        ('{ connect: { endpoints: ["tcp/127.0.0.1:0"] } }', "port 0"),
    ],
)
def test_config_file_that_breaks_the_bench_rules_is_refused_naming_the_key(
    tmp_path: Path, text: str, named: str
) -> None:
    path = tmp_path / "site.json5"
    path.write_text(text)
    with pytest.raises(ZenohConfigError, match=named):
        make_config("plant", config_file=path)


def test_config_file_that_zenoh_cannot_read_is_refused_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.json5"
    path.write_text("{ listen: ")
    with pytest.raises(ZenohConfigError, match="broken.json5"):
        make_config("plant", config_file=path)
    with pytest.raises(ZenohConfigError, match="does not exist"):
        make_config("plant", config_file=tmp_path / "absent.json5")


@pytest.mark.parametrize(
    "endpoint",
    ["tcp/127.0.0.1:7447", "tls/[::1]:7447", "tcp/localhost:0", "udp/10.0.0.2:65535", "quic/bench-host.example:7447"],
)
def test_validate_endpoint_accepts_zenoh_locators(endpoint: str) -> None:
    assert validate_endpoint(endpoint) == endpoint


@pytest.mark.parametrize(
    "endpoint",
    [
        "",
        "127.0.0.1:7447",
        "tcp/127.0.0.1",
        "tcp/127.0.0.1:99999",
        "tcp/300.1.1.1:7447",
        "http/127.0.0.1:80",
        "tcp/[zz::1]:7447",
        "tcp/host_name:7447",
        "tcp/127.0.0.1:7447#iface=lo",
        "tcp//127.0.0.1:7447",
        "garbage",
    ],
)
def test_validate_endpoint_refuses_garbage_cleanly(endpoint: str) -> None:
    with pytest.raises(ZenohConfigError, match="invalid endpoint"):
        validate_endpoint(endpoint)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"role": "admin"},
        {"role": "plant", "mode": "mesh"},
        {"role": "plant", "lease_ms": 10},
        {"role": "plant", "lease_ms": 1000.0},
        {"role": "plant", "keep_alive": 0},
        {"role": "plant", "connect": "tcp/127.0.0.1:7447"},
        {"role": "plant", "connect": ["tcp/127.0.0.1:0"]},
        {"role": "plant", "config_file": "/nonexistent/zenoh.json5"},
    ],
)
def test_make_config_refuses_invalid_arguments(kwargs: dict[str, object]) -> None:
    with pytest.raises(ZenohConfigError):
        make_config(**kwargs)  # type: ignore[arg-type]


# --- sessions --------------------------------------------------------------------------


def test_open_session_closes_on_an_exception(controller_endpoint: str) -> None:
    with (
        pytest.raises(RuntimeError, match="boom"),
        open_session(make_config("controller", listen=[controller_endpoint])) as session,
    ):
        raise RuntimeError("boom")
    assert session.is_closed()


def test_open_session_on_a_busy_port_is_a_session_error() -> None:
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        busy = f"tcp/127.0.0.1:{holder.getsockname()[1]}"
        with pytest.raises(SessionError) as raised, open_session(make_config("controller", listen=[busy])):
            pass
    said = str(raised.value)
    assert said.startswith(f"cannot listen on {busy}: the port is in use") and "--listen" in said
    assert ".rs" not in said and "os error" not in said  # zenoh's Rust source location and errno: not for users


def test_three_peers_form_a_mesh_and_see_each_others_publications(
    open_peer: OpenPeer, controller_endpoint: str
) -> None:
    controller = open_peer("controller", listen=[controller_endpoint])
    plant = open_peer("plant", connect=[controller_endpoint])
    panel = open_peer("operator", connect=[controller_endpoint])
    peers = {"controller": controller, "plant": plant, "operator": panel}
    received: dict[str, queue.Queue[str]] = {name: queue.Queue() for name in peers}
    for name, session in peers.items():
        session.declare_subscriber(tag_pattern(bench="mesh"), _key_collector(received[name]))

    expected = {tag_key(f"from/{name}", bench="mesh") for name in peers}
    seen: dict[str, set[str]] = {name: set() for name in peers}
    deadline = time.monotonic() + DEADLINE_S
    # Subscriptions propagate asynchronously: publish again until every peer has every key.
    while any(seen[name] != expected for name in peers) and time.monotonic() < deadline:
        for name, session in peers.items():
            session.put(tag_key(f"from/{name}", bench="mesh"), b"{}", encoding=JSON_ENCODING)
        for name in peers:
            try:
                while True:
                    seen[name].add(received[name].get(timeout=0.05))
            except queue.Empty:
                pass
    assert seen == {name: expected for name in peers}


def test_a_peer_listening_on_port_zero_is_reached_directly_through_gossip(
    open_peer: OpenPeer, controller_endpoint: str
) -> None:
    open_peer("controller", listen=[controller_endpoint])
    plant = open_peer("plant", connect=[controller_endpoint])
    panel = open_peer("operator", connect=[controller_endpoint])
    # The panel only ever dialled the controller: a link to the plant came from gossip.
    assert wait_until(lambda: str(plant.zid()) in {str(link.zid) for link in panel.info.links()})
    plant_ports = {link.src.rsplit(":", 1)[1] for link in plant.info.links()}
    assert "0" not in plant_ports


def test_a_closing_peer_is_seen_through_liveliness(open_peer: OpenPeer, controller_endpoint: str) -> None:
    controller = open_peer("controller", listen=[controller_endpoint])
    events: queue.Queue[tuple[str, str]] = queue.Queue()
    controller.liveliness().declare_subscriber(
        alive_pattern(bench="live"), lambda sample: events.put((str(sample.kind), str(sample.key_expr))), history=True
    )
    with open_session(make_config("plant", connect=[controller_endpoint])) as plant:
        # Keep the token: zenoh-python undeclares a token as soon as it is garbage-collected.
        token = plant.liveliness().declare_token(alive_key("plant", bench="live"))
        assert events.get(timeout=DEADLINE_S) == ("SampleKind.PUT", "hil/live/alive/plant")
        assert events.empty()
    assert events.get(timeout=DEADLINE_S) == ("SampleKind.DELETE", "hil/live/alive/plant")
    del token


def test_a_hung_peer_is_dropped_by_our_lease_not_zenohs_default(controller_endpoint: str, open_peer: OpenPeer) -> None:
    controller = open_peer("controller", listen=[controller_endpoint])
    events: queue.Queue[tuple[str, float]] = queue.Queue()
    controller.liveliness().declare_subscriber(
        alive_pattern(bench="hang"), lambda sample: events.put((str(sample.kind), time.monotonic()))
    )
    script = (
        "import sys, zenoh\n"
        "from protocol.session import make_config, open_session\n"
        "from protocol.keys import alive_key\n"
        f"with open_session(make_config('plant', connect=[{controller_endpoint!r}])) as s:\n"
        "    token = s.liveliness().declare_token(alive_key('plant', bench='hang'))\n"
        "    print('ready', flush=True)\n"
        "    sys.stdin.read()\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    child = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == b"ready"
        assert events.get(timeout=DEADLINE_S)[0] == "SampleKind.PUT"
        stopped_at = time.monotonic()
        os.kill(child.pid, signal.SIGSTOP)  # hung, not dead: its TCP links stay open
        kind, seen_at = events.get(timeout=ZENOH_DEFAULT_LEASE_S)
        assert kind == "SampleKind.DELETE"
        # The lease (1000 ms), not a closed socket, drops it: never before some 0.75 s of silence
        # (the last keep-alive came at most a quarter lease before the stop). The upper bound only
        # tells our lease from zenoh's default of 10 s, with room for a loaded machine's delays;
        # how close it comes to 1 s is not this test's to say.
        assert 0.5 < seen_at - stopped_at < ZENOH_DEFAULT_LEASE_S / 2
    finally:
        child.kill()
        child.wait(timeout=DEADLINE_S)


def test_acknowledged_write_round_trips_identity_value_and_status(
    open_peer: OpenPeer, controller_endpoint: str
) -> None:
    catalogue = default_catalogue()
    server = open_peer("controller", listen=[controller_endpoint])
    plant = open_peer("plant", connect=[controller_endpoint])

    def answer(query: zenoh.Query) -> None:
        with query:
            identity = decode_identity(query.attachment)
            path = write_path_from_key(query.key_expr, bench="ack")
            try:
                value = decode_write_request(query.payload if query.payload is not None else b"").value
                status = check_write(catalogue.get(path), value, identity.role)
            except DecodeError as error:
                status = error.status
            query.reply(query.key_expr, encode_write_reply(status, identity.role), encoding=JSON_ENCODING)

    server.declare_queryable(write_pattern(bench="ack"), answer, complete=True)
    # Declarations propagate asynchronously: wait until the plant knows of the queryable.
    probe = plant.declare_querier(write_key("op/lever", bench="ack"))
    # The stub types matching_status as bool; it is a MatchingStatus object (ZENOH_NOTES.md).
    assert wait_until(lambda: probe.matching_status.matching)  # type: ignore[attr-defined]

    def write(path: str, payload: bytes, attachment: bytes | None) -> tuple[StatusCode, str]:
        for reply in plant.get(
            write_key(path, bench="ack"), payload=payload, attachment=attachment, timeout=DEADLINE_S
        ):
            assert reply.ok is not None
            answer_ = decode_write_reply(reply.ok.payload)
            return answer_.status, answer_.message
        raise AssertionError("no reply")

    as_plant = encode_identity("plant", "test-plant")
    assert write("field/port/thrust", encode_write_request(350.0), as_plant) == (StatusCode.Good, "plant")
    assert write("field/port/thrust", encode_write_request(350.0), None) == (StatusCode.BadUserAccessDenied, "operator")
    assert write("op/lever", b'{"value": NaN}', None) == (StatusCode.BadDecodingError, "operator")
    assert write("op/lever", b'{"value": 1e400}', None) == (StatusCode.BadOutOfRange, "operator")


def test_zenohs_rust_source_locations_are_not_said() -> None:
    error = RuntimeError("Can not create a new TCP listener bound to tcp/127.0.0.1:1: [denied at /root/.cargo/git/x/io/tcp.rs:61.]")
    assert zenoh_reason(error) == "Can not create a new TCP listener bound to tcp/127.0.0.1:1: [denied]"
