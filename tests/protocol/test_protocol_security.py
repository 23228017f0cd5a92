"""Secure mode with real zenoh sessions on loopback: TLS, mutual authentication, rights by certificate CN."""

from __future__ import annotations

import json
import queue
import stat
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest
from support import free_port, wait_until
import zenoh
from cryptography import x509

from protocol.catalogue import check_write
from protocol.tag_table import default_catalogue
from protocol.certs import make_certs
from protocol.errors import ZenohConfigError
from protocol.keys import alive_key, alive_pattern, frame_key, tag_key, tag_pattern, write_key, write_pattern, writes_key
from protocol.status import StatusCode
from protocol.security import CERT_NAMES, access_control, secure_files
from protocol.session import make_config, open_session

DEADLINE_S = 5.0


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("secure")
    make_certs(directory)
    return directory


@pytest.fixture(scope="module")
def other_ca(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("other-ca")
    make_certs(directory)
    return directory


class Mesh:
    """A secure controller on a free TLS port, and peers that dial it."""

    def __init__(self, stack: ExitStack, certs: Path) -> None:
        self.endpoint = f"tls/127.0.0.1:{free_port()}"
        self._stack = stack
        self._certs = certs
        self.controller = self.open("controller", listen=[self.endpoint], connect=[])
        self.writes: queue.Queue[tuple[str, bytes]] = queue.Queue()
        handler = lambda s: self.writes.put((str(s.key_expr), s.payload.to_bytes()))  # noqa: E731
        stack.callback(self.controller.declare_subscriber(write_pattern("**"), handler).undeclare)
        stack.callback(self.controller.declare_queryable(tag_pattern("**"), _answer, complete=True).undeclare)

    def open(self, role: str, *, certs: Path | None = None, **kwargs: object) -> zenoh.Session:
        kwargs.setdefault("connect", [self.endpoint])
        kwargs.setdefault("listen", ["tls/127.0.0.1:0"])
        config = make_config(role, secure=certs or self._certs, **kwargs)  # type: ignore[arg-type]
        return self._stack.enter_context(open_session(config))

    def linked(self, common_name: str) -> bool:
        return any(link.auth_identifier == common_name for link in self.controller.info.links())



@pytest.fixture()
def mesh(certs: Path) -> Iterator[Mesh]:
    with ExitStack() as stack:
        yield Mesh(stack, certs)


def test_make_certs_writes_a_ca_and_one_certificate_per_role_with_its_common_name(certs: Path) -> None:
    for role, name in CERT_NAMES.items():
        files = secure_files(certs, role)
        cert = x509.load_pem_x509_certificate(files.certificate.read_bytes())
        assert cert.subject.rfc4514_string() == f"CN={name}"
        assert cert.issuer.rfc4514_string() == "CN=hil-bench CA"
        sans = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert "localhost" in sans.get_values_for_type(x509.DNSName)
        assert stat.S_IMODE(files.key.stat().st_mode) == 0o600


def test_make_certs_refuses_to_replace_a_ca_without_force(certs: Path) -> None:
    before = (certs / "ca.pem").read_bytes()
    with pytest.raises(ZenohConfigError, match="already holds a CA"):
        make_certs(certs)
    assert (certs / "ca.pem").read_bytes() == before


@pytest.mark.parametrize("hosts", [[], ["bad host"], ["-x.example"], "127.0.0.1"])
def test_make_certs_refuses_bad_hosts_and_writes_nothing(tmp_path: Path, hosts: list[str]) -> None:
    with pytest.raises(ZenohConfigError, match="host"):
        make_certs(tmp_path / "out", hosts)
    assert not (tmp_path / "out").exists()


def test_secure_mode_refuses_a_plain_tcp_endpoint_and_a_missing_certificate(certs: Path, tmp_path: Path) -> None:
    with pytest.raises(ZenohConfigError, match="TLS only: tcp/127.0.0.1:7447 .*tls/127.0.0.1:7447"):
        make_config("plant", secure=certs, connect=["tcp/127.0.0.1:7447"])
    (tmp_path / "ca.pem").write_bytes((certs / "ca.pem").read_bytes())
    with pytest.raises(ZenohConfigError, match="has no plant.pem"):
        make_config("plant", secure=tmp_path)
    with pytest.raises(ZenohConfigError, match="make-certs"):
        make_config("plant", secure=tmp_path / "absent")


def test_secure_mode_defaults_to_tls_endpoints(certs: Path) -> None:
    config = make_config("plant", secure=certs)
    assert json.loads(config.get_json("connect/endpoints")) == ["tls/127.0.0.1:7447"]
    assert json.loads(config.get_json("listen/endpoints")) == ["tls/127.0.0.1:0"]
    assert json.loads(config.get_json("transport/link/tls/enable_mtls")) is True


def test_a_config_file_may_not_touch_the_tls_settings_of_secure_mode(certs: Path, tmp_path: Path) -> None:
    path = tmp_path / "site.json5"
    path.write_text('{ transport: { link: { tls: { enable_mtls: false } } } }')
    with pytest.raises(ZenohConfigError, match="enable_mtls: --secure sets it"):
        make_config("plant", secure=certs, config_file=path)


@pytest.mark.parametrize(
    ("text", "named"),
    [
        # a trusted CA added through an endpoint's options: a foreign CA's "controller" then joined
        ('{ listen: { endpoints: ["tls/127.0.0.1:7447#root_ca_certificate_base64=QUJD"] } }', "listen endpoints"),
        ('{ connect: { endpoints: { peer: ["tls/127.0.0.1:7447?x=1"] } } }', "connect endpoints"),
        ('{ transport: { link: { tls: { root_ca_certificate_base64: "QUJD" } } } }', "root_ca_certificate_base64"),
        ('{ transport: { link: { tls: { connect_certificate_base64: "QUJD" } } } }', "connect_certificate_base64"),
        ('{ transport: { link: { tls: { close_link_on_expiration: true } } } }', "close_link_on_expiration"),
        ('{ transport: { auth: { usrpwd: { user: "a", password: "b" } } } }', "transport/auth"),
    ],
)
def test_a_config_file_under_secure_adds_no_trust_no_credential_and_no_endpoint_option(
    certs: Path, tmp_path: Path, text: str, named: str
) -> None:
    path = tmp_path / "site.json5"
    path.write_text(text)
    with pytest.raises(ZenohConfigError, match=named):
        make_config("controller", secure=certs, config_file=path)


def test_access_control_gives_each_role_exactly_the_write_keys_the_catalogue_allows() -> None:
    acl = access_control(default_catalogue(), "b1")
    rules = {rule["id"]: rule for rule in acl["rules"]}  # type: ignore[index]
    catalogue = default_catalogue()
    denied = {StatusCode.BadUserAccessDenied, StatusCode.BadNotWritable}
    for role, name in (("plant", "plant"), ("operator", "panel")):
        allowed = {f"hil/b1/write/{path}" for path, d in catalogue.items() if check_write(d, None, role) not in denied}
        assert set(rules[f"{name}-write"]["key_exprs"]) == allowed  # type: ignore[index]
    panel, plant = (set(rules[f"{name}-write"]["key_exprs"]) for name in ("panel", "plant"))  # type: ignore[index]
    assert "hil/b1/write/op/lever" in panel and not any("/write/field/" in key for key in panel)
    assert "hil/b1/write/field/port/shaft_speed" in plant and not any("/write/op/" in key for key in plant)
    assert "logger-write" not in rules
    assert acl["default_permission"] == "deny"
    ingress = [key for rule in acl["rules"] if rule["flows"] == ["ingress"] for key in rule["key_exprs"]]  # type: ignore[index]
    assert ingress and all(key.startswith("hil/b1/") for key in ingress)  # one bench's keys, never hil/*


def test_peers_with_certificates_of_the_bench_ca_link_and_are_known_by_their_common_name(mesh: Mesh) -> None:
    mesh.open("plant")
    mesh.open("operator")
    assert wait_until(lambda: mesh.linked("plant") and mesh.linked("panel"))


def test_each_role_writes_only_what_its_certificate_allows(mesh: Mesh) -> None:
    panel, plant, logger = mesh.open("operator"), mesh.open("plant"), mesh.open("logger")
    assert wait_until(lambda: all(mesh.linked(name) for name in ("panel", "plant", "logger")))
    lever, speed = write_key("op/lever"), write_key("field/ship/speed")
    panel.put(speed, b"panel writes field")
    plant.put(write_key("ctrl/logic"), b"plant writes ctrl")
    logger.put(lever, b"logger writes op")
    panel.put(lever, b"panel writes op")
    plant.put(speed, b"plant writes field")
    # a reply to the logger's read comes after its put has been judged (one link, in order)
    assert [r.ok is not None for r in logger.get(tag_key("ctrl/logic"), timeout=DEADLINE_S)] == [True]
    assert wait_until(lambda: mesh.writes.qsize() >= 2)
    got = sorted(_drain(mesh.writes))
    assert got == sorted([(lever, b"panel writes op"), (speed, b"plant writes field")])


def test_the_plant_s_certificate_may_not_write_the_operator_s_orders(mesh: Mesh) -> None:
    plant, panel = mesh.open("plant"), mesh.open("operator")
    assert wait_until(lambda: mesh.linked("plant") and mesh.linked("panel"))
    plant.put(write_key("op/lever"), b"plant sets the lever")  # it set the lever to 40 % before
    plant.put(write_key("op/adaptive"), b"plant switches the logic off")
    panel.put(write_key("op/lever"), b"panel sets the lever")
    assert [r.ok is not None for r in plant.get(tag_key("ctrl/logic"), timeout=DEADLINE_S)] == [True]
    assert wait_until(lambda: mesh.writes.qsize() >= 1)
    assert [r.ok is not None for r in panel.get(tag_key("ctrl/logic"), timeout=DEADLINE_S)] == [True]
    assert _drain(mesh.writes) == [(write_key("op/lever"), b"panel sets the lever")]


def test_a_certificate_of_another_bench_is_refused_before_the_process_joins(certs: Path) -> None:
    with pytest.raises(ZenohConfigError, match="CN is 'panel', expected 'panel@b1'.*--bench b1"):
        make_config("operator", secure=certs, bench="b1")


def test_a_panel_of_another_bench_of_the_same_ca_has_no_right_on_this_one(certs: Path, tmp_path: Path) -> None:
    other = _same_ca_other_bench(certs, tmp_path / "b2", "b2")  # one CA, two benches
    endpoint = f"tls/127.0.0.1:{free_port()}"
    writes: queue.Queue[str] = queue.Queue()
    with ExitStack() as stack:
        controller = stack.enter_context(open_session(make_config("controller", secure=certs, listen=[endpoint], connect=[])))
        for bench in ("bench", "b2"):
            stack.callback(controller.declare_subscriber(write_pattern("**", bench=bench), lambda s: writes.put(str(s.key_expr))).undeclare)
        stack.callback(controller.declare_queryable(tag_pattern("**"), _answer, complete=True).undeclare)
        stranger = stack.enter_context(open_session(make_config("operator", secure=other, listen=[], connect=[endpoint], bench="b2")))
        own = stack.enter_context(open_session(make_config("operator", secure=certs, listen=[], connect=[endpoint])))
        assert wait_until(lambda: {link.auth_identifier for link in controller.info.links()} == {"panel", "panel@b2"})
        stranger.put(write_key("op/lever"), b"b2's panel drives this bench")
        stranger.put(write_key("op/lever", bench="b2"), b"b2's keys")
        assert [r.ok for r in stranger.get(tag_key("ctrl/logic"), timeout=1.0)] == []  # nor may it read
        own.put(write_key("op/lever"), b"this bench's panel")
        assert writes.get(timeout=DEADLINE_S) == write_key("op/lever")
        assert [r.ok is not None for r in own.get(tag_key("ctrl/logic"), timeout=DEADLINE_S)] == [True]
        assert writes.empty()


def _same_ca_other_bench(certs: Path, directory: Path, bench: str) -> Path:
    """A copy of ``certs`` whose panel certificate is ``bench``'s, issued by the same CA."""
    import datetime
    import shutil

    from cryptography.hazmat.primitives.asymmetric import ec

    from protocol import certs as issuing

    shutil.copytree(certs, directory)
    key = ec.generate_private_key(ec.SECP256R1())
    start = datetime.datetime.now(datetime.timezone.utc) - datetime.timedelta(minutes=5)
    hosts = issuing._subject_names(issuing.DEFAULT_HOSTS)
    cert = issuing._leaf_certificate(f"panel@{bench}", key, issuing._ca_key(certs), hosts, start, start + datetime.timedelta(days=1))
    issuing._write_cert(directory / "panel.pem", cert)
    issuing._write_key(directory / "panel.key", key)
    return directory


def test_only_the_plant_may_put_a_write_batch(mesh: Mesh) -> None:
    batches: queue.Queue[bytes] = queue.Queue()
    mesh._stack.callback(mesh.controller.declare_subscriber(writes_key(), lambda s: batches.put(s.payload.to_bytes())).undeclare)
    panel, plant, logger = mesh.open("operator"), mesh.open("plant"), mesh.open("logger")
    assert wait_until(lambda: all(mesh.linked(name) for name in ("panel", "plant", "logger")))
    panel.put(writes_key(), b"panel batch")
    logger.put(writes_key(), b"logger batch")
    plant.put(writes_key(), b"plant batch")
    assert batches.get(timeout=DEADLINE_S) == b"plant batch"
    assert [r.ok is not None for r in panel.get(tag_key("ctrl/logic"), timeout=DEADLINE_S)] == [True]
    assert [r.ok is not None for r in logger.get(tag_key("ctrl/logic"), timeout=DEADLINE_S)] == [True]
    assert batches.empty()  # the panel's and the logger's were dropped, both links judged by now


def test_a_panel_acknowledged_write_to_field_gets_no_reply_while_one_to_op_is_answered(mesh: Mesh) -> None:
    mesh._stack.callback(mesh.controller.declare_queryable(write_pattern("**"), _answer, complete=True).undeclare)
    panel = mesh.open("operator")
    assert wait_until(lambda: mesh.linked("panel"))
    lever = [r.ok for r in panel.get(write_key("op/lever"), payload=b"{}", timeout=2.0)]
    speed = [r.ok for r in panel.get(write_key("field/ship/speed"), payload=b"{}", timeout=2.0)]
    assert [s.payload.to_bytes() for s in lever if s is not None] == [b"answered"]
    assert speed == []


@pytest.mark.parametrize("key", [tag_key("ctrl/port/pitch_command"), frame_key("ctrl")], ids=["tag", "frame"])
def test_the_plant_ignores_a_command_forged_by_a_panel_and_takes_the_controller_s(mesh: Mesh, key: str) -> None:
    plant = mesh.open("plant")
    panel = mesh.open("operator")
    inbox: queue.Queue[bytes] = queue.Queue()
    sub = plant.declare_subscriber(key, lambda s: inbox.put(s.payload.to_bytes()))
    try:
        # the panel's put would reach the plant over their direct link, where the plant's ACL drops it
        assert wait_until(lambda: any(link.auth_identifier == "panel" for link in plant.info.links()))
        publisher = mesh.controller.declare_publisher(key)
        forger = panel.declare_publisher(key)
        assert wait_until(lambda: publisher.matching_status.matching and forger.matching_status.matching)
        for n in range(3):
            forger.put(b"forged")
            publisher.put(f"real {n}".encode())
            assert inbox.get(timeout=DEADLINE_S) == f"real {n}".encode()
        assert inbox.empty()
        publisher.undeclare()
        forger.undeclare()
    finally:
        sub.undeclare()


def test_a_panel_cannot_pose_as_the_controller_through_its_liveliness_token(mesh: Mesh) -> None:
    seen: queue.Queue[str] = queue.Queue()
    listener = mesh.controller.liveliness().declare_subscriber(alive_pattern(), lambda s: seen.put(str(s.key_expr)))
    try:
        panel = mesh.open("operator")
        assert wait_until(lambda: mesh.linked("panel"))
        # declared in this order on one link: the forged token would come first
        forged = panel.liveliness().declare_token(alive_key("controller"))
        own = panel.liveliness().declare_token(alive_key("operator"))
        assert seen.get(timeout=DEADLINE_S) == alive_key("operator")
        assert seen.empty()
        del forged, own
    finally:
        listener.undeclare()


def test_a_peer_with_a_certificate_of_another_ca_is_refused(mesh: Mesh, other_ca: Path) -> None:
    stranger = mesh.open("operator", certs=other_ca, listen=[])
    inbox: queue.Queue[bytes] = queue.Queue()
    sub = stranger.declare_subscriber(tag_pattern("**"), lambda s: inbox.put(s.payload.to_bytes()))
    try:
        _controller_reaches_a_plant_but_not(mesh, inbox)
        assert stranger.info.links() == [] and not mesh.linked("panel")
        assert [r.ok for r in stranger.get(tag_pattern("**"), timeout=0.5)] == []
    finally:
        sub.undeclare()


def test_a_plain_tcp_peer_dialling_the_tls_port_is_refused(mesh: Mesh) -> None:
    tcp = mesh.endpoint.replace("tls/", "tcp/")
    plain = mesh._stack.enter_context(open_session(make_config("operator", listen=[], connect=[tcp])))
    inbox: queue.Queue[bytes] = queue.Queue()
    sub = plain.declare_subscriber(tag_pattern("**"), lambda s: inbox.put(s.payload.to_bytes()))
    try:
        _controller_reaches_a_plant_but_not(mesh, inbox)
        assert plain.info.links() == []
        assert [r.ok for r in plain.get(tag_pattern("**"), timeout=0.5)] == []
    finally:
        sub.undeclare()


def _controller_reaches_a_plant_but_not(mesh: Mesh, inbox: queue.Queue[bytes]) -> None:
    """A secure plant gets the controller's publications while ``inbox`` (an intruder's) stays empty."""
    friend = mesh.open("plant", listen=[])
    got: queue.Queue[bytes] = queue.Queue()
    sub = friend.declare_subscriber(tag_pattern("**"), lambda s: got.put(s.payload.to_bytes()))
    try:
        assert wait_until(lambda: mesh.linked("plant"))
        deadline = time.monotonic() + DEADLINE_S
        while got.qsize() < 20 and time.monotonic() < deadline:  # half a second of publications
            mesh.controller.put(tag_key("ctrl/logic"), b"secret")
            threading.Event().wait(0.025)
        assert got.qsize() >= 20 and inbox.empty()
    finally:
        sub.undeclare()


def _answer(query: zenoh.Query) -> None:
    with query:
        query.reply(query.key_expr, b"answered")


def _drain(q: queue.Queue[tuple[str, bytes]]) -> list[tuple[str, bytes]]:
    items = []
    while True:
        try:
            items.append(q.get_nowait())
        except queue.Empty:
            return items
