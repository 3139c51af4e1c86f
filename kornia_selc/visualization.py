"""Recording and drawing tracks: :class:`TrackHistory` collects :class:`~kornia_selc.tracker.TrackerOutput`
frames into flat arrays (for ``.npz`` / ``.csv`` files), :func:`draw_tracks` draws them with OpenCV,
:func:`add_caption` adds a title band with a legend, :func:`annotate_frame` both (a video's frames).

One table, :data:`STATUS_COLORS`, gives the colour of each track status: the markers of :func:`draw_tracks`
and the legend of :func:`add_caption` are drawn from it, by one function, so the legend shows exactly what
the drawing draws."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import cv2
import numpy as np
import torch

from ._checks import check_positive
from ._io import atomic_write
from .errors import DTypeError, ShapeError
from .tracker import TrackerOutput, TrackStatus

__all__ = [
    "STATUS_COLORS",
    "TRACK_COLUMNS",
    "TrackHistory",
    "add_caption",
    "annotate_frame",
    "draw_tracks",
    "status_counts",
    "track_color",
]

#: Columns of :meth:`TrackHistory.arrays` and of the files it writes.
TRACK_COLUMNS = ("frame", "id", "x", "y", "status", "confidence", "age")

#: BGR colour of each track status, in the drawing (:func:`draw_tracks`) and in its legend
#: (:func:`add_caption`): a tracked point is a blue dot, a new track a green ring, a missing one (searched
#: for, not seen) an amber open ring, a lost one a red cross. Trails take a colour per track instead.
STATUS_COLORS: dict[TrackStatus, tuple[int, int, int]] = {
    TrackStatus.TRACKED: (255, 160, 0),
    TrackStatus.NEW: (0, 255, 0),
    TrackStatus.MISSING: (0, 200, 255),
    TrackStatus.LOST: (0, 0, 255),
}
#: Order of the statuses in the legend and the counts line.
_STATUS_ORDER = (TrackStatus.TRACKED, TrackStatus.NEW, TrackStatus.MISSING, TrackStatus.LOST)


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

    Args:
        rows: keep the rows (``False``: only the trails, for drawing a long run in bounded memory).
        trail: keep only the last ``trail`` positions of each track (``None``: all).
    """

    def __init__(self, rows: bool = True, trail: Optional[int] = None) -> None:
        if trail is not None:
            check_positive(trail, "trail", integer=True)
        self._chunks: list[dict[str, np.ndarray]] = []
        self._paths: dict[int, list[tuple[float, float]]] = {}
        self._rows, self._trail = bool(rows), trail
        self.num_frames = 0

    def add(self, output: TrackerOutput, frame: Optional[int] = None) -> None:
        """Append one frame's output (``frame``: its index, default ``output.frame_index``)."""
        arr = output.numpy()
        n = int(arr["ids"].shape[0])
        index = output.frame_index if frame is None else int(frame)
        if self._rows:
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
            elif s != TrackStatus.MISSING:  # a missing track's row is where it is searched for, not a sighting
                path = self._paths.setdefault(int(i), [])
                path.append((float(x), float(y)))
                if self._trail is not None and len(path) > self._trail:
                    del path[0]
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
        arrays: dict[str, Any] = dict(self.arrays())

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as handle:  # a file object: numpy adds no ".npz" to the name
                np.savez_compressed(handle, **arrays)

        return atomic_write(path, write)

    def save_csv(self, path: Union[str, os.PathLike]) -> Path:
        """Write the rows to a ``.csv`` with a header line, atomically (status as its name)."""
        a = self.arrays()
        names = {int(s): s.name.lower() for s in TrackStatus}

        def write(tmp: Path) -> None:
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

        return atomic_write(path, write)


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


def _draw_trails(canvas: np.ndarray, trails: list[tuple[np.ndarray, tuple[int, int, int]]], tail: int) -> None:
    """Draw each ``(L,2)`` trail in place, older segments more transparent (four opacity steps)."""
    steps = 4
    for step in range(steps):  # oldest segments first, so newer ones lie on top
        layer = None
        for path, color in trails:
            n = len(path) - 1  # segments, newest last
            age = (n - 1 - np.arange(n)) * steps // max(tail - 1, 1)  # 0 (newest) .. steps - 1 (oldest)
            for i in np.nonzero(steps - 1 - np.minimum(age, steps - 1) == step)[0]:
                if layer is None:
                    layer = canvas.copy()
                cv2.line(layer, tuple(path[i]), tuple(path[i + 1]), color, 1, cv2.LINE_AA)
        if layer is not None:
            alpha = 0.25 + 0.65 * step / (steps - 1)
            cv2.addWeighted(layer, alpha, canvas, 1.0 - alpha, 0.0, dst=canvas)


