"""Plain mode against someone on the same host: what the bench takes from whom, and where it may listen."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator

import pytest
import zenoh

from protocol.datavalue import DataValue, encode
from protocol.keys import tag_key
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
