"""Ctrl-C while the command line starts: one line on stderr and exit code 130, not a traceback.

``kornia-selc`` and ``python -m kornia_selc`` import the package, torch with it (seconds), before
:func:`kornia_selc.cli.main` runs. The package imports this module first, which calls
:func:`guard_cli_startup`: in those two programs only (a library import is left alone), SIGINT then prints
one line and exits with :data:`EXIT_INTERRUPTED` at once, until :func:`kornia_selc.cli.main` is about to run
the command and gives Ctrl-C back to Python's :class:`KeyboardInterrupt` (:func:`end_cli_startup`), which the
commands handle themselves (``track`` writes what it tracked so far).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from types import FrameType
from typing import Optional

__all__ = ["EXIT_INTERRUPTED", "end_cli_startup", "guard_cli_startup", "ignore_interrupts"]

#: Exit code of a run stopped with Ctrl-C (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130

#: Names of the console script.
_SCRIPTS = ("kornia-selc", "kornia-selc.exe")


def _is_cli() -> bool:
    """Whether this process is ``kornia-selc`` or ``python -m kornia_selc``."""
    argv = list(getattr(sys, "orig_argv", []))
    for k, arg in enumerate(argv[:-1]):
        if arg == "-m":
            return argv[k + 1] == "kornia_selc"
    return bool(sys.argv) and os.path.basename(sys.argv[0]) in _SCRIPTS


def _interrupted(signum: int, frame: Optional[FrameType]) -> None:
    # An exception raised here could land in a half-done import that some library wraps in a bare except (a
    # later error would then print a traceback); nothing is written yet, so the process ends right here.
    try:
        sys.stderr.write("kornia-selc: interrupted while starting\n")
        sys.stderr.flush()
    finally:
        os._exit(EXIT_INTERRUPTED)


def guard_cli_startup() -> None:
    """In the command line's own process, make Ctrl-C exit quietly with 130 until :func:`end_cli_startup`."""
    if (
        _is_cli()
        and threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    ):
        signal.signal(signal.SIGINT, _interrupted)


def end_cli_startup() -> bool:
    """Give Ctrl-C back to :class:`KeyboardInterrupt` when :func:`guard_cli_startup` took it; returns whether
    it did (whether this is the command line's own process)."""
    if signal.getsignal(signal.SIGINT) is _interrupted:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        return True
    return False


def ignore_interrupts() -> None:
    """Ignore Ctrl-C from now on: the command is done, and the interpreter's shutdown (seconds with torch
    loaded) would otherwise end by the signal, exit code -2, instead of the command's code."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


guard_cli_startup()
