"""Secure mode end to end on loopback: make-certs, `up --secure`, and the tools with and without certificates."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.long(28)  # s, its tests together: scheduled first (tests/conftest.py)


def _tool(hil, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*hil.CLI, *args], capture_output=True, text=True, timeout=60)


def test_up_secure_serves_certified_tools_and_refuses_the_rest(hil, tmp_path: Path) -> None:
    certs = tmp_path / "certs"
    port = hil.free_endpoint().rsplit(":", 1)[1]
    endpoint, bench = f"tls/127.0.0.1:{port}", f"s{os.getpid()}"
    made = _tool(hil, "make-certs", str(certs), "--bench", bench)
    assert made.returncode == 0 and "copy" in made.stdout, made.stderr
    tag_log = tmp_path / "secure.csv"
    secure = ("--bench", bench, "--connect", endpoint, "--secure", str(certs))
    log = tmp_path / "up.log"
    with log.open("wb") as err:
        up = subprocess.Popen(
            [*hil.CLI, "up", "--no-panel", "--log", str(tag_log), "--listen", endpoint, "--bench", bench,
             "--secure", str(certs), "--time-scale", "2"],
            stderr=err,
            start_new_session=True,
        )
        try:
            assert hil.wait_until(lambda: _tool(hil, "read", "diag/ctrl/plant_alive", *secure).stdout.split()[1:2] == ["True"], 40.0), log.read_text()
            written = _tool(hil, "write", "op/lever", "30", *secure)
            assert written.returncode == 0 and written.stdout.startswith("Good"), written.stdout + written.stderr
            refused = _tool(hil, "write", "field/ship/speed", "3", *secure)
            assert refused.returncode == 1 and refused.stdout.startswith("BadUserAccessDenied"), refused.stdout
            plain = _tool(hil, "read", "op/lever", "--bench", bench, "--connect", f"tcp/127.0.0.1:{port}")
            assert plain.returncode == 3 and "not reachable" in plain.stderr, plain.stderr
            stranger_certs = tmp_path / "other"
            assert _tool(hil, "make-certs", str(stranger_certs), "--bench", bench).returncode == 0
            stranger = _tool(hil, "read", "op/lever", "--bench", bench, "--connect", endpoint, "--secure", str(stranger_certs))
            assert stranger.returncode == 3, stranger.stdout + stranger.stderr
            assert _tool(hil, "read", "op/lever", *secure).stdout.split()[1] == "30.0"
            faults = _tool(hil, "fault", "bias", "field/port/pitch", "0.1", *secure)  # the panel's right, served by the plant
            assert faults.returncode == 0 and faults.stdout.startswith("Good"), faults.stdout + faults.stderr
        finally:
            hil.stop_process(up)
    assert up.returncode == 0, log.read_text()
    assert f"hil/{bench}/tag/op/lever" in tag_log.read_text()
    assert f"{certs / 'ca.key'} is in the secure directory" in log.read_text()  # make-certs left the CA's key there


def test_a_bad_secure_directory_stops_up_before_any_role_starts(hil, tmp_path: Path) -> None:
    result = _tool(hil, "up", "--no-panel", "--no-log", "--secure", str(tmp_path / "none"))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "make-certs" in result.stderr


def test_config_file_merges_over_the_defaults_for_a_command(hil, tmp_path: Path) -> None:
    endpoint = hil.free_endpoint()
    site = tmp_path / "site.json5"
    site.write_text(f'{{ connect: {{ endpoints: ["{endpoint}"] }} }}')
    # nothing listens there: the tool dials the file's endpoint and says so
    result = _tool(hil, "read", "op/lever", "--config", str(site), "--timeout", "0.5")
    assert result.returncode == 3 and endpoint in result.stderr, result.stderr
    site.write_text("{ scouting: { multicast: { enabled: true } } }")
    refused = _tool(hil, "read", "op/lever", "--config", str(site))
    assert refused.returncode == 2 and "multicast" in refused.stderr and refused.stderr.count("\n") == 1


def test_a_controller_under_secure_refuses_a_config_file_that_would_add_a_ca(hil, tmp_path: Path) -> None:
    certs = tmp_path / "certs"
    assert _tool(hil, "make-certs", str(certs)).returncode == 0
    endpoint = hil.free_endpoint().replace("tcp/", "tls/")
    site = tmp_path / "site.json5"
    for text in (
        f'{{ listen: {{ endpoints: ["{endpoint}#root_ca_certificate_base64=QUJD"] }} }}',
        '{ transport: { link: { tls: { root_ca_certificate_base64: "QUJD" } } } }',  # zenoh's own error killed it
    ):
        site.write_text(text)
        result = _tool(hil, "controller", "--secure", str(certs), "--config", str(site), "--listen", endpoint)
        last = result.stderr.strip().splitlines()[-1]  # after the kernels' notice on a cold cache
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert "may not set" in last or "no #/? options" in last, result.stderr
