"""Long-term drift: per-frame error and surviving tracks over 120 synthetic low-quality frames.

Runs ``kornia_selc.eval.evaluate_drift`` on one ``SyntheticSequence`` per evaluation photo (and seed): the
SELC tracker as it comes (its Lucas-Kanade pass with the photometric refresh), preset ``anchor-refresh`` (the
refresh through the anchor for every refreshed track), preset ``network`` (the descriptor
for every track) with the anchor correcting drift, only checking it, or switched off, preset ``lk-first``, and
frame-to-frame bidirectional OpenCV LK, all from the same FAST points of frame 0, without re-detection.
Writes ``drift.md`` / ``.json`` / ``.png`` and ``drift_table.rst`` (used by the docs) to ``--out``.

    python benchmarks/drift.py                     # shipped weights, else the hand-made descriptor
    python benchmarks/drift.py --weights runs/x/selc.pt --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Optional

import cv2
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hpatches_synthetic import RESULTS, choose_descriptor, thread_counts, write_report  # noqa: E402
from tracking import _tracker_kwargs  # noqa: E402

from kornia_selc.eval.drift import DRIFT_METHODS  # noqa: E402


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--descriptor", default="auto", choices=["auto", "pretrained", "handmade", "random"])
    parser.add_argument("--weights", type=Path, default=None, help="SELC weights file (overrides --descriptor)")
    parser.add_argument("--methods", default=",".join(DRIFT_METHODS))
    parser.add_argument("--photos", nargs="+", default=["eval"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--max-points", type=int, default=200)
    parser.add_argument("--image-size", type=int, nargs=2, default=[240, 320], metavar=("H", "W"))
    parser.add_argument("--motion", default="moderate")
    parser.add_argument("--degrade", default="low_quality")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--tracker", nargs="*", default=[], metavar="KEY=VALUE", help="SELCTracker arguments")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    from kornia_selc.eval import drift_table, evaluate_drift, plot_drift

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    descriptor, source = choose_descriptor(args.descriptor, args.weights)
    print(f"descriptor: {source}", file=sys.stderr)
    start = time.perf_counter()
    results = evaluate_drift(
        descriptor,
        methods=[m for m in args.methods.split(",") if m],
        photos="eval" if args.photos == ["eval"] else args.photos,
        num_frames=args.frames,
        seeds=args.seeds,
        max_points=args.max_points,
        image_size=tuple(args.image_size),
        motion=args.motion,
        degrade=args.degrade,
        descriptor_source=source,
        tracker_kwargs=_tracker_kwargs(args.tracker),
        progress=lambda msg: print(msg, file=sys.stderr, flush=True),
    )
    results["threads"] = thread_counts()
    results["seconds"] = time.perf_counter() - start
    st = results["settings"]
    head = (
        f"{len(results['sequences'])} synthetic sequences ({', '.join(results['sequences'])}), "
        f"{st['num_frames']} frames {st['image_size'][0]}x{st['image_size'][1]}, {st['degrade']}, "
        f"{st['motion']} motion, up to {st['max_points']} FAST points of frame 0; "
        f"descriptor: {results['descriptor']}"
    )
    table = drift_table(results)
    out = args.out
    write_report(results, out, "drift", head, table)
    plot_drift(results, out / "drift.png", title=f"descriptor: {results['descriptor']}")
    print(f"{results['seconds']:.0f} s; wrote {out}/drift.{{md,json,png}}, drift_table.rst")
    return 0


if __name__ == "__main__":
    sys.exit(main())
