"""An OpenCV pyramidal Lucas-Kanade front end with the :class:`~kornia_selc.SELCTracker` interface.

:class:`LKTracker` is the reference of the tracking benchmarks (:mod:`kornia_selc.eval.tracking`): OpenCV's
``calcOpticalFlowPyrLK`` frame to frame, 21x21 window, 3 levels, forward-backward check 1 px, no RANSAC, so
that it is measured by the same code path as any tracker with ``update(frame) -> TrackerOutput``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Optional

import numpy as np
import torch

from .._checks import check_positive
from ..errors import DTypeError, ShapeError
from ..frames import gray_u8
from ..supervision import bidirectional_lk, detect_fast
from ..tracker import TrackerOutput, TrackStatus

if TYPE_CHECKING:
    from ..tracker.redetect import Redetector

__all__ = ["LKLossReason", "LKTracker", "LKTrackerOutput", "append_tracks"]


def append_tracks(tracker: Any, positions: torch.Tensor) -> int:
    """Start tracks at ``positions (N,2)`` in a front end that holds ``_ids``, ``_pos``, ``_age`` and
    ``_next_id`` (:class:`LKTracker`, :class:`~kornia_selc.eval.peer_tracker.PeerTracker`); returns ``N``."""
    n = int(positions.shape[0])
    tracker._ids = torch.cat([tracker._ids, torch.arange(tracker._next_id, tracker._next_id + n, dtype=torch.long)])
    tracker._next_id += n
    tracker._pos = torch.cat([tracker._pos, positions.float()])
    tracker._age = torch.cat([tracker._age, torch.zeros(n, dtype=torch.long)])
    return n


class LKLossReason(enum.IntEnum):
    """Why an :class:`LKTracker` track ended (``reason`` of its output rows; ``NONE`` for live rows)."""

    #: the track is alive.
    NONE = 0
    #: OpenCV's LK did not converge (status 0) forward or backward.
    LK_FAILED = 1
    #: the backward track came back farther than ``fb_threshold`` from the start.
    FORWARD_BACKWARD = 2
    #: the track came closer than ``border`` pixels to the image edge.
    BORDER = 3


@dataclass
class LKTrackerOutput(TrackerOutput):
    """A :class:`~kornia_selc.TrackerOutput` with the LK front end's per-row ``reason`` and ``fb_error``.

    Attributes:
        reason: :class:`LKLossReason` codes :math:`(N,)` int64.
        fb_error: forward-backward error in pixels :math:`(N,)` (0 for new rows, ``inf`` where LK failed).
    """

    reason: torch.Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.long))
    fb_error: torch.Tensor = field(default_factory=lambda: torch.zeros(0))


class LKTracker:
    """OpenCV pyramidal Lucas-Kanade front end with the :class:`~kornia_selc.SELCTracker` interface.

    Frame to frame, each live track is followed by :func:`~kornia_selc.supervision.bidirectional_lk`
    (forward, then backward from the result); it is lost when LK fails, when the backward track comes back
    farther than ``fb_threshold`` pixels, or when it comes closer than ``border`` pixels to the edge. No
    RANSAC. The first frame starts ``points`` if given, else FAST corners (strongest first, ``min_distance``
    apart, at one threshold); ``redetect`` refills to ``max_points`` every frame. With ``detector`` (e.g.
    ``Redetector.from_config(tracker.config)``) the corners are the SELC tracker's own (its adaptive threshold
    and grid), so that the two front ends follow as many points on frames that give few corners.
    ``confidence`` is ``1 / (1 + fb_error)``.

    Args:
        max_points: most live tracks.
        points: ``(N,2)`` start points of the first frame (e.g. another tracker's), or ``None``.
        win_size: LK window side.
        levels: pyramid levels (OpenCV ``maxLevel = levels - 1``).
        fb_threshold: largest forward-backward error, pixels.
        border: tracks closer than this to the edge are lost; corners closer are not detected.
        min_distance: smallest distance between a new corner and any track (``None``: the SELC tracker's
            default for the resolution).
        fast_threshold: FAST threshold (0..255).
        redetect: refill with FAST corners every frame.
        detector: the corners of the first frame and the refill, a
            :class:`~kornia_selc.tracker.redetect.Redetector` (its ``border`` and ``min_distance`` replace the
            arguments of those names for detection; corners closer than ``border`` to the edge are dropped);
            ``None``: FAST at ``fast_threshold``.

    Example:
        >>> import numpy as np, skimage.data
        >>> lk = LKTracker(max_points=50)
        >>> image = skimage.data.camera()[:240, :320]
        >>> first = lk.update(image)
        >>> out = lk.update(np.roll(image, 2, axis=1))
        >>> int(first.new.sum()), bool(out.tracked.sum() > 40)
        (50, True)
    """

    def __init__(
        self,
        max_points: int = 500,
        points: Optional[torch.Tensor] = None,
        win_size: int = 21,
        levels: int = 3,
        fb_threshold: float = 1.0,
        border: int = 4,
        min_distance: Optional[float] = None,
        fast_threshold: int = 20,
        redetect: bool = True,
        detector: Optional[Redetector] = None,
    ) -> None:
        check_positive(max_points, "max_points", integer=True)
        check_positive(win_size, "win_size", integer=True)
        check_positive(levels, "levels", integer=True)
        check_positive(fb_threshold, "fb_threshold")
        check_positive(border, "border", integer=True, allow_zero=True)
        if min_distance is not None:
            check_positive(min_distance, "min_distance", allow_zero=True)
        check_positive(fast_threshold, "fast_threshold", integer=True)
        if points is not None:
            if not isinstance(points, torch.Tensor) or points.dim() != 2 or points.shape[-1] != 2:
                raise ShapeError(f"points must be an (N,2) tensor, got {getattr(points, 'shape', points)}")
        self.max_points = int(max_points)
        self.start_points = None if points is None else points.detach().cpu().to(torch.float32)
        self.win_size, self.levels, self.fb_threshold = int(win_size), int(levels), float(fb_threshold)
        self.border = int(border)
        self.min_distance = None if min_distance is None else float(min_distance)
        self.fast_threshold = int(fast_threshold)
        self.redetect = bool(redetect)
        detect = getattr(detector, "detect", None)
        if detector is not None and not callable(detect):
            raise DTypeError(f"detector must be a Redetector (with a detect method), got {type(detector).__name__}")
        self.detector = detector
        self.reset()

    def reset(self) -> None:
        """Forget every track (ids restart at 0)."""
        self._gray: Optional[np.ndarray] = None
        self._ids = torch.zeros(0, dtype=torch.long)
        self._pos = torch.zeros(0, 2)
        self._age = torch.zeros(0, dtype=torch.long)
        self._next_id = 0
        self._frame_index = -1
        if self.detector is not None:
            self.detector.reset()

    def _inside(self, points: torch.Tensor, height: int, width: int) -> torch.Tensor:
        b = self.border
        x, y = points[:, 0], points[:, 1]
        return torch.isfinite(points).all(dim=1) & (x >= b) & (x <= width - 1 - b) & (y >= b) & (y <= height - 1 - b)

    def _detect(self, gray: np.ndarray, count: int) -> torch.Tensor:
        from ..tracker import default_min_distance

        h, w = gray.shape
        existing = self._pos if self._pos.numel() else None
        if self.detector is not None:
            points = self.detector.detect(gray, existing, count).float()
            return points[self._inside(points, h, w)]
        distance = self.min_distance if self.min_distance is not None else default_min_distance(h, w)
        points, _ = detect_fast(gray, count + 64, distance, self.fast_threshold, existing=existing)
        points = points[self._inside(points, h, w)]
        return points[:count]

    def update(self, frame: Any) -> LKTrackerOutput:
        """Track the live points into ``frame`` (a frame as :class:`~kornia_selc.SELCTracker` takes it)."""
        gray = gray_u8(frame, "frame")[0]
        h, w = gray.shape
        self._frame_index += 1
        if self._gray is not None and gray.shape != self._gray.shape:
            raise ShapeError(f"frame size changed from {self._gray.shape} to {gray.shape}")
        lost_ids = torch.zeros(0, dtype=torch.long)
        lost_pos, lost_age = torch.zeros(0, 2), torch.zeros(0, dtype=torch.long)
        lost_reason, lost_fb = torch.zeros(0, dtype=torch.long), torch.zeros(0)
        fb = torch.zeros(0)
        if self._gray is not None and self._ids.numel():
            p1, valid, fb = bidirectional_lk(
                self._gray, gray, self._pos, win_size=self.win_size, levels=self.levels, fb_threshold=self.fb_threshold
            )
            p1, valid, fb = p1.cpu().float(), valid.cpu(), fb.cpu().float()
            inside = self._inside(p1, h, w)
            keep = valid & inside
            reason = torch.full_like(self._ids, int(LKLossReason.FORWARD_BACKWARD))
            reason[~torch.isfinite(fb)] = int(LKLossReason.LK_FAILED)
            reason[valid & ~inside] = int(LKLossReason.BORDER)
            lost_ids, lost_pos, lost_age = self._ids[~keep], self._pos[~keep], self._age[~keep] + 1
            lost_reason, lost_fb = reason[~keep], fb[~keep]
            self._ids, self._pos, self._age, fb = self._ids[keep], p1[keep], self._age[keep] + 1, fb[keep]
        tracked = int(self._ids.numel())
        new_pos = torch.zeros(0, 2)
        if self._frame_index == 0 and self.start_points is not None:
            new_pos = self.start_points[self._inside(self.start_points, h, w)][: self.max_points]
        elif self._frame_index == 0 or self.redetect:
            if self.max_points > tracked:
                new_pos = self._detect(gray, self.max_points - tracked)
        n_new = append_tracks(self, new_pos)
        self._gray = gray
        live_fb = torch.cat([fb, torch.zeros(n_new)])
        status = torch.cat(
            [
                torch.full((tracked,), int(TrackStatus.TRACKED), dtype=torch.uint8),
                torch.full((n_new,), int(TrackStatus.NEW), dtype=torch.uint8),
                torch.full((int(lost_ids.numel()),), int(TrackStatus.LOST), dtype=torch.uint8),
            ]
        )
        all_fb = torch.cat([live_fb, lost_fb])
        return LKTrackerOutput(
            ids=torch.cat([self._ids, lost_ids]),
            positions=torch.cat([self._pos, lost_pos]),
            status=status,
            confidence=1.0 / (1.0 + all_fb),
            age=torch.cat([self._age, lost_age]),
            frame_index=self._frame_index,
            reason=torch.cat([torch.zeros(int(self._ids.numel()), dtype=torch.long), lost_reason]),
            fb_error=all_fb,
        )

    __call__ = update
