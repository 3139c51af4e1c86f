"""TrackerConfig: every setting of :class:`~kornia_selc.SELCTracker`, checked once, with presets."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Optional

from .._checks import check_choice, check_positive, check_range
from .._threads import check_threads
from ..backends import BACKENDS
from ..config import COARSE_MODES, MatchConfig, _Settings
from ..detection import DETECTORS, check_quality
from ..errors import DTypeError
from ..frames import COLOR_ORDERS

__all__ = [
    "ANCHOR_MODES",
    "AcceptanceConfig",
    "LKPassConfig",
    "COARSE_MODES",
    "DETECTORS",
    "GEOMETRIC_CHECKS",
    "MOTION_MODELS",
    "REFRESH_BY",
    "TrackerConfig",
]

ANCHOR_MODES = ("correct", "check", "off")
MOTION_MODELS = ("constant_velocity", "none")
GEOMETRIC_CHECKS = (None, "local", "fundamental", "homography")
#: How the Lucas-Kanade pass's refresh pulls a track back to its first frame (:class:`LKPassConfig`).
REFRESH_BY = ("photometric", "anchor")


@dataclass(frozen=True)
class AcceptanceConfig(_Settings):
    """Settings of the tracker's acceptance parts (:mod:`kornia_selc.tracker.acceptance`), nested as
    :attr:`TrackerConfig.acceptance`: the jump bound, the anchor, and the geometric check with the knobs of
    its ``"local"`` kind (:class:`~kornia_selc.tracker.acceptance.LocalMotionCheck`).

    Args:
        jump_factor: a match may move at most ``jump_factor * |expected motion| + jump_margin`` pixels from
            the track's last position (a longer jump ends the track as ``JUMP``); the expected motion is the
            largest of the predicted displacement, the last displacement and the frame's median displacement.
        jump_margin: see ``jump_factor`` (pixels).
        anchor: ``"correct"`` (the descriptor of the track's first frame, its *anchor*, is found in every new
            frame; when it is found near the track, the track moves onto it, so frame-to-frame errors do not
            accumulate; when it is found far away the track has drifted and ends), ``"check"`` (drift ends the
            track, no correction) or ``"off"``.
        anchor_threshold: largest distance in pixels between the anchor's peak and the track.
        anchor_min_similarity: anchor peak similarity from which the anchor is trusted (both defaults from
            the per-step curves of ``benchmarks/calibrate.py``).
        anchor_margin: smallest margin (peak minus second peak similarity) of an anchor peak that re-acquires
            a track whose own match failed (with ``anchor`` not ``"off"``).
        geometric_check: ``"local"`` (each track's motion must agree with the motion of its nearest
            neighbours, so independently moving objects keep their tracks), ``"fundamental"`` /
            ``"homography"`` (RANSAC between the previous and new positions of the tracked points, OpenCV;
            only the outliers end) or ``None``.
        geometric_threshold: largest disagreement in pixels; ``None``: 0.25 % of the image diagonal (2 px at
            640x480), at least 2 px (``benchmarks/calibrate.py``, synthetic and ``--footage`` real: the
            disagreement that best separates right from wrong steps is 1.7-1.9 px, in pixels whatever the
            frame's size); the local check widens it on noisy frames (``adaptive``).
        neighbours: the local check compares a track with this many nearest tracks (in the previous frame).
        min_neighbours: accepted neighbours a track needs to be judged; a track with that many neighbours of
            which fewer were accepted has no support and is rejected; a more isolated track is kept. At most
            ``neighbours``.
        min_agree: neighbours whose motion must agree with a judged track's; at most ``min_neighbours``.
        radius: farthest neighbour, pixels; ``None``: half the image's short side.
        relative: two motions agree when they differ by at most ``threshold + relative * |motion|`` pixels
            (rotation and scale change make neighbours' motions differ in proportion to the motion).
        adaptive: on noisy footage the threshold grows to ``adaptive`` times the frame's median disagreement;
            0 keeps it fixed.
        max_growth: the adaptive threshold stays at most ``max_growth`` times the threshold (a frame of garbage
            matches must not widen it without bound); at least 1.

    Example:
        >>> AcceptanceConfig(neighbours=6, min_neighbours=3).min_agree
        2
        >>> AcceptanceConfig(min_agree=4)
        Traceback (most recent call last):
        ...
        kornia_selc.errors.ValueRangeError: acceptance.min_agree must be in [1, 3], got 4
    """

    jump_factor: float = 3.0
    jump_margin: float = 8.0
    anchor: str = "correct"
    anchor_threshold: float = 3.0
    anchor_min_similarity: float = 0.885
    anchor_margin: float = 0.1
    geometric_check: Optional[str] = "local"
    geometric_threshold: Optional[float] = None
    neighbours: int = 8
    min_neighbours: int = 3
    min_agree: int = 2
    radius: Optional[float] = None
    relative: float = 0.1
    adaptive: float = 3.0
    max_growth: float = 2.0

    def __post_init__(self) -> None:
        p = "acceptance."
        check_positive(self.jump_factor, p + "jump_factor", allow_zero=True)
        check_positive(self.jump_margin, p + "jump_margin")
        check_choice(self.anchor, p + "anchor", ANCHOR_MODES)
        check_positive(self.anchor_threshold, p + "anchor_threshold")
        check_range(self.anchor_min_similarity, p + "anchor_min_similarity", -1.0, 1.0)
        check_range(self.anchor_margin, p + "anchor_margin", 0.0, 2.0)
        check_choice(self.geometric_check, p + "geometric_check", GEOMETRIC_CHECKS)
        if self.geometric_threshold is not None:
            check_positive(self.geometric_threshold, p + "geometric_threshold")
        check_positive(self.neighbours, p + "neighbours", integer=True)
        check_range(self.min_neighbours, p + "min_neighbours", 1, self.neighbours, integer=True)
        check_range(self.min_agree, p + "min_agree", 1, self.min_neighbours, integer=True)
        if self.radius is not None:
            check_positive(self.radius, p + "radius")
        check_positive(self.relative, p + "relative", allow_zero=True)
        check_positive(self.adaptive, p + "adaptive", allow_zero=True)
        check_range(self.max_growth, p + "max_growth", 1.0, float("inf"))


@dataclass(frozen=True)
class LKPassConfig(_Settings):
    """The tracker's Lucas-Kanade pass, nested as :attr:`TrackerConfig.lk_pass`; on by default.

    With ``enabled``, each track seen in the previous frame is first followed by bidirectional pyramidal
    Lucas-Kanade (:func:`~kornia_selc.supervision.bidirectional_lk`, from its last position, started at the
    motion prediction); where the backward track comes back within ``fb`` pixels, LK's result is kept, and only
    the other tracks (LK failed or unsure: blur, noise, a light change, a large motion) go through the
    descriptor, the coarse levels and the anchor. The jump and geometric checks judge every track; the anchor
    check the described ones, the photometric step those and the refreshed ones. The confidence of a track LK keeps is
    ``1 / (1 + forward-backward error)``.

    On the held-out real clips this default keeps more tracks than the descriptor for every track (preset
    ``"network"``) and than an OpenCV LK front end, in less time per frame than the network preset, with as
    little drift and slightly coarser survivors (the Benchmarks and Real footage pages of the docs).

    Args:
        enabled: run the pass (``False``: preset ``"network"``, the descriptor for every track).
        fb: largest forward-backward error of a step LK keeps, pixels (0.25: the error below which
            ``benchmarks/calibrate.py`` counts an LK step as sure).
        window: LK window side.
        levels: LK pyramid levels (OpenCV ``maxLevel = levels - 1``).
        min_ncc: also require this normalised cross-correlation of the two LK windows (``None``: no test).
        refresh: every ``refresh`` frames (staggered by id) a track LK keeps is pulled back to its first frame
            (with ``acceptance.anchor="correct"``), so LK's drift stays bounded; how, ``refresh_by`` says. 0
            (preset ``"lk-first"``): only the tracks LK is unsure of see their first frame.
        refresh_by: ``"photometric"`` (default): the refreshed track takes the photometric step to its window
            of the first frame (:class:`PhotometricConfig`); where that step is refused (it leaves
            ``photometric.max_shift``, or the windows' correlation stays under ``photometric.min_ncc``: LK has
            drifted further, or the view changed), the track is described at the next frame and moves onto its
            anchor's peak, as with ``"anchor"``. ``"anchor"``: every refreshed track is described in its patch
            around LK's result and moves onto its anchor's peak where that is trusted and within
            ``acceptance.anchor_threshold``, then takes the photometric step (one patch of the descriptor per
            refreshed track). Without the photometric step (``photometric.window=None``), ``"anchor"``.

    Example:
        >>> cfg = LKPassConfig()
        >>> cfg.enabled, cfg.refresh, cfg.refresh_by, cfg.replace(enabled=False).enabled
        (True, 4, 'photometric', False)
    """

    enabled: bool = True
    fb: float = 0.25
    window: int = 21
    levels: int = 3
    min_ncc: Optional[float] = None
    refresh: int = 4
    refresh_by: str = "photometric"

    def __post_init__(self) -> None:
        p = "lk_pass."
        if not isinstance(self.enabled, bool):
            raise DTypeError(f"{p}enabled must be True or False, got {self.enabled!r}")
        check_positive(self.fb, p + "fb")
        check_range(self.window, p + "window", 3, 101, integer=True)
        check_range(self.levels, p + "levels", 1, 8, integer=True)
        if self.min_ncc is not None:
            check_range(self.min_ncc, p + "min_ncc", -1.0, 1.0)
        check_positive(self.refresh, p + "refresh", integer=True, allow_zero=True)
        check_choice(self.refresh_by, p + "refresh_by", REFRESH_BY)


@dataclass(frozen=True)
class TrackerConfig(MatchConfig):
    """Settings of :class:`~kornia_selc.SELCTracker`: the matching fields of
    :class:`~kornia_selc.config.MatchConfig` plus the tracker's own. Every field is also a keyword argument of
    ``SELCTracker`` and a ``--flag`` of ``kornia-selc track``; a nested config's fields are set by a dict
    (``acceptance={"jump_factor": 2.0}``, ``photometric={"window": None}``) or by ``--acceptance.jump-factor``
    and ``--photometric.window``.

    Args:
        coarse: as in :class:`~kornia_selc.config.MatchConfig`, but ``"auto"`` by default: the fine level
            matches around the motion prediction and only the tracks whose fine match fails are re-acquired
            through the coarse levels (the jump, anchor and geometric checks guard what the fine level
            accepts); ``"always"`` runs every level for every track.
        max_points: number of tracks kept (refilled by re-detection).
        min_distance: smallest distance between a new corner and any track, pixels; ``None``: 1/24 of the
            short side, at least 8 (:func:`default_min_distance`).
        detector: corners of the re-detection, ``"fast"`` (FAST with an adaptive threshold,
            :func:`~kornia_selc.detection.detect_fast`) or ``"shi-tomasi"``
            (:func:`~kornia_selc.detection.detect_shi_tomasi`).
        fast_threshold: FAST threshold (0..255 scale): the corners above it come first.
        min_fast_threshold: floor of the adaptive FAST threshold: when ``fast_threshold`` gives too few
            corners (low contrast, blur; 27 of 500 on the first frame of a real street clip), weaker ones down
            to this floor fill the count. Equal to ``fast_threshold``: no adaptation.
        shi_tomasi_quality: smallest Shi-Tomasi response relative to the frame's largest, in (0, 1].
        border: tracks closer than this to the image edge are dropped and no corner is detected there (pixels);
            0 (default): a track ends when its match leaves the image (patches repeat the border pixels).
        min_texture: smallest standard deviation of a patch's intensities (images in [0, 1]) that is matched;
            flatter patches (a black or saturated frame) end the track as ``TEXTURELESS``.
        motion_model: ``"constant_velocity"`` (search around position + last displacement; a new track starts
            with the median displacement of the live tracks) or ``"none"``.
        acceptance: the acceptance parts' settings (:class:`AcceptanceConfig`: jump bound, anchor, geometric
            check), e.g. ``acceptance={"anchor": "check"}``.
        max_missing: frames a track may go unmatched before it ends. A missing track is reported as a
            ``MISSING`` row at its prediction (never as tracked: the tracker never reports a track it cannot see
            as tracked) and searched again in the next frames around its extrapolated position, from its last
            maps, so a noisy, blurred or occluded frame does not end it; when it is found it is reported
            ``TRACKED`` again under its id. Tracks that leave the image end at once. 0 ends every track at its
            first failure.
        redetect: refill to ``max_points`` with new corners every frame (``False``: the tracker starts only the
            ``points`` given to :meth:`~kornia_selc.SELCTracker.update`, and its own corners only on a first
            frame passed without ``points``).
        redetect_cells: rows of the re-detection grid: only cells short of their share of tracks are searched
            (:class:`~kornia_selc.tracker.redetect.Redetector`); 0 searches the whole image every frame.
        color_order: channel order of ``HxWx3`` numpy frames, ``"rgb"`` (default) or ``"bgr"`` (OpenCV).
        backend: inference backend of the descriptor (:mod:`kornia_selc.backends`).
        torch_threads: torch's intra-op threads while :meth:`~kornia_selc.SELCTracker.update` runs (and of the
            ONNX Runtime session it opens), restored after each call; ``None``: torch's setting as it stands.
            One by default: a frame is many small operators, which more threads do not speed up on an idle
            machine and which stall when other work holds a core (``lk-first`` at 176x144 beside one busy
            process, three runs: 38.4-46.9 ms per frame with one thread, 53.1-121.0 ms with two; at 1296x720 one
            run of two threads took 904.8 ms per frame).
        diagnostics: report per-row scores in :attr:`TrackerOutput.diagnostics`.
        lk_pass: the Lucas-Kanade pass (:class:`LKPassConfig`; on by default, with the photometric refresh
            every fourth frame; off in the presets ``"network"``, ``"accurate"`` and ``"paper"``).
    """

    coarse: str = "auto"  # the coarse levels re-acquire the tracks whose fine match fails
    max_points: int = 500
    min_distance: Optional[float] = None
    detector: str = "fast"
    fast_threshold: int = 20
    min_fast_threshold: int = 5
    shi_tomasi_quality: float = 0.0003
    border: int = 0
    motion_model: str = "constant_velocity"
    acceptance: AcceptanceConfig = field(default_factory=AcceptanceConfig)
    max_missing: int = 2
    redetect: bool = True
    redetect_cells: int = 8
    color_order: str = "rgb"
    backend: str = "auto"
    torch_threads: Optional[int] = 1
    diagnostics: bool = False
    lk_pass: LKPassConfig = field(default_factory=LKPassConfig)

    presets: ClassVar[dict[str, dict[str, Any]]] = {
        "default": {},
        "fast": MatchConfig.presets["fast"],
        # the descriptor for every track, two fine iterations
        "accurate": {"patch_size": 32, "iterations": 2, "lk_pass": {"enabled": False}},
        # the paper's pyramid for every point, no Lucas-Kanade pass, no anchor and no geometric check
        "paper": {
            "coarse": "always",
            "acceptance": {"anchor": "off", "geometric_check": None},
            "lk_pass": {"enabled": False},
        },
        # the descriptor for every track, every frame: no Lucas-Kanade pass
        "network": {"lk_pass": {"enabled": False}},
        # the default: Lucas-Kanade for the tracks it follows surely, the descriptor for the others and, every
        # fourth frame, the photometric step of each track (the anchor where it is refused); its name as a preset
        "hybrid": {},
        # the default with every refreshed track described and moved onto its anchor's peak first
        "anchor-refresh": {"lk_pass": {"refresh_by": "anchor"}},
        # Lucas-Kanade for the tracks it follows surely, the descriptor only for the others (no refresh)
        "lk-first": {"lk_pass": {"refresh": 0}},
    }
    moved: ClassVar[dict[str, str]] = {
        **MatchConfig.moved,
        **{
            name: f"acceptance.{name}"
            for name in (
                "anchor",
                "anchor_threshold",
                "anchor_min_similarity",
                "jump_factor",
                "jump_margin",
                "geometric_check",
                "geometric_threshold",
            )
        },
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        check_positive(self.max_points, "max_points", integer=True)
        if self.min_distance is not None:
            check_positive(self.min_distance, "min_distance", allow_zero=True)
        check_positive(self.fast_threshold, "fast_threshold", integer=True)
        check_range(self.fast_threshold, "fast_threshold", 1, 255, integer=True)
        check_choice(self.detector, "detector", DETECTORS)
        check_range(self.min_fast_threshold, "min_fast_threshold", 1, self.fast_threshold, integer=True)
        check_quality(self.shi_tomasi_quality, "shi_tomasi_quality")
        check_positive(self.border, "border", integer=True, allow_zero=True)
        check_choice(self.motion_model, "motion_model", MOTION_MODELS)
        for name in ("redetect", "diagnostics"):
            if not isinstance(getattr(self, name), bool):
                raise DTypeError(f"{name} must be True or False, got {getattr(self, name)!r}")
        check_positive(self.redetect_cells, "redetect_cells", integer=True, allow_zero=True)
        check_positive(self.max_missing, "max_missing", integer=True, allow_zero=True)
        check_choice(self.color_order, "color_order", COLOR_ORDERS)
        check_choice(self.backend, "backend", BACKENDS)
        if self.torch_threads is not None:
            check_threads(self.torch_threads, "torch_threads")
