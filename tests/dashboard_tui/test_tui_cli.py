"""The panel, log, log-convert and replay commands: their options, their errors, and the public surface."""

from __future__ import annotations

import argparse
import importlib
import inspect
from pathlib import Path

import pytest

from hil_bench.cli_panel import add_panel_commands
from runtime.errors import UserError

PUBLIC_MODULES = [
    "dashboard_tui.alarms",
    "dashboard_tui.convert",
    "dashboard_tui.link",
    "dashboard_tui.logcli",
    "dashboard_tui.panel",
    "dashboard_tui.plot",
    "dashboard_tui.replay",
    "dashboard_tui.role_logs",
    "dashboard_tui.screens",
    "dashboard_tui.source",
    "dashboard_tui.state",
    "dashboard_tui.taglog",
    "dashboard_tui.telegraph",
    "dashboard_tui.trends",
    "dashboard_tui.widgets",
    "hil_bench.cli_panel",
]


def parse(*argv: str) -> argparse.Namespace:
    """The arguments as the panel commands parse them."""
    parser = argparse.ArgumentParser(prog="hil-bench")
    add_panel_commands(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(list(argv))


def test_the_four_commands_are_registered_with_their_defaults() -> None:
    panel = parse("panel")
    assert (panel.bench, panel.connect, panel.log, panel.refresh) == ("bench", None, None, 5.0)
    log = parse("log", "--out", "run.csv", "--connect", "tcp/10.0.0.1:7447", "--connect", "tcp/10.0.0.2:7447")
    assert log.out == Path("run.csv") and log.connect == ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"]
    assert (log.duration, log.pattern, log.max_bytes, log.no_events) == (None, "**", None, False)
    convert = parse("log-convert", "a.csv", "a.1.csv", "--wide", "w.csv")
    assert (
        convert.files == [Path("a.csv"), Path("a.1.csv")] and convert.time == "source" and convert.resolution == 0.001
    )
    assert parse("replay", "a.csv", "--speed", "4").speed == 4.0


@pytest.mark.parametrize(
    ("text", "size"), [("2048", 2048), ("64k", 65536), ("50M", 50 * 1024**2), ("1.5g", int(1.5 * 1024**3))]
)
def test_sizes_take_k_m_and_g_suffixes(text: str, size: int) -> None:
    assert parse("log", "--out", "x.csv", "--max-bytes", text).max_bytes == size


@pytest.mark.parametrize(
    "argv",
    [
        ("replay", "a.csv", "--speed", "0"),
        ("replay", "a.csv", "--speed", "inf"),
        ("log", "--out", "x.csv", "--max-bytes", "10"),
        ("log", "--out", "x.csv", "--duration", "-1"),
        ("log-convert", "a.csv"),  # --wide is required
    ],
)
def test_bad_options_are_refused_by_the_parser(argv: tuple[str, ...]) -> None:
    with pytest.raises(SystemExit):
        parse(*argv)


def test_a_bad_bench_id_or_pattern_is_one_user_error(tmp_path: Path) -> None:
    args = parse("log", "--out", str(tmp_path / "x.csv"), "--bench", "a/b")
    with pytest.raises(UserError, match="bench"):
        args.handler(args)
    args = parse("log", "--out", str(tmp_path / "x.csv"), "--pattern", "op/*x")
    with pytest.raises(UserError, match="pattern"):
        args.handler(args)


def test_replaying_a_missing_log_is_a_user_error(tmp_path: Path) -> None:
    args = parse("replay", str(tmp_path / "missing.csv"))
    with pytest.raises(UserError, match="no tag log"):
        args.handler(args)


@pytest.mark.parametrize(
    ("header", "said"),
    [
        ("time_s,lever_pct,logic,ship_speed_kn", "the time series of an offline run (hil-bench simulate)"),
        ("time_s,unix_time_s,field/ship/speed [kn]", "a wide table of hil-bench log-convert"),
        ("x,y", "its first line is 'x,y'"),
    ],
)
def test_replaying_or_converting_a_file_that_is_not_a_tag_log_is_refused_at_once_saying_what_it_is(
    tmp_path: Path, header: str, said: str
) -> None:
    other = tmp_path / "timeseries.csv"
    other.write_text(f"{header}\n0.0,1,2,3\n")
    for command in (("replay", str(other)), ("log-convert", str(other), "--wide", str(tmp_path / "w" / "wide.csv"))):
        args = parse(*command)
        with pytest.raises(UserError) as refused:
            args.handler(args)  # the replay: before any panel opens
        assert f"not a tag log ({said}); a tag log is what up, panel --log or hil-bench log write" in str(refused.value)
    assert not (tmp_path / "w").exists()  # nothing made for a table that cannot be


def test_a_panel_on_a_bad_endpoint_is_a_user_error() -> None:
    args = parse("panel", "--connect", "tcp/nowhere")
    with pytest.raises(UserError, match="endpoint"):
        args.handler(args)


@pytest.mark.parametrize("module_name", PUBLIC_MODULES)
def test_all_lists_every_public_name_defined_in_the_module_and_each_has_a_docstring(module_name: str) -> None:
    module = importlib.import_module(module_name)
    exported = set(module.__all__)
    assert len(exported) == len(module.__all__), "duplicates in __all__"
    assert all(hasattr(module, name) for name in exported)
    defined_here = {
        name
        for name, member in vars(module).items()
        if not name.startswith("_")
        and (inspect.isclass(member) or inspect.isfunction(member))
        and getattr(member, "__module__", None) == module_name
    }
    assert defined_here <= exported
    for name in exported:
        member = getattr(module, name)
        if inspect.isclass(member) or inspect.isfunction(member):
            assert inspect.getdoc(member), f"{module_name}.{name} has no docstring"


def test_the_rotation_options_of_up_panel_and_log() -> None:
    from hil_bench.cli import build_parser

    up = build_parser().parse_args(["up"])
    assert (up.log_max_bytes, up.log_keep) == (100 * 1024**2, 30)  # bounded by default: 3 GiB at most
    assert build_parser().parse_args(["up", "--log-keep", "0"]).log_keep is None  # 0: every part
    assert parse("panel", "--log", "x.csv", "--log-keep", "5").log_keep == 5
    assert parse("log", "--out", "x.csv", "--max-bytes", "50M", "--keep", "3").keep == 3
