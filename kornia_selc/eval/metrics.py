"""Matching accuracy: MMA and recall at pixel thresholds (D2-Net's HPatches protocol, paper Sec. VI-C).

For one image pair, every keypoint of the first image has a true position in the second (from the
ground-truth homography) and, when the method returns it, a predicted one. With ``e`` the distance between the
two:

- **MMA@t** (mean matching accuracy) is the share of *returned* points with ``e <= t``. A pair where the
  method returns nothing scores 0 (D2-Net's code would produce NaN there), so returning nothing is never
  rewarded. Returned points whose true position lies outside the second image still count: a method should not
  return them.
- **recall@t** is the share of *all keypoints whose true position lies inside the second image* that are
  returned with ``e <= t``. Keypoints that leave the image are not in its denominator, because no method can
  place them; a pair with no such keypoint has no recall (NaN) and is left out of the mean.

Both are averaged over pairs (the D2-Net convention: each pair weighs the same whatever its keypoint count).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import torch

from .._checks import check_keypoints, check_number, check_positive, check_same_device, check_tensor
from ..errors import DTypeError, ShapeError, ValueRangeError

__all__ = [
    "DEFAULT_THRESHOLDS",
    "MatchingAccuracy",
    "matching_accuracy",
    "points_in_image",
]

#: Pixel thresholds of the HPatches protocol (MMA@1 .. MMA@10).
DEFAULT_THRESHOLDS: tuple[int, ...] = tuple(range(1, 11))


def _check_thresholds(thresholds: Sequence[float]) -> tuple[float, ...]:
    if isinstance(thresholds, (str, bytes, torch.Tensor)) or not isinstance(thresholds, Sequence):
        raise DTypeError(f"thresholds must be a sequence of numbers, got {type(thresholds).__name__}")
    values = tuple(check_number(t, "thresholds") for t in thresholds)
    if not values:
        raise ValueRangeError("thresholds must hold at least one value")
    if any(not math.isfinite(t) or t < 0 for t in values):
        raise ValueRangeError(f"thresholds must be finite and >= 0, got {values}")
    return values


def _check_mask(mask: object, name: str, shape: torch.Size) -> torch.Tensor:
    mask = check_tensor(mask, name)
    if mask.dtype != torch.bool:
        raise DTypeError(f"{name} must be a bool tensor, got dtype {mask.dtype}")
    if mask.shape != shape:
        raise ShapeError(f"{name} must have shape {tuple(shape)}, got {tuple(mask.shape)}")
    return mask


def points_in_image(points: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Whether each point lies inside an image of ``height x width`` pixels (pixel centres ``0 .. W-1``).

    Example:
        >>> points_in_image(torch.tensor([[[0.0, 0.0], [9.0, 3.5], [10.0, 2.0]]]), 5, 10)
        tensor([[ True,  True, False]])
    """
    points = check_keypoints(points, "points")
    check_positive(height, "height", integer=True)
    check_positive(width, "width", integer=True)
    x, y = points[..., 0], points[..., 1]
    finite = torch.isfinite(points).all(dim=-1)
    return finite & (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)


def matching_accuracy(
    points1: torch.Tensor,
    target1: torch.Tensor,
    valid: Optional[torch.Tensor] = None,
    in_view: Optional[torch.Tensor] = None,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
) -> dict[str, torch.Tensor]:
    r"""MMA and recall of one batch of image pairs at each pixel threshold (see the module notes).

    Args:
        points1: predicted positions in the second image :math:`(B,N,2)`; entries where ``valid`` is
            ``False`` are ignored (they may be NaN).
        target1: true positions :math:`(B,N,2)`.
        valid: :math:`(B,N)` bool, the points the method returned (default: all).
        in_view: :math:`(B,N)` bool, the points whose true position lies inside the second image (default:
            all); they form recall's denominator.
        thresholds: pixel thresholds ``t``; a point is correct at ``t`` when its error is ``<= t``.

    Returns:
        dict with ``mma (B,T)``, ``recall (B,T)`` (NaN for a pair with no point in view), ``errors (B,N)``
        (``inf`` where not returned), ``num_returned (B,)`` and ``num_in_view (B,)``, float64.

    Example:
        >>> target = torch.zeros(1, 3, 2)
        >>> pred = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [0.0, 4.0]]])
        >>> matching_accuracy(pred, target, thresholds=(1, 3, 5))["mma"]
        tensor([[0.3333, 0.6667, 1.0000]], dtype=torch.float64)
    """
    points1 = check_keypoints(points1, "points1")
    target1 = check_keypoints(target1, "target1", batch=points1.shape[0], num=points1.shape[1])
    check_same_device(("points1", points1), ("target1", target1))
    ts = _check_thresholds(thresholds)
    b, n = points1.shape[:2]
    device = points1.device
    valid = torch.ones(b, n, dtype=torch.bool, device=device) if valid is None else valid
    in_view = torch.ones(b, n, dtype=torch.bool, device=device) if in_view is None else in_view
    valid = _check_mask(valid, "valid", points1.shape[:2])
    in_view = _check_mask(in_view, "in_view", points1.shape[:2])
    check_same_device(("points1", points1), ("valid", valid), ("in_view", in_view))

    err = (points1.to(torch.float64) - target1.to(torch.float64)).norm(dim=-1)
    returned = valid & torch.isfinite(err)
    err = torch.where(returned, err, torch.full_like(err, math.inf))
    thr = torch.tensor(ts, dtype=torch.float64, device=device)
    correct = err[:, :, None] <= thr  # (B,N,T)
    num_returned = returned.sum(dim=1).to(torch.float64)
    num_in_view = in_view.sum(dim=1).to(torch.float64)
    hits = correct.sum(dim=1).to(torch.float64)  # (B,T)
    mma = torch.where(num_returned[:, None] > 0, hits / num_returned.clamp(min=1)[:, None], torch.zeros_like(hits))
    hits_in_view = (correct & in_view[:, :, None]).sum(dim=1).to(torch.float64)
    recall = torch.where(
        num_in_view[:, None] > 0,
        hits_in_view / num_in_view.clamp(min=1)[:, None],
        torch.full_like(hits, math.nan),
    )
    return {
        "mma": mma,
        "recall": recall,
        "errors": err,
        "num_returned": num_returned,
        "num_in_view": num_in_view,
    }


