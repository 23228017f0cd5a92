"""`hil-bench up` in a pseudo-terminal, as a user's terminal runs it: however it ends, no process of its bench remains.

Each test starts `up` as the session leader of a fresh pseudo-terminal (its controlling
terminal, as a shell in a terminal window or tmux pane gives it), with the panel, or headless
the tag logger, in the foreground on it. It then ends the bench one way: the operator quits
(q), Ctrl-C typed on the terminal, SIGTERM, the terminal closed (its master side shut: the
kernel hangs the terminal up and sends SIGHUP, as a closed window, an SSH drop or a killed
tmux session do), the panel dying, or `up` itself SIGKILLed. Then no process whose command
line names the bench is left, and the tag log is whole: every line complete, its side file
stamped as stopped.
"""

from __future__ import annotations

import csv
import fcntl
import json
import os
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pyte
import pytest
from support import processes_of_bench

from dashboard_tui.log_format import LOG_COLUMNS, meta_path
from runtime.signals import PARENT_ENV

pytestmark = pytest.mark.long(70)  # s, its tests together: scheduled first (tests/conftest.py)

# Make the inherited terminal the controlling one (the child is a session leader), then exec.
_TRAMPOLINE = "import fcntl, os, sys, termios; fcntl.ioctl(0, termios.TIOCSCTTY, 0); os.execv(sys.argv[1], sys.argv[1:])"
_ROWS, _COLS = 50, 170
_LEAVE_ALTERNATE_SCREEN = b"\x1b[?1049l"  # a full-screen program quitting (xterm's private mode 1049)
_ALARM = re.compile(r"\d\d:\d\d:\d\d ALARM")  # an alarm in the events pane
_PLANT_STOPPED = re.compile(r"stopped: (\d+) steps")  # the plant's exit line (the controller counts cycles)


@dataclass
class Terminal:
    """`up` on a pseudo-terminal: its process, the master side, what it has drawn so far, and that drawn as a user sees it.

    ``display`` is the screen after every chunk read, through a terminal emulator (pyte);
    ``unclean`` the first screens, once the panel is drawn, whose frame is not the panel's
    (a header, tab bar or key bar written over) or that show a line of the roles.
    """

    up: subprocess.Popen[bytes]
    master: int | None
    screen: bytearray = field(default_factory=bytearray)
    closing: threading.Event = field(default_factory=threading.Event)
    reader: threading.Thread | None = None
    emulator: pyte.Screen = field(default_factory=lambda: pyte.Screen(_COLS, _ROWS))
    display: list[str] = field(default_factory=list)
    panel_seen: bool = False
    panel_gone: bool = False
    unclean: list[list[str]] = field(default_factory=list)
    alarms: list[str] = field(default_factory=list)  # every alarm line the events pane showed
    seen: set[str] = field(default_factory=set)  # every line the panel showed, however briefly

    def __post_init__(self) -> None:
        self._stream = pyte.ByteStream(self.emulator)

    def feed(self, chunk: bytes) -> None:
        """What the terminal was sent: drawn on the emulator, the panel's screens checked until it leaves them."""
        self.screen += chunk
        drawn, leaves, after = chunk.partition(_LEAVE_ALTERNATE_SCREEN)  # the panel quitting: the shell's lines follow
        self._stream.feed(drawn)
        self.display = list(self.emulator.display)
        if not self.panel_gone and _is_panel(self.display):
            self.panel_seen = True
            if _unclean(self.display) and len(self.unclean) < 3:
                self.unclean.append(self.display)
            self.alarms += [line for line in self.display if _ALARM.search(line) and line not in self.alarms]
            self.seen.update(self.display)
        if leaves:
            self.panel_gone = self.panel_seen
            self._stream.feed(after)
            self.display = list(self.emulator.display)

    def shows(self, text: str) -> bool:
        """Whether ``text`` is on the screen now."""
        return any(text in line for line in self.display)

    def has_shown(self, text: str) -> bool:
        """Whether the panel has shown ``text`` at any time: an event a busy events pane has since scrolled away."""
        return any(text in line for line in self.seen)

    def type(self, keys: bytes) -> None:
        """Keys typed on the terminal."""
        assert self.master is not None
        os.write(self.master, keys)

    def close(self) -> None:
        """Shut the terminal: the master side closed, the kernel hangs the session up.

        The reader is stopped first: a read under way in another thread holds the master open
        past close(), and the kernel would hang the terminal up only once that read returned.
        """
        self.closing.set()
        if self.reader is not None:
            self.reader.join(timeout=5.0)
        if self.master is not None:
            os.close(self.master)
            self.master = None


