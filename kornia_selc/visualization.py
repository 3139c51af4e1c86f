"""Recording and drawing tracks: :class:`TrackHistory` collects :class:`~kornia_selc.tracker.TrackerOutput`
frames into flat arrays (for ``.npz`` / ``.csv`` files), :func:`draw_tracks` draws them with OpenCV."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any, Optional, Union

import cv2
import numpy as np
import torch

from .errors import DTypeError, ShapeError
from .tracker import TrackerOutput, TrackStatus

__all__ = ["TRACK_COLUMNS", "TrackHistory", "draw_tracks", "track_color"]

#: Columns of :meth:`TrackHistory.arrays` and of the files it writes.
TRACK_COLUMNS = ("frame", "id", "x", "y", "status", "confidence", "age")


def track_color(track_id: int) -> tuple[int, int, int]:
    """A stable, saturated BGR colour for a track id (golden-ratio hue steps)."""
    hue = int((track_id * 0.618033988749895 % 1.0) * 179)
    hsv = np.array([[[hue, 220, 255]]], np.uint8)
    b, g, r = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


class TrackHistory:
    """All rows of a tracking run, one per (frame, track): see :data:`TRACK_COLUMNS`.

    Example:
        >>> import numpy as np, skimage.data
        >>> from kornia_selc.tracker import SELCTracker
        >>> from kornia_selc.visualization import TrackHistory
        >>> tracker = SELCTracker(SELCDescriptor(), max_points=20)
        >>> history = TrackHistory()
        >>> image = skimage.data.camera()[:200, :200]
        >>> for shift in range(3):
        ...     history.add(tracker.update(np.roll(image, shift, axis=1)))
        >>> history.num_frames, sorted(history.arrays())
        (3, ['age', 'confidence', 'frame', 'id', 'status', 'x', 'y'])
    """

    def __init__(self) -> None:
        self._chunks: list[dict[str, np.ndarray]] = []
        self._paths: dict[int, list[tuple[float, float]]] = {}
        self.num_frames = 0

    def add(self, output: TrackerOutput, frame: Optional[int] = None) -> None:
        """Append one frame's output (``frame``: its index, default ``output.frame_index``)."""
        arr = output.numpy()
        n = int(arr["ids"].shape[0])
        index = output.frame_index if frame is None else int(frame)
        self._chunks.append(
            {
                "frame": np.full(n, index, np.int64),
                "id": arr["ids"].astype(np.int64),
                "x": arr["positions"][:, 0].astype(np.float32),
                "y": arr["positions"][:, 1].astype(np.float32),
                "status": arr["status"].astype(np.uint8),
                "confidence": arr["confidence"].astype(np.float32),
                "age": arr["age"].astype(np.int64),
            }
        )
        for i, (x, y), s in zip(arr["ids"], arr["positions"], arr["status"]):
            if s == TrackStatus.LOST:
                self._paths.pop(int(i), None)
            else:
                self._paths.setdefault(int(i), []).append((float(x), float(y)))
        self.num_frames += 1

    def paths(self, tail: Optional[int] = None) -> dict[int, np.ndarray]:
        """The live tracks' positions so far, ``id -> (L,2)`` (the last ``tail`` ones)."""
        out = {}
        for i, p in self._paths.items():
            pts = p if tail is None else p[-tail:]
            out[i] = np.asarray(pts, np.float32).reshape(-1, 2)
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        """Every row, as one array per column of :data:`TRACK_COLUMNS`."""
        if not self._chunks:
            dtypes = {"frame": np.int64, "id": np.int64, "status": np.uint8, "age": np.int64}
            return {c: np.zeros(0, dtypes.get(c, np.float32)) for c in TRACK_COLUMNS}
        return {c: np.concatenate([ch[c] for ch in self._chunks]) for c in TRACK_COLUMNS}

    def save_npz(self, path: Union[str, os.PathLike]) -> Path:
        """Write the rows to a compressed ``.npz`` (one array per column), atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        arrays: dict[str, Any] = dict(self.arrays())
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
        return path

    def save_csv(self, path: Union[str, os.PathLike]) -> Path:
        """Write the rows to a ``.csv`` with a header line, atomically (status as its name)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        a = self.arrays()
        names = {int(s): s.name.lower() for s in TrackStatus}
        with open(tmp, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(TRACK_COLUMNS)
            for k in range(int(a["id"].shape[0])):
                writer.writerow(
                    [
                        int(a["frame"][k]),
                        int(a["id"][k]),
                        f"{a['x'][k]:.3f}",
                        f"{a['y'][k]:.3f}",
                        names[int(a["status"][k])],
                        f"{a['confidence'][k]:.4f}",
                        int(a["age"][k]),
                    ]
                )
        os.replace(tmp, path)
        return path


def _to_bgr_u8(image: Union[np.ndarray, torch.Tensor]) -> np.ndarray:
    if isinstance(image, torch.Tensor):
        t = image.detach().cpu()
        if t.dim() == 4:
            if t.shape[0] != 1:
                raise ShapeError(f"image must be a single image, got shape {tuple(t.shape)}")
            t = t[0]
        if t.dim() == 3:
            t = t.permute(1, 2, 0)
        arr = t.numpy()
        if arr.ndim == 3 and arr.shape[2] == 3:
            arr = arr[..., ::-1]  # tensors are RGB
    elif isinstance(image, np.ndarray):
        arr = image
    else:
        raise DTypeError(f"image must be a numpy array or a tensor, got {type(image).__name__}")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
        raise ShapeError(f"image must be HxW or HxWx3, got shape {arr.shape}")
    if arr.dtype != np.uint8:
        if not np.issubdtype(arr.dtype, np.floating):
            raise DTypeError(f"image must be uint8 or float in [0, 1], got dtype {arr.dtype}")
        arr = np.clip(np.rint(arr * 255.0), 0, 255).astype(np.uint8)
    arr = np.ascontiguousarray(arr)
    return cv2.cvtColor(arr, cv2.COLOR_GRAY2BGR) if arr.ndim == 2 else arr.copy()


def draw_tracks(
    image: Union[np.ndarray, torch.Tensor],
    output: TrackerOutput,
    history: Optional[TrackHistory] = None,
    tail: int = 20,
    radius: int = 2,
) -> np.ndarray:
    """Draw one frame's tracks: the last ``tail`` positions of each live track as a polyline (from
    ``history``), a dot at its position (colour per id), new tracks as green rings, lost ones as red crosses.

    Args:
        image: the frame, numpy (``HxW`` gray or ``HxWx3`` BGR, uint8 or float in [0, 1]) or a tensor
            (``(C,H,W)`` / ``(1,C,H,W)`` RGB or gray, float in [0, 1]).
        output: the tracker's output for this frame.
        history: a :class:`TrackHistory` that already holds ``output`` (for the polylines).
        tail: polyline length in frames.
        radius: dot radius in pixels.

    Returns:
        a BGR uint8 ``HxWx3`` image (write it with :func:`cv2.imwrite`).

    Example:
        >>> import numpy as np, skimage.data
        >>> from kornia_selc.tracker import SELCTracker
        >>> from kornia_selc.visualization import draw_tracks
        >>> image = skimage.data.camera()[:128, :128]
        >>> out = SELCTracker(SELCDescriptor(), max_points=10).update(image)
        >>> draw_tracks(image, out).shape
        (128, 128, 3)
    """
    canvas = _to_bgr_u8(image)
    arr = output.numpy()
    paths = history.paths(tail) if history is not None else {}
    for i, (x, y), s in zip(arr["ids"], arr["positions"], arr["status"]):
        centre = (int(round(float(x))), int(round(float(y))))
        if s == TrackStatus.LOST:
            cv2.drawMarker(
                canvas, centre, (0, 0, 255), cv2.MARKER_TILTED_CROSS, 2 * radius + 4, 1, cv2.LINE_AA
            )
            continue
        color = track_color(int(i))
        path = paths.get(int(i))
        if path is not None and len(path) > 1:
            pts = np.rint(path).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(canvas, [pts], False, color, 1, cv2.LINE_AA)
        if s == TrackStatus.NEW:
            cv2.circle(canvas, centre, radius + 2, (0, 255, 0), 1, cv2.LINE_AA)
        else:
            cv2.circle(canvas, centre, radius, color, -1, cv2.LINE_AA)
    return canvas
