"""Table I on the synthetic HPatches stand-in: FAST + X, MMA / recall at 1..10 px per split.

Writes the stand-in (``kornia_selc.data.write_hpatches`` on the evaluation photos, which training never sees,
in the HPatches layout: ``i_`` illumination, ``v_`` viewpoint, ``l_`` low quality), runs
``kornia_selc.eval.evaluate_hpatches`` on it with SELC (single level and pyramid), OpenCV LK, ORB and SIFT
(plus any kornia learned feature whose weights are on disk), and writes to ``--out``:
``hpatches_synthetic.md`` / ``.json`` / ``_mma.png`` and ``hpatches_synthetic_table.rst`` (used by the docs).

    python benchmarks/hpatches_synthetic.py            # shipped weights, else the hand-made descriptor
    python benchmarks/hpatches_synthetic.py --weights runs/x/selc.pt
    python benchmarks/hpatches_synthetic.py --root /data/hpatches-sequences-release --exclude-oversize  # real

The descriptor used is printed and recorded in every output.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Optional

import torch
from torch import nn

from kornia_selc.config import MatchConfig, add_config_arguments, config_from_args

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def choose_descriptor(
    choice: str, weights: Optional[Path], fallback: str = "handmade"
) -> tuple[nn.Module, str]:
    """The descriptor for a benchmark run and a description of it.

    ``choice``: ``"auto"`` (the weights shipped in the package if present, else ``fallback``),
    ``"pretrained"``, ``"handmade"`` (the fixed filter-bank descriptor of ``tests/_handmade.py``: local
    normalised cross-correlation, no training) or ``"random"`` (an untrained ``SELCDescriptor``).
    ``weights`` overrides it.
    """
    from kornia_selc import SELCDescriptor, default_weights_path

    if weights is not None:
        return SELCDescriptor.from_file(weights), f"trained weights {weights}"
    if choice == "auto":
        choice = "pretrained" if default_weights_path().is_file() else fallback
        if choice != "pretrained":
            print(
                f"no shipped weights at {default_weights_path()}: using the {choice} descriptor",
                file=sys.stderr,
            )
    if choice == "pretrained":
        return SELCDescriptor.from_pretrained(), f"shipped weights {default_weights_path().name}"
    if choice == "handmade":
        sys.path.insert(0, str(ROOT / "tests"))
        from _handmade import FilterBankDescriptor

        return FilterBankDescriptor(), "hand-made filter bank (local NCC, untrained), not SELC's CNN"
    if choice == "random":
        torch.manual_seed(0)
        return SELCDescriptor().eval(), "random init, untrained"
    raise SystemExit(f"unknown descriptor {choice!r}")


def thread_counts() -> dict[str, int]:
    """The torch and OpenCV thread counts of this run, as the results record them."""
    import cv2

    return {"torch": torch.get_num_threads(), "opencv": cv2.getNumThreads()}


def write_report(results: dict[str, Any], out: Path, name: str, head: str, table: str, tail: str = "") -> None:
    """Write ``<name>.md`` (``head``, ``table``, then ``tail``), ``<name>.json`` (``results``) and
    ``<name>_table.rst`` to ``out``, and print ``head`` and ``table``."""
    from kornia_selc.eval import rst_table, save_json, save_text

    save_text(f"{head}\n\n{table}\n{tail}", out / f"{name}.md")
    save_json(results, out / f"{name}.json")
    save_text(rst_table(table), out / f"{name}_table.rst")
    print(head)
    print(table)


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--root",
        type=Path,
        default=None,
        help="an existing HPatches folder to evaluate instead of writing the stand-in",
    )
    parser.add_argument(
        "--data",
        type=Path,
        default=None,
        help="where to write the stand-in (default: a temporary folder, removed afterwards)",
    )
    parser.add_argument("--seed", type=int, default=0, help="stand-in seed")
    parser.add_argument(
        "--sequences-per-photo", type=int, default=1, help="stand-in sequences per photo and split"
    )
    parser.add_argument("--image-size", type=int, nargs=2, default=[480, 640], metavar=("H", "W"))
    parser.add_argument("--descriptor", default="auto", choices=["auto", "pretrained", "handmade", "random"])
    parser.add_argument(
        "--weights", type=Path, default=None, help="SELC weights file (overrides --descriptor)"
    )
    parser.add_argument("--methods", default="selc,selc-pyramid,lk,orb,sift,xfeat,hardnet,sosnet")
    parser.add_argument("--kornia-weights", type=Path, default=None, help="folder with kornia weights")
    parser.add_argument("--max-keypoints", type=int, default=500)
    add_config_arguments(parser, MatchConfig, preset="wide")
    parser.add_argument("--exclude-oversize", action="store_true")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    import cv2

    from kornia_selc.data import EVAL_PHOTOS, write_hpatches
    from kornia_selc.eval import (
        evaluate_hpatches,
        hpatches_table,
        plot_hpatches,
    )

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    descriptor, source = choose_descriptor(args.descriptor, args.weights)
    print(f"descriptor: {source}", file=sys.stderr)
    with tempfile.TemporaryDirectory() as tmp:
        root = args.root
        data_note = f"HPatches folder {root}"
        if root is None:
            root = args.data or Path(tmp)
            start = time.perf_counter()
            folders = write_hpatches(
                root,
                photos="eval",
                image_size=tuple(args.image_size),
                seed=args.seed,
                sequences_per_photo=args.sequences_per_photo,
                overwrite=True,
            )
            data_note = (
                f"synthetic HPatches stand-in: {len(folders)} sequences of 6 images "
                f"{args.image_size[0]}x{args.image_size[1]} from the evaluation photos "
                f"{', '.join(EVAL_PHOTOS)} "
                f"(seed {args.seed}, written in {time.perf_counter() - start:.1f} s)"
            )
        print(data_note, file=sys.stderr)
        start = time.perf_counter()
        results = evaluate_hpatches(
            root,
            methods=[m for m in args.methods.split(",") if m],
            descriptor=descriptor,
            max_keypoints=args.max_keypoints,
            config=config_from_args(MatchConfig, args),
            exclude_oversize=args.exclude_oversize,
            kornia_weights=args.kornia_weights,
            descriptor_source=source,
            progress=lambda msg: print(msg, file=sys.stderr, flush=True),
        )
        elapsed = time.perf_counter() - start
    results["data"] = data_note
    results["threads"] = thread_counts()
    results["seconds"] = elapsed
    table = hpatches_table(results)
    head = f"{data_note}; {results['protocol']['num_pairs']} pairs; descriptor: {results['descriptor']}"
    skipped = "".join(f"\n- skipped {k}: {v}" for k, v in results["skipped"].items())
    out = args.out
    write_report(results, out, "hpatches_synthetic", head, table, tail=f"{skipped}\n")
    plot_hpatches(results, out / "hpatches_synthetic_mma.png", title=f"descriptor: {results['descriptor']}")
    print(skipped.strip())
    print(f"{elapsed:.0f} s; wrote {out}/hpatches_synthetic.{{md,json}}, _mma.png, _table.rst")
    return 0


if __name__ == "__main__":
    sys.exit(main())
