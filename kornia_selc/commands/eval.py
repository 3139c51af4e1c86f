"""``kornia-selc eval hpatches ROOT`` and ``kornia-selc eval drift``: the paper's accuracy benchmarks.

Both write a markdown table, a JSON file and a plot (PNG) into ``--out`` and print the table. The SELC
descriptor comes from ``--weights PATH``, else from the weights shipped in the package; ``--random-init`` runs
an untrained descriptor (for checking the pipeline; its accuracy means nothing).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable, Optional

import cv2
import torch
from torch import nn

from ..errors import ValueRangeError, WeightsError

__all__ = ["add_descriptor_arguments", "apply_threads", "load_descriptor", "register", "run"]


def add_descriptor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--weights PATH`` / ``--random-init`` and ``--threads N``, shared by ``eval`` and ``bench``."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--weights",
        type=Path,
        default=None,
        metavar="PATH",
        help="SELC descriptor weights (SELCDescriptor.save or a training checkpoint); "
        "default: the shipped weights",
    )
    group.add_argument(
        "--random-init",
        action="store_true",
        help="use a randomly initialised SELCDescriptor (pipeline checks and cost only: untrained)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        metavar="N",
        help="set torch and OpenCV thread counts (default: leave them as they are)",
    )


def load_descriptor(args: argparse.Namespace) -> tuple[nn.Module, str]:
    """The descriptor the arguments ask for and a description of where it came from.

    Raises:
        WeightsError: the named or shipped weights file is missing or corrupt (the message says what to do).
    """
    from ..descriptor import SELCDescriptor, default_weights_path

    if getattr(args, "random_init", False):
        torch.manual_seed(0)
        return SELCDescriptor().eval(), "random init, untrained"
    if args.weights is not None:
        return SELCDescriptor.from_file(args.weights), f"weights {args.weights}"
    try:
        return SELCDescriptor.from_pretrained(), f"shipped weights {default_weights_path().name}"
    except WeightsError as exc:
        raise WeightsError(
            f"{exc}; or pass --weights PATH (a file written by `kornia-selc train`), "
            "or --random-init to check the pipeline with an untrained descriptor"
        ) from exc


def apply_threads(args: argparse.Namespace) -> None:
    """Apply ``--threads`` to torch and OpenCV."""
    if getattr(args, "threads", None) is not None:
        if args.threads < 1:
            raise ValueRangeError(f"--threads must be >= 1, got {args.threads}")
        torch.set_num_threads(args.threads)
        cv2.setNumThreads(args.threads)


def _progress(args: argparse.Namespace) -> Optional[Callable[[str], None]]:
    if args.quiet:
        return None
    return lambda msg: print(msg, file=sys.stderr, flush=True)


def _csv(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def register(subparsers: Any) -> None:
    """Add ``eval`` with its ``hpatches`` and ``drift`` sub-commands."""
    from ..eval.drift import DRIFT_METHODS
    from ..eval.hpatches import DEFAULT_METHODS
    from ..eval.methods import METHOD_NAMES

    parser = subparsers.add_parser(
        "eval",
        help="accuracy benchmarks: HPatches MMA, long-term drift",
        description="Accuracy benchmarks: HPatches-protocol MMA (Table I) and long-term drift.",
    )
    sub = parser.add_subparsers(dest="benchmark", metavar="BENCHMARK")
    sub.required = True

    hp = sub.add_parser(
        "hpatches",
        help="MMA / recall at 1..10 px on an HPatches folder (real or synthetic)",
        description="FAST + X on HPatches: FAST keypoints in image 1, each method places them in "
        "images 2..6; MMA and recall at 1..10 px per split (i_ illumination, v_ viewpoint, l_ low quality).",
    )
    hp.add_argument("root", type=Path, help="folder with <prefix>_<name>/1.ppm..6.ppm and H_1_2..H_1_6")
    hp.add_argument(
        "--methods",
        type=_csv,
        default=list(DEFAULT_METHODS),
        help=f"comma-separated, from {','.join(METHOD_NAMES)} (default: {','.join(DEFAULT_METHODS)})",
    )
    hp.add_argument(
        "--kornia-weights",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder holding kornia weights (xfeat.pt, ...); torch's hub cache is searched too",
    )
    hp.add_argument("--max-keypoints", type=int, default=500, help="FAST keypoints in image 1 (default 500)")
    hp.add_argument("--split", nargs="+", choices=["i", "v", "l"], default=None, help="splits (default: all)")
    hp.add_argument(
        "--exclude-oversize", action="store_true", help="drop the eight over-size sequences (D2-Net protocol)"
    )
    hp.add_argument("--max-sequences", type=int, default=None, help="at most this many sequences per split")
    hp.add_argument("--patch-size", type=int, default=32, help="SELC patch side (default 32)")
    hp.add_argument("--window-size", type=int, default=256, help="SELC pyramid window (default 256)")
    hp.add_argument(
        "--fast-threshold", type=int, default=20, help="FAST threshold, 0..255 scale (default 20)"
    )
    hp.add_argument(
        "--min-distance", type=float, default=10.0, help="FAST minimum distance in px (default 10)"
    )
    hp.add_argument(
        "--lk-fb-threshold", type=float, default=1.0, help="LK forward-backward threshold (default 1)"
    )
    hp.add_argument("--out", type=Path, default=Path("outputs/hpatches"), help="output folder")
    hp.add_argument("--quiet", action="store_true", help="no progress messages")
    add_descriptor_arguments(hp)
    hp.set_defaults(func=run_hpatches)

    dr = sub.add_parser(
        "drift",
        help="long-term drift on synthetic low-quality sequences with exact truth",
        description="Track FAST points of frame 0 through 100+ synthetic low-quality frames without "
        "re-detection; per-frame error and surviving tracks for SELC (with / without anchor) and LK.",
    )
    dr.add_argument(
        "--methods",
        type=_csv,
        default=["selc", "selc-noanchor", "lk"],
        help=f"comma-separated, from {','.join(DRIFT_METHODS)} (default: selc,selc-noanchor,lk)",
    )
    dr.add_argument(
        "--photos",
        nargs="+",
        default=["eval"],
        help="'eval' (the evaluation photos) or photo names (default: eval)",
    )
    dr.add_argument("--frames", type=int, default=120, help="frames per sequence (default 120)")
    dr.add_argument("--seeds", type=int, nargs="+", default=[0], help="sequence seeds (default 0)")
    dr.add_argument("--max-points", type=int, default=200, help="FAST points in frame 0 (default 200)")
    dr.add_argument("--image-size", type=int, nargs=2, default=[240, 320], metavar=("H", "W"))
    dr.add_argument("--motion", default="moderate", help="slow, moderate, fast or mixed (default moderate)")
    dr.add_argument(
        "--degrade", default="low_quality", help="low_quality, mild or none (default low_quality)"
    )
    dr.add_argument("--summary-frames", type=int, nargs="+", default=[10, 50, 100])
    dr.add_argument(
        "--lk-fb-threshold", type=float, default=1.0, help="LK forward-backward threshold (default 1)"
    )
    dr.add_argument("--out", type=Path, default=Path("outputs/drift"), help="output folder")
    dr.add_argument("--quiet", action="store_true", help="no progress messages")
    add_descriptor_arguments(dr)
    dr.set_defaults(func=run_drift)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Dispatch to the chosen benchmark."""
    func = {"hpatches": run_hpatches, "drift": run_drift}[args.benchmark]
    return func(args)


