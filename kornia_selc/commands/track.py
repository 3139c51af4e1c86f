"""``kornia-selc track VIDEO_OR_FOLDER``: track keypoints through a video file or a folder of frames.

Writes every (frame, track) row to ``PREFIX.npz`` (one array per column) and ``PREFIX.csv`` (columns
``frame, id, x, y, status, confidence, age``), and optionally an annotated video (``--video-out``).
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
import torch
from torch import nn

from ..errors import SELCError, WeightsError

__all__ = ["load_descriptor", "open_frames", "register", "run"]


def load_descriptor(weights: Optional[str], command: str) -> nn.Module:
    """The descriptor of ``--weights PATH``, or the shipped one; a missing file gets a message saying how to
    train one.

    Raises:
        WeightsError: the file is missing or unreadable (the message names it).
    """
    from .. import descriptor as descriptor_module

    path = Path(weights) if weights is not None else descriptor_module.default_weights_path()
    if not path.is_file():
        where = "--weights file" if weights is not None else "shipped weights file"
        raise WeightsError(
            f"the {where} {path} does not exist. Train a descriptor with "
            f"`kornia-selc train --out-dir runs/selc` (it writes runs/selc/weights.pt), then run "
            f"`kornia-selc {command} --weights runs/selc/weights.pt` or copy that file to "
            f"{descriptor_module.default_weights_path()}"
        )
    return descriptor_module.SELCDescriptor.from_file(path)


def open_frames(source: str) -> Any:
    """A frame dataset for a video file (:class:`~kornia_selc.data.VideoDataset`) or a folder of images
    (:class:`~kornia_selc.data.ImageFolderDataset`); items carry ``image`` ``(1,H,W)`` float in [0, 1].

    Raises:
        FileNotFoundError: nothing exists at ``source``.
        DatasetNotFoundError: the folder holds no image.
        DataFormatError: the file is not a video OpenCV can read.
    """
    from ..data import ImageFolderDataset, VideoDataset

    path = Path(source)
    if path.is_dir():
        return ImageFolderDataset(path)
    if path.is_file():
        return VideoDataset(path)
    raise FileNotFoundError(f"no such video file or frame folder: {path}")


def _video_writer(path: Path, fps: float, size: tuple[int, int]) -> cv2.VideoWriter:
    path.parent.mkdir(parents=True, exist_ok=True)
    codec = "mp4v" if path.suffix.lower() in (".mp4", ".m4v", ".mov") else "MJPG"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*codec), fps, size)
    if not writer.isOpened():
        raise SELCError(f"cannot write the video {path} with the {codec} codec; try an .avi path")
    return writer


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "track",
        help="track keypoints through a video or a folder of frames, write .npz/.csv (and a video)",
        description=(
            "Track FAST keypoints through a video file or a folder of frames with SELCTracker. Writes "
            "PREFIX.npz and PREFIX.csv with one row per frame and track (frame, id, x, y, status, "
            "confidence, age) and, with --video-out, an annotated video."
        ),
    )
    parser.add_argument("input", metavar="VIDEO_OR_FOLDER", help="a video file or a folder of image frames")
    parser.add_argument(
        "--out", default=None, help="output path prefix (default: INPUT_NAME_tracks in the current folder)"
    )
    parser.add_argument("--video-out", default=None, help="also write an annotated video (.avi MJPG or .mp4)")
    parser.add_argument("--weights", default=None, help="descriptor weights (default: the shipped selc.pt)")
    parser.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda (default cpu)")
    parser.add_argument("--max-points", type=int, default=500, help="tracks kept (default 500)")
    parser.add_argument("--patch-size", type=int, default=32, help="patch side in pixels (default 32)")
    parser.add_argument(
        "--window-size",
        type=int,
        default=None,
        help="coarse window in pixels (default: 1/8 of the short side)",
    )
    parser.add_argument(
        "--pyramid", action=argparse.BooleanOptionalAction, default=True, help="coarse-to-fine (default on)"
    )
    parser.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no summary line")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..tracker import SELCTracker
    from ..visualization import TrackHistory, draw_tracks

    if args.threads is not None:
        torch.set_num_threads(max(1, int(args.threads)))
    frames = open_frames(args.input)
    descriptor = load_descriptor(args.weights, "track").to(torch.device(args.device))
    tracker = SELCTracker(
        descriptor,
        max_points=args.max_points,
        patch_size=args.patch_size,
        window_size=args.window_size,
        pyramid=args.pyramid,
    )
    total = len(frames) if args.max_frames is None else min(len(frames), max(0, int(args.max_frames)))
    prefix = Path(args.out) if args.out is not None else Path.cwd() / f"{Path(args.input).stem}_tracks"
    history = TrackHistory()
    writer: Optional[cv2.VideoWriter] = None
    seconds = 0.0
    done = 0
    with tqdm(total=total, unit="frame", disable=args.quiet, file=sys.stderr) as bar:
        for k in range(total):
            item = frames[k]
            image = item["image"].to(torch.device(args.device))
            t0 = time.perf_counter()
            out = tracker.update(image)
            seconds += time.perf_counter() - t0
            history.add(out, frame=int(item.get("index", k)))
            if args.video_out is not None:
                canvas = draw_tracks(image, out, history)
                if writer is None:
                    fps = float(getattr(frames, "fps", 0.0) or 30.0)
                    writer = _video_writer(Path(args.video_out), fps, (canvas.shape[1], canvas.shape[0]))
                writer.write(canvas)
            done += 1
            bar.set_postfix(tracks=tracker.num_tracks)
            bar.update(1)
    if writer is not None:
        writer.release()
    npz = history.save_npz(prefix.with_name(prefix.name + ".npz"))
    csv_path = history.save_csv(prefix.with_name(prefix.name + ".csv"))
    if not args.quiet:
        rows = history.arrays()
        ms = 1000.0 * seconds / max(done, 1)
        tracked = int((rows["status"] == 0).sum())
        video = f" video={args.video_out}" if args.video_out is not None else ""
        print(
            f"frames={done} tracks={len(np.unique(rows['id']))} tracked_rows={tracked} ms_per_frame={ms:.1f} "
            f"npz={os.fspath(npz)} csv={os.fspath(csv_path)}{video}"
        )
    return 0
