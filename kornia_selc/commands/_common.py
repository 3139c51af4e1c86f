"""What the sub-commands share: argument types, the device check, the descriptor, threads, output folders.

Every check here turns bad input into a one-line message: the argparse types raise
:class:`argparse.ArgumentTypeError` (exit code 2), the others a typed :class:`~kornia_selc.SELCError`
(exit code 1), both printed by :func:`kornia_selc.cli.main` without a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any, Callable, Optional, Sequence, Union

import torch
from torch import nn

from .._threads import max_threads, set_threads
from ..config import config_from_args, given_settings
from ..errors import DeviceError, WeightsError
from ..tracker.config import TrackerConfig

__all__ = [
    "OUTPUT_ROOT",
    "add_command",
    "add_descriptor_arguments",
    "add_names_argument",
    "add_report_arguments",
    "benchmark_kwargs",
    "apply_threads",
    "tracker_config",
    "csv_list",
    "int_at_least",
    "load_descriptor",
    "output_file",
    "parse_device",
    "positive_float",
    "positive_int",
    "progress_printer",
    "resolve_device",
    "selc_descriptor",
    "thread_count",
    "write_report",
]

#: Folder (below the current one) that the commands write into when no output path is given.
OUTPUT_ROOT = Path("selc_outputs")


def int_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type accepting whole numbers ``>= minimum``.

    Example:
        >>> int_at_least(2)("3")
        3
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    parse.__name__ = f"int_at_least_{minimum}"
    return parse


#: argparse type: a whole number ``>= 1``.
positive_int = int_at_least(1)


def positive_float(text: str) -> float:
    """argparse type: a finite number ``> 0``."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def output_file(kind: str, suffixes: Sequence[str]) -> Callable[[str], Path]:
    """An argparse type for a file the command writes, whose format follows the name: ``suffixes`` lists the
    endings it can write, so a wrong name fails before any work.

    Example:
        >>> output_file("video", (".avi", ".mp4"))("out.mp4").name
        'out.mp4'
    """
    endings = " or ".join(suffixes)

    def parse(text: str) -> Path:
        path = Path(text)
        if not text.strip() or path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(
                f"the {kind}'s format follows its name: give one ending in {endings}, got {text!r}"
            )
        if path.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r} is a folder; give the {kind} file to write")
        return path

    parse.__name__ = f"{kind}_file"
    return parse


def output_folder(text: str) -> Path:
    """argparse type for a folder the command writes into: a non-empty path that is not an existing file.

    Example:
        >>> output_folder("selc_outputs/eval").as_posix()
        'selc_outputs/eval'
    """
    path = Path(text)
    if not text.strip():
        raise argparse.ArgumentTypeError("give the folder to write into, got an empty name")
    if path.is_file():
        raise argparse.ArgumentTypeError(f"{text!r} is a file, not a folder")
    return path


def csv_list(text: str) -> list[str]:
    """argparse type: ``"a, b,,c"`` -> ``["a", "b", "c"]``."""
    return [t.strip() for t in text.split(",") if t.strip()]


def add_names_argument(
    parser: argparse.ArgumentParser, flag: str, choices: Sequence[str], default: Optional[Sequence[str]]
) -> None:
    """A comma-separated list option (``--methods selc,lk``) of names from ``choices``; ``default=None``
    means all of them (left to the command)."""
    shown = "all" if default is None else ",".join(default)
    parser.add_argument(
        flag,
        type=csv_list,
        default=None if default is None else list(default),
        metavar="A,B,...",
        help=f"comma-separated, from {','.join(choices)} (default: {shown})",
    )


