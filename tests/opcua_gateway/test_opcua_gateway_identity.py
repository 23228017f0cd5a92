"""Secure mode's pure parts: password hashes, the password file, user and application certificates, who may write, each user's access level."""

from __future__ import annotations

import datetime
from pathlib import Path

import pytest
from asyncua import ua
from asyncua.common.callback import ServerItemCallback
from asyncua.crypto.permission_rules import User, UserRole
from cryptography import x509

from opcua_gateway._identity import (
    PasswordUser,
    certificate_user,
    check_password,
    hash_password,
    is_trusted,
    parse_passwords,
    with_password_user,
)
from opcua_gateway._secure import BenchUser, may_write, user_access_level
from protocol.certs import make_certs, opcua_user_certificate



@pytest.fixture
def now() -> datetime.datetime:
    """The time of the test (not of the module's import: the certificates are made later, and back-dated 5 min only)."""
    return datetime.datetime.now(datetime.timezone.utc)


@pytest.fixture(scope="module")
def cas(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    ours, theirs = tmp_path_factory.mktemp("ours"), tmp_path_factory.mktemp("theirs")
    make_certs(ours, force=True)
    make_certs(theirs, force=True)
    return ours, theirs


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_a_password_hash_is_salted_and_checks_only_its_password() -> None:
    first, second = hash_password("s3cret"), hash_password("s3cret")
    assert first != second and "s3cret" not in first  # a fresh salt each time, no password stored
    assert first.startswith("scrypt$16384$8$1$")
    assert check_password("s3cret", first) and check_password("s3cret", second)
    assert not check_password("s3cret ", first) and not check_password("", first)


@pytest.mark.parametrize("hashed", ["", "scrypt$1$2", "md5$16384$8$1$AAAA$AAAA", "scrypt$16384$8$1$!!$AAAA", "scrypt$3$8$1$AAAA$AAAA"])
def test_a_malformed_hash_never_checks(hashed: str) -> None:
    assert not check_password("anything", hashed)


def test_the_password_file_is_read_with_comments_and_a_line_replaced_by_name() -> None:
    alice, bob = PasswordUser("alice", "operator", hash_password("a")), PasswordUser("bob", "observer", hash_password("b"))
    text = with_password_user(with_password_user("# users\n\n", alice), bob)
    assert parse_passwords(text) == {"alice": alice, "bob": bob}
    alice2 = PasswordUser("alice", "observer", hash_password("c"))
    again = with_password_user(text, alice2)
    assert parse_passwords(again) == {"alice": alice2, "bob": bob} and again.startswith("# users\n")


@pytest.mark.parametrize(
    ("line", "said"),
    [
        ("alice operator", "expected NAME ROLE HASH"),
        ("alice admin scrypt$16384$8$1$AA==$AA==", "role 'admin'"),
        ("al/ice operator scrypt$16384$8$1$AA==$AA==", "user name"),
        ("alice operator plaintext", "scrypt"),
        ("alice operator scrypt$16384$8$1$AA==$AA==\nalice observer scrypt$16384$8$1$AA==$AA==", "line 2: user 'alice' is given twice"),
    ],
)
def test_a_bad_password_file_names_the_line(line: str, said: str) -> None:
    with pytest.raises(ValueError, match=said.replace("$", r"\$")):
        parse_passwords(line)


def test_a_user_certificate_counts_only_from_the_bench_ca_and_with_a_role(cas: tuple[Path, Path], now: datetime.datetime) -> None:
    ours, theirs = cas
    ca, other_ca = _cert(ours / "ca.pem"), _cert(theirs / "ca.pem")
    carol = _cert(opcua_user_certificate(ours, "carol", "operator")[0])
    assert certificate_user(carol, ca, now) == ("carol", "operator")
    assert certificate_user(carol, other_ca, now) is None
    assert certificate_user(carol, ca, now + datetime.timedelta(days=3650)) is None  # expired
    assert certificate_user(_cert(ours / "opcua-client.pem"), ca, now) is None  # no role in it
    assert certificate_user(ca, ca, now) is None


def test_an_application_certificate_is_trusted_from_the_ca_or_as_itself(cas: tuple[Path, Path], now: datetime.datetime) -> None:
    ours, theirs = cas
    ca, stranger = _cert(ours / "ca.pem"), _cert(theirs / "opcua-client.pem")
    assert is_trusted(_cert(ours / "opcua-client.pem"), [ca], now)
    assert not is_trusted(stranger, [ca], now)
    assert is_trusted(stranger, [ca, stranger], now)  # put in opcua-trusted/
    assert not is_trusted(stranger, [ca, stranger], now + datetime.timedelta(days=3650))
    assert not is_trusted(stranger, [], now)


def test_in_secure_mode_only_operators_write() -> None:
    operator = BenchUser(role=UserRole.User, name="alice", bench_role="operator")
    observer = BenchUser(role=UserRole.User, name="bob", bench_role="observer")
    assert may_write(operator, secure=True) and not may_write(observer, secure=True)
    assert not may_write(User(role=UserRole.User), secure=True)
    assert may_write(User(role=UserRole.Admin), secure=True)  # the server's own session, never a client
    assert may_write(User(role=UserRole.User), secure=False) and may_write(observer, secure=False)


def _read_back(user: User, attribute: int, level: int = 3) -> int:
    """What a session of ``user`` reads of ``attribute`` of a Variable whose stored value is ``level``, after the hook."""
    params = ua.ReadParameters(NodesToRead=[ua.ReadValueId(NodeId=ua.NodeId("op/lever", 2), AttributeId=attribute)])
    results = [ua.DataValue(ua.Variant(level, ua.VariantType.Byte))]
    user_access_level(ServerItemCallback(params, results, user), None)
    return results[0].Value.Value


@pytest.mark.parametrize(
    ("user", "seen"),
    [
        (BenchUser(role=UserRole.User, name="alice", bench_role="operator"), 3),
        (BenchUser(role=UserRole.User, name="bob", bench_role="observer"), 1),
        (User(role=UserRole.Admin), 3),  # the server's own session
    ],
    ids=["operator", "observer", "the server itself"],
)
def test_an_observer_reads_user_access_level_without_the_write_bits(user: User, seen: int) -> None:
    assert _read_back(user, ua.AttributeIds.UserAccessLevel) == seen
    assert _read_back(user, ua.AttributeIds.UserAccessLevel, level=0x7F) == (0x7F if seen == 3 else 0x7F & ~(2 | 8 | 32 | 64))
    assert _read_back(user, ua.AttributeIds.AccessLevel) == 3  # what the node allows anyone is not the user's
