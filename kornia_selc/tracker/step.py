"""The pieces of one tracker step: the fine matches of the tracks, the Lucas-Kanade pass and what the step returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import torch

from ..maps import DescriptorMaps
from ..supervision.lk import bidirectional_lk_u8
from .config import TrackerConfig
from .output import LossReason

__all__ = ["ENDS_NOW", "RETRY", "FineMatch", "Step", "lk_pass", "one_of", "select_rows"]

#: Reasons a failed fine match is retried through the coarse levels and the anchor.
RETRY = (LossReason.LOW_CONFIDENCE, LossReason.MUTUAL_CHECK, LossReason.OUT_OF_REACH)


@dataclass
class FineMatch:
    """The fine-level match of ``K`` tracks."""

    positions: torch.Tensor
    confidence: torch.Tensor
    mutual_error: torch.Tensor
    trusted: torch.Tensor
    texture: torch.Tensor
    maps: DescriptorMaps
    centres: torch.Tensor
    level: torch.Tensor  # index of the pyramid level the search started from (for the diagnostics)

    def take(self, rows: torch.Tensor, other: FineMatch) -> None:
        """Replace the rows ``rows`` (mask) with ``other``'s matching rows (``other`` holds only those rows)."""
        idx = rows.nonzero().squeeze(1)
        for name in ("positions", "confidence", "mutual_error", "trusted", "texture", "centres", "level"):
            getattr(self, name)[idx] = getattr(other, name)
        self.maps.assign(idx, other.maps)


@dataclass
class Step:
    """What following the live tracks into a frame gives (:meth:`SELCTracker._track`)."""

    lost: dict[str, torch.Tensor]  # the tracks that end: ids, positions, confidence, age, reason
    lost_scores: Optional[dict[str, torch.Tensor]]  # their diagnostics (with ``diagnostics``)
    motion: torch.Tensor  # median displacement of the kept tracks (2,)
    coarse: int  # tracks that ran the coarse levels
    reacquired: int  # of those, tracks kept
    lk: int  # tracks the Lucas-Kanade pass followed


#: Reasons that end a track at once instead of letting it go missing: it left the image. (A track whose anchor
#: disagrees with its match goes missing like any other failure: it keeps its last accepted position, so no
#: drift is taken on, and one degraded frame does not end it.)
ENDS_NOW = (LossReason.BORDER,)


def one_of(reason: torch.Tensor, codes: Sequence[LossReason]) -> torch.Tensor:
    """The rows whose ``reason`` is one of ``codes``."""
    out = torch.zeros_like(reason, dtype=torch.bool)
    for code in codes:
        out |= reason == int(code)
    return out


def select_rows(fine: FineMatch, rows: torch.Tensor) -> FineMatch:
    """The rows ``rows`` of ``fine`` (indices or a mask)."""
    return FineMatch(
        positions=fine.positions[rows],
        confidence=fine.confidence[rows],
        mutual_error=fine.mutual_error[rows],
        trusted=fine.trusted[rows],
        texture=fine.texture[rows],
        maps=fine.maps.select(rows),
        centres=fine.centres[rows],
        level=fine.level[rows],
    )


def lk_pass(
    gray0: np.ndarray,
    gray1: np.ndarray,
    last: torch.Tensor,
    predicted: torch.Tensor,
    seen: torch.Tensor,
    config: TrackerConfig,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The tracker's Lucas-Kanade pass: bidirectional LK (:func:`~kornia_selc.supervision.bidirectional_lk`) of
    the tracks ``seen`` in ``gray0`` from their ``last`` positions into ``gray1``, started at ``predicted``.

    Returns:
        ``(easy, positions, fb_error)``: the rows LK follows surely (forward-backward error at most
        ``config.lk_pass.fb``, and the NCC test of ``config.lk_pass.min_ncc``) :math:`(K,)`, LK's positions
        :math:`(K,2)` (the prediction where it was not run) and the errors :math:`(K,)` (``inf`` where it failed
        or was not run).
    """
    fb = torch.full_like(last[:, 0], float("inf"))
    positions = predicted.clone()
    easy = torch.zeros_like(seen)
    idx = seen.nonzero().squeeze(1)
    if idx.numel() == 0:
        return easy, positions, fb
    p1, valid, err = bidirectional_lk_u8(
        gray0,
        gray1,
        last[idx].to("cpu", torch.float32).numpy(),
        predicted[idx].to("cpu", torch.float32).numpy(),
        win_size=config.lk_pass.window,
        levels=config.lk_pass.levels,
        fb_threshold=config.lk_pass.fb,
        min_ncc=config.lk_pass.min_ncc,
    )
    positions[idx] = torch.from_numpy(p1).to(positions)
    fb[idx] = torch.from_numpy(err).to(fb)
    easy[idx] = torch.from_numpy(valid).to(seen.device)
    return easy, positions, fb
