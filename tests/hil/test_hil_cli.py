"""The command line without a bench: one line and a non-zero exit; and stopping on signals without a deadlock."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytestmark = pytest.mark.long(29)  # s, its tests together: scheduled first (tests/conftest.py)


@pytest.fixture(scope="module")
def absent(hil) -> dict[str, subprocess.CompletedProcess[str]]:
    """Each client tool run against an endpoint where nothing listens, all four at once."""
    endpoint = hil.free_endpoint()
    commands = {
        "tags": ["tags"],
        "read": ["read", "op/lever"],
        "write": ["write", "op/lever", "10"],
        "watch": ["watch", "**"],
    }
    running = {
        name: subprocess.Popen(
            [*hil.CLI, *args, "--connect", endpoint, "--timeout", "0.5"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, args in commands.items()
    }
    results = {}
    try:
        for name, child in running.items():
            out, err = child.communicate(timeout=30)
            results[name] = subprocess.CompletedProcess(child.args, child.returncode, out, err)
    finally:
        for child in running.values():
            hil.stop_process(child)  # type: ignore[arg-type]
    return results


@pytest.mark.parametrize("tool", ["tags", "read", "write", "watch"])
def test_a_tool_says_in_one_line_that_the_bench_is_not_reachable(absent, tool: str) -> None:
    result = absent[tool]
    assert result.returncode == 3
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"hil-bench {tool}: error: ") and "not reachable" in lines[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["write", "op/*", "1"], "no wildcard"),
        (["read", "op lever"], "invalid chunk"),
        (["controller", "--listen", "tcp/nowhere"], "invalid endpoint"),
        (["plant", "--time-scale", "0"], "argument --time-scale: 0 is not a time scale"),
        (["plant", "--rt-priority", "0"], "rt_priority"),
        (["controller", "--rt-priority", "100"], "rt_priority"),
        (["plant", "--spin-ms", "4", "--time-scale", "10"], "a spin of 4 ms"),
        (["controller", "--spin-ms", "5", "--cycle", "0.008"], "a spin of 5 ms"),
    ],
)
def test_a_malformed_request_is_a_user_error_before_any_network(hil, args: list[str], message: str) -> None:
    result = subprocess.run([*hil.CLI, *args], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert len(result.stderr.splitlines()) == 1 and message in result.stderr


@pytest.mark.parametrize(("value", "message"), [("9", "9 ms is outside 0 to 5 ms"), ("x", "not a number of milliseconds: 'x'")])
def test_a_spin_outside_its_range_is_refused_by_the_parser(hil, value: str, message: str) -> None:
    result = subprocess.run([*hil.CLI, "plant", "--spin-ms", value], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [f"hil-bench plant: error: argument --spin-ms: {message} (see hil-bench plant --help)"]


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["--time-scale", "0"], "argument --time-scale: 0 is not a time scale"),
        (["--time-scale", "nan"], "argument --time-scale: nan is not a time scale"),
        (["--ship", "broken.toml"], "ship file broken.toml: "),
        (["--ship", "missing.toml"], "ship file missing.toml: not found"),
        (["--bench", "a b"], "invalid bench id 'a b'"),
    ],
)
def test_up_refuses_a_bad_argument_or_ship_file_in_one_line_before_it_starts_anything(
    hil, tmp_path: Path, args: list[str], said: str
) -> None:
    (tmp_path / "broken.toml").write_text("[plant]\nfoo = 1\n")
    command = [*hil.CLI, "up", "--no-panel", "--listen", hil.free_endpoint(), *args]
    result = subprocess.run(command, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert result.returncode == 2
    assert len(result.stderr.splitlines()) == 1 and said in result.stderr, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.toml"]  # no log, no folder left behind


def test_up_and_the_controller_on_a_busy_port_say_which_and_how_to_pick_another(hil, tmp_path: Path) -> None:
    endpoint = hil.free_endpoint()
    host, port = endpoint.removeprefix("tcp/").rsplit(":", 1)
    with socket.create_server((host, int(port))):  # another program holds the port
        up = subprocess.run(
            [*hil.CLI, "up", "--listen", endpoint], capture_output=True, text=True, timeout=60, cwd=tmp_path
        )
        alone = subprocess.run([*hil.CLI, "controller", "--listen", endpoint], capture_output=True, text=True, timeout=60)
    assert up.returncode == 2 and list(tmp_path.iterdir()) == []
    assert up.stderr.splitlines() == [
        f"hil-bench up: error: {endpoint} is in use: another bench (or program) listens on port {port}; run this one on "
        f"another port with --listen tcp/{host}:PORT and its own id with --bench ID"
    ]
    assert alone.returncode == 2
    assert alone.stderr.splitlines()[-1] == (
        f"hil-bench controller: error: cannot listen on {endpoint}: the port is in use (another bench or program "
        "listens there); pick another port with --listen"
    )


def test_a_signal_while_the_stop_event_is_busy_still_stops_the_loop() -> None:
    """A handler that set the event itself would deadlock here: the main thread holds its lock."""
    script = textwrap.dedent(
        """
        import os, signal
        from runtime.signals import stop_on_signals
        with stop_on_signals() as stop:
            with stop._cond:  # as inside stop.wait(): the event's own lock is held
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(10_000):
                    pass  # Python-level handlers run here, between bytecodes
            assert stop.wait(5.0)
        print("stopped")
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=20)
    assert result.stdout.strip() == "stopped", result.stderr


