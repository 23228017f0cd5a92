"""Plain mode against someone on the same host: what the bench takes from whom, and where it may listen."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from protocol.datavalue import DataValue, encode, encode_write_reply
from protocol.keys import event_key, tag_key, write_key
from protocol.session import make_config, open_session
from protocol.status import StatusCode

pytestmark = pytest.mark.long(32)  # s, its tests together: scheduled first (tests/conftest.py)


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


def test_a_flood_of_bad_writes_leaves_the_cycle_its_period_the_operator_its_write_and_the_log_its_size(
    hil, bench, session, tmp_path
) -> None:
    """50,000 bad puts and 200 write batches of 3,000 bogus entries a second (the rates that caused 104
    overruns in 177 cycles, lost the operator's write and wrote 18.5 MB of events into a 3 s log)."""
    b = bench.bench

    def value(path: str) -> int:
        return int(_value(hil, session, b, path))  # type: ignore[arg-type]

    assert hil.wait_until(lambda: _value(hil, session, b, "diag/ctrl/plant_alive") is True, 30.0)
    events = session.declare_subscriber(event_key("write_rejected", bench=b), zenoh.handlers.FifoChannel(100_000))
    overruns, rejects, dropped = value("diag/ctrl/overruns"), value("diag/ctrl/write_rejects"), value("diag/ctrl/writes_dropped")
    writer = Path(__file__).with_name("flood_writer.py")
    flood = subprocess.Popen(
        [sys.executable, str(writer), bench.endpoint, b, "250", "200"], stdout=subprocess.PIPE, start_new_session=True
    )
    try:
        assert flood.stdout is not None and flood.stdout.readline() == b"flooding\n"
        assert hil.wait_until(lambda: value("diag/ctrl/write_rejects") > rejects + 20_000, 60.0)
        while events.try_recv() is not None:  # from here on, count the events of whole cycles
            pass
        start = value("diag/ctrl/cycle_count")
        for lever in (10.0, 20.0, 30.0):
            before = value("diag/ctrl/cycle_count")
            assert hil.write(session, b, "op/lever", lever).status is StatusCode.Good  # answered once applied
            assert value("diag/ctrl/cycle_count") - before <= 3  # its own budget: applied within a cycle or so
            assert _value(hil, session, b, "op/lever") == lever
        assert hil.wait_until(lambda: value("diag/ctrl/cycle_count") >= start + 40, 60.0)
        received = 0
        while events.try_recv() is not None:
            received += 1
        cycles = value("diag/ctrl/cycle_count") - start
        late = value("diag/ctrl/overruns") - overruns
        print(f"\nflood: {value('diag/ctrl/write_rejects') - rejects} rejected, "
              f"{value('diag/ctrl/writes_dropped') - dropped} dropped, {received} events in {cycles} cycles, {late} overruns")
        assert received <= 3 * (cycles + 2)  # a summary per writer and cycle (the flood's, this test's), not one per write
        assert value("diag/ctrl/writes_dropped") > dropped  # puts beyond the budget, counted
        # overruns are printed, not asserted: on a shared 2-core host the flooder and the others' loads
        # starve the cycle's thread whatever its budget; benchmarks/flood.py measures them on a quiet one
        assert _value(hil, session, b, "diag/ctrl/plant_alive") is True  # the plant's batches still judged
    finally:
        events.undeclare()
        hil.stop_process(flood)
