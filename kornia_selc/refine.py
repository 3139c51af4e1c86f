"""Differentiable sub-pixel peak of a similarity map: soft-argmax in a window around the arg-max."""

from __future__ import annotations

from typing import Optional, Union, cast

import torch
from torch import nn

from ._checks import check_bool, check_choice, check_odd_positive, check_positive, check_similarity_maps
from ._graph import eager_cache

__all__ = ["SUBPIXEL_METHODS", "SoftArgmaxRefine", "quadratic_refine", "refine_peaks", "soft_argmax_refine"]

#: Sub-pixel peak methods of :func:`refine_peaks`.
SUBPIXEL_METHODS = ("soft", "quadratic")


def soft_argmax_refine(
    similarity: torch.Tensor,
    window: Optional[int] = 5,
    temperature: float = 0.02,
    return_spread: bool = False,
) -> Union[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
    r"""Sub-pixel position of the peak of each similarity map.

    The integer arg-max picks the window (no gradient through the choice); inside the ``window x window``
    neighbourhood the positions are averaged with weights
    :math:`\operatorname{softmax}((s - s_{\max}) / t)`, so the result is differentiable with respect to the
    similarity values. Cells of the window that fall outside the map get zero weight. With ``window=None``
    the soft-argmax runs over the whole map.

    Args:
        similarity: maps :math:`(M,H,W)`.
        window: odd side of the refinement window, or ``None`` for the whole map.
        temperature: softmax temperature ``t > 0``; lower is closer to the hard arg-max.
        return_spread: also return the spread (weighted standard deviation, in map pixels), an uncertainty.

    Returns:
        positions :math:`(M,2)` as (x, y) map pixels, and with ``return_spread`` the spread :math:`(M,)`.

    Example:
        >>> sim = torch.zeros(1, 9, 9)
        >>> sim[0, 4, 5] = 1.0
        >>> sim[0, 4, 6] = 1.0
        >>> soft_argmax_refine(sim)
        tensor([[5.5000, 4.0000]])
    """
    similarity = check_similarity_maps(similarity)
    if window is not None:
        check_odd_positive(window, "window")
    check_positive(temperature, "temperature")
    check_bool(return_spread, "return_spread")
    m, h, w = similarity.shape
    dev, dt = similarity.device, similarity.dtype
    if m == 0 or h == 0 or w == 0:
        pos = similarity.new_zeros((m, 2))
        return (pos, similarity.new_zeros((m,))) if return_spread else pos
    flat = similarity.reshape(m, h * w)
    if window is None:
        ys, xs = torch.meshgrid(
            torch.arange(h, device=dev, dtype=dt), torch.arange(w, device=dev, dtype=dt), indexing="ij"
        )
        cand_x = xs.reshape(1, -1).expand(m, -1)
        cand_y = ys.reshape(1, -1).expand(m, -1)
        values = flat
        inside = torch.ones_like(flat, dtype=torch.bool)
    else:
        idx = flat.detach().argmax(dim=1)
        ay, ax = idx // w, idx % w
        dy, dx = _window_offsets(int(window), dev)
        iy = ay[:, None] + dy
        ix = ax[:, None] + dx
        inside = (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)
        gather = (iy.clamp(0, h - 1) * w + ix.clamp(0, w - 1)).long()
        values = torch.gather(flat, 1, gather)
        cand_x, cand_y = ix.to(dt), iy.to(dt)
    masked = values.masked_fill(~inside, float("-inf"))  # (-inf - peak) / t stays -inf: zero weight outside
    logits = (masked - masked.detach().amax(dim=1, keepdim=True)) / temperature
    weights = torch.softmax(logits, dim=1)
    px = (weights * cand_x).sum(dim=1)
    py = (weights * cand_y).sum(dim=1)
    pos = torch.stack([px, py], dim=-1)
    if not return_spread:
        return pos
    var = (weights * ((cand_x - px[:, None]) ** 2 + (cand_y - py[:, None]) ** 2)).sum(dim=1)
    return pos, torch.sqrt(var + torch.finfo(dt).eps)


@eager_cache(maxsize=16)
def _window_offsets(window: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """Row and column offsets ``(1, window**2)`` of the cells of a ``window x window`` window, row-major.

    Example:
        >>> _window_offsets(3, torch.device("cpu"))[1]
        tensor([[-1,  0,  1, -1,  0,  1, -1,  0,  1]])
    """
    with torch.inference_mode(False):  # cached: usable outside inference mode when first made inside it
        r = window // 2
        d = torch.arange(-r, r + 1, device=device)
        dy, dx = torch.meshgrid(d, d, indexing="ij")
        return dy.reshape(1, -1), dx.reshape(1, -1)


class SoftArgmaxRefine(nn.Module):
    r"""Module form of :func:`soft_argmax_refine`.

    Args:
        window: odd side of the refinement window around the arg-max (default 5), ``None`` for the whole map.
        temperature: softmax temperature (default 0.02 for cosine similarities in [-1, 1]).
        return_spread: also return the spread.

    Shape:
        - similarity: :math:`(M,H,W)`
        - output: :math:`(M,2)` (x, y), and :math:`(M,)` spread when asked.

    Example:
        >>> refine = SoftArgmaxRefine(window=3, temperature=0.1)
        >>> sim = torch.rand(4, 16, 16, requires_grad=True)
        >>> refine(sim).sum().backward()
        >>> sim.grad.shape
        torch.Size([4, 16, 16])
    """

    def __init__(self, window: Optional[int] = 5, temperature: float = 0.02, return_spread: bool = False) -> None:
        super().__init__()
        if window is not None:
            check_odd_positive(window, "window")
        check_positive(temperature, "temperature")
        self.window = window
        self.temperature = float(temperature)
        self.return_spread = return_spread

    def forward(self, similarity: torch.Tensor) -> Union[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        return soft_argmax_refine(similarity, self.window, self.temperature, self.return_spread)

    def extra_repr(self) -> str:
        return f"window={self.window}, temperature={self.temperature}, return_spread={self.return_spread}"


def quadratic_refine(similarity: torch.Tensor) -> torch.Tensor:
    r"""Sub-pixel peak by fitting a parabola through the arg-max and its 4-neighbours, per axis.

    The offset along x is :math:`(s_{-1} - s_{+1}) / (2 (s_{-1} - 2 s_0 + s_{+1}))`, clamped to half a pixel,
    and likewise along y. Differentiable in the similarity values; the classic sub-pixel estimator of
    correlation peaks, sharper than :func:`soft_argmax_refine` for hand-crafted descriptors.

    Args:
        similarity: maps :math:`(M,H,W)`.

    Returns:
        positions :math:`(M,2)`, (x, y) map pixels.

    Example:
        >>> xs = torch.arange(9.0)
        >>> sim = -((xs.view(1, 1, 9) - 4.3) ** 2 + (xs.view(1, 9, 1) - 3.8) ** 2)
        >>> quadratic_refine(sim)
        tensor([[4.3000, 3.8000]])
    """
    similarity = check_similarity_maps(similarity)
    m, h, w = similarity.shape
    if m == 0 or h == 0 or w == 0:
        return similarity.new_zeros((m, 2))
    flat = similarity.reshape(m, h * w)
    idx = flat.detach().argmax(dim=1)
    ay, ax = idx // w, idx % w

    def at(yy: torch.Tensor, xx: torch.Tensor) -> torch.Tensor:
        return torch.gather(flat, 1, (yy.clamp(0, h - 1) * w + xx.clamp(0, w - 1))[:, None])[:, 0]

    def offset(lo: torch.Tensor, mid: torch.Tensor, hi: torch.Tensor, ok: torch.Tensor) -> torch.Tensor:
        denom = lo - 2 * mid + hi
        safe = ok & (denom < -1e-12)
        off = (lo - hi) / (2 * torch.where(safe, denom, -torch.ones_like(denom)))
        return torch.where(safe, off.clamp(-0.5, 0.5), torch.zeros_like(off))

    s0 = at(ay, ax)
    okx = (ax > 0) & (ax < w - 1)
    oky = (ay > 0) & (ay < h - 1)
    dx = offset(at(ay, ax - 1), s0, at(ay, ax + 1), okx)
    dy = offset(at(ay - 1, ax), s0, at(ay + 1, ax), oky)
    return torch.stack([ax.to(similarity.dtype) + dx, ay.to(similarity.dtype) + dy], dim=-1)


def refine_peaks(
    similarity: torch.Tensor, method: str = "soft", window: Optional[int] = 5, temperature: float = 0.02
) -> torch.Tensor:
    """Sub-pixel peak of each map by ``method``: ``"soft"`` (:func:`soft_argmax_refine` with ``window`` and
    ``temperature``) or ``"quadratic"`` (:func:`quadratic_refine`).

    Returns:
        positions :math:`(M,2)`, (x, y) map pixels.

    Example:
        >>> sim = torch.zeros(1, 9, 9)
        >>> sim[0, 4, 5] = 1.0
        >>> refine_peaks(sim, "quadratic")
        tensor([[5., 4.]])
    """
    check_choice(method, "method", SUBPIXEL_METHODS)
    if method == "quadratic":
        return quadratic_refine(similarity)
    return cast(torch.Tensor, soft_argmax_refine(similarity, window, temperature))
