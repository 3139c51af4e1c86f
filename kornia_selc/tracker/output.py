"""What the tracker returns for a frame: track status, the reason a track ended, and the output rows."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import torch

from ..verdict import LossReason

__all__ = ["LossReason", "TrackStatus", "TrackerOutput"]


class TrackStatus(enum.IntEnum):
    """Status of a track in one :class:`TrackerOutput`."""

    #: followed from the previous frame.
    TRACKED = 0
    #: detected in this frame (FAST); its position is the corner itself.
    NEW = 1
    #: lost in this frame; reported once with its last reliable position, then dropped.
    LOST = 2
    #: live but not matched in this frame (``max_missing``): searched for again in the next frames. Its
    #: position is where it was searched for (its prediction), its confidence NaN, its ``reason`` the check
    #: that failed; it is not alive in this frame (:attr:`TrackerOutput.alive`).
    MISSING = 3


@dataclass
class TrackerOutput:
    """What :meth:`SELCTracker.update <kornia_selc.SELCTracker.update>` returns for one frame.

    The rows are every live track, in the order of :attr:`SELCTracker.ids <kornia_selc.SELCTracker.ids>`
    after the call (status ``TRACKED``, ``NEW`` or ``MISSING``: a track being searched for but not matched in
    this frame), followed by the tracks lost in this frame (status ``LOST``). Only ``TRACKED`` and ``NEW`` rows
    are :attr:`alive`: the tracker never reports a track it cannot see as tracked.

    Attributes:
        ids: track ids :math:`(N,)` int64, unique over the tracker's life (until ``reset()``).
        positions: (x, y) pixels in this frame :math:`(N,2)`; for lost tracks the last reliable position
            (in the previous frame); for missing tracks where they were searched for (the prediction).
        status: :class:`TrackStatus` values :math:`(N,)` uint8.
        confidence: fine-level peak similarity of the match :math:`(N,)` (at most 1); 1 for new tracks, NaN
            for missing tracks.
        age: frames since the track was detected :math:`(N,)` int64 (0 for new tracks).
        frame_index: index of the frame since the last reset (0 for the first).
        reason: :class:`LossReason` values :math:`(N,)` uint8: why each ``LOST`` row ended and why each
            ``MISSING`` row was not matched, ``NONE`` for the others.
        diagnostics: with ``TrackerConfig(diagnostics=True)``, per-row scores of the tracked, missing and lost
            rows (``confidence``, ``mutual_error``, ``anchor_similarity``, ``anchor_distance``, ``texture``,
            ``jump``, ``motion_residual``, ``level``: the search level that matched; for a missing row those of
            its failed match), ``(N,)`` each, NaN for new rows; ``None`` otherwise. They are what the acceptance
            thresholds are calibrated on.
    """

    ids: torch.Tensor
    positions: torch.Tensor
    status: torch.Tensor
    confidence: torch.Tensor
    age: torch.Tensor
    frame_index: int
    reason: torch.Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.uint8))
    diagnostics: Optional[dict[str, torch.Tensor]] = None

    def __post_init__(self) -> None:
        if self.reason.numel() != self.ids.numel():
            self.reason = torch.zeros(self.ids.shape, dtype=torch.uint8, device=self.ids.device)

    @property
    def tracked(self) -> torch.Tensor:
        """Boolean mask of the rows with status ``TRACKED``."""
        return self.status == int(TrackStatus.TRACKED)

    @property
    def new(self) -> torch.Tensor:
        """Boolean mask of the rows with status ``NEW``."""
        return self.status == int(TrackStatus.NEW)

    @property
    def lost(self) -> torch.Tensor:
        """Boolean mask of the rows with status ``LOST``."""
        return self.status == int(TrackStatus.LOST)

    @property
    def missing(self) -> torch.Tensor:
        """Boolean mask of the rows with status ``MISSING``."""
        return self.status == int(TrackStatus.MISSING)

    @property
    def alive(self) -> torch.Tensor:
        """Boolean mask of the rows seen in this frame (``TRACKED`` or ``NEW``; not ``MISSING`` or ``LOST``)."""
        return self.tracked | self.new

    def reason_counts(self, status: TrackStatus = TrackStatus.LOST) -> dict[str, int]:
        """How many rows of ``status`` (``LOST``: ended; ``MISSING``: not matched) have each :class:`LossReason`
        (only reasons that occur).

        Example:
            >>> out = TrackerOutput(
            ...     ids=torch.arange(4), positions=torch.zeros(4, 2), status=torch.tensor([0, 2, 2, 3]).byte(),
            ...     confidence=torch.ones(4), age=torch.zeros(4, dtype=torch.long), frame_index=1,
            ...     reason=torch.tensor([0, 2, 2, 3]).byte())
            >>> out.reason_counts(), out.reason_counts(TrackStatus.MISSING)
            ({'LOW_CONFIDENCE': 2}, {'MUTUAL_CHECK': 1})
        """
        counts = torch.bincount(self.reason[self.status == int(status)].long()).tolist()
        return {LossReason(v).name: c for v, c in enumerate(counts) if c}

    def numpy(self) -> dict[str, np.ndarray]:
        """The fields as numpy arrays (``ids``, ``positions``, ``status``, ``confidence``, ``age``, ``reason``),
        every row included (``MISSING`` ones too: select with ``status``)."""
        return {
            "ids": self.ids.cpu().numpy(),
            "positions": self.positions.float().cpu().numpy(),
            "status": self.status.cpu().numpy(),
            "confidence": self.confidence.float().cpu().numpy(),
            "age": self.age.cpu().numpy(),
            "reason": self.reason.cpu().numpy(),
        }

    def __len__(self) -> int:
        return int(self.ids.shape[0])
