"""Re-detection: new FAST corners that refill the tracker to ``max_points``, away from the live tracks."""

from __future__ import annotations

from typing import Optional

import torch

from .._checks import check_positive
from ..detection import detect_fast
from ..frames import Frame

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
    """FAST corners (OpenCV, with NMS, :func:`kornia_selc.detection.detect_fast`), strongest first, at least
    ``min_distance`` pixels from each other and from the live tracks, and ``border`` pixels inside the image,
    as VINS front ends refill their tracks.

    Args:
        threshold: FAST threshold (0..255 scale).
        border: no corner closer than this to the image edge (pixels).
        min_distance: smallest distance in pixels; ``None``: :func:`default_min_distance` of the frame.

    Example:
        >>> import numpy as np, skimage.data
        >>> from kornia_selc.frames import Frame
        >>> frame = Frame.from_input(skimage.data.camera(), 1, None, torch.float32)
        >>> Redetector(20, 4)(frame, None, 10).shape
        torch.Size([10, 2])
    """

    def __init__(self, threshold: int, border: int, min_distance: Optional[float] = None) -> None:
        self.threshold = int(threshold)
        self.border = int(border)
        self.min_distance = min_distance

    def __call__(self, frame: Frame, existing: Optional[torch.Tensor], count: int) -> torch.Tensor:
        """Up to ``count`` corners ``(Q,2)`` of ``frame`` (image pixels, the frame's device and dtype)."""
        image = frame.image
        h, w = frame.size
        b = self.border
        if count <= 0 or h - 2 * b < 7 or w - 2 * b < 7:
            return image.new_zeros((0, 2))
        gray = frame.gray_u8()[b : h - b, b : w - b]
        near = None if existing is None or existing.numel() == 0 else (existing.float().cpu().numpy() - b)
        spacing = self.min_distance if self.min_distance is not None else default_min_distance(h, w)
        points, _ = detect_fast(gray, count, spacing, self.threshold, nms=True, existing=near)
        return points.to(image.device, image.dtype) + b