def run_hpatches(args: argparse.Namespace) -> int:
    """Run ``eval hpatches`` and write ``hpatches.md``, ``hpatches.json`` and ``hpatches_mma.png``."""
    from ..eval.hpatches import evaluate_hpatches
    from ..eval.report import hpatches_table, plot_hpatches, save_json, save_text

    apply_threads(args)
    descriptor: Optional[nn.Module] = None
    source: Optional[str] = None
    if any(m.startswith("selc") for m in args.methods):
        descriptor, source = load_descriptor(args)
    results = evaluate_hpatches(
        args.root,
        methods=args.methods,
        descriptor=descriptor,
        max_keypoints=args.max_keypoints,
        splits=args.split,
        exclude_oversize=args.exclude_oversize,
        fast_min_distance=args.min_distance,
        fast_threshold=args.fast_threshold,
        patch_size=args.patch_size,
        window_size=args.window_size,
        lk_fb_threshold=args.lk_fb_threshold,
        kornia_weights=args.kornia_weights,
        max_sequences=args.max_sequences,
        descriptor_source=source,
        progress=_progress(args),
    )
    table = hpatches_table(results)
    head = (
        f"HPatches protocol on {results['root']}: {results['protocol']['num_pairs']} pairs, "
        f"sequences {results['num_sequences']}, descriptor: {results['descriptor']}"
    )
    notes = "".join(f"\n- skipped {name}: {reason}" for name, reason in results["skipped"].items())
    out = Path(args.out)
    save_text(f"{head}\n\n{table}\n{notes}\n", out / "hpatches.md")
    save_json(results, out / "hpatches.json")
    plot_hpatches(results, out / "hpatches_mma.png", title=f"descriptor: {results['descriptor']}")
    print(head)
    print(table)
    for name, reason in results["skipped"].items():
        print(f"skipped {name}: {reason}")
    print(f"wrote {out / 'hpatches.md'}, {out / 'hpatches.json'}, {out / 'hpatches_mma.png'}")
    return 0


def run_drift(args: argparse.Namespace) -> int:
    """Run ``eval drift`` and write ``drift.md``, ``drift.json`` and ``drift.png``."""
    from ..eval.drift import evaluate_drift
    from ..eval.report import drift_table, plot_drift, save_json, save_text

    apply_threads(args)
    descriptor: Optional[nn.Module] = None
    source: Optional[str] = None
    if any(m.startswith("selc") for m in args.methods):
        descriptor, source = load_descriptor(args)
    photos = "eval" if args.photos == ["eval"] else args.photos
    results = evaluate_drift(
        descriptor,
        methods=args.methods,
        photos=photos,
        num_frames=args.frames,
        seeds=args.seeds,
        max_points=args.max_points,
        image_size=tuple(args.image_size),
        motion=args.motion,
        degrade=args.degrade,
        summary_frames=args.summary_frames,
        lk_fb_threshold=args.lk_fb_threshold,
        descriptor_source=source,
        progress=_progress(args),
    )
    table = drift_table(results)
    st = results["settings"]
    head = (
        f"Drift on {len(results['sequences'])} synthetic sequences ({st['num_frames']} frames, "
        f"{st['image_size'][0]}x{st['image_size'][1]}, {st['degrade']}, {st['motion']} motion), "
        f"descriptor: {results['descriptor']}"
    )
    out = Path(args.out)
    save_text(f"{head}\n\n{table}\n", out / "drift.md")
    save_json(results, out / "drift.json")
    plot_drift(results, out / "drift.png", title=head)
    print(head)
    print(table)
    print(f"wrote {out / 'drift.md'}, {out / 'drift.json'}, {out / 'drift.png'}")
    return 0
