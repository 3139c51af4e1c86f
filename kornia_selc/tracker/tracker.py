"""SELCTracker: follow a few hundred keypoints through a video, frame by frame (a SLAM / VIO front end).

The tracker turns the matcher into a multi-frame front end (:meth:`SELCTracker.update` is written as its
numbered steps):

* **Lucas-Kanade first** (``lk_pass``, on by default). Each track seen in the previous frame is followed by
  bidirectional pyramidal LK; where LK comes back within ``lk_pass.fb`` pixels its result is kept, and only the
  other tracks (blur, noise, a light change, a large motion, a track that was missing) go through the
  descriptor. Every fourth frame (``lk_pass.refresh``, staggered by id) a track LK keeps takes the
  photometric step to its first window, which bounds LK's drift without the descriptor; where that step is
  refused (LK drifted further than the step reaches, or the view changed), the track is described at the next
  frame, moves onto its anchor and takes the step again (``lk_pass.refresh_by``). Preset ``"network"`` runs
  the descriptor for every track.
* **Reuse of the dense maps.** The fine patches cut in frame ``t`` around the tracks' predicted positions
  are the source patches of frame ``t + 1``: their maps are kept, and each track's position inside them
  (generally not the patch centre) is where its descriptor is sampled. Each frame therefore runs the
  descriptor once per track it matches (those the Lucas-Kanade pass did not keep, and those refreshed through
  their anchor), on the new frame only.
* **One descriptor call per step.** A new corner's patch is kept, not described: it is described the first
  time the network needs the track (its anchor and first source), in the batch of that frame, with the
  fine patches and the patches the Lucas-Kanade pass left stale (``lk_pass``). A call has a fixed cost
  whatever its batch, so a frame costs one call (and one per coarse retry), and a corner that LK follows
  costs none.
* **Search levels.** The fine level matches around the motion prediction (constant velocity, or positions
  given by the caller, e.g. from an IMU). A track whose fine match fails is *re-acquired* through the coarse
  levels of the search pyramid (:mod:`kornia_selc.pyramid`; centred half way between its last position and
  the prediction, so a motion that turns around is found as well as one that speeds up; its source patch cut
  from the frame it was last seen in, which the tracker keeps while a live track needs it), and then through
  its anchor, before it is given up.
* **Acceptance.** A match needs texture in its patch, a peak similarity of at least ``min_confidence``, a
  mutual check (matching back lands within ``mutual_threshold`` pixels of the track), a peak inside the
  patch's trusted area, and to stay ``border`` pixels inside the image; then the acceptance parts
  (:mod:`~kornia_selc.tracker.acceptance`: jump bound, anchor drift check and correction, the geometric
  check) run in order. Each lost track is reported once with the :class:`LossReason` that ended it.
* **Track management.** A track that fails goes *missing* (reported as a ``MISSING`` row at its prediction)
  for up to ``max_missing`` frames before it ends. Corners (adaptive FAST or Shi-Tomasi, ``detector``) refill
  the set to ``max_points``, at least ``min_distance`` pixels from the live tracks
  (:class:`~kornia_selc.tracker.redetect.Redetector`), as VINS front ends do; the caller's own points
  (``points=``) start tracks beside them or, with ``redetect=False``, instead of them.
* **Threads.** :meth:`SELCTracker.update` holds a lock: one tracker updated from several threads handles one
  frame at a time, so ids stay unique and the count stays within ``max_points``.

The tracker runs under :func:`torch.inference_mode` through an inference backend
(:mod:`kornia_selc.backends`): it is the deployment API, not the differentiable one (use
:func:`~kornia_selc.local_match` for training).
"""

from __future__ import annotations

import threading
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np
import torch

from .._checks import checks as argument_checks
from .._threads import torch_threads
from ..backends import _resolve_descriptor
from ..config import merge_config
from ..errors import DeviceError, ShapeError
from ..frames import Frame, FrameLike, to_channels
from ..maps import DescriptorMaps
from ..matching import inside_image, match_level, run_match
from ..patches import patch_texture
from ..photometric import run_photometric, sample_windows
from ..pyramid import SearchLevel, SearchPyramid, build_pyramid
from ..verdict import match_verdict
from .acceptance import AnchorCheck, AnchorPeaks, FrameMatches, default_acceptance, run_acceptance
from .config import TrackerConfig
from .inputs import check_points, check_predicted
from .output import LossReason, TrackerOutput, TrackStatus
from .redetect import Redetector
from .step import ENDS_NOW, RETRY, FineMatch, Step, lk_pass, one_of, select_rows
from .table import TrackTable

__all__ = ["SELCTracker"]


def _rows_of(maps: DescriptorMaps, mask: torch.Tensor) -> DescriptorMaps:
    """The maps of the rows ``mask`` selects (the maps themselves, no copy, when it selects all)."""
    return maps if bool(mask.all()) else maps.select(mask)


