"""Speed of SELCTracker and calc_optical_flow against OpenCV Lucas-Kanade, 480p to 2K, same frames, same points.

For each resolution a sequence is made from one mosaic of scikit-image photos (resized to the resolution,
then moved by a smooth camera-like similarity transform). Per frame, in this order:

1. OpenCV bidirectional LK (``winSize=(21,21)``, ``maxLevel=2``: 3 pyramid levels, 30 iterations / 0.01 px,
   forward + backward call, forward-backward check at 0.5 px) on the tracker's live points of the previous
   frame, that is on exactly the points SELC tracks in this frame ("LK flow");
2. the same LK step plus FAST re-detection to keep ``--points`` tracks, with the tracker's own re-detection
   code (:class:`kornia_selc.tracker.Redetector`): an LK front end doing the work ``SELCTracker.update`` does
   ("LK front end");
3. ``SELCTracker.update`` (the whole front-end step: the uint8 frame, patches, descriptor, matching, mutual
   and anchor checks, acceptance, FAST re-detection), for every config preset and backend asked for.

All get uint8 grayscale numpy frames. The first frame (detection only) is not timed. Each sequence is played
``--repeats`` times (the tracker reset in between, so every pass does the same work); the time of a frame is
the best of its passes (as :mod:`timeit` does: this removes the time other processes of a shared machine
took), and the tables report the median over frames. FLOPs per frame are counted on one eager frame with
:class:`torch.utils.flop_counter.FlopCounterMode` (convolutions and matrix products, including the
norm map's resampling products; sampling and element-wise operations are not counted) and compared with the
GFLOP/s of a 2048 x 2048 float32 matmul measured in the same run. The warm-up of a backend is the time of the
first two updates of a fresh tracker (``compile`` generates code there, ``onnxruntime`` exports and loads
the model) minus the same for eager. ``calc_optical_flow`` is timed on one pair per resolution against
``cv2.calcOpticalFlowPyrLK`` forward + backward on the same points, both with the LK parameters above
(``winSize=(21,21)``, ``maxLevel=2``; ``calc_optical_flow`` builds SELC levels that reach as far).

Run::

    python benchmarks/tracker_speed.py                                # eager, default + fast presets
    python benchmarks/tracker_speed.py --backends eager,compile,onnxruntime --profile
    python benchmarks/tracker_speed.py --weights my_selc.pt          # a trained descriptor
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import cv2
import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from kornia_selc import SELCDescriptor, calc_optical_flow
from kornia_selc.backends import BACKENDS, make_backend
from kornia_selc.eval.efficiency import TimedDescriptor
from kornia_selc.tracker import Redetector, SELCTracker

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
                img = (np.clip(img, 0, 1) * 255).astype(np.uint8) if img.dtype.kind == "f" else img.astype(np.uint8)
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
        out.append(cv2.warpAffine(big, m, (width, height), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT))
    return out


#: The LK parameters of every comparison here (21x21 window, 3 pyramid levels), given to calc_optical_flow too.
LK_PARAMS = {"winSize": (21, 21), "maxLevel": 2}


def lk_bidirectional(prev: np.ndarray, nxt: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """OpenCV forward + backward LK with the forward-backward check; returns the kept mask."""
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev, nxt, pts, None, criteria=crit, **LK_PARAMS)
    p0, st0, _ = cv2.calcOpticalFlowPyrLK(nxt, prev, p1, None, criteria=crit, **LK_PARAMS)
    fb = np.linalg.norm((p0 - pts).reshape(-1, 2), axis=1)
    return (st1.ravel() == 1) & (st0.ravel() == 1) & (fb < 0.5)


def fastest_per_frame(passes: Sequence[Sequence[float]]) -> list[float]:
    """Each frame's least time over passes that did the same work (``passes[p][t]``): what other processes of
    the shared machine took in a pass is left out."""
    return [min(times) for times in zip(*passes)]


def matmul_gflops(size: int = 2048, repeats: int = 5) -> float:
    a, b = torch.rand(size, size), torch.rand(size, size)
    a @ b
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2.0 * size**3 / best / 1e9


def run_resolution(
    name: str,
    frames: list[np.ndarray],
    descriptor: torch.nn.Module,
    points: int,
    preset: str,
    backend: str,
    repeats: int,
    count_flops: bool,
) -> dict[str, Any]:
    h, w = frames[0].shape[:2]
    # a spacing and FAST threshold that give the requested number of corners on the mosaic at every size
    min_distance = max(6.0, round(min(h, w) / 48.0))
    timed = TimedDescriptor(make_backend(descriptor, backend))
    tracker = SELCTracker(timed, preset, max_points=points, min_distance=min_distance, fast_threshold=10)
    redetector = Redetector(10, tracker.config.border, min_distance)
    runs: dict[str, list[list[float]]] = {"selc": [], "desc": [], "lk": [], "lk_front": []}
    stats: dict[str, list[int]] = {"tracked": [], "new": [], "lost": [], "coarse": [], "described": []}
    for rep in range(repeats):  # the same frames each time: the same work, so the best of the repeats
        tracker.reset()
        tracker.update(frames[0])
        lk_pts = tracker.positions.numpy().astype(np.float32).reshape(-1, 1, 2)
        times: dict[str, list[float]] = {k: [] for k in runs}
        for t in range(1, len(frames)):
            pts = tracker.positions.numpy().astype(np.float32).reshape(-1, 1, 2)
            t0 = time.perf_counter()
            lk_bidirectional(frames[t - 1], frames[t], pts)
            times["lk"].append((time.perf_counter() - t0) * 1000)
            t0 = time.perf_counter()  # LK front end: its own tracks, refilled to `points`
            kept = lk_bidirectional(frames[t - 1], frames[t], lk_pts)
            lk_pts = lk_pts[kept]
            fresh = redetector(_frame(frames[t]), torch.from_numpy(lk_pts.reshape(-1, 2)), points - len(lk_pts))
            lk_pts = np.concatenate([lk_pts, fresh.numpy().reshape(-1, 1, 2)]).astype(np.float32)
            times["lk_front"].append((time.perf_counter() - t0) * 1000)
            timed.seconds = 0.0
            t0 = time.perf_counter()
            tracker.update(frames[t])
            times["selc"].append((time.perf_counter() - t0) * 1000)
            times["desc"].append(timed.seconds * 1000)
            if rep == 0:
                for key in stats:
                    stats[key].append(int(tracker.stats[key]))
        for key in runs:
            runs[key].append(times[key])
    best = {key: fastest_per_frame(value) for key, value in runs.items()}
    flops = float("nan")
    if count_flops:  # one more frame (the sequence played backwards one step: the same kind of motion)
        with FlopCounterMode(display=False) as counter:
            tracker.update(frames[-2])
        flops = float(counter.get_total_flops())
    med = statistics.median
    row: dict[str, Any] = {
        "resolution": name,
        "size": [int(h), int(w)],
        "preset": preset,
        "backend": backend,
        "patch_size": tracker.config.patch_size,
        "levels": [[lv.patch_size, lv.scale] for lv in tracker.pyramid.levels],  # type: ignore[union-attr]
        "selc_ms": med(best["selc"]),
        "descriptor_ms": med(best["desc"]),
        "lk_ms": med(best["lk"]),
        "lk_front_end_ms": med(best["lk_front"]),
        "ratio_selc_over_lk": med(best["selc"]) / med(best["lk"]),
        "ratio_selc_over_lk_front_end": med(best["selc"]) / med(best["lk_front"]),
        "gflop_per_frame": flops / 1e9,
        "selc_ms_per_frame_best": best["selc"],
        "lk_ms_per_frame_best": best["lk"],
        "state_bytes": _state_bytes(tracker),
    }
    for key, values in stats.items():
        row[f"{key}_per_frame"] = statistics.fmean(values)
    return row


def _frame(image: np.ndarray):  # type: ignore[no-untyped-def]
    from kornia_selc.frames import Frame

    return Frame.from_input(image, 1, None, torch.float32)


def _state_bytes(tracker: SELCTracker) -> int:
    """Bytes the tracker keeps between frames (the track table, its descriptor maps included)."""
    table = tracker._table  # noqa: SLF001 - a measurement of the tracker's own state
    tensors = [table.ids, table.positions, table.velocity, table.age, table.centres]
    if table.anchor is not None:
        tensors.append(table.anchor)
    if table.maps is not None:
        tensors += list(getattr(table.maps, "levels", [])) or [table.maps.dense()]
    return int(sum(t.numel() * t.element_size() for t in tensors))


def warmup_seconds(frames: list[np.ndarray], descriptor: torch.nn.Module, points: int, backend: str) -> float:
    """Time of the first two updates of a fresh tracker on ``backend`` (compilation / export included)."""
    tracker = SELCTracker(descriptor, max_points=points, backend=backend, fast_threshold=10)
    t0 = time.perf_counter()
    tracker.update(frames[0])
    tracker.update(frames[1])
    return time.perf_counter() - t0


def drop_in_pair(
    frames: list[np.ndarray], descriptor: torch.nn.Module, points: int, repeats: int, backend: str
) -> dict:
    """``calc_optical_flow`` (plain and ``lk_pass=True``) vs OpenCV LK forward + backward and vs one
    ``cv2.calcOpticalFlowPyrLK`` call, on one pair, the same points and ``LK_PARAMS``."""
    h, w = frames[0].shape[:2]
    redetector = Redetector(10, 4, max(6.0, round(min(h, w) / 48.0)))
    pts = redetector(_frame(frames[0]), None, points).numpy().astype(np.float32).reshape(-1, 1, 2)
    ours, hybrid, lk, single = [], [], [], []
    calc_optical_flow(frames[0], frames[1], pts, None, **LK_PARAMS, descriptor=descriptor, backend=backend)  # prepare
    for _ in range(repeats):
        t0 = time.perf_counter()
        lk_bidirectional(frames[0], frames[1], pts)
        lk.append((time.perf_counter() - t0) * 1000)
        t0 = time.perf_counter()
        cv2.calcOpticalFlowPyrLK(frames[0], frames[1], pts, None, **LK_PARAMS)
        single.append((time.perf_counter() - t0) * 1000)
        t0 = time.perf_counter()
        calc_optical_flow(frames[0], frames[1], pts, None, **LK_PARAMS, descriptor=descriptor, backend=backend)
        ours.append((time.perf_counter() - t0) * 1000)
        t0 = time.perf_counter()
        _, status, _ = calc_optical_flow(
            frames[0], frames[1], pts, None, **LK_PARAMS, descriptor=descriptor, backend=backend, lk_pass=True
        )
        hybrid.append((time.perf_counter() - t0) * 1000)
    return {
        "points": int(pts.shape[0]),
        "drop_in_ms": min(ours),
        "lk_ms": min(lk),
        "ratio": min(ours) / min(lk),
        "lk_single_ms": min(single),
        "ratio_single": min(ours) / min(single),
        "drop_in_lk_pass_ms": min(hybrid),
        "ratio_lk_pass_single": min(hybrid) / min(single),
        "lk_pass_status_1": int(status.sum()),
    }


def profile_frames(frames: list[np.ndarray], descriptor: torch.nn.Module, points: int, preset: str) -> list[dict]:
    """Top operators (self CPU time per frame) of a few tracker updates, with torch.profiler."""
    h, w = frames[0].shape[:2]
    tracker = SELCTracker(
        descriptor, preset, max_points=points, min_distance=max(6.0, round(min(h, w) / 48.0)), fast_threshold=10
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


def rst_table(payload: dict[str, Any]) -> str:
    """The docs' tables of a run: every row, then the drop-in against LK, as RST list-tables."""
    cfg = payload["config"]
    head = (
        f"{cfg['points']} points, {cfg['threads']} thread(s), {payload['descriptor']}; 2048x2048 float32 matmul "
        f"{payload['matmul_gflops']:.1f} GFLOP/s in the same run; times in ms per frame.\n\n"
    )
    columns = [
        "resolution", "preset", "backend", "SELC", "of which descriptor", "LK flow", "LK front end",
        "SELC / LK flow", "SELC / LK front end", "GFLOP / frame", "GFLOP/s",
    ]  # fmt: skip
    lines = [".. list-table::", "   :header-rows: 1", ""]
    cells = [columns] + [
        [
            r["resolution"],
            r["preset"],
            r["backend"],
            f"{r['selc_ms']:.1f}",
            f"{r['descriptor_ms']:.1f}",
            f"{r['lk_ms']:.1f}",
            f"{r['lk_front_end_ms']:.1f}",
            f"{r['ratio_selc_over_lk']:.2f}",
            f"{r['ratio_selc_over_lk_front_end']:.2f}",
            f"{r['gflop_per_frame']:.3f}",
            f"{r['gflops_achieved']:.1f}",
        ]  # fmt: skip
        for r in payload["rows"]
    ]
    for row in cells:
        lines += [f"   * - {row[0]}"] + [f"     - {c}" for c in row[1:]]
    lines += [
        "",
        "``calc_optical_flow`` on one pair against ``cv2.calcOpticalFlowPyrLK`` with the same arguments (one call, "
        "and forward + backward); ``lk_pass``: ``calc_optical_flow(..., lk_pass=True)``:",
        "",
    ]
    lines += [".. list-table::", "   :header-rows: 1", ""]
    drop = [
        ["resolution", "calc_optical_flow ms", "lk_pass ms", "LK ms", "LK fwd + bwd ms", "ratio / LK", "lk_pass / LK"]
    ] + [
        [
            name,
            f"{d['drop_in_ms']:.1f}",
            f"{d.get('drop_in_lk_pass_ms', float('nan')):.1f}",
            f"{d.get('lk_single_ms', float('nan')):.1f}",
            f"{d['lk_ms']:.1f}",
            f"{d.get('ratio_single', float('nan')):.2f}",
            f"{d.get('ratio_lk_pass_single', float('nan')):.2f}",
        ]
        for name, d in payload["drop_in"].items()
    ]
    for row in drop:
        lines += [f"   * - {row[0]}"] + [f"     - {c}" for c in row[1:]]
    return head + "\n".join(lines) + "\n"


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30, help="frames per resolution (first one untimed)")
    parser.add_argument("--points", type=int, default=500, help="tracked points")
    parser.add_argument("--repeats", type=int, default=3, help="passes over each sequence (best per frame)")
    parser.add_argument("--threads", type=int, default=2, help="torch and OpenCV threads")
    parser.add_argument("--resolutions", default=",".join(RESOLUTIONS), help="comma list of " + ",".join(RESOLUTIONS))
    parser.add_argument("--presets", default="default,fast", help="comma list of TrackerConfig presets")
    parser.add_argument("--backends", default="eager", help="comma list of " + ",".join(BACKENDS[1:]))
    parser.add_argument("--weights", default=None, help="descriptor weights file (default: the shipped weights)")
    parser.add_argument("--profile", action="store_true", help="profile the 1080p frames (torch.profiler)")
    parser.add_argument("--out", default="benchmarks/results/tracker_speed.json", help="JSON output path")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    torch.manual_seed(0)
    if args.weights is not None:
        descriptor, note = SELCDescriptor.from_file(args.weights), f"weights {args.weights}"
    else:
        descriptor, note = SELCDescriptor.from_pretrained(), "shipped weights"
    load_before = os.getloadavg()[0]
    gflops_mm = matmul_gflops()
    source = mosaic()
    names = [r.strip() for r in args.resolutions.split(",") if r.strip()]
    presets = [p.strip() for p in args.presets.split(",") if p.strip()]
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    for name in names:
        if name not in RESOLUTIONS:
            parser.error(f"unknown resolution {name!r}; choose from {', '.join(RESOLUTIONS)}")
    sequences = {name: make_sequence(source, *RESOLUTIONS[name], args.frames) for name in names}
    warmup: dict[str, float] = {}
    first = sequences[names[0]]
    for backend in backends:
        warmup[backend] = warmup_seconds(first, descriptor, args.points, backend)
    rows, drop_in = [], {}
    for name in names:
        frames = sequences[name]
        drop_in[name] = drop_in_pair(frames, descriptor, args.points, args.repeats, backends[0])
        for preset in presets:
            for backend in backends:
                row = run_resolution(
                    name, frames, descriptor, args.points, preset, backend, args.repeats, backend == "eager"
                )
                rows.append(row)
                print(
                    f"# {name} {preset} {backend}: SELC {row['selc_ms']:.1f} ms, LK {row['lk_ms']:.1f} ms",
                    file=sys.stderr,
                )
    for row in rows:  # the same network and arithmetic on every backend: the eager count
        eager = [
            r
            for r in rows
            if r["resolution"] == row["resolution"] and r["preset"] == row["preset"] and r["backend"] == "eager"
        ]
        if eager and row["backend"] != "eager":
            row["gflop_per_frame"] = eager[0]["gflop_per_frame"]
        row["gflops_achieved"] = row["gflop_per_frame"] / (row["selc_ms"] / 1000.0)
    print(
        f"\nSELCTracker vs OpenCV LK, {args.points} points, {args.threads} threads, {args.frames - 1} timed frames "
        f"(median over frames of the best of {args.repeats} passes); descriptor: {note}"
    )
    print(
        f"2048x2048 float32 matmul: {gflops_mm:.1f} GFLOP/s; 1-min load average {load_before:.1f} at start, "
        f"{os.getloadavg()[0]:.1f} at the end ({os.cpu_count()} CPUs)\n"
    )
    print(
        "| resolution | preset | backend | levels (P@scale) | SELC ms | of which descriptor | LK flow ms "
        "| LK front end ms | SELC / LK flow | SELC / LK front end | GFLOP / frame | GFLOP/s | patches / frame "
        "| coarse / frame |"
    )
    print("|---" * 14 + "|")
    for r in rows:
        levels = " + ".join(f"{p}@{s:g}" for p, s in r["levels"])
        print(
            f"| {r['resolution']} | {r['preset']} | {r['backend']} | {levels} | {r['selc_ms']:.1f} | "
            f"{r['descriptor_ms']:.1f} | "
            f"{r['lk_ms']:.1f} | {r['lk_front_end_ms']:.1f} | {r['ratio_selc_over_lk']:.2f} | "
            f"{r['ratio_selc_over_lk_front_end']:.2f} | {r['gflop_per_frame']:.3f} | {r['gflops_achieved']:.1f} | "
            f"{r['described_per_frame']:.0f} | {r['coarse_per_frame']:.0f} |"
        )
    print("\n| resolution | calc_optical_flow ms | lk_pass ms | LK ms | LK fwd + bwd ms | ratio / LK | lk_pass / LK |")
    print("|---|---|---|---|---|---|---|")
    for name, d in drop_in.items():
        print(
            f"| {name} | {d['drop_in_ms']:.1f} | {d['drop_in_lk_pass_ms']:.1f} | {d['lk_single_ms']:.1f} | "
            f"{d['lk_ms']:.1f} | {d['ratio_single']:.2f} | {d['ratio_lk_pass_single']:.2f} |"
        )
    eager_ms = warmup.get("eager", 0.0)
    print(
        "\nwarm-up (first two updates of a fresh tracker, 500 points, "
        + names[0]
        + "): "
        + ", ".join(f"{b} {s:.2f} s (+{s - eager_ms:.2f} s over eager)" for b, s in warmup.items())
    )
    summary: dict[str, Any] = {}
    for preset in presets:
        for backend in backends:
            sub = {r["resolution"]: r for r in rows if r["preset"] == preset and r["backend"] == backend}
            key = f"{preset}_{backend}"
            if "1080p" in sub:
                summary[f"{key}_selc_over_lk_1080p"] = sub["1080p"]["ratio_selc_over_lk"]
            if "2K" in sub and "480p" in sub:
                summary[f"{key}_2k_over_480p"] = sub["2K"]["selc_ms"] / sub["480p"]["selc_ms"]
    if "1080p" in drop_in:
        summary["calc_optical_flow_over_lk_1080p"] = drop_in["1080p"]["ratio"]
    print()
    for key, value in summary.items():
        print(f"{key}: {value:.2f}")
    profile = None
    if args.profile:
        frames = make_sequence(source, *RESOLUTIONS["1080p"], 6)
        profile = profile_frames(frames, descriptor, args.points, presets[-1])
        print(f"\n1080p, eager, preset {presets[-1]}: operators by self CPU time per frame")
        for item in profile:
            print(f"  {item['op']:32s} {item['self_cpu_ms_per_frame']:8.1f} ms  {100 * item['share']:5.1f} %")
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"\npeak resident memory of the benchmark process: {peak_mb:.0f} MB")
    payload = {
        "config": vars(args),
        "load_average_1min_at_start": load_before,
        "descriptor": note,
        "matmul_gflops": gflops_mm,
        "warmup_seconds": warmup,
        "summary": summary,
        "drop_in": drop_in,
        "profile_1080p": profile,
        "peak_rss_mb": peak_mb,
        "rows": rows,
        **run_environment(),
    }
    write_results(payload, Path(args.out), rst_table)
    return 0


def run_environment() -> dict[str, Any]:
    """What a results file records of the machine it was measured on (beside its own load average at the start)."""
    return {
        "load_average_1_5_15_at_end": list(os.getloadavg()),
        "torch": torch.__version__,
        "opencv": cv2.__version__,
        "machine": platform.platform(),
        "cpu_count": os.cpu_count(),
    }


def write_results(payload: dict[str, Any], out: Path, table: Callable[[dict[str, Any]], str]) -> None:
    """Write ``payload`` as JSON to ``out`` and ``table(payload)`` beside it (``<stem>_table.rst``); the folder
    is made when missing."""
    from kornia_selc._io import atomic_write_text

    atomic_write_text(out, json.dumps(payload, indent=2))
    rst = out.with_name(out.stem + "_table.rst")
    atomic_write_text(rst, table(payload))
    print(f"wrote {out} and {rst}")


if __name__ == "__main__":
    sys.exit(main())
