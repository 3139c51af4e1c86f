"""``calc_optical_flow`` against ``cv2.calcOpticalFlowPyrLK``, both with default arguments, on the same points.

Two measurements, each on the same FAST points of the first image for both methods:

1. **Held-out pairs** (the stand-in of ``pretrained_vs_lk.py``: ``write_hpatches`` on the evaluation photos,
   seed 2027, 480x640): the "FAST + X" protocol of :func:`kornia_selc.eval.evaluate_hpatches`, MMA and
   recall@1/3 per split. Every call uses OpenCV's defaults (``winSize=(21, 21)``, ``maxLevel=3``);
   ``calc_optical_flow``'s ``status`` marks its returned points; LK runs twice: bidirectional (the points whose
   forward and backward call succeed and come back within 1 px, as in
   :class:`~kornia_selc.eval.methods.LKMethod`) and one way (its ``status`` alone, inside the image).
2. **Pure sub-pixel shifts**: each evaluation photo (gray, 480x640) moved by a known sub-pixel shift (cubic
   interpolation, the same image for both methods); the median and 90th percentile of the error of the
   returned points, and the share returned.

Prints the tables and writes JSON (``--out``)::

    python benchmarks/optical_flow.py --threads 1
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

ROOT = Path(__file__).resolve().parent.parent
SHIFTS = ((1.3, -0.6), (0.5, 0.5), (-2.25, 0.75), (3.6, 2.1), (0.2, -0.1))


class DropInMethod(nn.Module):
    """``calc_optical_flow`` with default arguments in the evaluation's call (tensors in, tensors out)."""

    label = "calc_optical_flow (defaults: 21x21, maxLevel=3)"

    def forward(self, image0: torch.Tensor, image1: torch.Tensor, keypoints0: torch.Tensor) -> dict[str, Any]:
        from kornia_selc import calc_optical_flow
        from kornia_selc.frames import gray_u8

        g0, g1 = gray_u8(image0)[0], gray_u8(image1)[0]
        pts = keypoints0[0].detach().cpu().numpy().astype(np.float32).reshape(-1, 1, 2)
        nxt, status, _ = calc_optical_flow(g0, g1, pts)
        valid = torch.from_numpy(status.reshape(-1) == 1)[None]
        points1 = torch.from_numpy(nxt.reshape(-1, 2)).to(keypoints0.dtype)[None]
        return {"keypoints1": torch.where(valid[..., None], points1, torch.nan), "valid": valid}


class OneWayLKMethod(nn.Module):
    """``cv2.calcOpticalFlowPyrLK`` with default arguments, one call, its ``status`` as the returned points."""

    label = "cv2.calcOpticalFlowPyrLK (defaults: 21x21, maxLevel=3), status only"

    def forward(self, image0: torch.Tensor, image1: torch.Tensor, keypoints0: torch.Tensor) -> dict[str, Any]:
        from kornia_selc.frames import gray_u8

        g0, g1 = gray_u8(image0)[0], gray_u8(image1)[0]
        pts = keypoints0[0].detach().cpu().numpy().astype(np.float32).reshape(-1, 1, 2)
        nxt, status, _ = cv2.calcOpticalFlowPyrLK(g0, g1, pts, None)
        h, w = g1.shape
        xy = nxt.reshape(-1, 2)
        inside = (xy[:, 0] >= 0) & (xy[:, 0] <= w - 1) & (xy[:, 1] >= 0) & (xy[:, 1] <= h - 1)
        valid = torch.from_numpy((status.reshape(-1) == 1) & inside)[None]
        points1 = torch.from_numpy(xy.copy()).to(keypoints0.dtype)[None]
        return {"keypoints1": torch.where(valid[..., None], points1, torch.nan), "valid": valid}


def shifted_photos(size: tuple[int, int]) -> list[tuple[str, np.ndarray, np.ndarray, tuple[float, float]]]:
    from kornia_selc.data import EVAL_PHOTOS, load_photo

    out = []
    for name in EVAL_PHOTOS:
        photo = load_photo(name)  # float gray in [0, 1]
        gray = np.clip(np.round(photo * 255.0), 0, 255).astype(np.uint8)
        gray = cv2.resize(gray, (size[1], size[0]), interpolation=cv2.INTER_CUBIC)
        for dx, dy in SHIFTS:
            matrix = np.float32([[1, 0, dx], [0, 1, dy]])
            moved = cv2.warpAffine(
                gray, matrix, (size[1], size[0]), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT
            )
            out.append((name, gray, moved, (dx, dy)))
    return out


