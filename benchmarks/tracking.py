"""Tracking benchmarks: SELC tracker against an OpenCV LK front end, with truth and by round trip.

On realistic synthetic footage (``kornia_selc.data.RealisticSequence``: a hand-held camera over an evaluation
photo, objects cut from other evaluation photos moving on their own, motion blur, exposure and light changes,
fresh noise every frame), clean and low quality (the same scenes and motion, another camera), both trackers
start from the same points of frame 0 (those the SELC tracker detects) on the same frames:

- with truth: survival, recall@1/@3, precision@3 and error of the tracks of frame 0 after ``--frames``
  frames, how the tracks on moving objects fare, and why tracks ended;
- round trip: frames ``0 .. K .. 0`` with fresh noise on the way back; alive %, back within 1 / 3 px of the
  start, the survivors' median round-trip error. ``--clip`` adds a folder of frames or a video file (no truth
  needed), clean and low quality.

The LK front end is ``kornia_selc.eval.tracking.LKTracker`` (21x21, 3 levels, forward-backward check 1 px, no
RANSAC); the SELC tracker runs with its defaults unless ``--tracker`` overrides them. Writes
``tracking.md`` / ``.json`` / ``.png`` and ``tracking_*_table.rst`` (used by the docs) to ``--out``.

    python benchmarks/tracking.py                               # shipped weights, 6 sequences of 40 frames
    python benchmarks/tracking.py --clip my_video.mp4 --round-trip 30
    python benchmarks/tracking.py --tracker acceptance.geometric_check=None min_confidence=0.5
"""

from __future__ import annotations

import argparse
import ast
import sys
import time
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hpatches_synthetic import RESULTS, choose_descriptor, thread_counts  # noqa: E402

LABELS = {
    "selc": "SELC tracker",
    "lk": "OpenCV LK front end (21x21, 3 levels, FB 1 px)",
}


def _tracker_kwargs(items: list[str]) -> dict[str, Any]:
    """``key=value`` pairs as tracker overrides; a nested setting is named by its dotted path
    (``acceptance.jump_factor=2``)."""
    from kornia_selc.config import nest_overrides

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--tracker takes key=value pairs, got {item!r}")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return nest_overrides(out)