class MatchingAccuracy:
    """Running MMA / recall over many image pairs: :func:`matching_accuracy` per pair, averaged over pairs.

    Args:
        thresholds: pixel thresholds (default 1..10).

    Example:
        >>> acc = MatchingAccuracy(thresholds=(1, 3, 5))
        >>> target = torch.zeros(1, 3, 2)
        >>> acc.update(torch.tensor([[[0.0, 0.0], [2.0, 0.0], [0.0, 4.0]]]), target)
        >>> acc.update(target, target, valid=torch.tensor([[True, False, False]]))
        >>> summary = acc.compute()
        >>> [round(v, 4) for v in summary["mma"]], [round(v, 4) for v in summary["recall"]]
        ([0.6667, 0.8333, 1.0], [0.3333, 0.5, 0.6667])
    """

    def __init__(self, thresholds: Sequence[float] = DEFAULT_THRESHOLDS) -> None:
        self.thresholds = _check_thresholds(thresholds)
        self.reset()

    def reset(self) -> None:
        """Forget every pair seen so far."""
        self._mma: list[torch.Tensor] = []
        self._recall: list[torch.Tensor] = []
        self._returned: list[torch.Tensor] = []
        self._in_view: list[torch.Tensor] = []
        self._keypoints: list[int] = []

    @property
    def num_pairs(self) -> int:
        """Number of pairs accumulated."""
        return sum(m.shape[0] for m in self._mma)

    def update(
        self,
        points1: torch.Tensor,
        target1: torch.Tensor,
        valid: Optional[torch.Tensor] = None,
        in_view: Optional[torch.Tensor] = None,
    ) -> None:
        """Add a batch of pairs (same arguments as :func:`matching_accuracy`)."""
        res = matching_accuracy(points1, target1, valid, in_view, self.thresholds)
        self._mma.append(res["mma"].cpu())
        self._recall.append(res["recall"].cpu())
        self._returned.append(res["num_returned"].cpu())
        self._in_view.append(res["num_in_view"].cpu())
        self._keypoints.extend([points1.shape[1]] * points1.shape[0])

    def compute(self) -> dict[str, object]:
        """Means over the pairs so far.

        Returns:
            dict with ``thresholds``, ``mma`` and ``recall`` (lists, one value per threshold; NaN when no pair
            was added), ``num_pairs``, ``mean_keypoints``, ``mean_returned`` and ``mean_in_view`` (per pair).
        """
        t = len(self.thresholds)
        if not self._mma:
            nan = [math.nan] * t
            return {
                "thresholds": list(self.thresholds),
                "mma": nan,
                "recall": list(nan),
                "num_pairs": 0,
                "mean_keypoints": math.nan,
                "mean_returned": math.nan,
                "mean_in_view": math.nan,
            }
        mma = torch.cat(self._mma).mean(dim=0)
        recall = torch.cat(self._recall).nanmean(dim=0)
        return {
            "thresholds": list(self.thresholds),
            "mma": [float(v) for v in mma],
            "recall": [float(v) for v in recall],
            "num_pairs": self.num_pairs,
            "mean_keypoints": float(sum(self._keypoints) / len(self._keypoints)),
            "mean_returned": float(torch.cat(self._returned).mean()),
            "mean_in_view": float(torch.cat(self._in_view).mean()),
        }