def draw_tracks(
    image: Union[np.ndarray, torch.Tensor],
    output: TrackerOutput,
    history: Optional[TrackHistory] = None,
    tail: int = 10,
    radius: int = 2,
) -> np.ndarray:
    """Draw one frame's tracks: a fading trail of the last ``tail`` positions of each live track (from
    ``history``, a colour per track), and a marker per track in its status's colour (:data:`STATUS_COLORS`):
    tracked points as dots, new tracks as rings, missing ones (searched for, not seen) as open rings, lost
    ones as crosses.

    Colour frames stay in colour; gray frames are drawn on in colour.

    Args:
        image: the frame, numpy (``HxW`` gray or ``HxWx3`` BGR, uint8 or float in [0, 1]) or a tensor
            (``(C,H,W)`` / ``(1,C,H,W)`` RGB or gray, float in [0, 1]).
        output: the tracker's output for this frame.
        history: a :class:`TrackHistory` that already holds ``output`` (for the trails).
        tail: trail length in frames (older segments fade out), ``>= 1``; 1 draws no trail.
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
    check_positive(tail, "tail", integer=True)
    check_positive(radius, "radius", integer=True)
    canvas = _to_bgr_u8(image)
    arr = output.numpy()
    paths = history.paths(int(tail)) if history is not None else {}
    live = arr["status"] != TrackStatus.LOST
    trails = []
    for i in arr["ids"][live]:
        path = paths.get(int(i))
        if path is not None and len(path) > 1:
            trails.append((np.rint(path).astype(np.int32), track_color(int(i))))
    _draw_trails(canvas, trails, int(tail))
    for (x, y), s in zip(arr["positions"], arr["status"]):
        _draw_marker(canvas, (int(round(float(x))), int(round(float(y)))), TrackStatus(int(s)), radius)
    return canvas


def _draw_marker(canvas: np.ndarray, centre: tuple[int, int], status: TrackStatus, radius: int) -> None:
    """The marker of one track of ``status`` at ``centre``, in its colour of :data:`STATUS_COLORS` (in place)."""
    color = STATUS_COLORS[status]
    if status == TrackStatus.LOST:
        cv2.drawMarker(canvas, centre, color, cv2.MARKER_TILTED_CROSS, 2 * radius + 4, 1, cv2.LINE_AA)
    elif status == TrackStatus.NEW:
        cv2.circle(canvas, centre, radius + 2, color, 1, cv2.LINE_AA)
    elif status == TrackStatus.MISSING:  # searched for there, not seen: an open ring
        cv2.circle(canvas, centre, radius + 1, color, 1, cv2.LINE_AA)
    else:
        cv2.circle(canvas, centre, radius, color, -1, cv2.LINE_AA)


def status_counts(output: TrackerOutput) -> dict[str, int]:
    """How many of the output's tracks have each status, by name (``tracked``, ``new``, ``missing``, ``lost``).

    Example:
        >>> import skimage.data
        >>> from kornia_selc.tracker import SELCTracker
        >>> tracker = SELCTracker(SELCDescriptor(), max_points=10)
        >>> image = skimage.data.camera()[100:228, 150:406]
        >>> status_counts(tracker.update(image))
        {'tracked': 0, 'new': 10, 'missing': 0, 'lost': 0}
    """
    status = output.numpy()["status"]
    return {s.name.lower(): int((status == int(s)).sum()) for s in _STATUS_ORDER}


def add_caption(image: np.ndarray, title: str, lines: Sequence[str] = (), legend: bool = True) -> np.ndarray:
    """A copy of a BGR picture with a dark band above it: the title, the ``lines`` and a legend of the
    symbols :func:`draw_tracks` draws, in the same colours (:data:`STATUS_COLORS`).

    The text is scaled to fit the picture's width.

    Args:
        image: a BGR uint8 ``HxWx3`` picture (e.g. from :func:`draw_tracks`).
        title: first line, in bold.
        lines: further lines (metrics, settings).
        legend: add the legend line.

    Returns:
        a BGR uint8 ``(H+band)xWx3`` picture; the band's height depends on the number of lines.

    Example:
        >>> import numpy as np
        >>> add_caption(np.zeros((120, 320, 3), np.uint8), "SELC", ["1 track"]).shape[1:]
        (320, 3)
    """
    _check_picture(image)
    return _caption(image, title, lines, legend, _fit_scale(image.shape[1], [title, *lines]))


def annotate_frame(
    image: Union[np.ndarray, torch.Tensor],
    output: TrackerOutput,
    history: Optional[TrackHistory] = None,
    frame: Optional[int] = None,
    tail: int = 10,
) -> np.ndarray:
    """One frame of an annotated video: :func:`draw_tracks` below a band with the frame number, the counts
    of the tracks per status and the legend.

    The band's height depends only on the frame's width, so every frame of a video has the same size.

    Args:
        image, output, history, tail: as in :func:`draw_tracks`.
        frame: the number shown (default ``output.frame_index``).

    Returns:
        a BGR uint8 ``(H+band)xWx3`` image.

    Example:
        >>> import skimage.data
        >>> from kornia_selc.tracker import SELCTracker
        >>> image = skimage.data.camera()[100:228, 150:406]
        >>> out = SELCTracker(SELCDescriptor(), max_points=10).update(image)
        >>> annotate_frame(image, out, frame=0).shape
        (176, 256, 3)
    """
    canvas = draw_tracks(image, output, history, tail=tail)
    index = output.frame_index if frame is None else int(frame)
    counts = status_counts(output)
    title = f"frame {index}"
    line = "   ".join(f"{name} {n}" for name, n in counts.items())
    widest = ["frame 8888888", "   ".join(f"{name} 88888" for name in counts)]  # counts up to 5 digits fit
    return _caption(canvas, title, [line], True, _fit_scale(canvas.shape[1], widest))


def _check_picture(image: object) -> None:
    if not (isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3):
        raise ShapeError(f"image must be a BGR uint8 HxWx3 array, got {getattr(image, 'shape', type(image))}")


_FONT = cv2.FONT_HERSHEY_SIMPLEX
#: The legend's entries: each status's marker, then a trail.
_LEGEND = (*((s.name.lower(), s) for s in _STATUS_ORDER), ("recent path", None))


def _legend_text() -> str:
    """A stand-in of the legend line's width (its glyphs as spaces), for the text scale."""
    return "    ".join("   " + name for name, _ in _LEGEND)


