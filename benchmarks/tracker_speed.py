"""Speed of SELCTracker against OpenCV bidirectional Lucas-Kanade, 480p to 2K, on the same frames and points.

For each resolution a sequence is made from one mosaic of scikit-image photos (resized to the resolution,
then moved by a smooth camera-like similarity transform). Per frame, in this order:

1. OpenCV bidirectional LK (``winSize=(21,21)``, ``maxLevel=2``: 3 pyramid levels, 30 iterations / 0.01 px,
   forward + backward call, forward-backward check at 0.5 px) on the tracker's live points of the previous
   frame, that is on exactly the points SELC tracks in this frame;
2. ``SELCTracker.update`` (the whole front-end step: conversion of the uint8 frame, patches, descriptor,
   matching, mutual and anchor checks, FAST re-detection to keep ``--points`` tracks).

Both get uint8 grayscale numpy frames. The first frame (detection only) is not timed. Each sequence is
played ``--repeats`` times (the tracker reset in between, so every pass does exactly the same work); the
time of a frame is the best of its passes (as :mod:`timeit` does, this removes the time that other
processes of a shared machine took), and the tables report the median over the frames. Times are
wall-clock (``time.perf_counter``), with the process CPU time (``time.process_time``, all threads)
beside them; the descriptor's share is timed by a wrapper around its forward. The tracker keeps its
defaults except the FAST spacing and threshold (``min_distance`` = 1/48 of the short side,
``fast_threshold`` = 10), chosen so that the mosaic yields the requested number of corners at every
resolution. FLOPs per frame are counted on one frame with
:class:`torch.utils.flop_counter.FlopCounterMode` (convolutions and matrix products; sampling and
element-wise operations are not counted), and compared with the GFLOP/s of a 2048 x 2048 float32 matmul
measured in the same run.

Run::

    python benchmarks/tracker_speed.py                      # 2 threads, 30 frames, 4 resolutions
    python benchmarks/tracker_speed.py --compile            # also the torch.compile'd descriptor
    python benchmarks/tracker_speed.py --patch-sizes 32,16  # also 16 px patches (a quarter of the work)
    python benchmarks/tracker_speed.py --weights my_selc.pt # a trained descriptor

Without ``--weights`` the shipped weights are used when they exist, otherwise a randomly initialised
:class:`~kornia_selc.SELCDescriptor` (same architecture and cost per patch; it loses more tracks, so the
tracker re-detects and runs the coarse level more often than with trained weights: the table reports the
patches described per frame, so costs can be compared per patch).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np
import torch
import torch._dynamo
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from kornia_selc import SELCDescriptor, WeightsError, default_weights_path
from kornia_selc.tracker import SELCTracker

RESOLUTIONS = {"480p": (480, 640), "720p": (720, 1280), "1080p": (1080, 1920), "2K": (1440, 2560)}
MOSAIC_PHOTOS = (
    "astronaut",
    "coffee",
    "chelsea",
    "rocket",
    "brick",
    "gravel",
    "camera",
    "grass",
    "immunohistochemistry",
    "coins",
    "moon",
    "hubble_deep_field",
    "retina",
    "page",
    "text",
)


class TimedDescriptor(nn.Module):
    """Wraps a descriptor and accumulates the wall-clock time spent in its forward."""

    def __init__(self, inner: nn.Module) -> None:
        super().__init__()
        self.inner = inner
        self.in_channels = int(getattr(inner, "in_channels", 1))
        self.seconds = 0.0

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        t0 = time.perf_counter()
        out = self.inner(patches)
        self.seconds += time.perf_counter() - t0
        return out


def mosaic(height: int = 1536, width: int = 2560, tile: int = 512) -> np.ndarray:
    """Gray uint8 mosaic of scikit-image photos, ``tile`` x ``tile`` each."""
    from skimage import data

    canvas = np.zeros((height, width), np.uint8)
    names = list(MOSAIC_PHOTOS)
    i = 0
    for y in range(0, height, tile):
        for x in range(0, width, tile):
            img = getattr(data, names[i % len(names)])()
            i += 1
            if img.ndim == 3:
                img = cv2.cvtColor(img[..., :3], cv2.COLOR_RGB2GRAY)
            if img.dtype != np.uint8:
                img = (
                    (np.clip(img, 0, 1) * 255).astype(np.uint8)
                    if img.dtype.kind == "f"
                    else img.astype(np.uint8)
                )
            img = cv2.resize(img, (tile, tile), interpolation=cv2.INTER_AREA)
            h, w = min(tile, height - y), min(tile, width - x)
            canvas[y : y + h, x : x + w] = img[:h, :w]
    return canvas


def make_sequence(source: np.ndarray, height: int, width: int, frames: int) -> list[np.ndarray]:
    """A smooth camera-like motion over ``source`` resized to cover the frame with a margin.

    Per frame about 0.8% of the width in translation (5 px at 480p, 15 px at 1080p), 0.1 degree of rotation
    and 0.1% of zoom, with a slow wobble.
    """
    big = cv2.resize(source, (int(width * 1.3), int(height * 1.3)), interpolation=cv2.INTER_AREA)
    cx, cy = big.shape[1] / 2.0, big.shape[0] / 2.0
    out = []
    for t in range(frames):
        shift_x = (t - frames / 2) * 0.008 * width + 0.002 * width * np.sin(t / 3.0)
        shift_y = 0.004 * height * t * np.cos(t / 8.0) - 0.05 * height
        m = cv2.getRotationMatrix2D((cx, cy), 0.1 * t, 1.0 + 0.001 * t)
        m[:, 2] += (width / 2.0 - cx - shift_x, height / 2.0 - cy - shift_y)
        out.append(
            cv2.warpAffine(big, m, (width, height), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        )
    return out


def lk_bidirectional(prev: np.ndarray, nxt: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """OpenCV forward + backward LK with the forward-backward check; returns the kept mask."""
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev, nxt, pts, None, winSize=(21, 21), maxLevel=2, criteria=crit)
    p0, st0, _ = cv2.calcOpticalFlowPyrLK(nxt, prev, p1, None, winSize=(21, 21), maxLevel=2, criteria=crit)
    fb = np.linalg.norm((p0 - pts).reshape(-1, 2), axis=1)
    return (st1.ravel() == 1) & (st0.ravel() == 1) & (fb < 0.5)


def matmul_gflops(size: int = 2048, repeats: int = 5) -> float:
    a, b = torch.rand(size, size), torch.rand(size, size)
    a @ b
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2.0 * size**3 / best / 1e9


def load_descriptor(weights: Optional[str]) -> tuple[nn.Module, str]:
    if weights is not None:
        return SELCDescriptor.from_file(weights), f"weights {weights}"
    try:
        return SELCDescriptor.from_pretrained(), f"shipped weights {default_weights_path()}"
    except WeightsError:
        return SELCDescriptor().eval(), "random-init SELCDescriptor (no shipped weights yet)"


def compile_descriptor(descriptor: nn.Module, points: int, patch_size: int) -> tuple[nn.Module, float]:
    """``torch.compile`` (dynamic shapes) of the channels-last descriptor, warmed up, and the seconds."""
    compiled = torch.compile(descriptor.to(memory_format=torch.channels_last), dynamic=True)
    t0 = time.perf_counter()
    with torch.inference_mode():
        for m in (points, 37):
            compiled(torch.rand(m, int(getattr(descriptor, "in_channels", 1)), patch_size, patch_size))
    return compiled, time.perf_counter() - t0


def run_resolution(
    name: str,
    frames: list[np.ndarray],
    descriptor: nn.Module,
    points: int,
    coarse: str,
    patch_size: int,
    repeats: int,
    count_flops: bool = True,
) -> dict[str, Any]:
    h, w = frames[0].shape[:2]
    timed = TimedDescriptor(descriptor)
    # a spacing and FAST threshold that give the requested number of corners on the mosaic at every size
    min_distance = max(6.0, round(min(h, w) / 48.0))
    tracker = SELCTracker(
        timed,
        max_points=points,
        coarse=coarse,
        patch_size=patch_size,
        min_distance=min_distance,
        fast_threshold=10,
    )
    n = len(frames) - 1
    selc_runs, selc_cpu_runs, desc_runs, lk_runs, lk_cpu_runs = [], [], [], [], []
    lk_points: list[int] = []
    stats: dict[str, list[int]] = {"tracked": [], "new": [], "lost": [], "coarse": [], "described": []}
    for rep in range(repeats):  # the same frames each time: the same work, so the best of the repeats
        tracker.reset()  # filters out the time other processes took from this one
        tracker.update(frames[0])
        selc_ms, selc_cpu, desc_ms, lk_ms, lk_cpu = [], [], [], [], []
        for t in range(1, len(frames)):
            pts = tracker.positions.numpy().astype(np.float32).reshape(-1, 1, 2)
            c0, t0 = time.process_time(), time.perf_counter()
            lk_bidirectional(frames[t - 1], frames[t], pts)
            lk_ms.append((time.perf_counter() - t0) * 1000)
            lk_cpu.append((time.process_time() - c0) * 1000)
            timed.seconds = 0.0
            c0, t0 = time.process_time(), time.perf_counter()
            tracker.update(frames[t])
            selc_ms.append((time.perf_counter() - t0) * 1000)
            selc_cpu.append((time.process_time() - c0) * 1000)
            desc_ms.append(timed.seconds * 1000)
            if rep == 0:
                lk_points.append(int(pts.shape[0]))
                for key in stats:
                    stats[key].append(int(tracker.stats[key]))
        selc_runs.append(selc_ms)
        selc_cpu_runs.append(selc_cpu)
        desc_runs.append(desc_ms)
        lk_runs.append(lk_ms)
        lk_cpu_runs.append(lk_cpu)

    def best(runs: list[list[float]]) -> list[float]:
        return [min(r[t] for r in runs) for t in range(n)]

    selc_ms, selc_cpu, desc_ms = best(selc_runs), best(selc_cpu_runs), best(desc_runs)
    lk_ms, lk_cpu = best(lk_runs), best(lk_cpu_runs)
    # FLOPs of one more frame (the sequence played backwards one step: the same kind of motion). A compiled
    # descriptor is not run under the counter (its dispatch mode and module hooks would make torch.compile
    # recompile, then fall back to eager): the caller copies the count of the eager run, the same arithmetic.
    flops = float("nan")
    if count_flops:
        counter = FlopCounterMode(display=False)
        with counter:
            tracker.update(frames[-2])
        flops = float(counter.get_total_flops())
    med = statistics.median
    row: dict[str, Any] = {
        "resolution": name,
        "size": [int(h), int(w)],
        "patch_size": patch_size,
        "window_size": tracker._window,
        "min_distance": min_distance,
        "selc_ms": med(selc_ms),
        "selc_ms_mean": statistics.fmean(selc_ms),
        "selc_cpu_ms": med(selc_cpu),
        "descriptor_ms": med(desc_ms),
        "lk_ms": med(lk_ms),
        "lk_ms_mean": statistics.fmean(lk_ms),
        "lk_cpu_ms": med(lk_cpu),
        "lk_points_per_frame": statistics.fmean(lk_points),
        "ratio_selc_over_lk": med(selc_ms) / med(lk_ms),
        "gflop_per_frame": flops / 1e9,
        "gflops_achieved": flops / 1e9 / (med(selc_ms) / 1000.0),
        "selc_ms_per_frame_best": selc_ms,
        "lk_ms_per_frame_best": lk_ms,
        "selc_ms_median_of_first_run": med(selc_runs[0]),
        "lk_ms_median_of_first_run": med(lk_runs[0]),
    }
    for key, values in stats.items():
        row[f"{key}_per_frame"] = statistics.fmean(values)
    return row


def profile_frames(frames: list[np.ndarray], descriptor: nn.Module, points: int, coarse: str) -> list[dict]:
    """Top operators (self CPU time per frame) of a few tracker updates, with torch.profiler."""
    h, w = frames[0].shape[:2]
    tracker = SELCTracker(
        descriptor,
        max_points=points,
        coarse=coarse,
        min_distance=max(6.0, round(min(h, w) / 48.0)),
        fast_threshold=10,
    )
    tracker.update(frames[0])
    tracker.update(frames[1])
    steps = frames[2:6]
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        for frame in steps:
            tracker.update(frame)
    events = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in events) or 1.0
    return [
        {
            "op": e.key,
            "self_cpu_ms_per_frame": e.self_cpu_time_total / 1000.0 / len(steps),
            "share": e.self_cpu_time_total / total,
        }
        for e in events[:15]
    ]


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30, help="frames per resolution (first one untimed)")
    parser.add_argument("--points", type=int, default=500, help="tracked points")
    parser.add_argument("--repeats", type=int, default=3, help="passes over each sequence (best per frame)")
    parser.add_argument("--threads", type=int, default=2, help="torch and OpenCV threads")
    parser.add_argument(
        "--resolutions", default=",".join(RESOLUTIONS), help="comma list of " + ",".join(RESOLUTIONS)
    )
    parser.add_argument(
        "--coarse", default="auto", choices=("auto", "always"), help="SELCTracker coarse mode"
    )
    parser.add_argument("--patch-sizes", default="32", help="comma list of patch sizes (default 32)")
    parser.add_argument("--compile", action="store_true", help="also time the torch.compile'd descriptor")
    parser.add_argument("--weights", default=None, help="descriptor weights file (default: shipped / random)")
    parser.add_argument("--profile", action="store_true", help="profile the 1080p frames (torch.profiler)")
    parser.add_argument("--out", default="benchmarks/results/tracker_speed.json", help="JSON output path")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    torch.manual_seed(0)
    descriptor, descriptor_note = load_descriptor(args.weights)
    load_before = os.getloadavg()[0]
    gflops_mm = matmul_gflops()
    source = mosaic()
    names = [r.strip() for r in args.resolutions.split(",") if r.strip()]
    for name in names:
        if name not in RESOLUTIONS:
            parser.error(f"unknown resolution {name!r}; choose from {', '.join(RESOLUTIONS)}")
    patch_sizes = [int(p) for p in args.patch_sizes.split(",") if p.strip()]
    variants = [(p, False) for p in patch_sizes] + ([(p, True) for p in patch_sizes] if args.compile else [])
    sequences = {name: make_sequence(source, *RESOLUTIONS[name], args.frames) for name in names}
    compile_seconds: dict[str, float] = {}
    rows = []
    for patch_size, compiled in variants:
        net = descriptor
        if compiled:
            # one compilation per patch size, from a clean cache: a graph compiled for several patch sizes
            # turns the spatial size into a symbol and is slower
            torch._dynamo.reset()
            net, seconds = compile_descriptor(descriptor, args.points, patch_size)
            compile_seconds[f"P{patch_size}"] = seconds
        for name in names:
            frames = sequences[name]
            count = not compiled
            row = run_resolution(
                name, frames, net, args.points, args.coarse, patch_size, args.repeats, count_flops=count
            )
            row["compiled"] = compiled
            if compiled:  # same network, same arithmetic: the eager run's count (see run_resolution)
                eager = [r for r in rows if r["resolution"] == name and r["patch_size"] == patch_size]
                if eager:
                    row["gflop_per_frame"] = eager[0]["gflop_per_frame"]
                    row["gflops_achieved"] = row["gflop_per_frame"] / (row["selc_ms"] / 1000.0)
            rows.append(row)
            print(
                f"# {name} P={patch_size} compile={compiled}: SELC {row['selc_ms']:.1f} ms, "
                f"LK {row['lk_ms']:.1f} ms",
                file=sys.stderr,
            )
    order = {name: i for i, name in enumerate(names)}
    rows.sort(key=lambda r: (order[r["resolution"]], r["compiled"], -r["patch_size"]))
    print(
        f"\nSELCTracker vs OpenCV bidirectional LK, {args.points} points, {args.threads} threads, "
        f"{args.frames - 1} timed frames (median over frames of the best of {args.repeats} passes), "
        f"coarse={args.coarse}; descriptor: {descriptor_note}"
    )
    print(
        f"2048x2048 float32 matmul: {gflops_mm:.1f} GFLOP/s; 1-min load average {load_before:.1f} at start, "
        f"{os.getloadavg()[0]:.1f} at the end ({os.cpu_count()} CPUs)\n"
    )
    print(
        "| resolution | P | descriptor | SELC ms | of which descriptor | SELC CPU ms | LK ms | LK CPU ms "
        "| SELC / LK | GFLOP / frame | GFLOP/s | patches / frame | coarse / frame | new / frame "
        "| tracked / frame |"
    )
    print("|---" * 15 + "|")
    for r in rows:
        print(
            f"| {r['resolution']} | {r['patch_size']} | {'compiled' if r['compiled'] else 'eager'} | "
            f"{r['selc_ms']:.1f} | {r['descriptor_ms']:.1f} | {r['selc_cpu_ms']:.1f} | {r['lk_ms']:.1f} | "
            f"{r['lk_cpu_ms']:.1f} | {r['ratio_selc_over_lk']:.2f} | {r['gflop_per_frame']:.3f} | "
            f"{r['gflops_achieved']:.1f} | {r['described_per_frame']:.0f} | {r['coarse_per_frame']:.0f} | "
            f"{r['new_per_frame']:.0f} | {r['tracked_per_frame']:.0f} |"
        )
    summary: dict[str, Any] = {}
    for patch_size, compiled in variants:
        sub = {
            r["resolution"]: r for r in rows if r["compiled"] == compiled and r["patch_size"] == patch_size
        }
        key = f"P{patch_size}_{'compiled' if compiled else 'eager'}"
        if "1080p" in sub:
            summary[f"{key}_selc_over_lk_1080p"] = sub["1080p"]["ratio_selc_over_lk"]
        if "2K" in sub and "480p" in sub:
            summary[f"{key}_2k_over_480p"] = sub["2K"]["selc_ms"] / sub["480p"]["selc_ms"]
    print()
    for key, value in summary.items():
        print(f"{key}: {value:.2f}")
    profile = None
    if args.profile:
        frames = make_sequence(source, *RESOLUTIONS["1080p"], 6)
        profile = profile_frames(frames, descriptor, args.points, args.coarse)
        print("\n1080p, eager, P=32: operators by self CPU time per frame")
        for item in profile:
            print(f"  {item['op']:32s} {item['self_cpu_ms_per_frame']:8.1f} ms  {100 * item['share']:5.1f} %")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "config": vars(args),
        "load_average_1_5_15_at_end": list(os.getloadavg()),
        "load_average_1min_at_start": load_before,
        "descriptor": descriptor_note,
        "matmul_gflops": gflops_mm,
        "compile_seconds": compile_seconds,
        "summary": summary,
        "profile_1080p": profile,
        "rows": rows,
        "torch": torch.__version__,
        "opencv": cv2.__version__,
        "machine": platform.platform(),
        "cpu_count": os.cpu_count(),
    }
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    os.replace(tmp, out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
