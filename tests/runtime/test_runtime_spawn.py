"""A child started through runtime.spawn runs this process's code, not a same-named package in its working directory."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from runtime.spawn import child_command, child_env


def _decoy(cwd: Path) -> None:
    """A package named like ours in the working directory, whose module says it ran."""
    (cwd / "runtime").mkdir()
    (cwd / "runtime" / "__init__.py").write_text("")
    (cwd / "runtime" / "spawn.py").write_text("print('the decoy ran')\n")


def test_a_child_runs_our_module_even_where_the_working_directory_holds_a_package_of_its_name(tmp_path: Path) -> None:
    _decoy(tmp_path)
    ours = subprocess.run(child_command("runtime.spawn"), cwd=tmp_path, env=child_env(), capture_output=True, text=True, timeout=60)
    assert ours.returncode == 0 and "the decoy ran" not in ours.stdout, ours.stderr
    plain = subprocess.run([sys.executable, "-m", "runtime.spawn"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert "the decoy ran" in plain.stdout  # what `python -m` alone would have run


def test_the_childs_environment_keeps_the_callers_and_adds_what_it_is_given(monkeypatch) -> None:
    monkeypatch.setenv("PYTHONPATH", "/elsewhere")
    env = child_env({"HIL_BENCH_PARENT_PID": "42"})
    first, *rest = env["PYTHONPATH"].split(":")
    assert (Path(first) / "runtime" / "spawn.py").is_file() and rest == ["/elsewhere"]
    assert env["HIL_BENCH_PARENT_PID"] == "42" and env["PATH"] == child_env()["PATH"]
