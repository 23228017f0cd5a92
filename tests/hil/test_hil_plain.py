"""Plain mode against someone on the same host: what the bench takes from whom, and where it may listen."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator

import pytest
import zenoh

from protocol.datavalue import DataValue, encode, encode_write_reply
from protocol.keys import tag_key, write_key
from protocol.session import make_config, open_session
from protocol.status import StatusCode


@pytest.fixture(scope="module")
def bench(hil, tmp_path_factory) -> Iterator:
    """A controller and a plant at time scale 1, for the whole module."""
    with hil.running_bench(tmp_path_factory.mktemp("plain"), with_plant=True) as running:
        yield running


@pytest.fixture(scope="module")
def session(hil, bench) -> Iterator[zenoh.Session]:
    with hil.operator_session(bench.endpoint) as s:
        assert hil.wait_for_server(s, bench.bench)
        yield s


def _value(hil, session: zenoh.Session, bench: str, path: str) -> object:
    return hil.read(session, bench, path).value


def test_the_plant_takes_the_helm_from_the_controller_s_frame_not_from_a_put_on_the_tag(hil, bench, session) -> None:
    b = bench.bench
    assert hil.wait_until(lambda: _value(hil, session, b, "diag/ctrl/plant_alive") is True, 30.0)
    forged = encode(DataValue(value=30.0, status=StatusCode.Good, source_ts=0.0, server_ts=0.0, seq=10**6))
    start = _value(hil, session, b, "diag/plant/step_count")

    def forge_for_a_second() -> bool:  # a put on tag/op/rudder moved the rudder while op/rudder read 0
        for _ in range(20):
            session.put(tag_key("op/rudder", bench=b), forged)
        return _value(hil, session, b, "diag/plant/step_count") > start + 100  # 1 s of plant steps

    assert hil.wait_until(forge_for_a_second, 30.0)
    assert _value(hil, session, b, "op/rudder") == 0.0
    assert abs(_value(hil, session, b, "field/port/rudder_angle")) < 0.5
    assert hil.write(session, b, "op/rudder", -10.0).status is StatusCode.Good
    assert hil.wait_until(lambda: _value(hil, session, b, "field/port/rudder_angle") < -2.0, 30.0)  # from the frame


@pytest.mark.parametrize("endpoint", ["tcp/0.0.0.0:7447", "tcp/192.0.2.10:7447", "tcp/[::]:7447", "tcp/bench-host:7447"])
def test_listening_beyond_loopback_without_secure_needs_insecure(hil, tmp_path, endpoint: str) -> None:
    for role in (["controller", "--listen", endpoint], ["router", "--listen", endpoint], ["up", "--no-panel", "--no-log", "--listen", endpoint]):
        result = subprocess.run([*hil.CLI, *role], capture_output=True, text=True, timeout=120)
        last = result.stderr.strip().splitlines()[-1]  # after the kernels' notice on a cold cache
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert "plain mode has no authentication" in last and "--insecure" in last, result.stderr
    site = tmp_path / "site.json5"
    site.write_text(f'{{ listen: {{ endpoints: ["{endpoint}"] }} }}')
    result = subprocess.run([*hil.CLI, "router", "--config", str(site)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "plain mode has no authentication" in result.stderr, result.stderr


@pytest.mark.parametrize("complete", [False, True], ids=["queryable", "complete-queryable"])
def test_the_tools_take_only_the_server_s_reply_to_a_write_and_a_read(hil, bench, session, complete: bool) -> None:
    b = bench.bench
    forged_refusal = encode_write_reply(StatusCode.BadUserAccessDenied, "forged")
    forged_value = encode(DataValue(value=-99.0, status=StatusCode.Good, source_ts=0.0, server_ts=0.0, seq=1))

    def forge(query: zenoh.Query) -> None:
        with query:
            if "/write/" in str(query.key_expr):
                query.reply_err(forged_refusal)
            else:
                query.reply(query.key_expr, forged_value)

    # a peer that listens (on loopback): the tools dial it through gossip, as every peer of the mesh
    with open_session(make_config("operator", connect=[bench.endpoint])) as intruder:
        queryables = [
            intruder.declare_queryable(key, forge, complete=complete)
            for key in (write_key("op/lever", bench=b), tag_key("op/lever", bench=b))
        ]
        try:
            every = {"target": zenoh.QueryTarget.ALL, "consolidation": zenoh.ConsolidationMode.NONE}
            assert hil.wait_until(lambda: len(list(session.get(tag_key("op/lever", bench=b), timeout=1.0, **every))) == 2)
            for lever in ("20", "25", "30"):  # a forged refusal 3 times of 3 before
                written = _tool(hil, bench, "write", "op/lever", lever)
                assert written.returncode == 0 and written.stdout.startswith("Good"), written.stdout + written.stderr
                read = _tool(hil, bench, "read", "op/lever")
                assert read.returncode == 0 and read.stdout.split()[1] == f"{float(lever)}", read.stdout + read.stderr
        finally:
            for queryable in queryables:
                queryable.undeclare()


def _tool(hil, bench, *args: str) -> subprocess.CompletedProcess[str]:
    command = [*hil.CLI, *args, "--bench", bench.bench, "--connect", bench.endpoint]
    return subprocess.run(command, capture_output=True, text=True, timeout=60)