@pytest.mark.parametrize(("role", "module"), [("plant", "client_plant.stepper"), ("controller", "server_controller.ship_controller")])
def test_a_role_whose_kernels_are_cached_does_not_say_it_compiles(role: str, module: str) -> None:
    # The test session compiled both (tests/conftest.py): a start loads them, and must not claim a first run.
    script = f"from {module} import compiles_first; print(compiles_first())"
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "False", result.stderr


@pytest.mark.parametrize(
    ("role", "args", "sig", "code"),
    [
        ("plant", ["--connect"], signal.SIGINT, 130),
        ("controller", ["--model", "compiled", "--listen"], signal.SIGTERM, 143),
    ],
)
def test_a_role_compiling_its_kernels_says_so_and_a_signal_stops_it_at_once(
    hil, tmp_path: Path, role: str, args: list[str], sig: signal.Signals, code: int
) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}  # a cold cache of its own: the kernels compile, 10-15 s
    child = subprocess.Popen(
        [*hil.CLI, role, *args, hil.free_endpoint()], stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
    )
    try:
        first = child.stderr.readline()  # type: ignore[union-attr]
        assert f"compiling the {role}'s kernels: first run only" in first
        child.send_signal(sig)
        # Before, it compiled on to the end and then ran: the deadline is for that bug, not a speed.
        assert child.wait(timeout=120.0) == code
        rest = child.stderr.read()  # type: ignore[union-attr]
        assert f"compiled the {role}'s kernels" not in rest  # stopped within the compile, not after it
        assert "Traceback" not in rest
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


def _compile_helpers(hil, pid: int) -> list[int]:
    """The children of ``pid`` that compile the plant's steps (client_plant.first_compile)."""
    return [c for c in hil.children_of(pid) if b"client_plant.first_compile" in Path(f"/proc/{c}/cmdline").read_bytes()]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_a_plant_on_a_cold_cache_compiles_its_steps_beside_itself_and_leaves_nothing_when_stopped(
    hil, tmp_path: Path, sig: signal.Signals
) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}  # a cold cache of its own
    plant = subprocess.Popen(
        [*hil.CLI, "plant", "--connect", hil.free_endpoint()], stderr=subprocess.PIPE, text=True, env=env,
        start_new_session=True,
    )  # fmt: skip
    helpers: list[int] = []

    def spawned() -> bool:
        helpers[:] = _compile_helpers(hil, plant.pid)
        return bool(helpers)

    try:
        assert "compiling the plant's kernels: first run only" in plant.stderr.readline()  # type: ignore[union-attr]
        assert hil.wait_until(spawned, timeout=60.0)  # once its parameters are made (they compile too)
        plant.send_signal(sig)  # SIGKILL: nothing of the plant runs; the kernel's parent-death signal ends the child
        plant.wait(timeout=120.0)
        assert hil.wait_until(lambda: not any(hil.alive(c) for c in helpers), timeout=30.0), helpers
    finally:
        if plant.poll() is None:
            plant.kill()
            plant.wait()
        for c in helpers:
            if hil.alive(c):
                os.kill(c, signal.SIGKILL)


_FIRST_COMPILE = """
import logging, os
from numba.core import event

said = []

class Said(logging.Handler):
    def emit(self, record):
        said.append(record.getMessage())

class FirstCompile(event.Listener):
    def on_start(self, e):
        told = any("compiling the {role}'s kernels: first run only" in m for m in said)
        print("told first" if told else "compiled untold: " + e.data["dispatcher"].py_func.__qualname__, flush=True)
        os._exit(0)  # the answer is in: nothing of the compile itself is needed

    def on_end(self, e):
        pass

logging.getLogger().addHandler(Said())
logging.getLogger().setLevel(logging.INFO)
event.register("numba:compile", FirstCompile())
{prepare}
print("nothing compiled", flush=True)
"""
_PREPARE = {
    "plant": "from client_plant.runner import PlantRunnerConfig, prepare_plant\nprepare_plant(PlantRunnerConfig())",
    "controller": "from server_controller.tag_server import TagServerConfig, prepare_controller\n"
    "prepare_controller(TagServerConfig(model='compiled'))",
}


@pytest.mark.parametrize("role", ["plant", "controller"])
def test_a_role_on_a_cold_cache_says_it_compiles_before_it_compiles_anything(tmp_path: Path, role: str) -> None:
    # Before, the plant built its parameters (which call compiled code) first: some 8 s of compiling untold.
    script = _FIRST_COMPILE.format(role=role, prepare=_PREPARE[role])
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}  # a cold cache of its own
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env)
    assert result.stdout.strip() == "told first", result.stdout + result.stderr