def _drain(term: Terminal, master: int) -> None:
    """Read what the terminal shows until it is to be closed (a full pty would block the panel)."""
    while not term.closing.is_set():
        ready, _, _ = select.select([master], [], [], 0.05)
        if not ready:
            continue
        try:
            chunk = os.read(master, 65536)
        except OSError:  # EIO once every slave is closed
            return
        if not chunk:
            return
        term.feed(chunk)


@contextmanager
def terminal(hil, args: list[str], cwd: Path, bench: str, env: dict[str, str] | None = None) -> Iterator[Terminal]:
    """``hil-bench ARGS`` as the session leader of a new pseudo-terminal; every process of ``bench`` stopped on exit."""
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", _ROWS, _COLS, 0, 0))
    env = {**os.environ, "TERM": "xterm-256color", "COLUMNS": str(_COLS), "LINES": str(_ROWS), **(env or {})}
    up = subprocess.Popen(
        [sys.executable, "-c", _TRAMPOLINE, *hil.CLI, *args],
        stdin=slave, stdout=slave, stderr=slave, start_new_session=True, env=env, cwd=cwd,
    )
    os.close(slave)
    term = Terminal(up, master)
    term.reader = threading.Thread(target=_drain, args=(term, master), daemon=True)
    term.reader.start()
    try:
        yield term
    finally:
        hil.stop_process(up)
        term.close()
        for pid in processes_of_bench(bench):  # never left behind, even by a failing test
            os.kill(pid, signal.SIGKILL)


def _is_panel(display: list[str]) -> bool:
    """Whether the screen is the panel's (its header's first words in the top line)."""
    return display[0].startswith(" HIL BENCH ")


def _unclean(display: list[str]) -> bool:
    """A panel screen with something not the panel's on it: its tab bar written over, a line of a role's."""
    return not display[2].startswith(" Overview [1]  Tags [2]") or any("hil-bench " in line for line in display)


def _role_of(pid: int) -> str:
    words = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    return words[words.index(b"hil_bench.cli") + 1].decode() if b"hil_bench.cli" in words else "up"


def _assert_log_whole(log: Path, bench: str) -> None:
    """Every line of the tag log complete, rows of the bench's tags in it, the side file stamped as stopped."""
    text = log.read_text()
    assert text.endswith("\n"), "the last row is cut"
    header, *rows = text.splitlines()
    assert header == ",".join(LOG_COLUMNS)
    assert any(f"hil/{bench}/tag/field/ship/speed" in row for row in rows)
    assert json.loads(meta_path(log).read_text())["stopped"] is not None


def _plant_s_last_step(term: Terminal, tmp_path: Path, panel: bool) -> int:
    """The steps the plant made, from its exit line: in its role log beside the panel, on the terminal headless."""
    said = (tmp_path / "tags.plant.log").read_text() if panel else term.screen.decode(errors="replace")
    made = _PLANT_STOPPED.search(said)
    assert made is not None, said[-2000:]
    return int(made.group(1))


def _assert_log_holds_the_plant_s_steps_to_its_last(log: Path, bench: str, last: int) -> None:
    """The plant frame's step counts in the log: one after the other, up to the plant's last step."""
    key = f"hil/{bench}/frame/plant/diag/plant/step_count"
    with log.open(newline="") as file:
        steps = [int(row[2]) for row in csv.reader(file) if row[1] == key]
    assert steps, "no plant frame logged"
    assert steps[-1] == last, f"logged to step {steps[-1]} of the plant's {last}"
    assert steps == list(range(steps[0], last + 1))  # no step lost on the way


