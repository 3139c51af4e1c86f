"""Acceptance parts of the tracker: checks that a frame's matches pass after the matching itself.

The matching step already refuses a match on its own evidence (no texture, low peak similarity, failed
mutual check, peak out of reach, border). The parts here look beyond one match: how far it jumped from the
track, whether the track's anchor agrees, whether its motion agrees with the other tracks'. Each part is a
small callable, passed to :class:`~kornia_selc.SELCTracker` in order (``checks=[...]``; by default
:func:`default_acceptance` builds them from the config); it returns the rows it rejects and may move the
accepted ones (the anchor correction does). A part sees a :class:`FrameMatches`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional, Protocol, Sequence

import cv2
import numpy as np
import torch

from ..backends import runs_loops
from ..maps import DescriptorMaps
from ..matching import run_locate
from ..pyramid import SearchLevel
from .config import TrackerConfig
from .output import LossReason

__all__ = [
    "AcceptanceCheck",
    "AnchorCheck",
    "AnchorPeaks",
    "FrameMatches",
    "JumpCheck",
    "LocalMotionCheck",
    "MIN_GEOMETRIC_THRESHOLD",
    "RansacCheck",
    "default_acceptance",
    "geometric_threshold",
]


@dataclass
class AnchorPeaks:
    """The anchors' peaks in the maps of :class:`FrameMatches` (one row per map), found by
    :meth:`AnchorCheck.locate` with ``config``'s settings: the tracker searches them once per frame, for its
    anchor re-acquisition, and the :class:`AnchorCheck` of the same settings uses them instead of searching
    again.

    Attributes:
        config: the settings the peaks were found with.
        positions: image positions :math:`(M,2)`.
        similarity: peak similarity :math:`(M,)`.
        margin: peak minus second peak :math:`(M,)`.
        inside: the peak lies in the patch's trusted area :math:`(M,)`.
    """

    config: TrackerConfig
    positions: torch.Tensor
    similarity: torch.Tensor
    margin: torch.Tensor
    inside: torch.Tensor


@dataclass
class FrameMatches:
    """The tracked rows of one frame, as the acceptance parts see them (``K`` rows, one per live track).

    Attributes:
        previous: positions in the previous frame :math:`(K,2)`.
        predicted: search centres (the motion prediction) :math:`(K,2)`.
        positions: matched positions in this frame :math:`(K,2)`; parts may move them.
        confidence: fine-level peak similarity :math:`(K,)`.
        ok: rows still accepted :math:`(K,)`; a part only looks at these.
        maps: fine descriptor maps of this frame's patches around the matches of the ``described`` rows (one
            map per such row, in row order; ``None`` when no row was described).
        centres: centres of those patches, one per map.
        anchor: the tracks' anchor descriptors :math:`(K,D)`.
        level: the fine search level.
        image_size: ``(height, width)``.
        velocity: the tracks' last displacement :math:`(K,2)` (pixels per frame).
        gap: frames between ``previous`` and this frame :math:`(K,)` (1, or more for a track that was
            missing); ``None``: 1 for every row.
        scores: per-row diagnostics the parts add (name -> :math:`(K,)`).
        described: the rows the descriptor matched :math:`(K,)` bool (the others were followed by the tracker's
            Lucas-Kanade pass and have no maps); ``None``: every row.
        anchor_peaks: the anchors' peaks in ``maps`` when the matching found them already
            (:class:`AnchorPeaks`); ``None``: not searched.
    """

    previous: torch.Tensor
    predicted: torch.Tensor
    positions: torch.Tensor
    confidence: torch.Tensor
    ok: torch.Tensor
    maps: Optional[DescriptorMaps]
    centres: torch.Tensor
    anchor: torch.Tensor
    level: SearchLevel
    image_size: tuple[int, int]
    velocity: torch.Tensor
    gap: Optional[torch.Tensor] = None
    scores: dict[str, torch.Tensor] = field(default_factory=dict)
    described: Optional[torch.Tensor] = None
    anchor_peaks: Optional[AnchorPeaks] = None

    def described_rows(self) -> torch.Tensor:
        """Indices of the rows that have maps, in the order of ``maps``."""
        if self.described is None:
            return torch.arange(int(self.confidence.shape[0]), device=self.confidence.device)
        return self.described.nonzero().squeeze(1)

    def gaps(self) -> torch.Tensor:
        """Frames between ``previous`` and this frame, per row :math:`(K,)` (``gap``, or ones)."""
        return torch.ones_like(self.confidence) if self.gap is None else self.gap

    def motion(self) -> torch.Tensor:
        """Displacement per frame of each row's match from its previous position :math:`(K,2)`."""
        return (self.positions - self.previous) / self.gaps()[:, None]


