"""The track table: the per-track state of :class:`~kornia_selc.SELCTracker`, held in slots.

A slot holds one track (``id >= 0``) or is free (``id == -1``). All state lives in tensors indexed by slot,
so every step of the tracker works on all slots at once; new tracks fill free slots first, and the table
grows (with some spare slots) or compacts (drops free slots) only when it must, so the state, in particular
the descriptor maps, is seldom copied.
"""

from __future__ import annotations

from typing import Optional

import torch

from ..maps import DescriptorMaps

__all__ = ["TrackTable"]


class TrackTable:
    """Per-slot track state.

    Attributes:
        ids: track id per slot :math:`(S,)` int64, ``-1`` for a free slot.
        positions: last position in image pixels :math:`(S,2)`.
        velocity: last displacement :math:`(S,2)` (pixels per frame).
        age: frames since detection :math:`(S,)` int64.
        missing: consecutive frames the track was not matched in :math:`(S,)` int64 (0: seen in the last
            frame); a missing track keeps its last position, velocity, maps and centres.
        anchor: descriptor at detection :math:`(S,D)` (``None`` before the first track).
        template: intensity window at detection :math:`(S,W,W)` for the photometric step (``None`` without).
        maps: the fine descriptor maps of the last frame's patches, the source of the next match.
        centres: centres of those patches :math:`(S,2)` (integer pixels).
        searched: where a missing track was searched for in the last frame :math:`(S,2)` (its prediction).
        reason: why a missing track was not matched in the last frame :math:`(S,)` uint8
            (:class:`~kornia_selc.tracker.LossReason` values, 0 for a track that was matched).
    """

    def __init__(self, device: torch.device, dtype: torch.dtype) -> None:
        self.ids = torch.zeros(0, dtype=torch.long, device=device)
        self.positions = torch.zeros(0, 2, device=device, dtype=dtype)
        self.velocity = torch.zeros(0, 2, device=device, dtype=dtype)
        self.age = torch.zeros(0, dtype=torch.long, device=device)
        self.missing = torch.zeros(0, dtype=torch.long, device=device)
        self.centres = torch.zeros(0, 2, device=device, dtype=dtype)
        self.searched = torch.zeros(0, 2, device=device, dtype=dtype)
        self.reason = torch.zeros(0, dtype=torch.uint8, device=device)
        self.anchor: Optional[torch.Tensor] = None
        self.template: Optional[torch.Tensor] = None
        self.maps: Optional[DescriptorMaps] = None

    @property
    def slots(self) -> int:
        """Number of slots ``S``."""
        return int(self.ids.shape[0])

    @property
    def live(self) -> torch.Tensor:
        """Boolean mask of the slots that hold a track (seen in the last frame or missing)."""
        return self.ids >= 0

    @property
    def seen(self) -> torch.Tensor:
        """Boolean mask of the slots whose track was matched in (or started on) the last frame."""
        return (self.ids >= 0) & (self.missing == 0)

    def __len__(self) -> int:
        """Number of live tracks."""
        return int(self.live.sum())

    def add(
        self,
        ids: torch.Tensor,
        positions: torch.Tensor,
        velocity: torch.Tensor,
        anchor: torch.Tensor,
        maps: DescriptorMaps,
        capacity: int,
        template: Optional[torch.Tensor] = None,
    ) -> torch.Tensor:
        """Start tracks in free slots, growing the table (up to a quarter spare, at most ``capacity``).

        Returns:
            the slots that received the tracks, in the order of ``ids``.
        """
        q = int(ids.shape[0])
        free = (~self.live).nonzero().squeeze(1)
        extra = q - min(q, int(free.numel()))
        if self.maps is None or self.anchor is None:
            self.maps, self.anchor = maps.empty_like(0), anchor[:0]
            self.template = None if template is None else template[:0]
        if extra > 0:
            needed = self.slots + extra
            self._grow(max(needed, min(capacity, -(-5 * needed // 4))) - self.slots)
            free = (~self.live).nonzero().squeeze(1)
        target = free[:q]
        self.ids[target] = ids
        self.positions[target] = positions
        self.velocity[target] = velocity
        self.age[target] = 0
        self.missing[target] = 0
        self.centres[target] = positions
        self.searched[target] = positions
        self.reason[target] = 0
        self.anchor[target] = anchor.to(self.anchor.dtype)
        self.maps.assign(target, maps)
        if self.template is not None and template is not None:
            self.template[target] = template.to(self.template.dtype)
        return target

    def _grow(self, n: int) -> None:
        self.ids = torch.cat([self.ids, self.ids.new_full((n,), -1)])
        self.positions = torch.cat([self.positions, self.positions.new_zeros((n, 2))])
        self.velocity = torch.cat([self.velocity, self.velocity.new_zeros((n, 2))])
        self.age = torch.cat([self.age, self.age.new_zeros((n,))])
        self.missing = torch.cat([self.missing, self.missing.new_zeros((n,))])
        self.centres = torch.cat([self.centres, self.centres.new_zeros((n, 2))])
        self.searched = torch.cat([self.searched, self.searched.new_zeros((n, 2))])
        self.reason = torch.cat([self.reason, self.reason.new_zeros((n,))])
        if self.anchor is not None and self.maps is not None:
            self.anchor = torch.cat([self.anchor, self.anchor.new_zeros((n, self.anchor.shape[1]))])
            self.maps = type(self.maps).cat([self.maps, self.maps.empty_like(n)])
        if self.template is not None:
            self.template = torch.cat([self.template, self.template.new_zeros((n, *self.template.shape[1:]))])

    def maps_of(self, rows: torch.Tensor) -> DescriptorMaps:
        """The maps of the slots ``rows`` (sorted indices); no copy when they are all the slots."""
        if self.maps is None:
            raise RuntimeError("the table holds no maps before its first track")
        return self.maps if int(rows.numel()) == self.slots else self.maps.select(rows)

    def set_maps(self, rows: torch.Tensor, maps: DescriptorMaps) -> None:
        """Store ``maps`` for the slots ``rows`` (sorted indices); taken by reference when they are all the slots."""
        if self.maps is None:
            raise RuntimeError("the table holds no maps before its first track")
        if int(rows.numel()) == self.slots:
            self.maps = maps
        else:
            self.maps.assign(rows, maps)

    def release(self, rows: torch.Tensor) -> None:
        """Free the slots ``rows`` (boolean mask or indices)."""
        self.ids[rows] = -1

    def compact_if_sparse(self) -> Optional[torch.Tensor]:
        """Drop the free slots (one copy of the state) when more than a quarter of them (and 64) are free.

        Free slots cost a wasted descriptor patch per frame; a compaction costs a copy of the maps, about as
        much as a hundred patches, so a few free slots are kept.

        Returns:
            the kept slot indices, or ``None`` when nothing changed.
        """
        live = self.live
        free = int((~live).sum())
        if free <= max(64, self.slots // 4):
            return None
        keep = live.nonzero().squeeze(1)
        self.ids, self.positions, self.velocity = self.ids[keep], self.positions[keep], self.velocity[keep]
        self.age, self.missing, self.centres = self.age[keep], self.missing[keep], self.centres[keep]
        self.searched, self.reason = self.searched[keep], self.reason[keep]
        if self.anchor is not None and self.maps is not None:
            self.anchor, self.maps = self.anchor[keep], self.maps.select(keep)
        if self.template is not None:
            self.template = self.template[keep]
        return keep