def _started(hil, term: Terminal, bench: str, log: Path, foreground: str) -> dict[str, int]:
    """Wait for the bench to run and its log to fill; its processes by role."""
    def running() -> bool:  # the plant stepping: its frames in the log
        return log.exists() and f"hil/{bench}/frame/plant/field/ship/speed".encode() in log.read_bytes()[-200_000:]

    assert hil.wait_until(running, timeout=60.0), term.screen[-2000:].decode(errors="replace")
    roles = {_role_of(pid): pid for pid in processes_of_bench(bench)}
    assert set(roles) == {"up", "controller", "plant", foreground}, roles
    assert roles["up"] == term.up.pid
    return roles


def _ends(term: Terminal, roles: dict[str, int], ending: str) -> None:
    if ending == "quit":
        term.type(b"q")
    elif ending == "ctrl-c":
        term.type(b"\x03")
    elif ending == "sigterm":
        os.kill(term.up.pid, signal.SIGTERM)
    elif ending == "terminal-closed":
        term.close()
    elif ending == "panel-dies":
        os.kill(roles["panel"], signal.SIGKILL)
    elif ending == "up-killed":
        os.kill(term.up.pid, signal.SIGKILL)
    else:
        raise AssertionError(ending)


def _end_up(hil, tmp_path: Path, panel: bool, ending: str) -> tuple[str, Path, Terminal, int]:
    """Start `up` (with its panel or headless) in a pseudo-terminal, end it by ``ending``, wait until nothing of it runs.

    Returns the bench id, the tag log, the terminal and up's exit code.
    """
    bench, log = f"u{hil.free_endpoint().rsplit(':', 1)[1]}", tmp_path / "tags.csv"
    headless = [] if panel else ["--no-panel"]
    args = ["up", *headless, "--bench", bench, "--listen", hil.free_endpoint(), "--log", str(log)]
    with terminal(hil, args, tmp_path, bench) as term:
        roles = _started(hil, term, bench, log, "panel" if panel else "log")
        _ends(term, roles, ending)
        assert hil.wait_until(lambda: not processes_of_bench(bench), timeout=20.0), [
            _role_of(p) for p in processes_of_bench(bench)
        ]
        if ending in ("quit", "ctrl-c", "sigterm"):  # its last line read: all before it too (a pty keeps order)
            assert hil.wait_until(lambda: b"tag log written to" in term.screen), term.screen[-2000:]
        return bench, log, term, term.up.wait(timeout=10.0)


@pytest.mark.parametrize(
    ("ending", "code"),
    [
        ("quit", 0),
        ("ctrl-c", 0),
        ("sigterm", 0),
        ("terminal-closed", None),  # whoever sees the hang-up first; nobody is there to read it
        ("panel-dies", 1),
        ("up-killed", -signal.SIGKILL),
    ],
)
def test_up_with_its_panel_leaves_no_process_of_its_bench_however_it_ends(
    hil, tmp_path: Path, ending: str, code: int | None
) -> None:
    bench, log, term, returned = _end_up(hil, tmp_path, True, ending)
    assert code is None or returned == code
    if ending == "panel-dies":
        assert b"the panel ended with code -9; stopped the bench" in term.screen
    else:  # the panel, which writes the log, ended of its own accord: the log is whole
        _assert_log_whole(log, bench)
    if ending in ("quit", "ctrl-c", "sigterm", "terminal-closed"):  # `up` stopped the plant before the panel
        _assert_log_holds_the_plant_s_steps_to_its_last(log, bench, _plant_s_last_step(term, tmp_path, True))


@pytest.mark.parametrize(("ending", "code"), [("ctrl-c", 0), ("terminal-closed", None), ("up-killed", -signal.SIGKILL)])
def test_up_without_a_panel_leaves_no_process_of_its_bench_however_it_ends(
    hil, tmp_path: Path, ending: str, code: int | None
) -> None:
    bench, log, term, returned = _end_up(hil, tmp_path, False, ending)
    assert code is None or returned == code
    _assert_log_whole(log, bench)
    if ending == "ctrl-c":  # `up` alone took it, and stopped the plant before the logger
        _assert_log_holds_the_plant_s_steps_to_its_last(log, bench, _plant_s_last_step(term, tmp_path, False))