class SELCTracker:
    r"""Multi-frame keypoint tracker with the SELC descriptor (the module docstring says what each step does).

    Feed frames one by one with :meth:`update` (or call the tracker). Each call returns a
    :class:`TrackerOutput` with the ids, positions, status, confidence, age and loss reason of every track.

    Args:
        descriptor: dense patch descriptor (default: :meth:`SELCDescriptor.from_pretrained()
            <kornia_selc.SELCDescriptor.from_pretrained>`): a :class:`~kornia_selc.SELCDescriptor`, any module
            mapping ``(M,C,P,P)`` patches to ``(M,D,P,P)`` maps, or a
            :class:`~kornia_selc.backends.DenseDescriptor`. Its ``in_channels`` (1 if absent) selects gray or
            RGB input; computation runs on its device and in its dtype. The backend runs a snapshot of its
            weights.
        config: a :class:`~kornia_selc.tracker.TrackerConfig` or a preset name (``"default"``, ``"network"``,
            ``"lk-first"``, ``"fast"``, ``"accurate"``, ``"paper"``;
            :attr:`~kornia_selc.tracker.TrackerConfig.presets`).
        checks: the acceptance parts, in order (default:
            :func:`~kornia_selc.tracker.acceptance.default_acceptance` of the config).
        redetector: makes new corners (default: :class:`~kornia_selc.tracker.redetect.Redetector` of the
            config).
        overrides: config fields, e.g. ``max_points=300``, ``patch_size=(16, 32)``,
            ``acceptance={"anchor": "check"}``.

    Example:
        >>> import skimage.data
        >>> tracker = SELCTracker(SELCDescriptor(), max_points=50)
        >>> image = skimage.data.camera()[:240, :320]
        >>> first = tracker.update(image)
        >>> out = tracker.update(np.roll(image, 1, axis=1))
        >>> out.positions.shape[1], int(first.new.sum())
        (2, 50)
    """

    def __init__(
        self,
        descriptor: Optional[object] = None,
        config: Union[TrackerConfig, str, None] = None,
        checks: Optional[Sequence[Callable[[FrameMatches], torch.Tensor]]] = None,
        redetector: Optional[Redetector] = None,
        **overrides: Any,
    ) -> None:
        self.config = merge_config(TrackerConfig, config, **overrides)
        self.descriptor, self._desc = _resolve_descriptor(descriptor, backend=self.config.backend)
        cfg = self.config
        #: the anchors' peak search of the re-acquisition and the refresh (with the correction's settings)
        self._anchors = AnchorCheck(cfg, correct=True, descriptor=self._desc)
        self._acceptance = None if checks is None else list(checks)
        if redetector is None:
            redetector = Redetector.from_config(cfg)
        self.redetector = redetector
        #: counts of the last update: ``tracked``, ``missing`` (live tracks not matched in this frame: the
        #: ``MISSING`` rows), ``new`` (of which ``new_points`` from ``points=``), ``lost``, ``coarse`` (tracks
        #: that ran the coarse levels), ``reacquired`` (of those, tracks kept), ``described`` (patches through
        #: the descriptor), ``lost_reasons`` and ``missing_reasons`` (:class:`LossReason` name -> count).
        self.stats: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.reset()

    # ------------------------------------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget every track and the previous frame; the next :meth:`update` starts afresh (ids from 0)."""
        with self._lock:
            self._reset()

    def _reset(self) -> None:
        self._point_ids = torch.zeros(0, dtype=torch.long, device=self._desc.device)
        #: the last frames, newest last, as far back as a live track was last seen: a track missing for ``m``
        #: frames was last seen in ``self._seen[-1 - m]``, where the coarse levels cut its source patch
        self._seen: list[Frame] = []
        self._size: Optional[tuple[int, int]] = None
        self._pyramid: Optional[SearchPyramid] = None
        self._parts: list[Callable[[FrameMatches], torch.Tensor]] = []
        self._frame_index = -1
        self._next_id = 0
        self._table = TrackTable(self._desc.device, self._desc.dtype, self._desc.descriptor_dim)
        reset = getattr(self.redetector, "reset", None)
        if callable(reset):
            reset()

    @property
    def _previous(self) -> Optional[Frame]:
        """The last frame (``None`` before the first)."""
        return self._seen[-1] if self._seen else None

    def _keep(self, frame: Frame) -> None:
        """Keep ``frame`` and the frames before it that a live track was last seen in (at most ``max_missing``)."""
        table = self._table
        live = table.live
        depth = int(table.missing[live].max()) if bool(live.any()) else 0
        self._seen = [*(self._seen[len(self._seen) - depth :] if depth > 0 else []), frame]

    @property
    def ids(self) -> torch.Tensor:
        """Ids of the live tracks :math:`(K,)`, the row order that ``predicted`` of :meth:`update` follows.

        The live tracks are the last output's rows that are not ``LOST``: ``TRACKED``, ``NEW`` and ``MISSING``
        (``max_missing``), which the next update searches too."""
        return self._table.ids[self._table.live]

    @property
    def positions(self) -> torch.Tensor:
        """Last known positions of the live tracks :math:`(K,2)`, in the order of :attr:`ids` (a missing track's
        from the last frame it was seen in)."""
        return self._table.positions[self._table.live]

    @property
    def point_ids(self) -> torch.Tensor:
        """Ids given to the ``points`` of the last :meth:`update` :math:`(N,)` int64, in their order; ``-1`` for
        a point that was not started (outside the image or within ``border`` pixels of its edge)."""
        return self._point_ids

    @property
    def num_tracks(self) -> int:
        """Number of live tracks (reported and missing)."""
        return len(self._table)

    @property
    def frame_index(self) -> int:
        """Index of the last frame since the last reset (``-1`` before the first)."""
        return self._frame_index

    @property
    def pyramid(self) -> Optional[SearchPyramid]:
        """The search levels (known after the first frame)."""
        return self._pyramid

    # ------------------------------------------------------------------------------------------ update
    def __call__(
        self,
        frame: FrameLike,
        predicted: Optional[Union[torch.Tensor, np.ndarray]] = None,
        points: Optional[Union[torch.Tensor, np.ndarray]] = None,
    ) -> TrackerOutput:
        return self.update(frame, predicted, points)

    def update(
        self,
        frame: FrameLike,
        predicted: Optional[Union[torch.Tensor, np.ndarray]] = None,
        points: Optional[Union[torch.Tensor, np.ndarray]] = None,
    ) -> TrackerOutput:
        """Track the live points into ``frame``, drop the lost ones and refill with new corners.

        Safe to call from several threads: calls run one at a time.

        Args:
            frame: a ``(C,H,W)`` or ``(1,C,H,W)`` float tensor in [0, 1] (C = 1 or 3, RGB), or a numpy ``HxW``
                / ``HxWx3`` image, uint8 or float in [0, 1] (channel order ``color_order``). Every frame of a
                sequence has the same size.
            predicted: optional search centres in this frame for the live tracks, :math:`(K,2)` in the order
                of :attr:`ids` (e.g. from an IMU); rows with NaN fall back to the motion model.
            points: optional positions in this frame where tracks start, the caller's own corners:
                :math:`(N,2)` or :math:`(1,N,2)` (x, y) pixels, a floating point tensor (on the descriptor's
                device) or numpy array, finite. They are reported as ``NEW`` rows with new ids
                (:attr:`point_ids` maps each point to its id), beside the tracker's own corners, which keep
                ``min_distance`` away from them and fill up to ``max_points`` (with ``redetect=False`` the
                tracker adds no corners of its own, not even on the first frame). Every point inside the image
                and at least ``border`` pixels from its edge is started, also closer than ``min_distance`` to a
                track and beyond ``max_points``; a point outside is not started (its :attr:`point_ids` entry is
                ``-1``). ``N = 0`` starts none.

        Returns:
            :class:`TrackerOutput` of this frame.

        Example:
            >>> import skimage.data
            >>> tracker = SELCTracker(SELCDescriptor(), max_points=10, redetect=False)
            >>> image = skimage.data.camera()[:240, :320]
            >>> out = tracker.update(image, points=np.array([[100.0, 80.0], [-5.0, 10.0]]))
            >>> tracker.point_ids.tolist(), out.ids.tolist(), out.new.tolist()
            ([0, -1], [0], [True])
        """
        with self._lock, torch.inference_mode(), torch_threads(self.config.torch_threads):
            return self._update(frame, predicted, points)

    def _update(
        self,
        frame_in: FrameLike,
        predicted: Optional[Union[torch.Tensor, np.ndarray]],
        points_in: Optional[Union[torch.Tensor, np.ndarray]],
    ) -> TrackerOutput:
        cfg, table = self.config, self._table
        self._described = 0
        # 1. the frame, in the descriptor's channels, device and dtype, and the caller's points
        frame = self._frame(frame_in)
        if self._size is not None and self._size != frame.size:
            raise ShapeError(
                f"frame has size {frame.size} but the sequence started at {self._size}; call reset() for a new sequence"
            )
        points = None if points_in is None else self._check_points(points_in)
        # 2. the first frame of a sequence fixes its size and search levels
        if self._size is None:
            self._start(frame)
        self._frame_index += 1
        rows = table.live.nonzero().squeeze(1)
        pred = None if predicted is None else self._check_predicted(predicted, int(rows.numel()))
        with argument_checks(False):  # the inputs are checked: the steps run on the tracker's own tensors
            table.scores = {}
            # 3.-7. follow the live tracks (prediction, LK pass, fine match, re-acquisition, acceptance, update)
            step, tracked, missing = None, 0, 0
            motion = torch.zeros(2, device=table.ids.device, dtype=table.positions.dtype)
            if rows.numel() > 0 and self._previous is not None:
                step = self._track(frame, self._previous, rows, pred)
                motion = step.motion
                alive = table.ids[rows] >= 0
                tracked = int((alive & (table.missing[rows] == 0)).sum())
                missing = int((alive & (table.missing[rows] > 0)).sum())
            # 8. start the caller's points and refill with new corners
            detect = cfg.redetect or (self._previous is None and points is None)
            new, started = self._birth(frame, motion, points, detect)
            self._keep(frame)
            # 9. compact the table when many slots are free, then report
            keep = table.compact_if_sparse()
            if keep is not None and new is not None:
                new = new[keep]
        out = self._output(new, step)
        lost = None if step is None else step.lost
        self.stats = {
            "tracked": tracked,
            "missing": missing,
            "new": 0 if new is None else int(new.sum()),
            "new_points": started,
            "lost": 0 if lost is None else int(lost["ids"].numel()),
            "lk": 0 if step is None else step.lk,
            "coarse": 0 if step is None else step.coarse,
            "reacquired": 0 if step is None else step.reacquired,
            "described": self._described,
            "lost_reasons": out.reason_counts(),
            "missing_reasons": out.reason_counts(TrackStatus.MISSING),
        }
        return out

    # ---------------------------------------------------------------------------------------- the steps
    def _frame(self, frame: FrameLike) -> Frame:
        device = self._desc.device
        if isinstance(frame, torch.Tensor) and frame.device != device:
            raise DeviceError(
                f"frame is on {frame.device} but the descriptor is on {device}; move them to the same device"
            )
        return Frame.from_input(
            frame, self._desc.in_channels, device, self._desc.dtype, color_order=self.config.color_order
        )

    def _start(self, frame: Frame) -> None:
        self._size = frame.size
        self._pyramid = build_pyramid(frame.size, self.config)
        given = self._acceptance
        parts = given if given is not None else default_acceptance(self.config, frame.size, self._desc)
        self._parts = list(parts)

    def _check_predicted(self, predicted: object, k: int) -> torch.Tensor:
        return check_predicted(predicted, k, self._table.positions)

    def _check_points(self, points: object) -> torch.Tensor:
        return check_points(points, self._table.positions)

    def _describe(self, patches: torch.Tensor) -> DescriptorMaps:
        self._described += int(patches.shape[0])
        return self._desc.describe(patches)

    def _fine(
        self,
        frame: Frame,
        centres: torch.Tensor,
        source: DescriptorMaps,
        points0: torch.Tensor,
        level_index: int,
        described: Optional[tuple[torch.Tensor, DescriptorMaps]] = None,
    ) -> FineMatch:
        """Fine match of ``K`` tracks into patches of ``frame`` centred at the integer ``centres`` (``described``:
        those patches and their maps, when this step's batch described them already)."""
        cfg = self.config
        level = self._fine_level
        if described is None:
            patches = self._patches(frame, centres)
            maps = self._describe(patches)
        else:
            patches, maps = described
        res = run_match(self._desc, source, points0, maps, cfg, mutual=True)
        back = (res["points0_back"] - points0).norm(dim=-1) * level.scale
        return FineMatch(
            positions=level.to_image(res["points1"], centres),
            confidence=res["confidence"],
            mutual_error=back,
            trusted=level.trusted(res["points1"]),
            texture=patch_texture(patches),
            maps=maps,
            centres=centres,
            level=torch.full_like(res["confidence"], float(level_index)),
        )

    @property
    def _levels(self) -> SearchPyramid:
        if self._pyramid is None:
            raise RuntimeError("the search levels are built by the first frame")
        return self._pyramid

    @property
    def _fine_level(self) -> SearchLevel:
        return self._levels.fine

    def _verdict(self, fine: FineMatch) -> torch.Tensor:
        """Reason codes :math:`(K,)` of the fine matches' own checks (:func:`~kornia_selc.verdict.match_verdict`)."""
        return match_verdict(
            self.config,
            confidence=fine.confidence,
            trusted=fine.trusted,
            inside=self._inside(fine.positions),
            texture=fine.texture,
            mutual_error=fine.mutual_error,
        )

    def _inside(self, points: torch.Tensor) -> torch.Tensor:
        """Which ``points`` lie inside the frame, at least ``border`` pixels from its edge."""
        h, w = self._size  # type: ignore[misc]
        return inside_image(points, h, w, float(self.config.border))

    def _coarse(self, frame: Frame, origin: torch.Tensor, centres: torch.Tensor, gap: torch.Tensor) -> torch.Tensor:
        """Coarse-to-fine estimate through the coarse levels: tracks at ``origin`` in the frame they were last
        seen in (``gap`` :math:`(K,)` frames before the previous one: a missing track's source is its last view,
        not the frame that did not show it), searched around ``centres`` in ``frame``. Returns image positions
        :math:`(K,2)`."""
        groups = [(self._seen_in(int(g)), (gap == g).nonzero().squeeze(1)) for g in gap.unique().tolist()]
        for level in self._levels.coarse:
            self._described += 2 * int(origin.shape[0])
            patches0 = None
            if len(groups) > 1:  # sources from several frames, put back in the rows' order
                cut = torch.cat([level.extract(seen.image, origin[idx][None], seen.cache)[0] for seen, idx in groups])
                order = torch.cat([idx for _, idx in groups])
                patches0 = torch.empty_like(cut).index_copy_(0, order, cut)
            source = groups[0][0]
            res = match_level(
                level,
                self._desc,
                source.image,
                frame.image,
                origin[None],
                centres[None],
                self.config,
                False,
                (source.cache, frame.cache),
                patches0=patches0,
            )
            centres = res.keypoints1[0]
        return centres

    def _seen_in(self, gap: int) -> Frame:
        """The frame a track missing for ``gap`` frames was last seen in (the oldest kept one at most)."""
        return self._seen[max(-len(self._seen), -1 - gap)]

    def _lk_pass(
        self, previous: Frame, frame: Frame, last: torch.Tensor, predicted: torch.Tensor, seen: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:func:`~kornia_selc.tracker.step.lk_pass` of the tracks ``seen`` in ``previous``, kept inside the frame."""
        easy, positions, fb = lk_pass(previous.gray_u8(), frame.gray_u8(), last, predicted, seen, self.config)
        return easy & self._inside(positions), positions, fb

    def _refresh(
        self,
        idx: torch.Tensor,
        positions: torch.Tensor,
        anchor: torch.Tensor,
        described: tuple[DescriptorMaps, torch.Tensor],
    ) -> tuple[torch.Tensor, DescriptorMaps, torch.Tensor]:
        """Anchor correction of the rows ``idx`` that the Lucas-Kanade pass keeps (``lk_pass.refresh``): with the
        maps of their patches of this frame and those patches' centres (``described``), a row moves onto its
        anchor's peak where that is trusted and within ``anchor_threshold`` (in place, in ``positions``).
        Returns the rows, their maps and the patch centres."""
        acc = self.config.acceptance
        maps, centres = described
        found, peak, _, inside = self._anchors.locate(maps, anchor[idx], centres, self._fine_level)
        near = (found - positions[idx]).norm(dim=-1) <= acc.anchor_threshold
        move = inside & (peak >= acc.anchor_min_similarity) & near
        positions[idx[move]] = found[move].to(positions.dtype)
        return idx, maps, centres

    def _describe_at(self, frame: Frame, points: torch.Tensor) -> tuple[DescriptorMaps, torch.Tensor]:
        """Fine maps of ``frame``'s patches centred at the whole pixels nearest ``points``, and those centres."""
        centres = points.round()
        return self._describe(self._patches(frame, centres)), centres

    def _patches(self, frame: Frame, centres: torch.Tensor) -> torch.Tensor:
        """Fine-level patches :math:`(K,C,P,P)` of ``frame`` centred at ``centres`` :math:`(K,2)`."""
        return self._fine_level.extract(frame.image, centres[None], frame.cache)[0]

    def _describe_batch(self, groups: Sequence[Optional[torch.Tensor]]) -> list[Optional[DescriptorMaps]]:
        """The maps of several groups of patches (``None``: no patch) from one descriptor call: a call has a
        fixed cost whatever its batch."""
        filled = [g for g in groups if g is not None]
        if not filled:
            return [None] * len(groups)
        maps = self._describe(filled[0] if len(filled) == 1 else torch.cat(filled))
        out: list[Optional[DescriptorMaps]] = []
        start = 0
        for g in groups:
            if g is None:
                out.append(None)
                continue
            n = int(g.shape[0])
            out.append(maps if n == len(maps) else maps.select(slice(start, start + n)))
            start += n
        return out

    def _network_inputs(
        self,
        frame: Frame,
        previous: Frame,
        rows: torch.Tensor,
        last: torch.Tensor,
        hard: torch.Tensor,
        due: torch.Tensor,
        unseen: torch.Tensor,
        positions: torch.Tensor,
        fine_centres: Optional[torch.Tensor],
    ) -> tuple[Optional[tuple[DescriptorMaps, torch.Tensor]], Optional[tuple[torch.Tensor, DescriptorMaps]]]:
        """What the network needs this step, from one descriptor call, before it matches (rows index ``rows``):

        - the birth patches of the tracks it needs (``hard``, ``due``) that have no anchor yet: their anchors,
          and the source maps of the ``hard`` ones not seen since their first frame (``unseen``);
        - the patches of ``previous`` around the other ``hard`` tracks not described there (the Lucas-Kanade pass
          followed them into it): their source maps (the anchors and sources go into the table);
        - the patches of ``frame`` around the ``due`` tracks' ``positions`` (the refresh), and around the ``hard``
          tracks' ``fine_centres`` (the fine match; ``None``: matched later, after the coarse levels).

        Returns the refresh's maps and centres and the fine match's patches and maps (``None`` where not asked).
        """
        table, level = self._table, self._fine_level
        k = int(rows.numel())
        is_hard = torch.zeros(k, dtype=torch.bool, device=rows.device)
        is_hard[hard] = True
        to_source = is_hard & ~table.described[rows]
        needs_anchor = is_hard.clone()
        needs_anchor[due] = True
        needs_anchor &= ~table.anchored[rows]
        births = needs_anchor | (to_source & unseen)
        need_idx, stale_idx = births.nonzero().squeeze(1), (to_source & ~unseen).nonzero().squeeze(1)
        anchor_of, source_of = needs_anchor[births], (to_source & unseen)[births]  # of the ``births`` rows

        def cut(image: Frame, centres: torch.Tensor) -> Optional[torch.Tensor]:
            return self._patches(image, centres) if centres.shape[0] > 0 else None

        stale_centres = last[stale_idx].round()
        refresh_centres = positions[due].round()
        fine_patches = None if fine_centres is None else cut(frame, fine_centres)
        births_at = rows[need_idx]
        patches = table.birth.index_select(0, births_at) if births_at.numel() > 0 and table.birth is not None else None
        birth_maps, stale_maps, refresh_maps, fine_maps = self._describe_batch(
            [patches, cut(previous, stale_centres), cut(frame, refresh_centres), fine_patches]
        )
        if birth_maps is not None:
            if bool(anchor_of.any()):
                on = need_idx[anchor_of]
                centre = last.new_full((int(on.numel()), 2), level.centre)
                table.set_anchor(rows[on], _rows_of(birth_maps, anchor_of).sample(centre))
            if bool(source_of.any()):
                on = need_idx[source_of]
                table.set_source(rows[on], _rows_of(birth_maps, source_of), table.centres[rows[on]])
        if stale_maps is not None:
            table.set_source(rows[stale_idx], stale_maps, stale_centres)
        refresh = None if refresh_maps is None else (refresh_maps, refresh_centres)
        fine = None if fine_patches is None or fine_maps is None else (fine_patches, fine_maps)
        return refresh, fine

    def _sources(self, rows: torch.Tensor, last: torch.Tensor) -> tuple[DescriptorMaps, torch.Tensor]:
        """The source maps of the slots ``rows`` (described ones) and each track's position in them."""
        table = self._table
        return table.maps_of(rows), self._fine_level.to_patch(last, table.centres[rows])

    def _refresh_photometric(self) -> bool:
        """Whether the Lucas-Kanade pass refreshes by the photometric step first (``lk_pass.refresh_by``)."""
        cfg = self.config
        return cfg.lk_pass.refresh_by == "photometric" and cfg.photometric.window is not None

    def _coarse_first(self) -> bool:
        """Whether every track runs the coarse levels before its fine match (``coarse="always"``)."""
        return self.config.coarse == "always" and bool(self._levels.coarse)

    def _match(
        self,
        frame: Frame,
        rows: torch.Tensor,
        last: torch.Tensor,
        predicted: torch.Tensor,
        described: Optional[tuple[torch.Tensor, DescriptorMaps]],
    ) -> tuple[FineMatch, torch.Tensor, int, int, Optional[AnchorPeaks]]:
        """Steps 4-5 for the slots ``rows``: the fine match around the prediction (``described``: its patches and
        their maps, from this step's batch), then the re-acquisition of the failed ones through the coarse levels
        and their anchor. Returns the matches, their reason codes, the counts of tracks that ran the coarse
        levels and were re-acquired, and the anchors' peaks in the matches' maps (``None`` with the anchor off).
        The table keeps the rows' source maps: a track that goes missing keeps them for its next search."""
        cfg, pyramid = self.config, self._levels
        source, points0 = self._sources(rows, last)
        centres, coarse_rows = predicted, 0
        if self._coarse_first():
            centres = self._coarse(frame, last, predicted, self._table.missing[rows])
            coarse_rows = int(rows.numel())
        level_index = 0 if cfg.coarse == "always" else len(pyramid) - 1
        fine = self._fine(frame, centres.round(), source, points0, level_index, described)
        reason = self._verdict(fine)
        retry = one_of(reason, RETRY)
        reacquired = 0
        if cfg.coarse == "auto" and pyramid.coarse and bool(retry.any()):
            idx = retry.nonzero().squeeze(1)
            coarse_rows = int(idx.numel())
            hedge = last[idx] + 0.5 * (predicted[idx] - last[idx])  # half way: a motion that turns is found too
            estimate = self._coarse(frame, last[idx], hedge, self._table.missing[rows[idx]])
            again = self._fine(frame, estimate.round(), source.select(idx), points0[idx], 0)
            verdict = self._verdict(again)
            passed = verdict == 0
            take = torch.zeros_like(retry)
            take[idx[passed]] = True
            fine.take(take, select_rows(again, passed))
            reason[idx] = verdict  # a track that still fails ends with the reason of its last attempt
            reacquired = int(passed.sum())
        peaks = None
        if cfg.acceptance.anchor != "off":  # one search of the anchors: the re-acquisition's and the anchor check's
            anchor = self._table.anchor[rows]  # type: ignore[index]
            peaks = self._anchors.peaks(fine.maps, anchor, fine.centres, self._fine_level)
            reacquired += self._anchor_reacquire(fine, reason, peaks)
        return fine, reason, coarse_rows, reacquired, peaks

    def _track(self, frame: Frame, previous: Frame, rows: torch.Tensor, pred: Optional[torch.Tensor]) -> Step:
        cfg, table, level = self.config, self._table, self._fine_level
        # 3. predict: constant velocity (or the caller's positions); a missing track is extrapolated further
        last = table.positions[rows]
        velocity = table.velocity[rows]
        gap = (table.missing[rows] + 1).to(last.dtype)
        predicted = last + velocity * gap[:, None] if cfg.motion_model == "constant_velocity" else last.clone()
        if pred is not None:
            predicted = torch.where(torch.isfinite(pred), pred, predicted)
        k = int(rows.numel())
        # 4. the Lucas-Kanade pass (lk_pass) keeps the tracks it follows surely, the network matches the others
        easy = torch.zeros(k, dtype=torch.bool, device=rows.device)
        positions, confidence, fb = predicted.clone(), torch.ones_like(last[:, 0]), None
        refreshed: Optional[tuple[torch.Tensor, DescriptorMaps, torch.Tensor]] = None
        due, retouched = rows[:0], rows[:0]  # the refresh through the anchor, and by the photometric step alone
        if cfg.lk_pass.enabled:
            easy, lk_positions, fb = self._lk_pass(previous, frame, last, predicted, table.missing[rows] == 0)
            positions[easy] = lk_positions[easy]
            confidence = 1.0 / (1.0 + fb)
            if cfg.lk_pass.refresh > 0 and cfg.acceptance.anchor == "correct":  # LK's drift, bounded
                turn = easy & ((table.ids[rows] + self._frame_index) % cfg.lk_pass.refresh == 0)
                if self._refresh_photometric():  # the anchor for those whose photometric refresh was refused
                    pending = table.refresh_due[rows]
                    due, retouched = (easy & pending).nonzero().squeeze(1), (turn & ~pending).nonzero().squeeze(1)
                else:
                    due = turn.nonzero().squeeze(1)
        hard = (~easy).nonzero().squeeze(1)
        unseen = table.age[rows] == table.missing[rows]  # not seen since its first frame: its source is its birth patch
        # one descriptor call for the anchors and sources the step needs, the refresh and the fine match
        fine_centres = None if self._coarse_first() else predicted[hard].round()
        refresh_maps, described = self._network_inputs(
            frame, previous, rows, last, hard, due, unseen, positions, fine_centres
        )
        if refresh_maps is not None:
            refreshed = self._refresh(due, positions, table.anchor[rows], refresh_maps)
        reason = torch.zeros(k, dtype=torch.uint8, device=rows.device)
        fine, coarse_rows, reacquired, peaks = None, 0, 0, None
        if hard.numel() > 0:  # 4.-5. fine match, re-acquisition through the coarse levels and the anchor
            fine, reason[hard], coarse_rows, reacquired, peaks = self._match(
                frame, rows[hard], last[hard], predicted[hard], described
            )
            positions[hard], confidence[hard] = fine.positions, fine.confidence
        # a track that could not be matched while its prediction left the image has left the view
        reason[(reason != 0) & ~self._inside(predicted)] = int(LossReason.BORDER)
        # 6. acceptance parts: jump bound, anchor drift, geometry (the anchor on the described rows)
        matches = FrameMatches(
            previous=last,
            predicted=predicted,
            positions=positions,
            confidence=confidence,
            ok=reason == 0,
            maps=fine.maps if fine is not None else None,
            centres=fine.centres if fine is not None else last[:0],
            anchor=table.anchor[rows],  # type: ignore[index]
            level=level,
            image_size=self._size,  # type: ignore[arg-type]
            velocity=velocity,
            gap=gap,
            described=None if fine is not None and hard.numel() == k else ~easy,
            anchor_peaks=peaks,
        )
        run_acceptance(self._parts, matches, reason)
        accepted = None
        if cfg.photometric.window is not None and table.template is not None:
            # the network's rows, and the refreshed ones: both refreshes end with the step to the first window
            refined = ~easy
            refined[due] = True
            refined[retouched] = True
            accepted = self._photometric(frame, matches, table.template[rows], (reason == 0) & refined)
        reason[(reason == 0) & ~self._inside(matches.positions)] = int(LossReason.BORDER)
        ok = reason == 0
        if cfg.lk_pass.enabled:  # a refused photometric refresh: the anchor's refresh at the next frame
            table.refresh_due[rows] = False
            if accepted is not None and retouched.numel() > 0:
                table.refresh_due[rows[retouched[ok[retouched] & ~accepted[retouched]]]] = True
        # 7. update the state: a failed track goes missing (keeping its last maps) or ends; the lost tracks
        # are reported once, with their last reliable position
        missing = ~ok & (table.missing[rows] < cfg.max_missing) & ~one_of(reason, ENDS_NOW)
        ends = ~ok & ~missing
        kept = rows[ok]
        table.velocity[kept] = matches.motion()[ok]
        table.positions[kept] = matches.positions[ok]
        table.age[rows[ok | missing]] += 1
        table.missing[kept] = 0
        table.missing[rows[missing]] += 1
        table.searched[rows[missing]] = predicted[missing]  # a MISSING row reports where it was searched for
        table.reason[rows] = torch.where(missing, reason, torch.zeros_like(reason))
        if fine is not None:  # the new maps; a missing track keeps the ones it was seen in (the table's, its source)
            kept_maps = missing[hard]
            if bool(kept_maps.any()):
                idx = kept_maps.nonzero().squeeze(1)
                fine.maps.assign(idx, table.maps_of(rows[hard[idx]]))
                fine.centres[idx] = table.centres[rows[hard[idx]]]
            table.set_source(rows[hard], fine.maps, fine.centres)  # by reference where the rows are all the slots
        # followed by LK, then refused: the patch it was seen in (a track not seen since its first frame keeps
        # its birth patch)
        stale = missing & easy & ~table.described[rows] & ~unseen
        if bool(stale.any()):
            table.set_source(rows[stale], *self._describe_at(previous, last[stale]))
        table.described[rows[easy & ok]] = False
        if refreshed is not None:  # the refreshed tracks keep this frame's patches as their next source
            idx, maps, centres = refreshed
            good = ok[idx]
            if bool(good.any()):
                table.set_source(rows[idx[good]], _rows_of(maps, good), centres[good])
        table.confidence[rows] = torch.where(missing, torch.full_like(confidence, float("nan")), confidence)
        gone = rows[ends]
        lost = {
            "ids": table.ids[gone].clone(),
            "positions": last[ends],
            "confidence": confidence[ends],
            "age": table.age[gone].clone(),
            "reason": reason[ends],
        }
        lost_scores = None
        if cfg.diagnostics:
            values = self._scores(hard, fine, matches, fb)
            table.set_scores(rows[~ends], {name: v[~ends] for name, v in values.items()})
            lost_scores = {name: v[ends] for name, v in values.items()}
        table.release(gone)
        moved = table.velocity[kept]
        motion = moved.median(dim=0).values if moved.shape[0] > 0 else torch.zeros_like(last[0])
        return Step(lost, lost_scores, motion, coarse_rows, reacquired, int((easy & ok).sum()))

    def _photometric(
        self, frame: Frame, matches: FrameMatches, template: torch.Tensor, ok: torch.Tensor
    ) -> torch.Tensor:
        """The final photometric step of the rows ``ok``, against each track's window from its first frame.
        Returns where the step was taken (``False`` where refused or not run)."""
        cfg = self.config
        idx = ok.nonzero().squeeze(1)
        ncc = torch.full_like(matches.confidence, float("nan"))
        accepted = torch.zeros_like(ok)
        if idx.numel() > 0:
            out = run_photometric(
                self._desc,
                frame.image,
                matches.positions[idx][None],
                template[idx][None],
                cfg.photometric.iterations,
                cfg.photometric.min_ncc,
                cfg.photometric.max_shift,
            )
            matches.positions[idx] = out["points"][0]
            ncc[idx] = out["ncc"][0]
            accepted[idx] = out["accepted"][0].to(accepted.device)
        matches.scores["photometric_ncc"] = ncc
        return accepted

    def _anchor_reacquire(self, fine: FineMatch, reason: torch.Tensor, peaks: AnchorPeaks) -> int:
        """Accept a failed match where the track's anchor is found (``peaks``: the anchors' peaks in ``fine``'s
        maps), strongly and unambiguously, in its patch."""
        retry = one_of(reason, RETRY)
        if not bool(retry.any()):
            return 0
        idx = retry.nonzero().squeeze(1)
        cfg = self.config
        pos, peak, margin, inside = peaks.positions[idx], peaks.similarity[idx], peaks.margin[idx], peaks.inside[idx]
        acc = cfg.acceptance
        found = inside & (peak >= max(acc.anchor_min_similarity, cfg.min_confidence)) & (margin >= acc.anchor_margin)
        good = idx[found]
        fine.positions[good] = pos[found]
        fine.confidence[good] = peak[found]
        reason[good] = 0
        return int(good.numel())

    def _scores(
        self, hard: torch.Tensor, fine: Optional[FineMatch], matches: FrameMatches, fb: Optional[torch.Tensor]
    ) -> dict[str, torch.Tensor]:
        """Diagnostics of the ``K`` rows of this frame (name -> :math:`(K,)`; NaN where a score was not made:
        the network's scores of the rows the Lucas-Kanade pass followed)."""
        k = int(matches.confidence.shape[0])
        values = {"confidence": matches.confidence.float()}
        for name in ("mutual_error", "texture", "level"):
            full = torch.full((k,), float("nan"), device=matches.confidence.device)
            if fine is not None:
                full[hard] = getattr(fine, name).float()
            values[name] = full
        if fb is not None:
            values["lk_fb_error"] = fb.float()
        return {**values, **{name: v.float() for name, v in matches.scores.items()}}

    def _birth(
        self, frame: Frame, motion: torch.Tensor, given: Optional[torch.Tensor], detect: bool
    ) -> tuple[Optional[torch.Tensor], int]:
        """Start tracks on the caller's points ``given`` (those inside the image), then on corners detected
        away from the live tracks and from them (with ``detect``). Returns the mask of the new slots (``None``
        when none) and the number of the caller's points started."""
        cfg, table = self.config, self._table
        h, w = frame.size
        points = torch.zeros(0, 2, device=table.ids.device, dtype=table.positions.dtype)
        self._point_ids = torch.zeros(0, dtype=torch.long, device=table.ids.device)
        if given is not None:
            inside = inside_image(given, h, w, float(cfg.border))
            points = given[inside]
            self._point_ids = torch.full(inside.shape, -1, dtype=torch.long, device=table.ids.device)
            self._point_ids[inside] = torch.arange(
                self._next_id, self._next_id + int(points.shape[0]), device=table.ids.device
            )
        started = int(points.shape[0])
        if detect:
            live = table.live
            existing = torch.cat([table.positions[live], points]) if bool(live.any()) or started else None
            room = cfg.max_points - len(table) - started
            points = torch.cat([points, self.redetector(frame, existing, room).to(points.dtype)])
        q = int(points.shape[0])
        if q == 0:
            return None, started
        # their patches are described when the network first needs them (with that frame's batch)
        patches = self._patches(frame, points)
        template = None
        if cfg.photometric.window is not None:
            gray = to_channels(frame.image, 1).to(points.dtype)
            template = sample_windows(gray, points[None], cfg.photometric.window)[0]
        ids = torch.arange(self._next_id, self._next_id + q, device=table.ids.device, dtype=torch.long)
        self._next_id += q
        velocity = motion.expand(q, 2) if cfg.motion_model == "constant_velocity" else torch.zeros_like(points)
        slots = table.add(ids, points, velocity, patches, cfg.max_points, template)
        mask = torch.zeros(table.slots, dtype=torch.bool, device=table.ids.device)
        mask[slots] = True
        return mask, started

    def _output(self, new: Optional[torch.Tensor], step: Optional[Step]) -> TrackerOutput:
        """Live slots in slot order (``NEW`` where ``new``, ``MISSING`` where not matched, else ``TRACKED``),
        then the tracks lost now (``step``'s)."""
        table = self._table
        live = table.live
        if new is None:
            new = torch.zeros_like(live)
        gone = table.missing > 0
        status = torch.where(gone, int(TrackStatus.MISSING), int(TrackStatus.TRACKED))
        status = torch.where(new, int(TrackStatus.NEW), status).to(torch.uint8)[live]
        ids, age, conf = table.ids[live], table.age[live], table.confidence[live]
        pos = torch.where(gone[:, None], table.searched, table.positions)[live]
        reason = table.reason[live].clone()
        diagnostics = None
        if table.scores and step is not None and step.lost_scores is not None:
            diagnostics = {k: torch.cat([v[live], step.lost_scores[k]]) for k, v in table.scores.items()}
        lost = None if step is None else step.lost
        if lost is not None and lost["ids"].numel() > 0:
            n = int(lost["ids"].numel())
            status = torch.cat(
                [status, torch.full((n,), int(TrackStatus.LOST), dtype=torch.uint8, device=status.device)]
            )
            ids = torch.cat([ids, lost["ids"]])
            pos = torch.cat([pos, lost["positions"]])
            conf = torch.cat([conf, lost["confidence"].to(conf.dtype)])
            age = torch.cat([age, lost["age"]])
            reason = torch.cat([reason, lost["reason"]])
        return TrackerOutput(
            ids=ids.clone(),
            positions=pos.clone(),
            status=status,
            confidence=conf.clone(),
            age=age.clone(),
            frame_index=self._frame_index,
            reason=reason,
            diagnostics=diagnostics,
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}(config={self.config})"
