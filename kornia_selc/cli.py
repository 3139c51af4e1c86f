"""The ``kornia-selc`` command line: ``demo``, ``track``, ``train``, ``eval``, ``bench``.

Each sub-command lives in its own module under :mod:`kornia_selc.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to the function that runs it.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn, Optional, Sequence

from .errors import SELCError

__all__ = ["build_parser", "main"]

COMMANDS = ("demo", "track", "train", "eval", "bench")

#: Exit code of a run stopped with Ctrl-C (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit code 2); sub-parsers inherit the class."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command whose module is installed."""
    parser = _Parser(prog="kornia-selc", description="SELC keypoint tracking: demo, track, train, eval, bench.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"kornia_selc.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"kornia_selc.commands.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``kornia-selc`` executable; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (SELCError, OSError) as exc:  # OSError: missing files, a full disk, a folder that is a file
        print(f"kornia-selc {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"kornia-selc {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
