"""``kornia-selc demo``: track through a synthetic video made from a real photo, with known ground truth.

The sequence is :class:`kornia_selc.data.SyntheticSequence` (a camera moving smoothly over a scikit-image
photo, with mild blur, exposure drift, noise and JPEG), so the true position of every tracked point is
known. The demo tracks with :class:`~kornia_selc.SELCTracker`, draws the tracks on the last frame into a
PNG, and prints one line::

    frames=60 tracks=612 mean_error_px=0.41 within_1px=0.93 ms_per_frame=180.2 out=selc_demo.png

``tracks`` counts the distinct tracks, ``mean_error_px`` and ``within_1px`` are over every (frame, track)
with status tracked (distance to the true position of the track's first detection, carried by the exact
homographies), and ``ms_per_frame`` is the mean time of :meth:`SELCTracker.update` after the first frame.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from ..errors import ValueRangeError

__all__ = ["register", "run"]


def _size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected HEIGHTxWIDTH such as 480x640, got {text!r}") from exc
    if h < 32 or w < 32:
        raise argparse.ArgumentTypeError(f"the frames must be at least 32x32, got {text!r}")
    return h, w


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="track through a synthetic video of a real photo, print the error against the truth",
        description=(
            "Make a synthetic video from a scikit-image photo (exact ground truth), track it with "
            "SELCTracker, write a PNG with the tracks and print one metrics line."
        ),
    )
    parser.add_argument("--out", default="selc_demo.png", help="PNG to write (default selc_demo.png)")
    parser.add_argument("--weights", default=None, help="descriptor weights (default: the shipped selc.pt)")
    parser.add_argument("--frames", type=int, default=60, help="sequence length (default 60)")
    parser.add_argument("--size", type=_size, default=(480, 640), help="HEIGHTxWIDTH (default 480x640)")
    parser.add_argument(
        "--photo", default="chelsea", help="scikit-image photo name (default chelsea, an evaluation photo)"
    )
    parser.add_argument(
        "--motion", default="moderate", help="slow, moderate, fast or mixed (default moderate)"
    )
    parser.add_argument("--degrade", default="mild", help="none, mild or low_quality (default mild)")
    parser.add_argument("--seed", type=int, default=0, help="sequence seed (default 0)")
    parser.add_argument("--max-points", type=int, default=500, help="tracks kept (default 500)")
    parser.add_argument("--device", default="cpu", help="torch device (default cpu)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.set_defaults(func=run)


def _errors(
    ids: np.ndarray, pos: np.ndarray, status: np.ndarray, frame: int, births: dict, homographies: np.ndarray
) -> np.ndarray:
    """Distances of the tracked rows of one frame to the truth."""
    from ..tracker import TrackStatus

    rows = np.nonzero(status == TrackStatus.TRACKED)[0]
    if rows.size == 0:
        return np.zeros(0)
    errs = np.empty(rows.size)
    for j, r in enumerate(rows):
        t0, p0 = births[int(ids[r])]
        h = homographies[frame] @ np.linalg.inv(homographies[t0])
        q = h @ np.array([p0[0], p0[1], 1.0])
        errs[j] = float(np.hypot(q[0] / q[2] - pos[r, 0], q[1] / q[2] - pos[r, 1]))
    return errs


def run(args: argparse.Namespace) -> int:
    from ..data import SyntheticSequence
    from ..tracker import SELCTracker, TrackStatus
    from ..visualization import TrackHistory, draw_tracks
    from .track import load_descriptor

    if args.frames < 2:
        raise ValueRangeError(f"--frames must be at least 2, got {args.frames}")
    if args.threads is not None:
        torch.set_num_threads(max(1, int(args.threads)))
    device = torch.device(args.device)
    descriptor = load_descriptor(args.weights, "demo").to(device)
    seq = SyntheticSequence(
        args.photo,
        num_frames=args.frames,
        image_size=args.size,
        seed=args.seed,
        motion=args.motion,
        degrade=args.degrade,
    )
    frames = seq.frames.to(device)
    homographies = seq.homographies.numpy()
    tracker = SELCTracker(descriptor, max_points=args.max_points)
    history = TrackHistory()
    births: dict[int, tuple[int, np.ndarray]] = {}
    errors = []
    seconds = 0.0
    out = None
    for t in range(frames.shape[0]):
        t0 = time.perf_counter()
        out = tracker.update(frames[t])
        if t > 0:
            seconds += time.perf_counter() - t0
        history.add(out)
        arr = out.numpy()
        for i, p, s in zip(arr["ids"], arr["positions"], arr["status"]):
            if s == TrackStatus.NEW:
                births[int(i)] = (t, p.astype(np.float64))
        errors.append(_errors(arr["ids"], arr["positions"], arr["status"], t, births, homographies))
    if out is None:
        raise ValueRangeError("the sequence has no frame")
    canvas = draw_tracks(frames[-1], out, history, tail=20)
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(".tmp_" + path.stem + ".png")
    if not cv2.imwrite(str(tmp), canvas):
        raise ValueRangeError(f"cannot write the PNG {path}")
    os.replace(tmp, path)
    err = np.concatenate(errors) if errors else np.zeros(0)
    mean_err = float(err.mean()) if err.size else float("nan")
    within = float((err <= 1.0).mean()) if err.size else float("nan")
    ms = 1000.0 * seconds / (frames.shape[0] - 1)
    tracks = len(births)
    print(
        f"frames={frames.shape[0]} tracks={tracks} mean_error_px={mean_err:.3f} within_1px={within:.3f} "
        f"ms_per_frame={ms:.1f} out={os.fspath(path)}"
    )
    return 0
