"""``kornia-selc track VIDEO_OR_FOLDER``: track keypoints through a video file or a folder of frames.

Writes every (frame, track) row to ``PREFIX.npz`` (one array per column of :data:`COLUMNS`, status and
reason as codes, with ``status_names`` / ``reason_names``: the name of each code) and ``PREFIX.csv`` (the same
columns, status and reason by name: ``tracked``, ``new``, ``missing``, ``lost``; ``none``,
``low_confidence``, ...), and optionally an annotated video (``--video-out``): the tracks drawn on the
frames (:func:`~kornia_selc.visualization.annotate_frame`) below a band with the frame number, the counts of
tracked / new / missing / lost tracks and a legend in the drawing's colours. The rows are streamed to disk as
the frames are tracked (memory does not grow with the video's length); the files appear under their names at
the end, the video only once its file is checked to hold every frame (a full disk is an error, exit code 1).
``PREFIX`` defaults to ``selc_outputs/<input name>_tracks``. Ctrl-C stops the run after the current frame:
what was tracked so far is written and the command exits with code 130. ``ms_per_frame`` is the mean time of
an update after the first frame (the first, a warm-up that may load or compile the backend, is reported
apart).
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import IO, Any, Optional, TextIO

import cv2
import numpy as np

from .._io import atomic_write, commit_temp, new_temp
from ..config import add_config_arguments
from ..errors import SELCError
from ..tracker.config import TrackerConfig
from ..tracker.output import LossReason, TrackerOutput, TrackStatus
from ..visualization import TRACK_COLUMNS
from ._common import (
    OUTPUT_ROOT,
    add_command,
    add_descriptor_arguments,
    apply_threads,
    load_descriptor,
    output_file,
    parse_device,
    positive_int,
    tracker_config,
)

__all__ = ["COLUMNS", "open_frames", "register", "run"]

#: Columns of the files ``track`` writes: one row per frame and reported track.
COLUMNS = (*TRACK_COLUMNS, "reason")
_DTYPES = {"frame": np.int64, "id": np.int64, "status": np.uint8, "reason": np.uint8, "age": np.int64}

#: The command's line in ``kornia-selc --help`` and its own help text.
SUMMARY = "track keypoints through a video or a folder of frames, write .npz/.csv (and a video)"
DETAILS = (
    "Track keypoints through a video file or a folder of frames with SELCTracker. Streams one row per "
    "frame and track (frame, id, x, y, status, confidence, age, reason; status tracked / new / missing / "
    "lost, reason the check that lost it) to PREFIX.npz and PREFIX.csv and, with --video-out, writes an "
    "annotated video. ms_per_frame leaves out the first frame (warm-up). Ctrl-C writes what was tracked so far."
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
    """The annotated video, written to a temporary file beside its path (opened on the first frame) and moved
    under its name by :meth:`finish` once the file is checked to hold every frame; a write that fails (a full
    disk) raises :class:`OSError` and leaves no video."""

    def __init__(self, path: Optional[str], fps: float) -> None:
        self.path = None if path is None else Path(path)
        self.fps = fps
        self.writer: Optional[cv2.VideoWriter] = None
        self.tmp: Optional[Path] = None
        self.frames = 0

    def write(self, canvas: np.ndarray) -> None:
        if self.path is None:
            return
        if self.writer is None:
            self.tmp = new_temp(self.path)
            codec = "mp4v" if self.path.suffix.lower() in (".mp4", ".m4v", ".mov") else "MJPG"
            size = (canvas.shape[1], canvas.shape[0])
            self.writer = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter.fourcc(*codec), self.fps, size)
            if not self.writer.isOpened():
                self.discard()
                raise SELCError(f"cannot write the video {self.path} with the {codec} codec; try an .avi path")
        try:
            self.writer.write(canvas)
        except (OSError, cv2.error) as exc:
            raise OSError(f"cannot write the video {self.path}: {exc}") from exc
        self.frames += 1

    def release(self) -> None:
        if self.writer is not None:
            self.writer.release()
            self.writer = None

    def discard(self) -> None:
        """Release the writer and remove the temporary file (no video)."""
        self.release()
        if self.tmp is not None:
            self.tmp.unlink(missing_ok=True)
            self.tmp = None

    def finish(self) -> None:
        """Check that the file holds every frame written, then move it under its name.

        Raises:
            OSError: the file is short (OpenCV drops what a full disk refuses without an error) or cannot be
                flushed; it is removed.
        """
        self.release()
        if self.tmp is None or self.path is None:
            return
        try:
            capture = cv2.VideoCapture(str(self.tmp))
            held = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) if capture.isOpened() else 0
            capture.release()
            size = self.tmp.stat().st_size
            if held != self.frames:
                raise OSError(
                    f"the video {self.path} is incomplete: its file ({size} bytes) holds {max(held, 0)} of the "
                    f"{self.frames} frames written (is the disk full?); no video was kept"
                )
            commit_temp(self.tmp, self.path)
            self.tmp = None
        finally:
            self.discard()


class _TrackFiles:
    """The rows, streamed to disk frame by frame: CSV lines and each column's raw values go to temporary
    files beside ``PREFIX``; :meth:`close` packs the columns into ``PREFIX.npz`` and moves the CSV in place."""

    def __init__(self, prefix: Path) -> None:
        self.npz_path = prefix.with_name(prefix.name + ".npz")
        self.csv_path = prefix.with_name(prefix.name + ".csv")
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = Path(tempfile.mkdtemp(dir=self.csv_path.parent, prefix=f".{prefix.name}.rows."))
        self._csv: TextIO = open(self._tmp / "rows.csv", "w", newline="")
        self._writer = csv.writer(self._csv)
        self._writer.writerow(COLUMNS)
        self._columns = {c: open(self._tmp / f"{c}.bin", "wb") for c in COLUMNS}
        self.rows = 0
        self.counts = {s.name.lower(): 0 for s in TrackStatus}
        self.tracks = 0

    def add(self, out: TrackerOutput, frame: int) -> None:
        arr = out.numpy()
        n = int(arr["ids"].shape[0])
        values = {
            "frame": np.full(n, frame),
            "id": arr["ids"],
            "x": arr["positions"][:, 0],
            "y": arr["positions"][:, 1],
            "status": arr["status"],
            "confidence": arr["confidence"],
            "age": arr["age"],
            "reason": arr["reason"],
        }
        for c in COLUMNS:
            values[c].astype(_DTYPES.get(c, np.float32)).tofile(self._columns[c])
        status, reason = _STATUS_NAMES[arr["status"]], _REASON_NAMES[arr["reason"]]
        rows = zip(arr["ids"], arr["positions"], status, arr["confidence"], arr["age"], reason)
        self._writer.writerows(
            (frame, int(i), f"{x:.3f}", f"{y:.3f}", st, f"{cf:.4f}", int(a), rs) for i, (x, y), st, cf, a, rs in rows
        )
        self.rows += n
        for s in TrackStatus:
            self.counts[s.name.lower()] += int((arr["status"] == int(s)).sum())
        if n:
            self.tracks = max(self.tracks, int(arr["ids"].max()) + 1)  # ids count from 0, one per started track

    def _handles(self) -> list[IO[Any]]:
        return [self._csv, *self._columns.values()]

    def close(self) -> tuple[Path, Path]:
        """Write ``PREFIX.npz`` and ``PREFIX.csv`` (atomically) and remove the temporary files."""
        try:
            for f in self._handles():
                f.close()
            arrays: dict[str, Any] = {  # mapped, not read: numpy packs them in chunks
                c: np.memmap(self._tmp / f"{c}.bin", _DTYPES.get(c, np.float32), "r")
                if self.rows
                else np.zeros(0, _DTYPES.get(c, np.float32))
                for c in COLUMNS
            }
            arrays["status_names"], arrays["reason_names"] = _STATUS_NAMES, _REASON_NAMES

            def write(tmp: Path) -> None:
                with open(tmp, "wb") as handle:  # a file object: numpy adds no ".npz" to the name
                    np.savez_compressed(handle, **arrays)

            atomic_write(self.npz_path, write)
            atomic_write(self.csv_path, lambda tmp: os.replace(self._tmp / "rows.csv", tmp))
        finally:
            self.abort()
        return self.npz_path, self.csv_path

    def abort(self) -> None:
        """Remove the temporary files (after an error: no outputs)."""
        for f in self._handles():
            f.close()
        shutil.rmtree(self._tmp, ignore_errors=True)


#: Name of each :class:`TrackStatus` / :class:`LossReason` code (index = code), as the files write them.
_STATUS_NAMES = np.array([s.name.lower() for s in sorted(TrackStatus)])
_REASON_NAMES = np.array([r.name.lower() for r in sorted(LossReason)])


def register(subparsers: Any) -> None:
    """Add the ``track`` sub-command."""
    parser = add_command(subparsers, "track", run, SUMMARY, DETAILS)
    parser.add_argument("input", metavar="VIDEO_OR_FOLDER", help="a video file or a folder of image frames")
    parser.add_argument(
        "--out",
        default=None,
        help=f"output path prefix (default: {OUTPUT_ROOT}/INPUT_NAME_tracks, below the current folder)",
    )
    parser.add_argument(
        "--video-out",
        default=None,
        type=lambda text: str(output_file("video", (".avi", ".mp4", ".m4v", ".mov"))(text)),
        help="also write an annotated video (.avi MJPG or .mp4 / .m4v / .mov MPEG-4)",
    )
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
    from ..visualization import TrackHistory, annotate_frame

    threads = apply_threads(args.threads)
    frames = open_frames(args.input)
    descriptor, _ = load_descriptor(args.weights, "track")
    tracker = SELCTracker(descriptor.to(args.device), tracker_config(args, threads))
    total = len(frames) if args.max_frames is None else min(len(frames), args.max_frames)
    prefix = Path(args.out) if args.out is not None else OUTPUT_ROOT / f"{Path(args.input).stem}_tracks"
    history = TrackHistory(rows=False, trail=args.trail)  # the video's trails only: the rows go to disk
    video = _VideoOut(args.video_out, float(getattr(frames, "fps", 0.0) or 30.0))
    files = _TrackFiles(prefix)
    seconds: list[float] = []
    interrupted = False
    try:
        with tqdm(total=total, unit="frame", disable=args.quiet, file=sys.stderr) as bar:
            for k in range(total):
                item = frames[k]
                image = item["image"].to(args.device)
                t0 = time.perf_counter()
                out = tracker.update(image)
                seconds.append(time.perf_counter() - t0)
                index = int(item.get("index", k))
                files.add(out, index)
                if video.path is not None:
                    history.add(out)
                    video.write(annotate_frame(image, out, history, frame=index, tail=args.trail))
                bar.set_postfix(rows=files.rows, tracked=int(out.tracked.sum()), missing=int(out.missing.sum()))
                bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
    except BaseException:
        files.abort()
        video.discard()
        raise
    try:
        npz, csv_path = files.close()
    except BaseException:
        video.discard()
        raise
    video.finish()  # after the rows are safe: a video that did not reach the disk whole is an error
    done = len(seconds)
    written = f"npz={os.fspath(npz)} csv={os.fspath(csv_path)}"
    if video.path is not None and video.frames:
        written += f" video={os.fspath(video.path)}"
    if interrupted:
        print(f"kornia-selc track: interrupted after {done} of {total} frames; wrote {written}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if not args.quiet:
        ms = 1000.0 * sum(seconds[1:]) / (done - 1) if done > 1 else float("nan")
        first = 1000.0 * seconds[0] if seconds else float("nan")
        counts = " ".join(f"{name}_rows={n}" for name, n in files.counts.items())
        print(f"ms_per_frame leaves out the first frame (warm-up), which took {first:.1f} ms")
        print(
            f"frames={done} tracks={files.tracks} rows={files.rows} {counts} ms_per_frame={ms:.1f} "
            f"first_frame_ms={first:.1f} {written}"
        )
    return 0
