"""A real image pair with exact truth: scikit-image's rectified stereo pair with ground-truth disparity.

``skimage.data.stereo_motorcycle()`` is the *Motorcycle* scene of the Middlebury 2014 stereo benchmark,
downsampled by 4 (741x500): a rectified left / right pair and the left view's ground-truth disparity in
pixels of these images. Checked against the images (OpenCV template matching at 137 corners of the left
image, normalised cross-correlation above 0.9, sub-pixel peak): the point ``(x, y)`` of the left image is
``(x - d(x, y), y)`` in the right image, ``d`` read at the *left* pixel, to a median 0.15 px (96 % within
1 px); reading ``d`` at the right pixel instead is off by a median 1.8 px. Pixels without truth hold
``inf`` (7.3 % of the image; scikit-image's documentation says NaN). Disparities range from 7 to 60 px.

:func:`stereo_motorcycle` returns a :class:`StereoPair`: both images as ``(C,H,W)`` tensors, the disparity,
its validity mask, and :meth:`StereoPair.true_points`, the true position in the right image of any point of
the left one, with a mask of the points whose truth is reliable: disparity known at the four pixels around
it and smooth there (no depth edge in between), the point not hidden in the right view by a nearer surface,
and its match inside the right image. This is what the "Fast + X" evaluation needs (keypoints of the left
image, their true positions in the right one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .._checks import check_floating, check_tensor
from ..errors import ShapeError
from ..frames import as_image
from .photos import convert_image

__all__ = ["StereoPair", "stereo_motorcycle"]

#: Largest disparity difference between the four pixels around a point for its truth to count (pixels).
SMOOTH_DISPARITY = 1.0


@dataclass
class StereoPair:
    """A rectified stereo pair with the left view's disparity (see the module notes for the convention).

    Attributes:
        image0: the left image ``(C,H,W)`` float32 in [0, 1].
        image1: the right image ``(C,H,W)``.
        disparity: ``(H,W)`` float32 pixels, left-image indexed; NaN where unknown.
        valid: ``(H,W)`` bool, where the disparity is known.
        occluded: ``(H,W)`` bool, left pixels hidden in the right view by a nearer surface.
        name: the pair's name.
    """

    image0: torch.Tensor
    image1: torch.Tensor
    disparity: torch.Tensor
    valid: torch.Tensor
    occluded: torch.Tensor
    name: str = "motorcycle"

    def true_points(self, points0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """True positions in the right image of points of the left image: ``(x - d(x, y), y)``.

        ``d`` is interpolated bilinearly between the four pixels around each point. A point's truth is
        reliable (``valid``) when those four disparities are known and within :data:`SMOOTH_DISPARITY`
        pixels of each other, the point is inside the left image and not occluded in the right one, and its
        match lies inside the right image.

        Args:
            points0: ``(N,2)`` or ``(B,N,2)`` floating point (x, y) pixels of the left image.

        Returns:
            ``(points1, valid)`` with the shape of ``points0`` and its leading shape; ``points1`` has the
            points' dtype and device (NaN where the disparity is unknown).
        """
        points0 = check_tensor(points0, "points0")
        check_floating(points0, "points0")
        if points0.dim() not in (2, 3) or points0.shape[-1] != 2:
            raise ShapeError(f"points0 must have shape (N,2) or (B,N,2) (x, y), got {tuple(points0.shape)}")
        p = points0.detach().cpu().to(torch.float64).reshape(-1, 2).numpy()
        disp = self.disparity.numpy().astype(np.float64)
        h, w = disp.shape
        x, y = p[:, 0], p[:, 1]
        inside = np.isfinite(p).all(axis=1) & (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
        xs, ys = np.where(inside, x, 0.0), np.where(inside, y, 0.0)
        x0 = np.clip(np.floor(xs).astype(int), 0, w - 2)
        y0 = np.clip(np.floor(ys).astype(int), 0, h - 2)
        fx, fy = xs - x0, ys - y0
        corners = np.stack([disp[y0, x0], disp[y0, x0 + 1], disp[y0 + 1, x0], disp[y0 + 1, x0 + 1]], axis=1)
        weights = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)
        known = np.isfinite(corners).all(axis=1)
        safe = np.where(np.isfinite(corners), corners, 0.0)
        d = np.where(known, (safe * weights).sum(axis=1), np.nan)
        smooth = known & (np.ptp(safe, axis=1) <= SMOOTH_DISPARITY)
        hidden = self.occluded.numpy()[np.round(ys).astype(int), np.round(xs).astype(int)]
        x1 = x - d
        valid = inside & smooth & ~hidden & (x1 >= 0) & (x1 <= w - 1)
        out = np.stack([x1, y], axis=1)
        points1 = torch.from_numpy(out).to(points0.device, points0.dtype).reshape(points0.shape)
        return points1, torch.from_numpy(valid).to(points0.device).reshape(points0.shape[:-1])


def _occlusion(disparity: np.ndarray) -> np.ndarray:
    """Left pixels whose right-view position is taken by a nearer surface (a disparity larger by > 1 px)."""
    h, w = disparity.shape
    known = np.isfinite(disparity)
    target = np.round(np.arange(w)[None, :] - np.where(known, disparity, 0.0)).astype(int)
    usable = known & (target >= 0) & (target < w)
    nearest = np.full((h, w), -np.inf)
    rows = np.repeat(np.arange(h)[:, None], w, axis=1)
    np.maximum.at(nearest, (rows[usable], target[usable]), disparity[usable])
    front = np.full((h, w), -np.inf)
    front[usable] = nearest[rows[usable], target[usable]]
    return usable & (front > disparity + 1.0)


def stereo_motorcycle(color: bool = False) -> StereoPair:
    """scikit-image's rectified *Motorcycle* pair (Middlebury 2014, 741x500) with its ground truth.

    Args:
        color: RGB ``(3,H,W)`` images instead of grayscale ``(1,H,W)``.

    Returns:
        A :class:`StereoPair` (``disparity`` is NaN where the benchmark has no truth).

    Example:
        >>> import torch
        >>> from kornia_selc.data import stereo_motorcycle
        >>> pair = stereo_motorcycle()
        >>> pair.image0.shape, round(float(pair.valid.float().mean()), 3)
        (torch.Size([1, 500, 741]), 0.927)
        >>> points1, ok = pair.true_points(torch.tensor([[300.0, 300.0]]))
        >>> bool(ok[0]), [round(v, 2) for v in points1[0].tolist()]  # same row, 48.1 px to the left
        (True, [251.9, 300.0])
    """
    from skimage import data

    left, right, disparity = data.stereo_motorcycle()
    disp = np.asarray(disparity, np.float32).copy()
    disp[~np.isfinite(disp)] = np.nan
    valid = np.isfinite(disp)
    return StereoPair(
        image0=as_image(convert_image(left, color), "image0")[0],
        image1=as_image(convert_image(right, color), "image1")[0],
        disparity=torch.from_numpy(disp),
        valid=torch.from_numpy(valid),
        occluded=torch.from_numpy(_occlusion(disp)),
    )