def resolve_device(text: Union[str, torch.device], name: str = "--device") -> torch.device:
    """The torch device named by ``text``, checked to exist in this torch build and on this machine.

    Raises:
        DeviceError: ``text`` is not a device name, or names a CUDA / MPS device this machine lacks.

    Example:
        >>> resolve_device("cpu")
        device(type='cpu')
    """
    try:
        device = torch.device(text)
    except (RuntimeError, TypeError, ValueError):
        raise DeviceError(f"{name} {str(text)!r} is not a torch device; use cpu, cuda, cuda:N or mps") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            build = "a CPU-only torch build" if torch.version.cuda is None else "torch, but no CUDA device is visible"
            raise DeviceError(f"{name} {text}: this machine has {build} ({torch.__version__}); use --device cpu")
        count = torch.cuda.device_count()
        if device.index is not None and device.index >= count:
            raise DeviceError(f"{name} {text}: only {count} CUDA device(s) are visible (cuda:0..cuda:{count - 1})")
    elif device.type == "mps":
        if not torch.backends.mps.is_available():
            raise DeviceError(f"{name} {text}: MPS is not available on this machine; use --device cpu")
    elif device.type != "cpu":
        raise DeviceError(f"{name} {text}: the commands run on cpu, cuda or mps, not {device.type}")
    return device


def parse_device(text: str) -> torch.device:
    """argparse type for ``--device``: :func:`resolve_device` with its message as the argparse error."""
    try:
        return resolve_device(text)
    except DeviceError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--device {text}: ")) from None


def add_command(
    subparsers: Any, name: str, run: Optional[Callable[[argparse.Namespace], int]], summary: str, details: str
) -> argparse.ArgumentParser:
    """Add sub-command ``name`` (``summary``: its line in ``--help``; ``details``: its own help text) that
    runs ``run(args)``; returns its parser for the command's arguments."""
    parser: argparse.ArgumentParser = subparsers.add_parser(name, help=summary, description=details)
    if run is not None:
        parser.set_defaults(func=run)
    return parser


