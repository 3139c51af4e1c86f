"""Acceptance benchmark of trained weights: FAST + SELC against FAST + OpenCV LK on held-out synthetic pairs.

Writes the synthetic HPatches-style stand-in (``write_hpatches`` on the evaluation photos, which training
never sees, with a seed training never uses), runs the "FAST + X" protocol of ``kornia_selc.eval`` with the
same FAST keypoints for every method, and checks the targets of the shipped weights:

* recall@3 of SELC at least 20 points above LK on the illumination and low-quality splits,
* recall@3 of SELC not below LK on the viewpoint split,
* MMA@3 of SELC not more than 2 points below LK on any split.

It prints a markdown table and the verdict per target, and writes JSON (``--out``).

    python benchmarks/pretrained_vs_lk.py                       # the shipped weights
    python benchmarks/pretrained_vs_lk.py --weights runs/x/weights.pt --out benchmarks/results/x.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import torch

from kornia_selc.config import MatchConfig, add_config_arguments, config_from_args

ROOT = Path(__file__).resolve().parents[1]
SPLITS = {"i": "illumination", "v": "viewpoint", "l": "low_quality"}


def _metric(res: dict, method: str, split: str, kind: str, t: float = 3.0) -> float:
    summary = res["methods"][method]["splits"][split]
    thresholds = [float(x) for x in summary["thresholds"]]
    return 100.0 * float(summary[kind][thresholds.index(t)])


def check_targets(res: dict, selc: str = "selc-pyramid", lk: str = "lk") -> list[dict]:
    """The verdict of each target, with the figures it compares."""
    rows = []
    for key, split in SPLITS.items():
        if key not in res["methods"][lk]["splits"]:
            continue
        r_s, r_l = _metric(res, selc, key, "recall"), _metric(res, lk, key, "recall")
        m_s, m_l = _metric(res, selc, key, "mma"), _metric(res, lk, key, "mma")
        margin = 0.0 if split == "viewpoint" else 20.0
        rows.append({"target": f"{split}: recall@3 >= LK + {margin:g}", "selc": r_s, "lk": r_l,
                     "passed": r_s >= r_l + margin})
        rows.append({"target": f"{split}: MMA@3 >= LK - 2", "selc": m_s, "lk": m_l, "passed": m_s >= m_l - 2.0})
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--weights", type=Path, default=None, help="weights file (default: the shipped weights)")
    parser.add_argument("--root", type=Path, default=None, help="an HPatches-layout folder to use instead")
    parser.add_argument("--seed", type=int, default=2027, help="seed of the stand-in (training uses 0)")
    parser.add_argument("--sequences-per-photo", type=int, default=2)
    parser.add_argument("--size", type=int, nargs=2, default=(480, 640), metavar=("H", "W"))
    parser.add_argument("--max-keypoints", type=int, default=500)
    add_config_arguments(parser, MatchConfig, preset="wide")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "pretrained_vs_lk.json")
    args = parser.parse_args()

    from kornia_selc import SELCDescriptor
    from kornia_selc.data import write_hpatches
    from kornia_selc.eval import evaluate_hpatches
    from kornia_selc.eval.report import hpatches_table

    torch.set_num_threads(args.threads)
    desc = SELCDescriptor.from_file(args.weights) if args.weights else SELCDescriptor.from_pretrained()
    source = str(args.weights) if args.weights else "shipped weights (kornia_selc/weights/selc.pt)"
    with tempfile.TemporaryDirectory() as tmp:
        root = args.root
        if root is None:
            root = Path(tmp) / "hpatches_synthetic"
            write_hpatches(root, photos="eval", image_size=tuple(args.size), seed=args.seed,
                           sequences_per_photo=args.sequences_per_photo)
        t0 = time.perf_counter()
        res = evaluate_hpatches(root, methods=["selc", "selc-pyramid", "lk"], descriptor=desc,
                                max_keypoints=args.max_keypoints, config=config_from_args(MatchConfig, args),
                                descriptor_source=source)
        seconds = time.perf_counter() - t0
    rows = check_targets(res)
    print(f"descriptor: {source}; stand-in seed {args.seed}, {args.size[0]}x{args.size[1]}, "
          f"{res['num_sequences']} sequences; {seconds:.0f} s; torch threads {torch.get_num_threads()}")
    print(hpatches_table(res))
    print()
    print("| target | SELC (pyramid) | LK | passed |")
    print("|---|---:|---:|---|")
    for r in rows:
        print(f"| {r['target']} | {r['selc']:.2f} | {r['lk']:.2f} | {'yes' if r['passed'] else 'NO'} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"command": "python benchmarks/pretrained_vs_lk.py " + " ".join(sys.argv[1:]),
               "seconds": seconds, "targets": rows, "results": res}
    from kornia_selc._io import atomic_write_text

    atomic_write_text(args.out, json.dumps(payload, indent=2, default=str))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
