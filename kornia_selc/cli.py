"""The ``kornia-selc`` command line: ``demo``, ``track``, ``train``, ``eval``, ``bench``.

Each sub-command lives in its own module under :mod:`kornia_selc.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to the function that runs it.

Errors are one line on stderr (exit code 1; usage errors 2), Ctrl-C one line (exit code 130, also while the
program starts: :mod:`kornia_selc._startup`). The package's log messages (``kornia_selc`` logger: a backend
compiling or exporting, a training run resuming) go to stderr as ``kornia-selc: ...`` lines, unless
``--quiet``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import sys
from typing import Iterator, NoReturn, Optional, Sequence

from ._startup import EXIT_INTERRUPTED, end_cli_startup, ignore_interrupts
from .errors import SELCError

__all__ = ["EXIT_INTERRUPTED", "build_parser", "main"]

COMMANDS = ("demo", "track", "train", "eval", "bench")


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


@contextlib.contextmanager
def _log_to_stderr(quiet: bool) -> Iterator[None]:
    """While a command runs, the package's INFO messages are ``kornia-selc: ...`` lines on stderr (warnings
    only with ``quiet``), and only there (not passed on to the root logger), unless a handler is already set
    on the package's logger."""
    package = logging.getLogger("kornia_selc")
    if package.handlers:
        yield
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("kornia-selc: %(message)s"))
    level, propagate = package.level, package.propagate
    package.addHandler(handler)
    package.setLevel(logging.WARNING if quiet else logging.INFO)
    package.propagate = False
    try:
        yield
    finally:
        package.removeHandler(handler)
        package.setLevel(level)
        package.propagate = propagate


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``kornia-selc`` executable; returns the exit code."""
    prog = "kornia-selc"
    own_process = False
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if getattr(args, "func", None) is None:
            parser.print_help()
            return 2
        prog = f"kornia-selc {args.command}"
        own_process = end_cli_startup()  # from here on Ctrl-C is a KeyboardInterrupt, which the commands handle
        with _log_to_stderr(bool(getattr(args, "quiet", False))):
            return int(args.func(args) or 0)
    except (SELCError, OSError) as exc:  # OSError: missing files, a full disk, a folder that is a file
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if own_process:
            ignore_interrupts()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