class AcceptanceCheck(Protocol):
    """An acceptance part: ``reason`` names its rejections; calling it returns the rejected rows ``(K,)``."""

    reason: LossReason

    def __call__(self, matches: FrameMatches) -> torch.Tensor: ...


#: Smallest default threshold of the geometric check, pixels: the motion residual that best separates right
#: from wrong steps on real footage (1.9 px, ``benchmarks/calibrate.py --footage``) and on the synthetic
#: sequences at 640x480 (1.74 px, ``benchmarks/calibrate.py``), rounded up.
MIN_GEOMETRIC_THRESHOLD = 2.0


def geometric_threshold(config: TrackerConfig, image_size: tuple[int, int]) -> float:
    """The geometric check's threshold in pixels: the config's, or 0.25 % of the image diagonal, at least
    :data:`MIN_GEOMETRIC_THRESHOLD` (a match's error is in pixels whatever the frame's size).

    Example:
        >>> geometric_threshold(TrackerConfig(), (480, 640)), geometric_threshold(TrackerConfig(), (144, 176))
        (2.0, 2.0)
    """
    if config.acceptance.geometric_threshold is not None:
        return float(config.acceptance.geometric_threshold)
    return max(MIN_GEOMETRIC_THRESHOLD, round(0.0025 * math.hypot(*image_size), 2))


class JumpCheck:
    """Rejects matches farther than ``factor * |expected motion| + margin`` pixels from the last position.

    The expected motion is the largest of the predicted displacement, the track's last displacement and the
    median displacement of the frame's accepted matches (the motion of a track without history: a camera
    that starts moving moves every track alike).
    """

    reason = LossReason.JUMP

    def __init__(self, factor: float, margin: float) -> None:
        self.factor, self.margin = float(factor), float(margin)

    def __call__(self, matches: FrameMatches) -> torch.Tensor:
        gap = matches.gaps()
        jump = (matches.positions - matches.previous).norm(dim=-1)
        expected = torch.maximum(
            (matches.predicted - matches.previous).norm(dim=-1), matches.velocity.norm(dim=-1) * gap
        )
        moved = matches.motion()[matches.ok]
        if moved.shape[0] > 0:
            expected = torch.maximum(expected, float(moved.median(dim=0).values.norm()) * gap)
        allowed = self.factor * expected + self.margin
        matches.scores["jump"] = jump
        return jump > allowed