def shift_errors(size: tuple[int, int], max_points: int) -> dict[str, dict[str, float]]:
    from kornia_selc import calc_optical_flow
    from kornia_selc.detection import detect_fast

    errors: dict[str, list[np.ndarray]] = {"selc": [], "lk": []}
    counts = {"selc": 0, "lk": 0}
    total = 0
    for _, gray, moved, (dx, dy) in shifted_photos(size):
        pts = detect_fast(gray, max_points=max_points, min_distance=10.0)[0].numpy().astype(np.float32)
        keep = (pts[:, 0] > 8) & (pts[:, 0] < size[1] - 9) & (pts[:, 1] > 8) & (pts[:, 1] < size[0] - 9)
        pts = pts[keep].reshape(-1, 1, 2)
        truth = pts.reshape(-1, 2) + np.float32([dx, dy])
        total += len(pts)
        nxt, st, _ = calc_optical_flow(gray, moved, pts)
        ok = st.reshape(-1) == 1
        errors["selc"].append(np.linalg.norm(nxt.reshape(-1, 2)[ok] - truth[ok], axis=1))
        counts["selc"] += int(ok.sum())
        fwd, st1, _ = cv2.calcOpticalFlowPyrLK(gray, moved, pts, None)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(moved, gray, fwd, None)
        fb = np.linalg.norm(back.reshape(-1, 2) - pts.reshape(-1, 2), axis=1)
        ok = (st1.reshape(-1) == 1) & (st2.reshape(-1) == 1) & (fb <= 1.0)
        errors["lk"].append(np.linalg.norm(fwd.reshape(-1, 2)[ok] - truth[ok], axis=1))
        counts["lk"] += int(ok.sum())
    out = {}
    for name, parts in errors.items():
        err = np.concatenate(parts)
        out[name] = {
            "points": total,
            "returned": counts[name] / max(total, 1),
            "median_error": float(np.median(err)) if err.size else float("nan"),
            "p90_error": float(np.percentile(err, 90)) if err.size else float("nan"),
        }
    return out


def _at3(summary: dict[str, Any], kind: str) -> float:
    thresholds = [float(x) for x in summary["thresholds"]]
    return 100.0 * float(summary[kind][thresholds.index(3.0)])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=2027, help="seed of the stand-in (training uses 0)")
    parser.add_argument("--sequences-per-photo", type=int, default=2)
    parser.add_argument("--size", type=int, nargs=2, default=(480, 640), metavar=("H", "W"))
    parser.add_argument("--max-keypoints", type=int, default=500)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "optical_flow.json")
    args = parser.parse_args()

    from kornia_selc.data import write_hpatches
    from kornia_selc.eval import evaluate_hpatches
    from kornia_selc.eval.methods import LKMethod
    from kornia_selc.eval.report import hpatches_table

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    size = (int(args.size[0]), int(args.size[1]))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "hpatches_synthetic"
        write_hpatches(
            root, photos="eval", image_size=size, seed=args.seed, sequences_per_photo=args.sequences_per_photo
        )
        # both LK forms with maxLevel=3 (4 levels), OpenCV's default
        methods = {
            "calc_optical_flow": DropInMethod(),
            "lk": LKMethod(win_size=21, levels=4),
            "lk-oneway": OneWayLKMethod(),
        }
        pairs = evaluate_hpatches(
            root, methods=methods, max_keypoints=args.max_keypoints, descriptor_source="shipped weights"
        )
    shifts = shift_errors(size, args.max_keypoints)
    seconds = time.perf_counter() - t0
    recall = {s: {m: _at3(pairs["methods"][m]["splits"][s], "recall") for m in methods} for s in pairs["splits"]}
    print(
        f"stand-in seed {args.seed}, {size[0]}x{size[1]}, {pairs['num_sequences']} sequences; "
        f"{seconds:.0f} s; threads {args.threads}"
    )
    print(hpatches_table(pairs))
    print()
    print("| split | calc_optical_flow recall@3 | LK bidirectional | LK one way | at least both LKs |")
    print("|---|---:|---:|---:|---|")
    for split, row in recall.items():
        ok = "yes" if row["calc_optical_flow"] >= max(row["lk"], row["lk-oneway"]) else "NO"
        print(f"| {split} | {row['calc_optical_flow']:.2f} | {row['lk']:.2f} | {row['lk-oneway']:.2f} | {ok} |")
    print()
    print("| pure shifts (6 photos x 5 shifts) | points | returned | median error (px) | 90th percentile (px) |")
    print("|---|---:|---:|---:|---:|")
    labels = {"selc": DropInMethod.label, "lk": "cv2.calcOpticalFlowPyrLK (defaults), forward-backward 1 px"}
    for name, row in shifts.items():
        print(
            f"| {labels[name]} | {row['points']} | {100 * row['returned']:.1f} % | {row['median_error']:.3f} "
            f"| {row['p90_error']:.3f} |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "command": "python benchmarks/optical_flow.py " + " ".join(sys.argv[1:]),
        "seconds": seconds,
        "shifts": [list(s) for s in SHIFTS],
        "pairs": pairs,
        "recall@3": recall,
        "pure_shifts": shifts,
    }
    from kornia_selc._io import atomic_write_text

    atomic_write_text(args.out, json.dumps(payload, indent=2, default=str))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