def _load_clip(path: Path, count: int) -> list[torch.Tensor]:
    from kornia_selc.data import ImageFolderDataset, VideoDataset

    source = ImageFolderDataset(path) if path.is_dir() else VideoDataset(path)
    frames = []
    for k, item in enumerate(source):
        if k >= count:
            break
        frames.append(item["image"])
    return frames


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--descriptor", default="auto", choices=["auto", "pretrained", "handmade", "random"])
    parser.add_argument("--weights", type=Path, default=None, help="SELC weights file (overrides --descriptor)")
    parser.add_argument("--photos", nargs="+", default=["eval"], help="background photos ('eval': EVAL_PHOTOS)")
    parser.add_argument("--sequences", type=int, default=6)
    parser.add_argument("--frames", type=int, default=40, help="frames of the truth-based sequences")
    parser.add_argument("--round-trip", type=int, default=20, help="K of the round trip 0..K..0 (0: skip)")
    parser.add_argument("--image-size", type=int, nargs=2, default=[480, 640], metavar=("H", "W"))
    parser.add_argument("--max-points", type=int, default=400)
    parser.add_argument("--conditions", nargs="+", default=["clean", "low_quality"])
    parser.add_argument("--clip", type=Path, default=None, help="a folder of frames or a video file (round trip)")
    parser.add_argument("--tracker", nargs="*", default=[], metavar="KEY=VALUE", help="SELCTracker arguments")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rows", action="store_true", help="also write every row with its true error (npz)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    for name in ("sequences", "frames", "max_points", "threads"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.round_trip < 0 or args.round_trip >= args.frames:
        parser.error("--round-trip must be in [0, --frames - 1]")

    from kornia_selc._io import atomic_write
    from kornia_selc.data import EVAL_PHOTOS, RealisticSequence, round_trip_clip
    from kornia_selc.data.common import sequence_seed
    from kornia_selc.eval import describe_descriptor, rst_table, save_json, save_text
    from kornia_selc.eval.tracking import default_trackers, evaluate_round_trip, evaluate_tracking
    from kornia_selc.eval.tracking_report import plot_survival, reasons_table, round_trip_table, truth_table

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    descriptor, source = choose_descriptor(args.descriptor, args.weights)
    print(f"descriptor: {source}", file=sys.stderr)
    kwargs = _tracker_kwargs(args.tracker)
    trackers = default_trackers(descriptor, max_points=args.max_points, tracker_kwargs=kwargs)
    photos = list(EVAL_PHOTOS) if args.photos == ["eval"] else args.photos
    size = (int(args.image_size[0]), int(args.image_size[1]))

    def sequences(preset: str) -> list[RealisticSequence]:
        return [
            RealisticSequence(
                photos[i % len(photos)],
                num_frames=args.frames,
                image_size=size,
                seed=sequence_seed(args.seed, i),
                degrade=preset,
                name=f"{photos[i % len(photos)]}_{i}",
            )
            for i in range(args.sequences)
        ]

    def progress(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    start = time.perf_counter()
    report: dict[str, Any] = {"benchmark": "tracking", "labels": LABELS, "conditions": {}}
    rows: dict[str, np.ndarray] = {}
    for preset in args.conditions:
        progress(f"== {preset}: truth, {args.sequences} sequences of {args.frames} frames")
        condition: dict[str, Any] = {
            "truth": evaluate_tracking(trackers, sequences(preset), rows=args.rows, progress=progress)
        }
        if args.rows:
            for method, res in condition["truth"]["methods"].items():
                for key, value in res.pop("rows").items():
                    rows[f"{preset}/{method}/{key}"] = value
        if args.round_trip:
            progress(f"== {preset}: round trip 0..{args.round_trip}..0")
            clips = (seq.round_trip(args.round_trip) for seq in sequences(preset))
            condition["round_trip"] = evaluate_round_trip(trackers, clips, progress=progress)
        report["conditions"][preset] = condition
    if args.clip is not None:
        frames = _load_clip(args.clip, args.round_trip + 1)
        for camera in ("clean", "low_quality"):
            progress(f"== {args.clip.name} ({camera}): round trip 0..{len(frames) - 1}..0")
            clip = round_trip_clip(frames, camera=camera, seed=args.seed, name=args.clip.name)
            report["conditions"][f"{args.clip.name} ({camera})"] = {
                "round_trip": evaluate_round_trip(trackers, [clip], progress=progress)
            }
    report["settings"] = {
        "photos": photos,
        "sequences": args.sequences,
        "frames": args.frames,
        "round_trip": args.round_trip,
        "image_size": list(size),
        "max_points": args.max_points,
        "seed": args.seed,
        "tracker_kwargs": {k: repr(v) for k, v in kwargs.items()},
        "clip": None if args.clip is None else str(args.clip),
    }
    report["descriptor"] = describe_descriptor(descriptor, source)
    report["threads"] = thread_counts()
    report["seconds"] = time.perf_counter() - start

    st = report["settings"]
    head = (
        f"{st['sequences']} realistic sequences ({', '.join(dict.fromkeys(photos[: st['sequences']]))} backgrounds), "
        f"{st['frames']} frames {size[0]}x{size[1]}, round trip 0..{st['round_trip']}..0, up to "
        f"{st['max_points']} points of frame 0 (the SELC tracker's, shared with LK); descriptor: {report['descriptor']}"
        + (f"; SELC tracker arguments {kwargs}" if kwargs else "")
    )
    tables = {"truth": truth_table(report), "round_trip": round_trip_table(report), "reasons": reasons_table(report)}
    out = args.out
    text = (
        f"{head}\n\n## With truth (tracks of frame 0, at frame {st['frames'] - 1})\n\n{tables['truth']}\n\n"
        f"## Round trip\n\n{tables['round_trip']}\n\n## Why tracks ended (with truth)\n\n{tables['reasons']}\n"
    )
    save_text(text, out / "tracking.md")
    save_json(report, out / "tracking.json")
    for name, table in tables.items():
        save_text(rst_table(table), out / f"tracking_{name}_table.rst")
    plot_survival(report, out / "tracking.png", title=f"descriptor: {report['descriptor']}")
    if rows:
        atomic_write(out / "tracking_rows.npz", lambda tmp: np.savez_compressed(tmp, **rows))
    print(text)
    print(f"{report['seconds']:.0f} s; wrote {out}/tracking.{{md,json,png}}, tracking_*_table.rst")
    return 0


if __name__ == "__main__":
    sys.exit(main())
