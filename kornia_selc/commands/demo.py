"""``kornia-selc demo``: track through a synthetic video made from a real photo, with known ground truth.

The sequence is :class:`kornia_selc.data.SyntheticSequence` (a camera moving smoothly over a scikit-image
photo, with mild blur, exposure drift, noise and JPEG), so the true position of every tracked point is
known. The demo tracks with :class:`~kornia_selc.SELCTracker` (a progress bar on stderr), draws the tracks on
the last frame into a PNG with a title, the metrics and a legend (``selc_outputs/selc_demo.png`` by
default), and prints one line::

    frames=60 tracks=644 mean_error_px=0.619 within_1px=0.946 ms_per_frame=387.1 out=selc_outputs/selc_demo.png

(one run on a shared 2-core CPU). The tracker keeps up to ``max_points`` (500) tracks at a time and replaces
lost ones with new corners; ``tracks`` counts the distinct tracks, ``mean_error_px`` and ``within_1px`` are
over every (frame, track) with status tracked (distance to the true position of the track's first
detection, carried by the exact homographies), and ``ms_per_frame`` is the mean time of
:meth:`SELCTracker.update` after the first frame. It runs one thread unless ``--threads`` or
``OMP_NUM_THREADS`` says otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .._io import atomic_write
from ..config import add_config_arguments
from ..data import PHOTO_NAMES, SEQUENCE_DEGRADATIONS, TRAJECTORY_PRESETS
from ..errors import SELCError
from ..tracker.config import TrackerConfig
from ._common import (
    OUTPUT_ROOT,
    add_command,
    add_descriptor_arguments,
    apply_threads,
    int_at_least,
    load_descriptor,
    output_file,
    parse_device,
    tracker_config,
)

__all__ = ["register", "run"]

#: The command's line in ``kornia-selc --help`` and its own help text.
SUMMARY = "track through a synthetic video of a real photo, print the error against the truth"
DETAILS = (
    "Make a synthetic video from a scikit-image photo (exact ground truth), track it with "
    "SELCTracker, write a PNG with the tracks and print one metrics line."
)


#: Picture formats of ``--out`` (OpenCV chooses the format from the name).
_PICTURES = (".png", ".jpg", ".jpeg")


def _size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected HEIGHTxWIDTH such as 480x640, got {text!r}") from exc
    if h < 32 or w < 32 or h > 4096 or w > 4096:
        raise argparse.ArgumentTypeError(f"the frames must be from 32x32 to 4096x4096, got {text!r}")
    return h, w


def _photo(text: str) -> str:
    """argparse type for ``--photo``: a shipped photo's name or an image file."""
    if text in PHOTO_NAMES or Path(text).is_file():
        return text
    raise argparse.ArgumentTypeError(f"{text!r} is neither an image file nor a photo name ({', '.join(PHOTO_NAMES)})")


def register(subparsers: Any) -> None:
    """Add the ``demo`` sub-command."""
    parser = add_command(subparsers, "demo", run, SUMMARY, DETAILS)
    default_out = OUTPUT_ROOT / "selc_demo.png"
    parser.add_argument(
        "--out",
        type=output_file("picture", _PICTURES),
        default=default_out,
        help=f"PNG to write (default {default_out})",
    )
    parser.add_argument("--frames", type=int_at_least(2), default=60, help="sequence length (default 60)")
    parser.add_argument("--size", type=_size, default=(480, 640), help="HEIGHTxWIDTH (default 480x640)")
    parser.add_argument(
        "--photo",
        type=_photo,
        default="chelsea",
        help="scikit-image photo name or an image file (default chelsea, an evaluation photo)",
    )
    motions = (*TRAJECTORY_PRESETS, "mixed")
    parser.add_argument("--motion", choices=motions, default="moderate", help="camera motion (default moderate)")
    parser.add_argument("--degrade", choices=tuple(SEQUENCE_DEGRADATIONS), default="mild", help="(default mild)")
    parser.add_argument("--seed", type=int, default=0, help="sequence seed (default 0)")
    parser.add_argument("--device", type=parse_device, default="cpu", help="torch device (default cpu)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_descriptor_arguments(parser, random_init=False)
    add_config_arguments(parser, TrackerConfig)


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
    """Track the synthetic video, write the picture and print the metrics line."""
    from tqdm import tqdm

    from ..data import SyntheticSequence
    from ..tracker import SELCTracker, TrackStatus
    from ..visualization import TrackHistory, add_caption, draw_tracks

    threads = apply_threads(args.threads)
    descriptor, _ = load_descriptor(args.weights, "demo")
    seq = SyntheticSequence(
        args.photo,
        num_frames=args.frames,
        image_size=args.size,
        seed=args.seed,
        motion=args.motion,
        degrade=args.degrade,
    )
    frames = seq.frames.to(args.device)
    homographies = seq.homographies.numpy()
    tracker = SELCTracker(descriptor.to(args.device), tracker_config(args, threads))
    history = TrackHistory()
    births: dict[int, tuple[int, np.ndarray]] = {}
    errors = []
    seconds = 0.0
    with tqdm(total=frames.shape[0], unit="frame", desc="demo", disable=args.quiet, file=sys.stderr) as bar:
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
            bar.set_postfix(tracks=tracker.num_tracks)
            bar.update(1)
    err = np.concatenate(errors)
    mean_err = float(err.mean()) if err.size else float("nan")
    within = float((err <= 1.0).mean()) if err.size else float("nan")
    ms = 1000.0 * seconds / (frames.shape[0] - 1)
    picture = add_caption(
        draw_tracks(frames[-1], out, history, tail=10),
        f"SELC tracker, frame {frames.shape[0]} of a synthetic video of '{args.photo}'",
        [
            f"{args.motion} motion, {args.degrade} degradation, exact ground truth",
            f"{len(births)} tracks: mean error {mean_err:.2f} px, {100 * within:.1f}% within 1 px, {ms:.0f} ms/frame",
        ],
    )
    path = Path(args.out)

    def write(tmp: Path) -> None:
        if not cv2.imwrite(str(tmp), picture):
            raise SELCError(f"cannot write the PNG {path} (OpenCV chooses the format from the name: use .png)")

    atomic_write(path, write)
    print(
        f"frames={frames.shape[0]} tracks={len(births)} mean_error_px={mean_err:.3f} within_1px={within:.3f} "
        f"ms_per_frame={ms:.1f} out={os.fspath(path)}"
    )
    return 0
