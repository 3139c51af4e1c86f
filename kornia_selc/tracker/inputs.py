"""Checks of what a caller gives :meth:`SELCTracker.update <kornia_selc.SELCTracker.update>` besides the frame:
the predicted positions of the live tracks and the points to start."""

from __future__ import annotations

import numpy as np
import torch

from .._checks import check_floating, check_tensor
from ..errors import DeviceError, DTypeError, ShapeError, ValueRangeError

__all__ = ["check_points", "check_predicted"]


def _floating_tensor(value: object, name: str, like: torch.Tensor) -> torch.Tensor:
    """``value`` (a float tensor on ``like``'s device, or a float numpy array) as a tensor there."""
    device = like.device
    if isinstance(value, np.ndarray):
        if not np.issubdtype(value.dtype, np.floating):
            raise DTypeError(f"{name} must be a floating point array, got dtype {value.dtype}")
        value = torch.from_numpy(np.ascontiguousarray(value)).to(device)
    value = check_tensor(value, name)
    check_floating(value, name)
    if value.device != device:
        raise DeviceError(f"{name} is on {value.device} but the tracks are on {device}")
    return value


def check_predicted(predicted: object, k: int, like: torch.Tensor) -> torch.Tensor:
    """The caller's search centres of the ``k`` live tracks, :math:`(K,2)` in ``like``'s device and dtype.

    Example:
        >>> check_predicted(np.zeros((2, 2)), 2, torch.zeros(0, 2)).shape
        torch.Size([2, 2])
    """
    predicted = _floating_tensor(predicted, "predicted", like)
    if predicted.shape != (k, 2):
        raise ShapeError(
            f"predicted must have shape ({k},2), one row per live track in the order of tracker.ids, "
            f"got {tuple(predicted.shape)}"
        )
    return predicted.to(like.dtype)


def check_points(points: object, like: torch.Tensor) -> torch.Tensor:
    """The caller's start points as an :math:`(N,2)` tensor in ``like``'s device and dtype (``(1,N,2)`` too).

    Example:
        >>> check_points(torch.ones(1, 3, 2), torch.zeros(0, 2)).shape
        torch.Size([3, 2])
    """
    points = _floating_tensor(points, "points", like)
    if points.dim() == 3 and points.shape[0] == 1:
        points = points[0]
    if points.dim() != 2 or points.shape[-1] != 2:
        raise ShapeError(f"points must have shape (N,2) or (1,N,2) (x, y), got {tuple(points.shape)}")
    if not bool(torch.isfinite(points).all()):
        row = int((~torch.isfinite(points).all(dim=1)).nonzero()[0, 0])
        raise ValueRangeError(f"points must be finite, row {row} is {points[row].tolist()}")
    return points.to(like.dtype)
