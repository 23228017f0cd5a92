"""The `hil-bench` console script: argument parsing only; each command's work lives in its package."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Final, NoReturn

from hil_bench.cli_bench import add_bench_commands
from hil_bench.cli_offline import add_offline_commands
from hil_bench.cli_panel import add_panel_commands
from runtime.errors import UserError
from runtime.signals import bind_to_parent, quiet_unraisable

__all__ = ["UP_CHILDREN", "main", "build_parser"]

Handler = Callable[[argparse.Namespace], int]
UP_CHILDREN: Final = frozenset({"controller", "plant", "panel", "log"})  # what `up` starts, each bound to it


def _outlive_no_up(command: str) -> None:
    """Bind a child of `up` to it (``runtime.signals.bind_to_parent``); exit 143 at once if it is gone already."""
    try:
        bind_to_parent()
    except SystemExit:
        print(f"hil-bench {command}: the hil-bench up that started it is gone; not starting", file=sys.stderr)
        raise


class _Parser(argparse.ArgumentParser):
    """argparse's parser, its mistakes said in one line (its usage is --help's)."""

    def error(self, message: str) -> NoReturn:
        """One line naming the mistake and where the options are; exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every sub-command."""
    parser = _Parser(
        prog="hil-bench",
        description="Ship propulsion control bench: twin-screw CPP ship, slam start and crash stop.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    add_offline_commands(sub)
    add_bench_commands(sub)
    add_panel_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: parse, dispatch, and turn a user's mistake into one line and an exit code."""
    args = build_parser().parse_args(argv)
    if args.command in UP_CHILDREN:
        _outlive_no_up(args.command)
    handler: Handler = args.handler
    try:
        return handler(args)
    except UserError as err:
        print(f"hil-bench {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        # Interrupted inside a numba compile, llvmlite's objects are left half-built, and their
        # __del__ would print "Exception ignored" tracebacks as they go: nothing of the user's.
        quiet_unraisable()
        return 130


if __name__ == "__main__":
    sys.exit(main())
