"""The track table: the per-track state of :class:`~kornia_selc.SELCTracker`, held in slots.

A slot holds one track (``id >= 0``) or is free (``id == -1``). All state lives in tensors indexed by slot
(the *columns* of the table), so every step of the tracker works on all slots at once; new tracks fill free
slots first, and the table grows (with some spare slots) or compacts (drops free slots) only when it must,
so the state, in particular the descriptor maps, is seldom copied. Every column is grown, filled for a new
track and compacted by the same code: a column is declared once, in :data:`COLUMNS`.
"""

from __future__ import annotations

from typing import Optional

import torch

from ..errors import ShapeError
from ..maps import DescriptorMaps

__all__ = ["COLUMNS", "TrackTable"]

#: The per-slot columns: name -> (trailing shape, dtype, value of a free or new slot). ``"float"`` is the
#: table's floating dtype. Their meaning is in :class:`TrackTable`'s docstring.
COLUMNS: dict[str, tuple[tuple[int, ...], str, float]] = {
    "ids": ((), "long", -1),
    "positions": ((2,), "float", 0.0),
    "velocity": ((2,), "float", 0.0),
    "age": ((), "long", 0),
    "missing": ((), "long", 0),
    "centres": ((2,), "float", 0.0),
    "searched": ((2,), "float", 0.0),
    "reason": ((), "uint8", 0),
    "confidence": ((), "float", 1.0),
    "described": ((), "bool", 0),
    "anchored": ((), "bool", 0),
    "refresh_due": ((), "bool", 0),
}