def test_up_keeps_the_roles_output_off_its_panel_and_shows_their_lines_in_the_events_pane(hil, tmp_path: Path) -> None:
    bench, log = f"r{hil.free_endpoint().rsplit(':', 1)[1]}", tmp_path / "tags.csv"
    args = ["up", "--bench", bench, "--listen", hil.free_endpoint(), "--log", str(log)]
    with terminal(hil, args, tmp_path, bench) as term:
        _started(hil, term, bench, log, "panel")
        started = hil.wait_until(lambda: term.has_shown("info  controller and plant running"), timeout=60.0)
        assert started, "\n".join(term.display)
        assert term.has_shown("controller: plant present"), "\n".join(term.display)
        assert term.alarms == []  # the start raised none
        term.type(b"\x03")
        assert hil.wait_until(lambda: not processes_of_bench(bench), timeout=20.0)
        assert term.up.wait(timeout=10.0) == 0
    assert term.panel_seen and term.unclean == [], "\n".join(term.unclean[0] if term.unclean else [])
    for role, says in (("controller", "plant present"), ("plant", "controller present")):
        lines = (tmp_path / f"tags.{role}.log").read_text().splitlines()
        assert any(line.endswith(f" INFO {says}") for line in lines), lines
        assert " INFO stopped: " in lines[-1]  # the role's summary, in its file: stopped as a clean stop
        assert f"hil-bench {role}:".encode() not in term.screen  # not a line of it on the terminal
    assert b"the roles' output is in" in term.screen  # up says where, once its panel is gone


def test_up_on_a_cold_kernel_cache_says_the_roles_compile_raises_no_alarm_and_ctrl_c_stops_it(hil, tmp_path: Path) -> None:
    # A first run: numba's cache empty, both roles compile for tens of seconds before they join.
    bench, log = f"k{hil.free_endpoint().rsplit(':', 1)[1]}", tmp_path / "tags.csv"
    args = ["up", "--bench", bench, "--listen", hil.free_endpoint(), "--log", str(log)]
    with terminal(hil, args, tmp_path, bench, env={"NUMBA_CACHE_DIR": str(tmp_path / "numba")}) as term:
        compiling = "starting: compiling its kernels (first run only), "
        drawn = lambda: term.shows(compiling) and term.shows("PLANT DATA starting") and term.shows("CONTROLLER starting")  # noqa: E731
        assert hil.wait_until(drawn, timeout=60.0), "\n".join(term.display)
        assert term.shows("STARTING") and not term.shows("NO DATA")
        assert term.alarms == []  # from the first screen on
        term.type(b"\x03")
        assert hil.wait_until(lambda: not processes_of_bench(bench), timeout=20.0)
        assert term.up.wait(timeout=10.0) == 0
    assert term.panel_seen and term.unclean == [], "\n".join(term.unclean[0] if term.unclean else [])
    assert log.read_text().splitlines()[0] == ",".join(LOG_COLUMNS)  # the log is whole, if short
    assert json.loads(meta_path(log).read_text())["stopped"] is not None


def test_a_child_of_up_that_finds_up_gone_at_its_start_stops_at_once(hil, tmp_path: Path) -> None:
    """The parent-death binding races the parent's own death: a child reparented before it binds exits 143."""
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    bench = f"o{os.getpid()}"
    child = subprocess.Popen(
        [*hil.CLI, "plant", "--connect", hil.free_endpoint(), "--bench", bench],
        env={**os.environ, PARENT_ENV: str(gone.pid)},
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.wait(timeout=60) == 128 + signal.SIGTERM
        said = child.stderr.read()  # type: ignore[union-attr]
        assert "Traceback" not in said and "the hil-bench up that started it is gone" in said
    finally:
        hil.stop_process(child)


def test_a_command_up_does_not_start_ignores_a_parent_named_in_its_environment(hil) -> None:
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    result = subprocess.run(
        [*hil.CLI, "tags", "--help"], env={**os.environ, PARENT_ENV: str(gone.pid)}, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0 and "usage" in result.stdout
