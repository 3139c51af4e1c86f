"""Re-detection: new corners (adaptive FAST or Shi-Tomasi) that refill the tracker to ``max_points``, away from
the live tracks."""

from __future__ import annotations

from typing import TYPE_CHECKING, Optional

import numpy as np
import torch

from .._checks import check_choice, check_positive
from ..detection import DETECTORS, Box, check_quality, detect_fast, detect_shi_tomasi
from ..frames import Frame

if TYPE_CHECKING:
    from .config import TrackerConfig

__all__ = ["Redetector", "default_min_distance"]


def default_min_distance(height: int, width: int) -> float:
    """Smallest distance between tracked points for a resolution: 1/24 of the short side, at least 8 px.

    20 px at 480p, 45 px at 1080p.

    Example:
        >>> default_min_distance(480, 640)
        20.0
    """
    check_positive(height, "height", integer=True)
    check_positive(width, "width", integer=True)
    return float(max(8.0, round(min(height, width) / 24.0)))


class Redetector:
    """Corners, strongest first, at least ``min_distance`` pixels from each other and from the live tracks,
    and ``border`` pixels inside the image, as VINS front ends refill their tracks: FAST (OpenCV, with NMS,
    :func:`kornia_selc.detection.detect_fast`) whose threshold falls to ``min_threshold`` when the frame gives
    too few corners, or Shi-Tomasi (:func:`kornia_selc.detection.detect_shi_tomasi`).

    With ``cells > 0`` the image is divided into a grid (``cells`` rows of square cells) and only the cells
    holding fewer tracks than their share (``max_points / number of cells``) are searched, as ORB-SLAM
    spreads its features: at steady state the search covers the few places where tracks were lost or new
    content came into view, so its cost follows the missing tracks rather than the resolution. A searched
    cell that gives no new corner (a flat sky, a wall) is left out for the next ``cooldown`` calls. The whole
    image is searched on the first frame, when most cells are to be searched, and when the cells searched do
    not give the corners asked for (so the count is refilled whenever the image has room for it).
    ``cells=0`` always searches the whole image.

    Args:
        threshold: FAST threshold (0..255 scale).
        border: no corner closer than this to the image edge (pixels).
        min_distance: smallest distance in pixels; ``None``: :func:`default_min_distance` of the frame.
        cells: rows of the search grid (0: no grid).
        cooldown: calls for which a cell that gave no corner is not searched again.
        detector: ``"fast"`` or ``"shi-tomasi"``.
        min_threshold: floor of the adaptive FAST threshold (``None``: ``threshold``, no adaptation).
        quality: Shi-Tomasi quality level (relative to the frame's largest response).

    Example:
        >>> import numpy as np, skimage.data
        >>> from kornia_selc.frames import Frame
        >>> frame = Frame.from_input(skimage.data.camera(), 1, None, torch.float32)
        >>> Redetector(20, 4)(frame, None, 10).shape
        torch.Size([10, 2])
        >>> Redetector(20, 4, detector="shi-tomasi")(frame, None, 10).shape
        torch.Size([10, 2])
    """

    def __init__(
        self,
        threshold: int,
        border: int,
        min_distance: Optional[float] = None,
        cells: int = 8,
        cooldown: int = 10,
        detector: str = "fast",
        min_threshold: Optional[int] = None,
        quality: float = 0.0003,
    ) -> None:
        check_positive(threshold, "threshold", integer=True)
        check_positive(border, "border", integer=True, allow_zero=True)
        if min_distance is not None:
            check_positive(min_distance, "min_distance", allow_zero=True)
        check_positive(cells, "cells", integer=True, allow_zero=True)
        check_positive(cooldown, "cooldown", integer=True, allow_zero=True)
        check_choice(detector, "detector", DETECTORS)
        if min_threshold is not None:
            check_positive(min_threshold, "min_threshold", integer=True)
        check_quality(quality)
        self.detector = detector
        self.min_threshold = None if min_threshold is None else int(min_threshold)
        self.quality = float(quality)
        self.threshold = int(threshold)
        self.border = int(border)
        self.min_distance = min_distance
        self.cells = int(cells)
        self.cooldown = int(cooldown)
        self.reset()

    @classmethod
    def from_config(cls, config: TrackerConfig) -> Redetector:
        """The re-detection of a :class:`~kornia_selc.tracker.TrackerConfig` (what the tracker builds).

        Example:
            >>> from kornia_selc.tracker import TrackerConfig
            >>> r = Redetector.from_config(TrackerConfig(detector="shi-tomasi"))
            >>> r.detector, r.threshold, r.min_threshold
            ('shi-tomasi', 20, 5)
        """
        return cls(
            config.fast_threshold,
            config.border,
            config.min_distance,
            config.redetect_cells,
            detector=config.detector,
            min_threshold=config.min_fast_threshold,
            quality=config.shi_tomasi_quality,
        )

    def _detect(
        self,
        gray: np.ndarray,
        count: int,
        spacing: float,
        near: Optional[np.ndarray],
        boxes: Optional[list[Box]],
    ) -> torch.Tensor:
        if self.detector == "shi-tomasi":
            return detect_shi_tomasi(gray, count, spacing, self.quality, existing=near, regions=boxes)[0]
        low = self.min_threshold
        return detect_fast(gray, count, spacing, self.threshold, existing=near, regions=boxes, min_threshold=low)[0]

    def reset(self) -> None:
        """Forget which cells gave no corner (a new sequence)."""
        self._rest: Optional[np.ndarray] = None  # per cell: calls left before it is searched again

    def _grid(self, size: tuple[int, int]) -> tuple[int, int, int]:
        side = max(1, min(size) // self.cells)
        return side, -(-size[0] // side), -(-size[1] // side)

    def _cells_of(self, points: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        side, rows, cols = self._grid(size)
        ix = np.clip((points[:, 0] // side).astype(np.int64), 0, cols - 1)
        iy = np.clip((points[:, 1] // side).astype(np.int64), 0, rows - 1)
        return iy * cols + ix

    def regions(self, size: tuple[int, int], existing: Optional[torch.Tensor], count: int) -> Optional[list[Box]]:
        """The boxes ``(y0, y1, x0, x1)`` of the cells to search, or ``None`` for the whole image."""
        if self.cells == 0 or existing is None or existing.numel() == 0:
            return None
        h, w = size
        side, rows, cols = self._grid(size)
        target = (int(existing.shape[0]) + count) / (rows * cols)
        counts = np.bincount(self._cells_of(existing.float().cpu().numpy(), size), minlength=rows * cols)
        search = counts < target
        if self._rest is not None and self._rest.shape == search.shape:
            search &= self._rest <= 0
        if search.mean() > 0.5:
            return None
        search = search.reshape(rows, cols)
        boxes = []
        for r in range(rows):
            free = np.flatnonzero(search[r])
            if free.size == 0:
                continue
            breaks = np.flatnonzero(np.diff(free) > 1)
            for a, b in zip(np.r_[free[0], free[breaks + 1]], np.r_[free[breaks], free[-1]]):
                boxes.append((r * side, min((r + 1) * side, h), int(a) * side, min((int(b) + 1) * side, w)))
        return boxes

    def __call__(self, frame: Frame, existing: Optional[torch.Tensor], count: int) -> torch.Tensor:
        """Up to ``count`` corners ``(Q,2)`` of ``frame`` (image pixels, the frame's device and dtype)."""
        image = frame.image
        if count <= 0:  # nothing asked: not even the frame's gray image
            return image.new_zeros((0, 2))
        return self.detect(frame.gray_u8(), existing, count).to(image.device, image.dtype)

    def detect(self, gray: np.ndarray, existing: Optional[torch.Tensor], count: int) -> torch.Tensor:
        """Up to ``count`` corners ``(Q,2)`` float32 on the CPU of an ``(H,W)`` uint8 ``gray`` image, away from
        ``existing`` :math:`(K,2)` (what :meth:`__call__` runs on a frame's gray image; for a front end that
        holds gray images, e.g. :class:`~kornia_selc.eval.tracking.LKTracker` refilled with the tracker's
        corners).

        Example:
            >>> import skimage.data
            >>> Redetector(20, 4).detect(skimage.data.camera(), None, 10).shape
            torch.Size([10, 2])
        """
        h, w = gray.shape
        b = self.border
        if count <= 0 or h - 2 * b < 7 or w - 2 * b < 7:
            return torch.zeros(0, 2)
        gray = gray[b : h - b, b : w - b]
        near = None if existing is None or existing.numel() == 0 else (existing.float().cpu().numpy() - b)
        spacing = self.min_distance if self.min_distance is not None else default_min_distance(h, w)
        shifted = None if existing is None or existing.numel() == 0 else existing - b
        boxes = self.regions(gray.shape, shifted, count)
        points = self._detect(gray, count, spacing, near, boxes)
        self._rest_cells(gray.shape, boxes, points.numpy())
        if boxes is not None and points.shape[0] < count:  # the short cells were not enough: the whole image
            points = self._detect(gray, count, spacing, near, None)
        return points + b

    def _rest_cells(self, size: tuple[int, int], boxes: Optional[list[Box]], found: np.ndarray) -> None:
        """Searched cells that gave no corner rest for ``cooldown`` calls; the others count down."""
        if self.cells == 0:
            return
        side, rows, cols = self._grid(size)
        if self._rest is None or self._rest.shape != (rows * cols,):
            self._rest = np.zeros(rows * cols, np.int64)
        self._rest -= 1
        searched = np.zeros((rows, cols), bool)
        if boxes is None:
            searched[:] = True
        for y0, _, x0, x1 in boxes or []:
            searched[y0 // side, x0 // side : -(-x1 // side)] = True
        gave = np.zeros(rows * cols, bool)
        gave[self._cells_of(found, size)] = True
        self._rest[searched.reshape(-1) & ~gave] = self.cooldown