class AnchorCheck:
    """Finds each track's anchor (its first descriptor) in this frame's maps; drift ends the track.

    When the anchor's peak similarity reaches ``min_similarity`` and lies farther than ``threshold`` pixels from
    the match, the track has drifted (or jumped to a look-alike) and is rejected; when it lies within the
    threshold and ``correct`` is set, the match moves onto the anchor's sub-pixel peak, so frame-to-frame errors
    do not accumulate (the template-update strategy of Matthews et al., PAMI 2004). A weaker anchor peak (the
    appearance changed) leaves the match as it is. The peaks are those of :attr:`FrameMatches.anchor_peaks`
    when the matching found them with this check's settings (the tracker's own search, once per frame), else
    this check searches them (:meth:`locate`).
    """

    reason = LossReason.ANCHOR_DRIFT

    def __init__(self, config: TrackerConfig, correct: bool, descriptor: Optional[object] = None) -> None:
        self.config = config
        self.correct = bool(correct)
        self.descriptor = descriptor  # the maps' descriptor: its backend may find the peaks (run_locate)
        self.threshold = float(config.acceptance.anchor_threshold)
        self.min_similarity = float(config.acceptance.anchor_min_similarity)

    def locate(
        self, maps: DescriptorMaps, anchor: torch.Tensor, centres: torch.Tensor, level: SearchLevel
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Anchor peaks: image positions :math:`(K,2)`, similarity :math:`(K,)`, margin :math:`(K,)`, trusted."""
        found = run_locate(self.descriptor, anchor, maps, self.config)
        points = found["points1"]
        return level.to_image(points, centres), found["confidence"], found["margin"], level.trusted(points)

    def peaks(
        self, maps: DescriptorMaps, anchor: torch.Tensor, centres: torch.Tensor, level: SearchLevel
    ) -> AnchorPeaks:
        """:meth:`locate` as :class:`AnchorPeaks` (with this check's settings)."""
        return AnchorPeaks(self.config, *self.locate(maps, anchor, centres, level))

    def _peaks_of(
        self, matches: FrameMatches, maps: DescriptorMaps, rows: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Positions, similarity and trusted flag of the anchors' peaks of ``rows`` in ``maps``: the ones the
        matching found with these settings, else a search now."""
        found = matches.anchor_peaks
        if found is not None and (found.config is self.config or found.config == self.config):
            return found.positions, found.similarity, found.inside
        pos, peak, _, inside = self.locate(maps, matches.anchor[rows], matches.centres, matches.level)
        return pos, peak, inside

    def __call__(self, matches: FrameMatches) -> torch.Tensor:
        rows = matches.described_rows()
        nan = torch.full_like(matches.confidence, float("nan"))
        similarity, distance = nan, nan.clone()
        matches.scores["anchor_similarity"], matches.scores["anchor_distance"] = similarity, distance
        reject = torch.zeros_like(matches.ok)
        if rows.numel() == 0 or matches.maps is None:
            return reject
        pos_a, peak, inside = self._peaks_of(matches, matches.maps, rows)
        dist = (pos_a - matches.positions[rows]).norm(dim=-1)
        similarity[rows], distance[rows] = peak.to(similarity.dtype), dist.to(distance.dtype)
        trusted = (peak >= self.min_similarity) & inside
        far = dist > self.threshold
        if self.correct:
            move = matches.ok[rows] & trusted & ~far
            matches.positions = matches.positions.clone()
            matches.positions[rows] = torch.where(move[:, None], pos_a, matches.positions[rows])
        reject[rows] = trusted & far
        return reject


class LocalMotionCheck:
    """Each track's motion must agree with the motion of some of its accepted nearest neighbours.

    Independently moving objects (hands, people, leaves) keep their tracks, since neighbours on one object
    move alike, and so do tracks on the edge of an object, which still have neighbours on their own side; a
    wrong match agrees with none. Neighbours are the ``neighbours`` nearest tracks (in the previous frame)
    within ``radius`` pixels (default half the image's short side). Two motions agree when they differ
    by at most ``threshold + relative * |motion|`` pixels (rotation and scale change make neighbours' motions
    differ in proportion to the motion); on noisy footage the threshold grows to ``adaptive`` times the
    frame's median disagreement, at most ``max_growth`` times ``threshold`` (a frame of garbage matches, whose
    disagreements are large everywhere, must not widen it without bound); ``adaptive=0`` keeps it fixed.
    A track with at least ``min_neighbours`` accepted neighbours needs
    ``min_agree`` of them to agree. A track with ``min_neighbours`` neighbours of which fewer were accepted
    (most of its surroundings failed: a scene cut, a noise frame, a flash) has no support and is rejected too;
    an isolated track, with fewer neighbours than that, is kept.

    With ``compiled`` (:func:`default_acceptance` sets it on the ONNX Runtime backend where numba's loops run,
    :func:`~kornia_selc.backends.runs_loops`), the check on CPU tensors runs as one compiled loop
    (``kornia_selc/_motion_kernel.py``) instead of some forty small tensor operations; it decides
    alike except where two neighbours lie at the same distance from a track.
    """

    reason = LossReason.GEOMETRY

    def __init__(
        self,
        threshold: float,
        neighbours: int = 8,
        min_neighbours: int = 3,
        min_agree: int = 2,
        radius: Optional[float] = None,
        relative: float = 0.1,
        adaptive: float = 3.0,
        max_growth: float = 2.0,
        compiled: bool = False,
    ) -> None:
        self.threshold = float(threshold)
        self.adaptive = float(adaptive)
        self.max_growth = float(max_growth)
        self.neighbours = int(neighbours)
        self.min_neighbours = int(min_neighbours)
        self.min_agree = int(min_agree)
        self.radius = radius
        self.relative = float(relative)
        self.compiled = bool(compiled)

    def __call__(self, matches: FrameMatches) -> torch.Tensor:
        k_rows = int(matches.ok.shape[0])
        residual = torch.full_like(matches.confidence, float("nan"))
        matches.scores["motion_residual"] = residual
        if k_rows <= self.min_neighbours:
            return torch.zeros_like(matches.ok)
        prev = matches.previous
        motion = matches.motion()
        radius = self.radius if self.radius is not None else min(matches.image_size) / 2.0
        if self.compiled and k_rows >= 2 and prev.device.type == "cpu" and motion.device.type == "cpu":
            from .._motion_kernel import local_motion

            reject, found, threshold = local_motion(self, prev, motion, matches.ok, radius)
            residual.copy_(found)
            matches.scores["motion_threshold"] = torch.full_like(residual, threshold)
            return reject
        dist = torch.cdist(prev, prev)
        dist.fill_diagonal_(float("inf"))
        near, idx = dist.topk(min(self.neighbours, k_rows - 1), dim=1, largest=False)
        close = near <= radius
        accepted = close & matches.ok[idx]
        n_close, n_ok = close.sum(dim=1), accepted.sum(dim=1)
        other = motion[idx]  # (K,k,2)
        diff = (motion[:, None] - other).norm(dim=-1)
        judged = n_ok >= self.min_neighbours
        # each track's disagreement with its min_agree-th closest accepted neighbour motion
        ranked = torch.where(accepted, diff, torch.full_like(diff, float("inf"))).sort(dim=1).values
        kth = ranked[:, min(self.min_agree, ranked.shape[1]) - 1]
        residual.copy_(torch.where(judged, kth, torch.full_like(kth, float("nan"))))
        threshold = self.threshold
        if self.adaptive > 0 and bool((judged & matches.ok).any()):
            noise = self.adaptive * float(kth[judged & matches.ok].median())
            threshold = min(max(threshold, noise), self.max_growth * self.threshold)
        matches.scores["motion_threshold"] = torch.full_like(residual, threshold)
        allowed = threshold + self.relative * torch.maximum(motion.norm(dim=-1)[:, None], other.norm(dim=-1))
        agree = (accepted & (diff <= allowed)).sum(dim=1)
        disagree = judged & (agree < self.min_agree)
        unsupported = ~judged & (n_close >= self.min_neighbours)
        return disagree | unsupported


class RansacCheck:
    """RANSAC fundamental matrix (or homography) between previous and new positions; outliers are rejected.

    Only the outliers of the best model end; a frame whose model explains few matches keeps its inliers (no
    frame-wide rejection). Skipped with fewer than twice the model's minimal sample.
    """

    reason = LossReason.GEOMETRY

    def __init__(self, model: str, threshold: float) -> None:
        self.model = model
        self.threshold = float(threshold)

    def __call__(self, matches: FrameMatches) -> torch.Tensor:
        rows = matches.ok.nonzero().squeeze(1)
        reject = torch.zeros_like(matches.ok)
        support = 16 if self.model == "fundamental" else 8
        if int(rows.numel()) < support:
            return reject
        a = matches.previous[rows].double().cpu().numpy()
        b = matches.positions[rows].double().cpu().numpy()
        if self.model == "fundamental":
            model, mask = cv2.findFundamentalMat(a, b, cv2.FM_RANSAC, self.threshold, 0.999)
        else:
            model, mask = cv2.findHomography(a, b, cv2.RANSAC, self.threshold, maxIters=2000, confidence=0.999)
        if model is None or mask is None or mask.shape[0] != a.shape[0]:
            return reject
        inlier = torch.from_numpy(mask.reshape(-1).astype(np.bool_)).to(reject.device)
        reject[rows] = ~inlier
        return reject


def default_acceptance(
    config: TrackerConfig, image_size: tuple[int, int], descriptor: Optional[object] = None
) -> list[AcceptanceCheck]:
    """The acceptance parts of ``config``, in order: jump, anchor (unless off), geometric check (if any);
    ``descriptor``: the backend that makes the maps the anchor is searched in
    (:func:`~kornia_selc.matching.run_locate`).

    Example:
        >>> [type(p).__name__ for p in default_acceptance(TrackerConfig(), (480, 640))]
        ['JumpCheck', 'AnchorCheck', 'LocalMotionCheck']
    """
    acc = config.acceptance
    parts: list[AcceptanceCheck] = [JumpCheck(acc.jump_factor, acc.jump_margin)]
    if acc.anchor != "off":
        parts.append(AnchorCheck(config, correct=acc.anchor == "correct", descriptor=descriptor))
    threshold = geometric_threshold(config, image_size)
    if acc.geometric_check == "local":
        parts.append(
            LocalMotionCheck(
                threshold,
                neighbours=acc.neighbours,
                min_neighbours=acc.min_neighbours,
                min_agree=acc.min_agree,
                radius=acc.radius,
                relative=acc.relative,
                adaptive=acc.adaptive,
                max_growth=acc.max_growth,
                compiled=runs_loops(descriptor),
            )
        )
    elif acc.geometric_check is not None:
        parts.append(RansacCheck(acc.geometric_check, threshold))
    return parts


def run_acceptance(
    parts: Sequence[Callable[[FrameMatches], torch.Tensor]], matches: FrameMatches, reason: torch.Tensor
) -> None:
    """Run ``parts`` in order on the rows still accepted; write each rejection's reason into ``reason``."""
    for part in parts:
        if not bool(matches.ok.any()):
            return
        failed = part(matches) & matches.ok
        code = int(getattr(part, "reason", LossReason.GEOMETRY))
        reason[failed] = code
        matches.ok = matches.ok & ~failed
