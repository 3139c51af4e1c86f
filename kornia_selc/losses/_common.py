"""Shared pieces of the losses: argument checks, reductions, distances and the cross similarity maps."""

from __future__ import annotations

from typing import Optional, cast

import torch

from .._checks import (
    check_descriptor_maps,
    check_floating,
    check_odd_positive,
    check_positive,
    check_same_device,
    check_tensor,
)
from ..errors import ShapeError, ValueRangeError
from ..matching import sample_descriptors, similarity_map
from ..refine import soft_argmax_refine

REDUCTIONS = ("mean", "sum", "none")

#: Defaults shared with the tracker's read-out, so that training shapes the peak the tracker reads.
WINDOW = 5
TEMPERATURE = 0.02


def check_reduction(reduction: str, allowed: tuple[str, ...] = REDUCTIONS) -> None:
    if reduction not in allowed:
        raise ValueRangeError(f"reduction must be one of {allowed}, got {reduction!r}")


def check_window(window: Optional[int], name: str = "window") -> None:
    if window is not None:
        check_odd_positive(window, name)


def reduce(loss: torch.Tensor, reduction: str, mask: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Reduce ``loss`` as kornia does; with ``mask`` only the kept entries count and dropped ones read 0.

    ``"mean"`` of nothing is 0 (not NaN), so a batch whose pairs were all dropped still backpropagates.
    """
    if mask is not None:
        loss = torch.where(mask, loss, torch.zeros_like(loss))
    if reduction == "none":
        return loss
    total = loss.sum()
    if reduction == "sum":
        return total
    count = loss.numel() if mask is None else int(mask.sum())
    return total / max(count, 1)


def attach(loss: torch.Tensor, *inputs: torch.Tensor) -> torch.Tensor:
    """Keep an empty ``loss`` (no points) attached to the graph of ``inputs``.

    The core samplers return fresh zeros for zero points, so without this link ``backward()`` on a batch
    without points would fail; a non-empty ``loss`` is returned unchanged.
    """
    if loss.numel() > 0:
        return loss
    return loss + sum((t.sum() for t in inputs), loss.new_zeros(())) * 0.0


def distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Euclidean distance along the last axis, with a finite gradient at zero distance."""
    return torch.sqrt(((a - b) ** 2).sum(dim=-1) + torch.finfo(a.dtype).tiny)


def locate(similarity: torch.Tensor, window: Optional[int], temperature: float) -> torch.Tensor:
    """Differentiable peak position of each map (:func:`~kornia_selc.soft_argmax_refine`)."""
    return cast(torch.Tensor, soft_argmax_refine(similarity, window, temperature))


def check_points(points: object, name: str, num: int) -> torch.Tensor:
    points = check_tensor(points, name)
    if points.shape != (num, 2):
        raise ShapeError(f"{name} must have shape ({num},2) (x, y patch pixels), got {tuple(points.shape)}")
    check_floating(points, name)
    return points


def check_pair(
    dense_a: object, dense_b: object, points_a: object, points_b: object
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Check ``dense_a (N,D,H,W)``, ``dense_b (N,D,H',W')`` and the positions ``(N,2)`` in their pixels."""
    dense_a = check_descriptor_maps(dense_a, "dense_a")
    dense_b = check_descriptor_maps(dense_b, "dense_b")
    if dense_a.shape[:2] != dense_b.shape[:2]:
        raise ShapeError(
            f"dense_a {tuple(dense_a.shape)} and dense_b {tuple(dense_b.shape)} must agree in N and D"
        )
    n = dense_a.shape[0]
    points_a = check_points(points_a, "points_a", n)
    points_b = check_points(points_b, "points_b", n)
    check_same_device(
        ("dense_a", dense_a), ("dense_b", dense_b), ("points_a", points_a), ("points_b", points_b)
    )
    return dense_a, dense_b, points_a.to(dense_a.dtype), points_b.to(dense_a.dtype)


def cross_similarity(
    dense_a: torch.Tensor, dense_b: torch.Tensor, points_a: torch.Tensor, points_b: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Similarity maps of Eq. 1 in both directions.

    Returns:
        ``sim_b (N,H',W')``: the descriptor of ``points_a`` (sampled from ``dense_a``) against ``dense_b``,
        whose true peak is ``points_b``; and ``sim_a (N,H,W)``: the descriptor of ``points_b`` against
        ``dense_a``, whose true peak is ``points_a``.
    """
    sim_b = similarity_map(dense_b, sample_descriptors(dense_a, points_a))
    sim_a = similarity_map(dense_a, sample_descriptors(dense_b, points_b))
    return sim_b, sim_a


def check_stack(dense: object, name: str) -> torch.Tensor:
    """Check a ``(N,M,D,P,P)`` stack of square dense maps (``M`` patches per point)."""
    dense = check_tensor(dense, name)
    if dense.dim() != 5:
        raise ShapeError(f"{name} must have shape (N,M,D,P,P), got {tuple(dense.shape)}")
    check_floating(dense, name)
    if dense.shape[-1] != dense.shape[-2]:
        raise ShapeError(f"{name} must hold square maps (P,P), got {tuple(dense.shape)}")
    return dense


def check_stack_points(points: object, name: str, lead: tuple[int, ...]) -> torch.Tensor:
    points = check_tensor(points, name)
    if tuple(points.shape) != (*lead, 2):
        raise ShapeError(f"{name} must have shape {(*lead, 2)}, got {tuple(points.shape)}")
    check_floating(points, name)
    return points


def check_threshold(value: Optional[float], name: str) -> None:
    if value is not None:
        check_positive(value, name)