def _fit_scale(width: int, texts: Sequence[str]) -> float:
    """The text scale that fits the widest of ``texts`` and the legend into ``width`` pixels."""
    widest = max(cv2.getTextSize(t, _FONT, 1.0, 2)[0][0] for t in [*texts, _legend_text()] if t)
    return float(np.clip((width - 12) / max(widest, 1), 0.3, 0.6))


def _caption(image: np.ndarray, title: str, lines: Sequence[str], legend: bool, scale: float) -> np.ndarray:
    width = image.shape[1]
    texts = [title, *lines]
    line_h = int(np.ceil(32 * scale)) + 4
    layout = _legend_layout(width, scale) if legend else []
    rows = len(texts) + (1 + max(row for row, _ in layout) if layout else 0)
    band = np.full((rows * line_h + 6, width, 3), 32, np.uint8)
    for k, text in enumerate(texts):
        y = (k + 1) * line_h - 4
        cv2.putText(band, text, (6, y), _FONT, scale, (255, 255, 255), 2 if k == 0 else 1, cv2.LINE_AA)
    if legend:
        _draw_legend(band, [((len(texts) + row + 1) * line_h - 4, x) for row, x in layout], scale)
    return np.concatenate([band, image], axis=0)


def _legend_radius(scale: float) -> int:
    return max(2, int(round(5 * scale)))


def _legend_layout(width: int, scale: float) -> list[tuple[int, int]]:
    """Where each legend entry starts: ``(row, x)``; entries that would pass the right edge start a new row
    (a narrow picture gets a legend of several rows, every entry visible)."""
    r = _legend_radius(scale)
    row, x = 0, 6
    layout = []
    for name, status in _LEGEND:
        entry = (4 * r if status is not None else 6 * r) + cv2.getTextSize(name, _FONT, scale, 1)[0][0]
        if x > 6 and x + entry > width - 4:
            row, x = row + 1, 6
        layout.append((row, x))
        x += entry + 5 * r
    return layout


def _draw_legend(band: np.ndarray, starts: list[tuple[int, int]], scale: float) -> None:
    """The legend entries at their ``(baseline y, x)``: each status's marker (:func:`_draw_marker`, as the
    drawing draws it) and name, then a trail in a few track colours."""
    r = _legend_radius(scale)
    white = (235, 235, 235)
    for (name, status), (y, x) in zip(_LEGEND, starts):
        cx, cy = x + r, y - r
        if status is not None:
            _draw_marker(band, (cx, cy), status, max(1, r - 1))
        else:
            for k in range(3):  # a colour per track, as the trails get them
                x0 = x + k * r
                cv2.line(band, (x0, cy + r), (x0 + r, cy - r), track_color(k + 1), 1, cv2.LINE_AA)
            x += 2 * r
        x += 4 * r
        cv2.putText(band, name, (x, y), _FONT, scale, white, 1, cv2.LINE_AA)
