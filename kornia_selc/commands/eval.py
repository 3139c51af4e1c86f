"""``kornia-selc eval hpatches ROOT`` and ``kornia-selc eval drift``: the paper's accuracy benchmarks.

Both write a markdown table, a JSON file and a plot (PNG) into ``--out`` (default
``selc_outputs/hpatches`` / ``selc_outputs/drift``) and print the table. The SELC
descriptor comes from ``--weights PATH``, else from the weights shipped in the package; ``--random-init`` runs
an untrained descriptor (for checking the pipeline; its accuracy means nothing).
"""

from __future__ import annotations

import argparse
from functools import partial
from pathlib import Path
from typing import Any

from ._common import (
    add_command,
    add_names_argument,
    add_report_arguments,
    benchmark_kwargs,
    int_at_least,
    positive_float,
    positive_int,
    selc_descriptor,
    write_report,
)

__all__ = ["register", "run", "run_drift", "run_hpatches"]

#: The command's line in ``kornia-selc --help`` and its own help text.
SUMMARY = "accuracy benchmarks: HPatches MMA, long-term drift"
DETAILS = "Accuracy benchmarks: HPatches-protocol MMA (Table I) and long-term drift."
HPATCHES = (
    "MMA / recall at 1..10 px on an HPatches folder (real or synthetic)",
    "FAST + X on HPatches: FAST keypoints in image 1, each method places them in images 2..6; MMA and recall "
    "at 1..10 px per split (i_ illumination, v_ viewpoint, l_ low quality).",
)
DRIFT = (
    "long-term drift on synthetic low-quality sequences with exact truth",
    "Track FAST points of frame 0 through 100+ synthetic low-quality frames without re-detection; per-frame "
    "error and surviving tracks for SELC (with / without anchor) and LK.",
)


def register(subparsers: Any) -> None:
    """Add ``eval`` with its ``hpatches`` and ``drift`` sub-commands."""
    from ..config import MatchConfig, add_config_arguments
    from ..eval.drift import DRIFT_METHODS
    from ..eval.hpatches import DEFAULT_METHODS
    from ..eval.methods import METHOD_NAMES

    parser = add_command(subparsers, "eval", run, SUMMARY, DETAILS)
    sub = parser.add_subparsers(dest="benchmark", metavar="BENCHMARK")
    sub.required = True

    hp = add_command(sub, "hpatches", None, *HPATCHES)
    hp.add_argument("root", type=Path, help="folder with <prefix>_<name>/1.ppm..6.ppm and H_1_2..H_1_6")
    add_names_argument(hp, "--methods", METHOD_NAMES, DEFAULT_METHODS)
    hp.add_argument(
        "--kornia-weights",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder holding kornia weights (xfeat.pt, loftr_outdoor.ckpt, ...); torch's hub cache is searched too",
    )
    hp.add_argument("--max-keypoints", type=positive_int, default=500, help="FAST keypoints in image 1 (default 500)")
    hp.add_argument("--split", nargs="+", choices=["i", "v", "l"], default=None, help="splits (default: all)")
    hp.add_argument(
        "--exclude-oversize", action="store_true", help="drop the eight over-size sequences (D2-Net protocol)"
    )
    hp.add_argument("--max-sequences", type=positive_int, default=None, help="at most this many sequences per split")
    hp.add_argument("--fast-threshold", type=int, default=20, help="FAST threshold, 0..255 scale (default 20)")
    hp.add_argument("--min-distance", type=float, default=10.0, help="FAST minimum distance in px (default 10)")
    hp.add_argument(
        "--lk-fb-threshold", type=positive_float, default=1.0, help="LK forward-backward threshold (default 1)"
    )
    add_config_arguments(hp, MatchConfig, preset="wide")
    add_report_arguments(hp, "hpatches", run_hpatches)

    dr = add_command(sub, "drift", None, *DRIFT)
    add_names_argument(dr, "--methods", DRIFT_METHODS, ("selc", "selc-noanchor", "lk"))
    dr.add_argument(
        "--photos",
        nargs="+",
        default=["eval"],
        help="'eval' (the evaluation photos) or photo names (default: eval)",
    )
    dr.add_argument("--frames", type=int_at_least(2), default=120, help="frames per sequence (default 120)")
    dr.add_argument("--seeds", type=int, nargs="+", default=[0], help="sequence seeds (default 0)")
    dr.add_argument("--max-points", type=positive_int, default=200, help="FAST points in frame 0 (default 200)")
    dr.add_argument("--image-size", type=int_at_least(32), nargs=2, default=[240, 320], metavar=("H", "W"))
    dr.add_argument("--motion", default="moderate", help="slow, moderate, fast or mixed (default moderate)")
    dr.add_argument("--degrade", default="low_quality", help="low_quality, mild or none (default low_quality)")
    dr.add_argument("--summary-frames", type=int_at_least(0), nargs="+", default=[10, 50, 100])
    dr.add_argument(
        "--lk-fb-threshold", type=positive_float, default=1.0, help="LK forward-backward threshold (default 1)"
    )
    add_report_arguments(dr, "drift", run_drift)


