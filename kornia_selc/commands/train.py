"""``kornia-selc train``: train a SELC descriptor without labels (stage 1, stage 2 or both)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._common import add_command, resolve_device

if TYPE_CHECKING:
    from ..train.config import TrainConfig

__all__ = ["register", "run"]

#: The command's line in ``kornia-selc --help`` and its own help text.
SUMMARY = "train a descriptor from LK pseudo ground truth and consistency losses"
DETAILS = (
    "Train SELC without labels. Every configuration field can be set in a TOML recipe (--config: a file "
    "or a shipped recipe's name such as tiny) and overridden here. --resume continues the last "
    "checkpoint of --out-dir with the run's own settings (its config.toml, unless --config is given): it "
    "honours a changed lr, weight_decay, grad_clip, step counts and bookkeeping, and refuses any other "
    "change. Distributed: "
    "torchrun --nproc_per_node N -m kornia_selc train ..."
)


def register(subparsers: Any) -> None:
    """Add the ``train`` sub-command."""
    from ..train.config import add_config_arguments

    parser = add_command(subparsers, "train", run, SUMMARY, DETAILS)
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue from the last checkpoint in --out-dir, with the settings of its config.toml unless --config",
    )
    add_config_arguments(parser)


def _config(args: argparse.Namespace) -> TrainConfig:
    """The run's configuration: ``--config`` plus the flags; on ``--resume`` without ``--config``, the
    ``config.toml`` of ``--out-dir`` (when there is one) plus the flags."""
    from ..train.config import config_from_args

    config = config_from_args(args)
    own = Path(config.out_dir) / "config.toml"
    if args.resume and args.config is None and own.is_file():
        config = config_from_args(argparse.Namespace(**{**vars(args), "config": str(own), "out_dir": config.out_dir}))
    return config


def run(args: argparse.Namespace) -> int:
    """Train; prints one summary line (what a resume changed and removed goes to stderr)."""
    from ..train.trainer import train

    config = _config(args)
    resolve_device(config.device)
    result = train(config, resume=args.resume)
    for note in result.notes:
        print(f"kornia-selc train: {note}", file=sys.stderr)
    if result.weights is not None:
        terms = " ".join(f"{k}={v:.4f}" for k, v in result.last_losses.items())
        state = " already_finished=true" if result.already_finished else ""
        print(f"step={result.step} seconds={result.seconds:.1f} weights={result.weights}{state} {terms}".rstrip())
    return 0
