"""Training ablation on the drift benchmark: the same tracker and sequences, one row per weights file.

Each ``NAME=PATH`` weights file is run through :func:`kornia_selc.eval.evaluate_drift` (SELC tracker with
its default anchor handling, held-out photos, low-quality frames) and summarised at frames 10, 50, 100;
LK runs once as the reference. Prints a markdown table and writes JSON (``--out``).

    python benchmarks/ablation.py stage1=runs/selc_stage1/weights.pt full=runs/stage2_full/weights.pt \\
        no_srp=runs/stage2_no_srp/weights.pt no_mrp=runs/stage2_no_mrp/weights.pt \\
        no_mhm=runs/stage2_no_mhm/weights.pt
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("weights", nargs="+", help="NAME=PATH of each weights file")
    parser.add_argument("--photos", nargs="+", default=["chelsea", "gravel", "motorcycle_left"])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--max-points", type=int, default=150)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "ablation.json")
    args = parser.parse_args()

    from kornia_selc import SELCDescriptor
    from kornia_selc.eval import evaluate_drift

    torch.set_num_threads(args.threads)
    rows = {}
    t0 = time.perf_counter()
    for i, spec in enumerate(args.weights):
        if "=" not in spec:
            parser.error(f"weights must be NAME=PATH, got {spec!r}")
        name, path = spec.split("=", 1)
        methods = ("selc", "lk") if i == 0 else ("selc",)
        res = evaluate_drift(SELCDescriptor.from_file(path), methods=methods, photos=args.photos,
                             num_frames=args.frames, max_points=args.max_points, summary_frames=(10, 50, 100),
                             descriptor_source=path)
        for key, value in res["methods"].items():
            rows[name if key == "selc" else value["label"]] = value
    seconds = time.perf_counter() - t0
    frames = (10, 50, 100)
    header = "| weights | " + " | ".join(f"err@{f} (px) | <1px@{f} | alive@{f}" for f in frames) + " |"
    print(f"drift ablation: photos {args.photos}, {args.frames} frames 240x320 low quality, "
          f"{args.max_points} FAST points of frame 0; {seconds:.0f} s")
    print(header)
    print("|---|" + "---:|" * (3 * len(frames)))
    for name, value in rows.items():
        cells = []
        for f in frames:
            s = value["summary"].get(str(f), {})
            cells += [f"{s.get('mean_error', float('nan')):.2f}", f"{100 * s.get('within_1px', float('nan')):.1f}%",
                      f"{100 * s.get('survival', float('nan')):.1f}%"]
        print(f"| {name} | " + " | ".join(cells) + " |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"command": "python benchmarks/ablation.py " + " ".join(sys.argv[1:]), "seconds": seconds,
               "photos": args.photos, "frames": args.frames, "rows": rows}
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2, default=str))
    os.replace(tmp, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
