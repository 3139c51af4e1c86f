"""Shared pieces of the losses: argument checks, reductions, distances and the cross similarity maps."""

from __future__ import annotations

import inspect
from typing import Any, Callable, ClassVar, Optional, Union, cast

import torch
from torch import nn

from .._checks import (
    check_descriptor_maps,
    check_finite,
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

#: What a thresholded loss returns: the loss, or the loss and its keep mask (``return_mask=True``).
MaskedOutput = Union[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]
#: What a weighted sum of terms returns: the loss, or the loss and its terms (``return_terms=True``).
TermsOutput = Union[torch.Tensor, tuple[torch.Tensor, dict[str, torch.Tensor]]]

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
    check_finite(points, name)
    return points


def check_pair(
    dense_a: object, dense_b: object, points_a: object, points_b: object
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Check ``dense_a (N,D,H,W)``, ``dense_b (N,D,H',W')`` and the positions ``(N,2)`` in their pixels."""
    dense_a = check_descriptor_maps(dense_a, "dense_a")
    dense_b = check_descriptor_maps(dense_b, "dense_b")
    if dense_a.shape[:2] != dense_b.shape[:2]:
        raise ShapeError(f"dense_a {tuple(dense_a.shape)} and dense_b {tuple(dense_b.shape)} must agree in N and D")
    n = dense_a.shape[0]
    points_a = check_points(points_a, "points_a", n)
    points_b = check_points(points_b, "points_b", n)
    check_same_device(("dense_a", dense_a), ("dense_b", dense_b), ("points_a", points_a), ("points_b", points_b))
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
    check_finite(points, name)
    return points


def check_threshold(value: Optional[float], name: str) -> None:
    if value is not None:
        check_positive(value, name)


def keep(error: torch.Tensor, threshold: Optional[float]) -> torch.Tensor:
    """Mask of the entries whose (detached) ``error`` is at most ``threshold`` (all of them for ``None``)."""
    if threshold is None:
        return torch.ones_like(error, dtype=torch.bool)
    return error.detach() <= threshold


def thresholded(error: torch.Tensor, threshold: Optional[float], reduction: str, return_mask: bool) -> Any:
    """Reduce ``error`` over the entries within ``threshold`` (the mis-track rule of Eq. 15-17)."""
    mask = keep(error, threshold)
    loss = reduce(error, reduction, mask)
    return (loss, mask) if return_mask else loss


def bind_settings(
    function: Callable[..., Any], settings: dict[str, Any], exclude: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Every keyword setting of ``function`` (its parameters with a default, less ``exclude``), updated by
    ``settings``.

    Raises:
        TypeError: a name in ``settings`` that is not a setting of ``function``.
    """
    defaults = {
        name: p.default
        for name, p in inspect.signature(function).parameters.items()
        if p.default is not inspect.Parameter.empty and name not in exclude
    }
    unknown = sorted(set(settings) - set(defaults))
    if unknown:
        raise TypeError(f"{function.__name__} has no setting {', '.join(unknown)}; its settings are {sorted(defaults)}")
    return {**defaults, **settings}


class LossModule(nn.Module):
    """Module form of a functional loss: ``XLoss(**settings)`` holds the keyword arguments of ``x_loss``.

    The settings are the function's defaults updated by the keyword arguments given here, checked once at
    construction (a wrong value raises the function's typed error, a wrong name a ``TypeError``); each call
    passes the tensors on to the function with them. Subclasses name the function and its settings check as
    class keywords: ``class XLoss(LossModule, function=x_loss, check=check_x_args)``.
    """

    #: The functional loss.
    function: ClassVar[Callable[..., Any]]
    #: Checks every setting of :attr:`function` (keyword arguments), raising its typed errors.
    check: ClassVar[Callable[..., None]]
    #: Optional tensor arguments of :attr:`function` (given per call, not settings).
    inputs: ClassVar[tuple[str, ...]] = ()

    def __init_subclass__(
        cls,
        function: Optional[Callable[..., Any]] = None,
        check: Optional[Callable[..., None]] = None,
        **kwargs: Any,
    ) -> None:
        super().__init_subclass__(**kwargs)
        if function is not None:
            cls.function = staticmethod(function)  # type: ignore[assignment]
        if check is not None:
            cls.check = staticmethod(check)  # type: ignore[assignment]

    def __init__(self, **settings: Any) -> None:
        super().__init__()
        self.settings = bind_settings(type(self).function, settings, type(self).inputs)
        type(self).check(**self.settings)

    def extra_repr(self) -> str:
        return ", ".join(f"{k}={v!r}" for k, v in self.settings.items())
