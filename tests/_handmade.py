"""A fixed, hand-made dense descriptor for tests that need no training.

Each pixel's descriptor is its Gaussian-smoothed ``k x k`` neighbourhood (sampled every ``step`` pixels)
minus the neighbourhood mean, L2-normalised: correlating two such maps is local normalised
cross-correlation, whose peaks are smooth enough for sub-pixel refinement. It is a fixed filter bank
(one shifted delta per channel after a Gaussian), implemented with ``conv2d``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import nn

if TYPE_CHECKING:
    from kornia_selc import SELCTracker
    from kornia_selc.tracker import FrameMatches


def _bank(size: int, step: int, sigma: float) -> torch.Tensor:
    r = int(3 * sigma + 0.5)
    ax = torch.arange(-r, r + 1, dtype=torch.float64)
    g1 = torch.exp(-(ax**2) / (2 * sigma * sigma))
    g = torch.outer(g1, g1)
    g = g / g.sum()
    half = (size // 2) * step
    full = 2 * (half + r) + 1
    filters = []
    for iy in range(size):
        for ix in range(size):
            f = torch.zeros(full, full, dtype=torch.float64)
            cy, cx = iy * step + r, ix * step + r
            f[cy - r : cy + r + 1, cx - r : cx + r + 1] = g
            filters.append(f)
    bank = torch.stack(filters)
    bank = bank - bank.mean(dim=0, keepdim=True)  # subtract the neighbourhood mean
    return bank[:, None].float()


class FilterBankDescriptor(nn.Module):
    """Local NCC descriptor: smoothed neighbourhood minus its mean, L2-normalised per pixel."""

    in_channels = 1

    def __init__(self, size: int = 5, step: int = 2, sigma: float = 1.0) -> None:
        super().__init__()
        self.register_buffer("weight", _bank(size, step, sigma))

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        w = self.weight.to(patches.dtype)
        y = F.conv2d(F.pad(patches, [w.shape[-1] // 2] * 4, mode="replicate"), w)
        return F.normalize(y, dim=1, eps=1e-8)


class RedOnly(nn.Module):
    """An RGB descriptor that sees only the red channel (through :class:`FilterBankDescriptor`)."""

    in_channels = 3

    def __init__(self) -> None:
        super().__init__()
        self.inner = FilterBankDescriptor()

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        return self.inner(patches[:, :1])


def frame_matches(previous: torch.Tensor, positions: torch.Tensor, **fields: object) -> FrameMatches:
    """A :class:`~kornia_selc.tracker.FrameMatches` of ``K`` rows for the acceptance parts' tests: every row
    accepted, confidence 1, no maps, a 32 px fine level on a 320x240 frame; ``fields`` replace any of them."""
    from kornia_selc.pyramid import SearchLevel
    from kornia_selc.tracker import FrameMatches

    k = previous.shape[0]
    base = dict(
        previous=previous,
        predicted=previous.clone(),
        positions=positions,
        confidence=torch.ones(k),
        ok=torch.ones(k, dtype=torch.bool),
        maps=None,
        centres=previous.round(),
        anchor=torch.zeros(k, 25),
        level=SearchLevel(32),
        image_size=(240, 320),
        velocity=torch.zeros(k, 2),
    )
    base.update(fields)
    return FrameMatches(**base)  # type: ignore[arg-type]


def count_describe_calls(tracker: SELCTracker) -> list[int]:
    """Record the batch size of each call of ``tracker``'s descriptor backend (the list grows as it runs)."""
    calls: list[int] = []
    describe = tracker._desc.describe  # noqa: SLF001

    def counted(patches: torch.Tensor) -> object:
        calls.append(int(patches.shape[0]))
        return describe(patches)

    tracker._desc.describe = counted  # type: ignore[method-assign]  # noqa: SLF001
    return calls
