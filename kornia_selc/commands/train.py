"""``kornia-selc train``: train a SELC descriptor without labels (stage 1, stage 2 or both)."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    from ..train.config import add_config_arguments

    parser = subparsers.add_parser(
        "train",
        help="train a descriptor from LK pseudo ground truth and consistency losses",
        description=(
            "Train SELC without labels. Every configuration field can be set in a TOML recipe (--config, see "
            "configs/) and overridden here. Distributed: torchrun --nproc_per_node N -m kornia_selc train ..."
        ),
    )
    parser.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out-dir")
    add_config_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..train.config import config_from_args
    from ..train.trainer import train

    config = config_from_args(args)
    result = train(config, resume=args.resume)
    if result.weights is not None:
        terms = " ".join(f"{k}={v:.4f}" for k, v in result.last_losses.items())
        print(f"step={result.step} seconds={result.seconds:.1f} weights={result.weights} {terms}")
    return 0
