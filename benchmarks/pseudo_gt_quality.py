"""How good is the LK pseudo ground truth? FAST + bidirectional LK on photo pairs with an exact homography.

Each scikit-image photo is warped with random homographies of three strengths (``cv2.warpPerspective``),
with and without photometric change, blur and noise; FAST corners (top 500, NMS, 10 px apart) of the first
image are tracked into the second with :func:`kornia_selc.supervision.bidirectional_lk`, and the kept
points are compared with their true positions. Points whose true position leaves the second image are left
out of every figure (they have no correct answer).

Columns: ``rejected`` (share of the points the forward-backward / NCC checks drop), ``kept/pair``,
``median err`` (px, kept points), ``<= 1 px`` and ``> 3 px`` (shares of the kept points: the accuracy of
the supervision and its gross error rate).

Usage::

    python benchmarks/pseudo_gt_quality.py   # writes benchmarks/results/pseudo_gt_quality.json
    python benchmarks/pseudo_gt_quality.py --seeds 1 --out /tmp/q.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Optional

import cv2
import numpy as np
import skimage.color
import skimage.data
import torch

from kornia_selc.supervision import bidirectional_lk, detect_fast

PHOTOS = ("camera", "astronaut", "coffee", "chelsea", "rocket", "brick", "grass", "gravel")
# corner displacement (share of the longer image side, uniform per coordinate) and rotation (degrees)
LEVELS = {"mild": (0.02, 0.0), "moderate": (0.05, 5.0), "strong": (0.10, 10.0)}
CONDITIONS = ("clean", "photometric", "blur", "noise", "all")
# (label, fb_threshold, min_ncc): the default first, then the alternatives compared on every pair
SETTINGS = (
    ("fb 0.5 (default)", 0.5, None),
    ("fb 1.0", 1.0, None),
    ("fb 0.5 + ncc 0.8", 0.5, 0.8),
    ("fb 0.5 + ncc 0.9", 0.5, 0.9),
)


def load_photo(name: str) -> np.ndarray:
    img = getattr(skimage.data, name)()
    if img.ndim == 3:
        img = skimage.color.rgb2gray(img)
    return np.asarray(img, dtype=np.float32) / (255.0 if img.dtype == np.uint8 else 1.0)


def random_homography(rng: np.random.Generator, w: int, h: int, level: str) -> np.ndarray:
    shift, rot = LEVELS[level]
    src = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], dtype=np.float32)
    dst = src + rng.uniform(-shift, shift, size=(4, 2)).astype(np.float32) * max(w, h)
    angle = np.deg2rad(rng.uniform(-rot, rot))
    c = np.array([(w - 1) / 2, (h - 1) / 2], dtype=np.float32)
    r = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]], dtype=np.float32)
    dst = (dst - c) @ r.T + c
    return cv2.getPerspectiveTransform(src, dst.astype(np.float32)).astype(np.float64)


def photometric(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    h, w = img.shape
    gamma = rng.uniform(0.6, 0.8) if rng.random() < 0.5 else rng.uniform(1.3, 1.6)
    gain = rng.uniform(0.7, 1.3)
    shade = np.linspace(rng.uniform(0.75, 0.9), rng.uniform(1.0, 1.15), w, dtype=np.float32)[None, :]
    return np.clip(gain * img**gamma * shade + rng.uniform(-0.05, 0.05), 0, 1).astype(np.float32)


def motion_blur(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    length = int(rng.integers(5, 10))
    kernel = np.zeros((length, length), np.float32)
    kernel[length // 2, :] = 1.0
    rot = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), float(rng.uniform(0, 180)), 1.0)
    line = np.asarray(cv2.warpAffine(kernel, rot, (length, length)), dtype=np.float32)
    return np.asarray(
        cv2.filter2D(img, -1, line / line.sum(), borderType=cv2.BORDER_REFLECT), dtype=np.float32
    )


def noise(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return np.clip(img + rng.normal(0, 0.03, img.shape), 0, 1).astype(np.float32)


DEGRADE: dict[str, tuple[Callable[[np.ndarray, np.random.Generator], np.ndarray], ...]] = {
    "clean": (),
    "photometric": (photometric,),
    "blur": (motion_blur,),
    "noise": (noise,),
    "all": (photometric, motion_blur, noise),
}


def apply_h(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    ph = np.c_[pts, np.ones(len(pts))] @ h.T
    return ph[:, :2] / ph[:, 2:]


def evaluate_pair(
    img0: np.ndarray,
    img1: np.ndarray,
    h: np.ndarray,
    settings: tuple[tuple[str, float, Optional[float]], ...],
) -> dict[str, dict[str, Any]]:
    kps, _ = detect_fast(img0, max_points=500, min_distance=10.0, threshold=20)
    pts = kps.numpy()
    truth = apply_h(h, pts)
    hh, ww = img1.shape
    in_view = (truth[:, 0] >= 0) & (truth[:, 0] <= ww - 1) & (truth[:, 1] >= 0) & (truth[:, 1] <= hh - 1)
    out: dict[str, dict[str, Any]] = {}
    for label, fb_th, ncc in settings:
        t0 = time.perf_counter()
        p1, valid, _ = bidirectional_lk(img0, img1, kps, fb_threshold=fb_th, min_ncc=ncc)
        ms = (time.perf_counter() - t0) * 1e3
        err = np.linalg.norm(p1.numpy() - truth, axis=1)
        kept = valid.numpy() & in_view
        out[label] = {
            "detected": int(in_view.sum()),
            "kept": int(kept.sum()),
            "errors": err[kept],
            "lk_ms": ms,
        }
    return out


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    detected = sum(r["detected"] for r in records)
    kept = sum(r["kept"] for r in records)
    errors = np.concatenate([r["errors"] for r in records]) if records else np.zeros(0)
    return {
        "pairs": len(records),
        "detected_per_pair": detected / max(len(records), 1),
        "kept_per_pair": kept / max(len(records), 1),
        "rejected": 1.0 - kept / max(detected, 1),
        "median_error_px": float(np.median(errors)) if errors.size else float("nan"),
        "within_1px": float(np.mean(errors <= 1.0)) if errors.size else float("nan"),
        "over_3px": float(np.mean(errors > 3.0)) if errors.size else float("nan"),
        "lk_ms_per_pair": float(np.mean([r["lk_ms"] for r in records])) if records else float("nan"),
    }


def run(seeds: int, photos: tuple[str, ...]) -> dict[str, Any]:
    results: dict[str, dict[str, dict[str, list[dict[str, Any]]]]] = {
        s[0]: {lv: {c: [] for c in CONDITIONS} for lv in LEVELS} for s in SETTINGS
    }
    for p_idx, name in enumerate(photos):
        img = load_photo(name)
        hh, ww = img.shape
        for lv_idx, level in enumerate(LEVELS):
            for seed in range(seeds):
                rng = np.random.default_rng([p_idx, lv_idx, seed])
                h = random_homography(rng, ww, hh, level)
                warped = cv2.warpPerspective(
                    img, h, (ww, hh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
                )
                for c_idx, cond in enumerate(CONDITIONS):
                    crng = np.random.default_rng([p_idx, lv_idx, seed, c_idx, 7])
                    img0, img1 = img, warped
                    for fn in DEGRADE[cond]:  # the second image is degraded, as a later low-quality frame
                        img1 = fn(img1, crng)
                    for label, rec in evaluate_pair(img0, img1, h, SETTINGS).items():
                        results[label][level][cond].append(rec)
    summary: dict[str, Any] = {}
    for label, by_level in results.items():
        summary[label] = {
            lv: {c: summarize(recs) for c, recs in by_cond.items()} for lv, by_cond in by_level.items()
        }
        summary[label]["all"] = summarize(
            [r for by_cond in by_level.values() for recs in by_cond.values() for r in recs]
        )
    return summary


def markdown(summary: dict[str, Any]) -> str:
    lines = []
    default = SETTINGS[0][0]
    lines.append(f"Setting: {default}, FAST top 500 (NMS, 10 px apart), LK winSize 21, 3 levels.\n")
    lines.append("| motion | condition | pairs | rejected | kept/pair | median err px | <= 1 px | > 3 px |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for level in LEVELS:
        for cond, s in summary[default][level].items():
            lines.append(
                f"| {level} | {cond} | {s['pairs']} | {s['rejected']:.1%} | {s['kept_per_pair']:.0f} | "
                f"{s['median_error_px']:.3f} | {s['within_1px']:.1%} | {s['over_3px']:.2%} |"
            )
    lines.append("\nAll pairs (every motion and condition) per setting:\n")
    lines.append("| setting | rejected | kept/pair | median err px | <= 1 px | > 3 px |")
    lines.append("|---|---|---|---|---|---|")
    for label, by_level in summary.items():
        allrec = by_level["all"]
        lines.append(
            f"| {label} | {allrec['rejected']:.1%} | {allrec['kept_per_pair']:.0f} | "
            f"{allrec['median_error_px']:.3f} | {allrec['within_1px']:.1%} | {allrec['over_3px']:.2%} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="benchmarks/results/pseudo_gt_quality.json", help="JSON output path")
    parser.add_argument("--seeds", type=int, default=3, help="homographies per photo and motion level")
    parser.add_argument("--photos", nargs="+", default=list(PHOTOS), help="scikit-image photo names")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    t0 = time.perf_counter()
    summary = run(args.seeds, tuple(args.photos))
    print(markdown(summary))
    payload = {
        "command": "python benchmarks/pseudo_gt_quality.py "
        + " ".join(f"--{k} {' '.join(v) if isinstance(v, list) else v}" for k, v in vars(args).items()),
        "photos": list(args.photos),
        "seeds": args.seeds,
        "levels": {k: {"corner_shift": v[0], "rotation_deg": v[1]} for k, v in LEVELS.items()},
        "settings": [{"label": s[0], "fb_threshold": s[1], "min_ncc": s[2]} for s in SETTINGS],
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "opencv": cv2.__version__,
            "torch": torch.__version__,
        },
        "seconds": time.perf_counter() - t0,
        "results": summary,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(payload, f, indent=2)
    os.replace(tmp, out)
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