def run(args: argparse.Namespace) -> int:
    """Dispatch to the chosen benchmark."""
    func = {"hpatches": run_hpatches, "drift": run_drift}[args.benchmark]
    return func(args)


def run_hpatches(args: argparse.Namespace) -> int:
    """Run ``eval hpatches`` and write ``hpatches.md``, ``hpatches.json`` and ``hpatches_mma.png``."""
    from ..config import MatchConfig, config_from_args
    from ..eval.hpatches import evaluate_hpatches
    from ..eval.report import hpatches_table, plot_hpatches

    descriptor, source = selc_descriptor(args, "eval hpatches")
    names = ("methods", "max_keypoints", "exclude_oversize", "fast_threshold")
    more = ("lk_fb_threshold", "kornia_weights", "max_sequences")
    kwargs = benchmark_kwargs(args, source, *names, *more, splits="split", fast_min_distance="min_distance")
    config = config_from_args(MatchConfig, args)
    results = evaluate_hpatches(args.root, descriptor=descriptor, config=config, **kwargs)
    head = (
        f"HPatches protocol on {results['root']}: {results['protocol']['num_pairs']} pairs, "
        f"sequences {results['num_sequences']}, descriptor: {results['descriptor']}"
    )
    notes = "".join(f"\n- skipped {name}: {reason}" for name, reason in results["skipped"].items())
    plot = ("hpatches_mma.png", partial(plot_hpatches, results, title=f"descriptor: {results['descriptor']}"))
    write_report(Path(args.out), "hpatches", head, hpatches_table(results), results, plot, notes)
    return 0


def run_drift(args: argparse.Namespace) -> int:
    """Run ``eval drift`` and write ``drift.md``, ``drift.json`` and ``drift.png``."""
    from ..eval.drift import evaluate_drift
    from ..eval.report import drift_table, plot_drift

    descriptor, source = selc_descriptor(args, "eval drift")
    photos = "eval" if args.photos == ["eval"] else args.photos
    names = ("methods", "seeds", "max_points", "motion", "degrade", "summary_frames", "lk_fb_threshold")
    kwargs = benchmark_kwargs(args, source, *names, num_frames="frames")
    results = evaluate_drift(descriptor, photos=photos, image_size=tuple(args.image_size), **kwargs)
    st = results["settings"]
    head = (
        f"Drift on {len(results['sequences'])} synthetic sequences ({st['num_frames']} frames, "
        f"{st['image_size'][0]}x{st['image_size'][1]}, {st['degrade']}, {st['motion']} motion), "
        f"descriptor: {results['descriptor']}"
    )
    plot = ("drift.png", partial(plot_drift, results, title=head))
    dropped = [f for f in args.summary_frames if f not in results["summary_frames"]]
    notes = ""
    if dropped:
        notes = (
            f"\n- no summary at frame {', '.join(map(str, dropped))}: the sequences have frames 0 to "
            f"{st['num_frames'] - 1}; give --frames {max(dropped) + 1} or more to report them"
        )
    write_report(Path(args.out), "drift", head, drift_table(results), results, plot, notes)
    return 0
