"""README gives a new user two commands, and CI runs exactly the README's test command."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    head = text.split("\n## ", 1)[0]
    return [m.strip() for m in re.findall(r"^    (\S.*)$", head, flags=re.M)]


def test_readme_opens_with_an_install_and_run_command_a_test_command_and_the_quick_subset():
    cmds = _readme_commands()
    assert len(cmds) == 3
    assert "pip install" in cmds[0] and "hil-bench" in cmds[0]
    assert "pip install" in cmds[1] and "pytest" in cmds[1]
    quick = cmds[2].split()
    assert quick[:4] == [".venv/bin/python", "-m", "pytest", "-q"]
    folders = [word for word in quick if word.startswith("tests/")]
    assert folders and all((ROOT / folder).is_dir() for folder in folders)
    assert "tests/hil" not in folders  # the subset starts no bench process


def test_ci_runs_exactly_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    commands = [line for line in ci if line and not line.startswith(("#", "set ", "cd "))]
    assert commands == [_readme_commands()[1]]