class TrackTable:
    """Per-slot track state.

    Args:
        device: where the state lives.
        dtype: the floating dtype of positions, velocities and the other float columns.
        anchor_dim: ``D`` of the anchors, the descriptor's dimension.

    Attributes:
        ids: track id per slot :math:`(S,)` int64, ``-1`` for a free slot.
        positions: last position in image pixels :math:`(S,2)`.
        velocity: last displacement :math:`(S,2)` (pixels per frame).
        age: frames since detection :math:`(S,)` int64.
        missing: consecutive frames the track was not matched in :math:`(S,)` int64 (0: seen in the last
            frame); a missing track keeps its last position, velocity, maps and centres.
        centres: centres of the patches of ``maps`` :math:`(S,2)` (integer pixels).
        searched: where a missing track was searched for in the last frame :math:`(S,2)` (its prediction).
        reason: why a missing track was not matched in the last frame :math:`(S,)` uint8
            (:class:`~kornia_selc.tracker.LossReason` values, 0 for a track that was matched).
        confidence: the confidence reported for the last frame :math:`(S,)` (NaN for a missing track).
        described: whether ``maps`` hold the patch around the track's last position :math:`(S,)` bool (a
            track followed by the Lucas-Kanade pass was not described in its last frame, nor a new one: its
            patch waits in ``birth``).
        anchored: whether ``anchor`` holds the track's descriptor :math:`(S,)` bool (set the first time the
            network needs the track: its birth patch is described then, in the batch of that frame).
        refresh_due: whether the track's next refresh by the Lucas-Kanade pass goes through its anchor
            :math:`(S,)` bool (its photometric refresh was refused; ``lk_pass.refresh_by="photometric"``).
        anchor: descriptor at detection :math:`(S,D)`, NaN until ``anchored``.
        birth: the patch a track started on :math:`(S,C,P,P)`, centred on its first position (``None`` before
            the first track): the source of its anchor and, until the track is first seen again, of its match.
        template: intensity window at detection :math:`(S,W,W)` for the photometric step (``None`` without).
        maps: the fine descriptor maps of the last frame's patches, the source of the next match.
        scores: per-slot diagnostics of the last frame (name -> :math:`(S,)`, NaN where not measured), kept
            in step with the slots; empty unless the tracker reports diagnostics.

    Example:
        >>> table = TrackTable(torch.device("cpu"), torch.float32)
        >>> len(table), table.slots, table.nbytes()
        (0, 0, 0)
    """

    ids: torch.Tensor
    positions: torch.Tensor
    velocity: torch.Tensor
    age: torch.Tensor
    missing: torch.Tensor
    centres: torch.Tensor
    searched: torch.Tensor
    reason: torch.Tensor
    confidence: torch.Tensor
    described: torch.Tensor
    anchored: torch.Tensor
    refresh_due: torch.Tensor

    def __init__(self, device: torch.device, dtype: torch.dtype, anchor_dim: int = 0) -> None:
        self._device, self._dtype = device, dtype
        for name in COLUMNS:
            setattr(self, name, self._column(name, 0))
        self.anchor = torch.zeros((0, int(anchor_dim)), dtype=dtype, device=device)
        self.birth: Optional[torch.Tensor] = None
        self.template: Optional[torch.Tensor] = None
        self.maps: Optional[DescriptorMaps] = None
        self.scores: dict[str, torch.Tensor] = {}

    def _column(self, name: str, n: int) -> torch.Tensor:
        trailing, kind, fill = COLUMNS[name]
        dtype = self._dtype if kind == "float" else getattr(torch, kind)
        return torch.full((n, *trailing), fill, dtype=dtype, device=self._device)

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

    def _tensors(self) -> list[torch.Tensor]:
        """Every tensor of the state (the columns, anchor, template, scores and the maps' own tensors)."""
        out = [getattr(self, name) for name in COLUMNS] + list(self.scores.values()) + [self.anchor]
        out += [t for t in (self.birth, self.template) if t is not None]
        if self.maps is not None:
            out += self.maps.tensors()
        return out

    def nbytes(self) -> int:
        """Bytes of the state the tracker keeps between frames (every column, the anchors, birth patches,
        templates, scores and descriptor maps)."""
        return int(sum(t.numel() * t.element_size() for t in self._tensors()))

    def add(
        self,
        ids: torch.Tensor,
        positions: torch.Tensor,
        velocity: torch.Tensor,
        patches: torch.Tensor,
        capacity: int,
        template: Optional[torch.Tensor] = None,
    ) -> torch.Tensor:
        """Start tracks in free slots, growing the table (up to a quarter spare, at most ``capacity``).

        A new track is neither ``described`` nor ``anchored``: ``patches`` :math:`(Q,C,P,P)`, centred on
        ``positions``, are kept in ``birth`` until the network first needs the track.

        Returns:
            the slots that received the tracks, in the order of ``ids``.
        """
        q = int(ids.shape[0])
        free = (~self.live).nonzero().squeeze(1)
        extra = q - min(q, int(free.numel()))
        if self.birth is None:
            self.birth = patches.new_zeros((self.slots, *patches.shape[1:]))
        if self.template is None and template is not None:
            self.template = template.new_zeros((self.slots, *template.shape[1:]))
        if extra > 0:
            needed = self.slots + extra
            self._grow(max(needed, min(capacity, -(-5 * needed // 4))) - self.slots)
            free = (~self.live).nonzero().squeeze(1)
        target = free[:q]
        for name, (_, _, fill) in COLUMNS.items():
            getattr(self, name)[target] = fill
        for values in self.scores.values():
            values[target] = float("nan")
        self.ids[target] = ids
        self.positions[target] = positions
        self.velocity[target] = velocity
        self.centres[target] = positions
        self.searched[target] = positions
        self.anchor[target] = float("nan")
        self.birth[target] = patches.to(self.birth.dtype)
        if self.template is not None and template is not None:
            self.template[target] = template.to(self.template.dtype)
        return target

    def set_anchor(self, rows: torch.Tensor, anchor: torch.Tensor) -> None:
        """The anchor descriptors :math:`(K,D)` of the slots ``rows``, from their described birth patches."""
        if anchor.shape[1] != self.anchor.shape[1]:
            raise ShapeError(f"anchors of dimension {anchor.shape[1]} for a table of {self.anchor.shape[1]}")
        self.anchor[rows] = anchor.to(self.anchor.dtype)
        self.anchored[rows] = True

    def _grow(self, n: int) -> None:
        for name in COLUMNS:
            setattr(self, name, torch.cat([getattr(self, name), self._column(name, n)]))
        self.scores = {k: torch.cat([v, v.new_full((n,), float("nan"))]) for k, v in self.scores.items()}
        self.anchor = torch.cat([self.anchor, self.anchor.new_full((n, self.anchor.shape[1]), float("nan"))])
        if self.maps is not None:
            self.maps = type(self.maps).cat([self.maps, self.maps.empty_like(n)])
        for name in ("birth", "template"):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, torch.cat([value, value.new_zeros((n, *value.shape[1:]))]))

    def maps_of(self, rows: torch.Tensor) -> DescriptorMaps:
        """The maps of the slots ``rows`` (sorted indices, ``described`` ones); no copy when they are all the slots."""
        if self.maps is None:
            raise RuntimeError("the table holds no maps before a track is described")
        return self.maps if int(rows.numel()) == self.slots else self.maps.select(rows)

    def set_maps(self, rows: torch.Tensor, maps: DescriptorMaps) -> None:
        """Store ``maps`` for the slots ``rows`` (sorted indices); taken by reference when they are all the slots."""
        if int(rows.numel()) == self.slots:
            self.maps = maps
        elif self.maps is None:  # the first maps: room for every slot
            self.maps = maps.empty_like(self.slots)
            self.maps.assign(rows, maps)
        else:
            self.maps.assign(rows, maps)

    def set_source(self, rows: torch.Tensor, maps: DescriptorMaps, centres: torch.Tensor) -> None:
        """The patches the next match of the slots ``rows`` (sorted indices) starts from: their ``maps``, centred
        at ``centres``, around the tracks' last positions (so ``described`` is set)."""
        self.set_maps(rows, maps)
        self.centres[rows] = centres
        self.described[rows] = True

    def set_scores(self, rows: torch.Tensor, values: dict[str, torch.Tensor]) -> None:
        """This frame's diagnostics: ``values[name] (K,)`` for the slots ``rows``, NaN for every other slot."""
        self.scores = {}
        for name, v in values.items():
            full = torch.full((self.slots,), float("nan"), device=v.device, dtype=torch.float32)
            full[rows] = v.float()
            self.scores[name] = full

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
        for name in COLUMNS:
            setattr(self, name, getattr(self, name)[keep])
        self.scores = {k: v[keep] for k, v in self.scores.items()}
        self.anchor = self.anchor[keep]
        if self.maps is not None:
            self.maps = self.maps.select(keep)
        for name in ("birth", "template"):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, value[keep])
        return keep
