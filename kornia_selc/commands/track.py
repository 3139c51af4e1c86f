"""``kornia-selc track VIDEO_OR_FOLDER``: track keypoints through a video file or a folder of frames.

Writes every (frame, track) row to ``PREFIX.npz`` (one array per column) and ``PREFIX.csv`` (columns
``frame, id, x, y, status, confidence, age``), and optionally an annotated video (``--video-out``) drawn on
the frames in their own colours. ``PREFIX`` defaults to ``selc_outputs/<input name>_tracks``. Ctrl-C stops
the run after the current frame: what was tracked so far is written and the command exits with code 130.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np

from ..config import add_config_arguments, config_from_args
from ..errors import SELCError
from ..tracker.config import TrackerConfig
from ._common import (
    OUTPUT_ROOT,
    add_command,
    add_descriptor_arguments,
    apply_threads,
    load_descriptor,
    parse_device,
    positive_int,
)

__all__ = ["open_frames", "register", "run"]

#: The command's line in ``kornia-selc --help`` and its own help text.
SUMMARY = "track keypoints through a video or a folder of frames, write .npz/.csv (and a video)"
DETAILS = (
    "Track FAST keypoints through a video file or a folder of frames with SELCTracker. Writes "
    "PREFIX.npz and PREFIX.csv with one row per frame and track (frame, id, x, y, status, "
    "confidence, age) and, with --video-out, an annotated video. Ctrl-C writes what was tracked so far."
)


def open_frames(source: str, color: bool = True) -> Any:
    """A frame dataset for a video file (:class:`~kornia_selc.data.VideoDataset`) or a folder of images
    (:class:`~kornia_selc.data.ImageFolderDataset`); items carry ``image`` ``(C,H,W)`` float in [0, 1]
    (RGB with ``color``, else gray).

    Raises:
        FileNotFoundError: nothing exists at ``source``.
        DatasetNotFoundError: the folder holds no image.
        DataFormatError: the file is not a video OpenCV can read.
    """
    from ..data import ImageFolderDataset, VideoDataset

    path = Path(source)
    if path.is_dir():
        return ImageFolderDataset(path, color=color)
    if path.is_file():
        return VideoDataset(path, color=color)
    raise FileNotFoundError(f"no such video file or frame folder: {path}")


class _VideoOut:
    """The annotated video: opened on the first frame, always released (also after Ctrl-C)."""

    def __init__(self, path: Optional[str], fps: float) -> None:
        self.path = None if path is None else Path(path)
        self.fps = fps
        self.writer: Optional[cv2.VideoWriter] = None
        self.frames = 0

    def write(self, canvas: np.ndarray) -> None:
        if self.path is None:
            return
        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            codec = "mp4v" if self.path.suffix.lower() in (".mp4", ".m4v", ".mov") else "MJPG"
            size = (canvas.shape[1], canvas.shape[0])
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter.fourcc(*codec), self.fps, size)
            if not self.writer.isOpened():
                raise SELCError(f"cannot write the video {self.path} with the {codec} codec; try an .avi path")
        self.writer.write(canvas)
        self.frames += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
            self.writer = None


def register(subparsers: Any) -> None:
    """Add the ``track`` sub-command."""
    parser = add_command(subparsers, "track", run, SUMMARY, DETAILS)
    parser.add_argument("input", metavar="VIDEO_OR_FOLDER", help="a video file or a folder of image frames")
    parser.add_argument(
        "--out",
        default=None,
        help=f"output path prefix (default: {OUTPUT_ROOT}/INPUT_NAME_tracks, below the current folder)",
    )
    parser.add_argument("--video-out", default=None, help="also write an annotated video (.avi MJPG or .mp4)")
    parser.add_argument(
        "--trail", type=positive_int, default=10, help="frames of each track's fading trail in the video (default 10)"
    )
    parser.add_argument(
        "--device", type=parse_device, default="cpu", help="torch device, e.g. cpu or cuda (default cpu)"
    )
    parser.add_argument("--max-frames", type=positive_int, default=None, help="stop after this many frames")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no summary line")
    add_descriptor_arguments(parser, random_init=False)
    add_config_arguments(parser, TrackerConfig)


def run(args: argparse.Namespace) -> int:
    """Track, write the outputs; returns 0, or 130 after Ctrl-C (the outputs then hold the frames done)."""
    from tqdm import tqdm

    from ..cli import EXIT_INTERRUPTED
    from ..tracker import SELCTracker
    from ..visualization import TrackHistory, draw_tracks

    apply_threads(args.threads)
    frames = open_frames(args.input)
    descriptor, _ = load_descriptor(args.weights, "track")
    tracker = SELCTracker(descriptor.to(args.device), config_from_args(TrackerConfig, args))
    total = len(frames) if args.max_frames is None else min(len(frames), args.max_frames)
    prefix = Path(args.out) if args.out is not None else OUTPUT_ROOT / f"{Path(args.input).stem}_tracks"
    history = TrackHistory()
    video = _VideoOut(args.video_out, float(getattr(frames, "fps", 0.0) or 30.0))
    seconds = 0.0
    done = 0
    interrupted = False
    try:
        with tqdm(total=total, unit="frame", disable=args.quiet, file=sys.stderr) as bar:
            for k in range(total):
                item = frames[k]
                image = item["image"].to(args.device)
                t0 = time.perf_counter()
                out = tracker.update(image)
                seconds += time.perf_counter() - t0
                history.add(out, frame=int(item.get("index", k)))
                if video.path is not None:
                    video.write(draw_tracks(image, out, history, tail=args.trail))
                done += 1
                bar.set_postfix(tracks=tracker.num_tracks)
                bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        video.close()
    npz = history.save_npz(prefix.with_name(prefix.name + ".npz"))
    csv_path = history.save_csv(prefix.with_name(prefix.name + ".csv"))
    written = f"npz={os.fspath(npz)} csv={os.fspath(csv_path)}"
    if video.path is not None and video.frames:
        written += f" video={os.fspath(video.path)}"
    if interrupted:
        print(f"kornia-selc track: interrupted after {done} of {total} frames; wrote {written}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if not args.quiet:
        rows = history.arrays()
        ms = 1000.0 * seconds / max(done, 1)
        tracked = int((rows["status"] == 0).sum())
        print(
            f"frames={done} tracks={len(np.unique(rows['id']))} tracked_rows={tracked} ms_per_frame={ms:.1f} {written}"
        )
    return 0