def add_descriptor_arguments(parser: argparse.ArgumentParser, random_init: bool = True) -> None:
    """``--weights PATH`` (and ``--random-init`` when ``random_init``) and ``--threads N``."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--weights",
        type=Path,
        default=None,
        metavar="PATH",
        help="SELC descriptor weights (SELCDescriptor.save or a training checkpoint); default: the shipped weights",
    )
    if random_init:
        group.add_argument(
            "--random-init",
            action="store_true",
            help="use a randomly initialised SELCDescriptor (pipeline checks and cost only: untrained)",
        )
    parser.add_argument(
        "--threads",
        type=thread_count,
        default=None,
        metavar="N",
        help=f"torch and OpenCV CPU threads, 1 to {max_threads()} (default: OMP_NUM_THREADS, else 1: "
        "more threads lose time when other work shares the cores)",
    )


def add_report_arguments(parser: argparse.ArgumentParser, name: str, func: Callable[..., int]) -> None:
    """What the ``eval`` and ``bench`` reports share: ``--out`` (default ``selc_outputs/NAME``), ``--quiet``,
    the descriptor arguments with ``--random-init``, and ``func`` as the command to run."""
    default = OUTPUT_ROOT / name
    parser.add_argument("--out", type=output_folder, default=default, help=f"output folder (default {default})")
    parser.add_argument("--quiet", action="store_true", help="no progress messages")
    add_descriptor_arguments(parser)
    parser.set_defaults(func=func)


def load_descriptor(
    weights: Optional[Union[str, Path]], command: str, random_init: Optional[bool] = None
) -> tuple[nn.Module, str]:
    """The descriptor of ``--weights PATH`` (or the shipped one, or a random one) and where it came from.

    Args:
        weights: the ``--weights`` path, ``None`` for the shipped weights.
        command: the sub-command's name, for the message saying how to get weights.
        random_init: ``True`` for an untrained descriptor (seeded); ``None`` when the command has no
            ``--random-init`` (the message then does not offer it).

    Raises:
        WeightsError: the file is missing or corrupt; the message names it and says how to train one.
    """
    from ..descriptor import SELCDescriptor, default_weights_path

    if random_init:
        torch.manual_seed(0)
        return SELCDescriptor().eval(), "random init, untrained"
    shipped = default_weights_path()
    path = Path(weights) if weights is not None else shipped
    if not path.is_file():
        other = ", or --random-init to check the pipeline with an untrained descriptor" if random_init is False else ""
        if weights is None:
            raise WeightsError(
                f"the shipped weights file {shipped} is missing: reinstall kornia-selc (`pip install -e .` in a "
                f"clone), or train your own without labels (`kornia-selc train --config selc_synthetic`) and pass them "
                f"with --weights PATH{other}"
            )
        raise WeightsError(
            f"the --weights file {path} does not exist. Give a file written by `kornia-selc train` (its weights.pt "
            f"or a checkpoint_*.pt, e.g. `kornia-selc {command} --weights runs/selc/weights.pt`), or leave out "
            f"--weights to use the shipped weights{other}"
        )
    source = f"weights {weights}" if weights is not None else f"shipped weights {shipped.name}"
    return SELCDescriptor.from_file(path), source


def thread_count(text: str) -> int:
    """argparse type for ``--threads``: a whole number in ``[1, max_threads()]``.

    Example:
        >>> thread_count("1")
        1
    """
    value = positive_int(text)
    if value > max_threads():
        raise argparse.ArgumentTypeError(f"must be at most {max_threads()}, the CPUs this process may use; got {value}")
    return value


def apply_threads(threads: Optional[int]) -> int:
    """Set torch's and OpenCV's CPU thread counts (``None``: :func:`kornia_selc._threads.default_threads`);
    returns the count."""
    return set_threads(threads, "--threads")


def tracker_config(args: argparse.Namespace, threads: int) -> TrackerConfig:
    """The tracker's settings of the command line; the tracker's ``torch_threads`` is the command's thread
    count (``--threads``) unless ``--torch-threads`` is given."""
    config = config_from_args(TrackerConfig, args)
    if "torch_threads" in given_settings(args):
        return config
    return dataclasses.replace(config, torch_threads=threads)


def progress_printer(quiet: bool) -> Optional[Callable[[str], None]]:
    """A callback printing progress messages to stderr, or ``None`` when ``quiet``."""
    if quiet:
        return None
    return lambda msg: print(msg, file=sys.stderr, flush=True)


def selc_descriptor(args: argparse.Namespace, command: str) -> tuple[Optional[nn.Module], Optional[str]]:
    """Apply ``--threads`` and load the descriptor of ``--weights`` / ``--random-init`` when one of
    ``args.methods`` is a SELC method; ``(None, None)`` otherwise."""
    apply_threads(args.threads)
    if any(m.startswith("selc") for m in args.methods):
        return load_descriptor(args.weights, command, random_init=args.random_init)
    return None, None


def benchmark_kwargs(args: argparse.Namespace, source: Optional[str], *names: str, **renamed: str) -> dict[str, Any]:
    """Keyword arguments of an ``evaluate_*`` / ``benchmark_*`` function: ``name=args.name`` for ``names``,
    ``key=args.<attr>`` for ``renamed`` (``key="attr"``), the descriptor's ``source`` and ``--quiet``'s progress
    printer."""
    kwargs = {name: getattr(args, name) for name in names}
    kwargs.update({key: getattr(args, attr) for key, attr in renamed.items()})
    return {**kwargs, "descriptor_source": source, "progress": progress_printer(args.quiet)}


def write_report(
    out: Path,
    name: str,
    head: str,
    table: str,
    results: dict[str, Any],
    plot: Optional[tuple[str, Callable[[Path], Path]]] = None,
    notes: str = "",
) -> None:
    """Write ``NAME.md`` (head, table, notes), ``NAME.json`` and, given ``(file name, writer)``, the plot into
    ``out``; print the head, the table and the notes, then the files written."""
    from ..eval.report import save_json, save_text

    written = [save_text(f"{head}\n\n{table}\n{notes}\n", out / f"{name}.md"), save_json(results, out / f"{name}.json")]
    if plot is not None:
        written.append(plot[1](out / plot[0]))
    print(head)
    print(table)
    if notes:
        print(notes.strip())
    print("wrote " + ", ".join(str(p) for p in written))
