"""Long-term drift: how far tracks wander from the truth over 100+ low-quality frames, and how many survive.

Each sequence is a :class:`~kornia_selc.data.SyntheticSequence` (a camera moving smoothly over an
evaluation photo, with exposure drift, motion blur, noise and JPEG), so the true position of any point of
frame 0 is known in every frame. FAST points of frame 0 (those :class:`~kornia_selc.SELCTracker` detects in
its first frame) are tracked to the end without re-detection by:

- ``"selc"``: :class:`~kornia_selc.SELCTracker` as it comes (the Lucas-Kanade pass,
  :class:`~kornia_selc.tracker.LKPassConfig`: Lucas-Kanade for the tracks it follows surely, the descriptor for
  the others, and every fourth frame the photometric step of each track to its first window, through its anchor
  where that is refused) with its anchor check correcting drift (``acceptance.anchor="correct"``);
- ``"selc-anchor-refresh"``: preset ``"anchor-refresh"``: the same, each refreshed track described and moved onto
  its anchor's peak before the photometric step;
- ``"selc-network"``: preset ``"network"``: the descriptor for every track, every frame, with the anchor
  correction;
- ``"selc-check"``: preset ``"network"`` whose anchor check only marks drifted tracks lost
  (``acceptance.anchor="check"``);
- ``"selc-noanchor"``: preset ``"network"`` with the anchor check switched off (``acceptance.anchor="off"``),
  frame-to-frame matching only;
- ``"selc-lk-first"``: preset ``"lk-first"``: Lucas-Kanade for the tracks it follows surely, the descriptor only
  for the others;
- ``"lk"``: OpenCV pyramidal LK frame to frame, forward-backward checked
  (:func:`~kornia_selc.supervision.bidirectional_lk`); a track is dropped the first time the check fails.

Per frame ``t`` and method: ``mean_error`` (pixels, over the surviving tracks whose true position is
inside frame ``t``), ``within_1px`` (share of those within 1 px), ``survival`` (surviving tracks / tracks in
frame 0; a track that is missing in frame ``t``, :attr:`~kornia_selc.tracker.TrackerConfig.max_missing`,
does not count there), and ``visible`` (share of the frame-0 points still inside frame ``t``: the most any method can
keep). Tracks are pooled over the sequences.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np
import torch
from torch import nn

from .._checks import check_floating, check_names, check_positive, check_tensor
from ..errors import DTypeError, ShapeError, ValueRangeError
from ..tracker.config import TrackerConfig
from .hpatches import describe_descriptor
from .tracking import LKTracker, TrackRun, run_tracker

__all__ = ["DRIFT_METHODS", "evaluate_drift", "track_lk", "track_selc"]

#: Methods :func:`evaluate_drift` can run.
DRIFT_METHODS: tuple[str, ...] = (
    "selc",
    "selc-anchor-refresh",
    "selc-network",
    "selc-check",
    "selc-noanchor",
    "selc-lk-first",
    "lk",
)

#: The anchor mode and further tracker settings of each SELC method.
_SETTINGS: dict[str, tuple[str, dict[str, Any]]] = {
    "selc": ("correct", {}),
    "selc-anchor-refresh": ("correct", TrackerConfig.presets["anchor-refresh"]),
    "selc-network": ("correct", TrackerConfig.presets["network"]),
    "selc-check": ("check", TrackerConfig.presets["network"]),
    "selc-noanchor": ("off", TrackerConfig.presets["network"]),
    "selc-lk-first": ("correct", TrackerConfig.presets["lk-first"]),
}
_LABELS = {
    "selc": "SELC tracker (LK pass, refresh 4, anchor correct)",
    "selc-anchor-refresh": "SELC tracker, preset anchor-refresh (LK pass)",
    "selc-check": "SELC tracker, preset network, anchor check",
    "selc-noanchor": "SELC tracker, preset network, no anchor",
    "selc-network": "SELC tracker, preset network (anchor correct)",
    "selc-lk-first": "SELC tracker, preset lk-first (LK pass)",
    "lk": "OpenCV LK (bidirectional, frame to frame)",
}


def _check_frames(frames: object) -> torch.Tensor:
    """``frames`` as the trackers here take them: a ``(T,C,H,W)`` floating point tensor with ``T >= 1``."""
    frames = check_tensor(frames, "frames")
    if frames.dim() != 4 or frames.shape[0] == 0 or frames.shape[1] not in (1, 3):
        raise ShapeError(f"frames must have shape (T,C,H,W) with T >= 1 and C 1 or 3, got {tuple(frames.shape)}")
    check_floating(frames, "frames")
    return frames


def _as_dict(run: TrackRun) -> dict[str, torch.Tensor]:
    return {"points0": run.points0, "positions": run.positions, "alive": run.alive, "seconds": run.seconds}


def track_selc(
    frames: torch.Tensor,
    descriptor: nn.Module,
    max_points: int = 500,
    anchor: str = "correct",
    **tracker_kwargs: Any,
) -> dict[str, torch.Tensor]:
    """Track the FAST points :class:`~kornia_selc.SELCTracker` detects in frame 0 through ``frames``.

    Args:
        frames: :math:`(T,C,H,W)` float in [0, 1].
        descriptor: the dense descriptor module.
        max_points: FAST points detected in frame 0.
        anchor: the tracker's anchor mode (``"correct"``, ``"check"`` or ``"off"``: its ``acceptance.anchor``).
        tracker_kwargs: further :class:`~kornia_selc.tracker.TrackerConfig` settings (re-detection is always
            off).

    Returns:
        dict with ``points0 (N,2)`` (frame 0), ``positions (T,N,2)`` (NaN once a track is lost),
        ``alive (T,N)`` bool, and ``seconds (T,)`` per update (see :func:`~kornia_selc.eval.tracking.run_tracker`).
    """
    from ..config import merge_config
    from ..tracker import SELCTracker, TrackerConfig

    frames = _check_frames(frames)
    config = merge_config(TrackerConfig, None, max_points=max_points, redetect=False, **tracker_kwargs)
    tracker = SELCTracker(descriptor, config.replace(acceptance={"anchor": anchor}))
    return _as_dict(run_tracker(tracker, frames))


def track_lk(
    frames: torch.Tensor,
    points0: torch.Tensor,
    fb_threshold: float = 1.0,
    win_size: int = 21,
    levels: int = 3,
) -> dict[str, torch.Tensor]:
    """Frame-to-frame bidirectional LK from ``points0``; a track is dropped when its check fails once.

    The :class:`~kornia_selc.eval.tracking.LKTracker` front end without re-detection and without a border
    margin (a track is kept up to the image edge).

    Args:
        frames: :math:`(T,C,H,W)` float in [0, 1].
        points0: :math:`(N,2)` points of frame 0.
        fb_threshold: largest forward-backward error in pixels.
        win_size: LK window side.
        levels: LK pyramid levels.

    Returns:
        dict with ``points0``, ``positions (T,N,2)`` (NaN once lost), ``alive (T,N)`` and ``seconds (T,)``.

    Example:
        >>> import skimage.data
        >>> frame = torch.from_numpy(skimage.data.camera()).float()[None] / 255
        >>> out = track_lk(torch.stack([frame, frame, frame]), torch.tensor([[200.0, 63.0]]))
        >>> out["alive"].tolist()
        [[True], [True], [True]]
    """
    frames = _check_frames(frames)
    points0 = check_tensor(points0, "points0")
    if points0.dim() != 2 or points0.shape[-1] != 2:
        raise ShapeError(f"points0 must have shape (N,2), got {tuple(points0.shape)}")
    check_floating(points0, "points0")
    n = max(1, int(points0.shape[0]))
    tracker = LKTracker(
        max_points=n,
        points=points0,
        win_size=win_size,
        levels=levels,
        fb_threshold=fb_threshold,
        border=0,
        redetect=False,
    )
    return _as_dict(run_tracker(tracker, frames))


def evaluate_drift(
    descriptor: Optional[nn.Module] = None,
    methods: Sequence[str] = ("selc", "selc-noanchor", "lk"),
    photos: Union[str, Sequence[str]] = "eval",
    num_frames: int = 120,
    seeds: Sequence[int] = (0,),
    max_points: int = 200,
    image_size: tuple[int, int] = (240, 320),
    motion: str = "moderate",
    degrade: Union[bool, str] = "low_quality",
    summary_frames: Sequence[int] = (10, 50, 100),
    lk_fb_threshold: float = 1.0,
    tracker_kwargs: Optional[dict[str, Any]] = None,
    descriptor_source: Optional[str] = None,
    progress: Optional[Callable[[str], None]] = None,
) -> dict[str, Any]:
    """Per-frame drift and survival of SELC (with and without the anchor check) and LK on synthetic sequences.

    Args:
        descriptor: the SELC descriptor (default :meth:`~kornia_selc.SELCDescriptor.from_pretrained`).
        methods: entries of :data:`DRIFT_METHODS`.
        photos: ``"eval"`` (:data:`~kornia_selc.data.EVAL_PHOTOS`, never seen in training) or photo names.
        num_frames: frames per sequence (at least the largest of ``summary_frames`` + 1 to report it).
        seeds: one sequence per photo and seed.
        max_points: FAST points detected in frame 0.
        image_size: ``(H, W)`` of the frames.
        motion: camera motion preset of :class:`~kornia_selc.data.SyntheticSequence`.
        degrade: degradation preset (``"low_quality"``, ``"mild"``, ``"none"``).
        summary_frames: frames of the summary table.
        lk_fb_threshold: forward-backward threshold of the LK baseline.
        tracker_kwargs: further :class:`~kornia_selc.SELCTracker` arguments for the SELC methods.
        descriptor_source: how the descriptor was obtained, for the report.
        progress: called with a short message after each sequence and method.

    Returns:
        dict with ``benchmark``, ``settings``, ``descriptor``, ``sequences`` (names), ``summary_frames`` and
        ``methods``: name -> ``label``, ``ms_per_frame``, ``per_frame`` (lists of ``mean_error``,
        ``within_1px``, ``survival``, ``visible``, one value per frame) and ``summary`` (frame -> the same
        values at that frame).

    Example:
        >>> res = evaluate_drift(methods=["lk"], photos=["camera"], num_frames=12, max_points=20,
        ...                      image_size=(96, 128), summary_frames=(10,))
        >>> res["methods"]["lk"]["summary"]["10"]["survival"] <= 1.0
        True
    """
    from ..data import EVAL_PHOTOS, SyntheticSequence

    methods = check_names(methods, "methods")
    if not isinstance(photos, str):
        photos = check_names(photos, "photos")
    if descriptor is not None and not isinstance(descriptor, nn.Module):
        raise DTypeError(f"descriptor must be a torch.nn.Module or None, got {type(descriptor).__name__}")
    if not isinstance(seeds, (list, tuple)):
        raise DTypeError(f"seeds must be a list of ints, got {type(seeds).__name__}")
    for seed in seeds:
        check_positive(seed, "seeds", integer=True, allow_zero=True)
    if tracker_kwargs is not None and not isinstance(tracker_kwargs, dict):
        raise DTypeError(f"tracker_kwargs must be a dict or None, got {type(tracker_kwargs).__name__}")
    if descriptor_source is not None and not isinstance(descriptor_source, str):
        raise DTypeError(f"descriptor_source must be a str or None, got {type(descriptor_source).__name__}")
    if progress is not None and not callable(progress):
        raise DTypeError(f"progress must be a callable or None, got {type(progress).__name__}")
    bad = [m for m in methods if m not in DRIFT_METHODS]
    if bad:
        raise ValueRangeError(f"unknown method(s) {bad}; choose from {DRIFT_METHODS}")
    if not methods:
        raise ValueRangeError("methods must hold at least one method")
    check_positive(num_frames, "num_frames", integer=True)
    if num_frames < 2:
        raise ValueRangeError(f"num_frames must be >= 2, got {num_frames}")
    check_positive(max_points, "max_points", integer=True)
    if not seeds:
        raise ValueRangeError("seeds must hold at least one seed")
    # checked before the (minutes-long) run, not when the summary is written
    if not isinstance(summary_frames, (list, tuple)):
        raise DTypeError(f"summary_frames must be a list of frame numbers, got {type(summary_frames).__name__}")
    for frame in summary_frames:
        check_positive(frame, "summary_frames", integer=True, allow_zero=True)
    check_positive(lk_fb_threshold, "lk_fb_threshold")
    names = list(EVAL_PHOTOS) if photos == "eval" else ([photos] if isinstance(photos, str) else list(photos))
    selc = [m for m in methods if m.startswith("selc")]
    from ..descriptor import SELCDescriptor

    if descriptor is None and selc:
        descriptor = SELCDescriptor.from_pretrained()
        descriptor_source = descriptor_source or "shipped weights (from_pretrained)"
    # FAST detection in frame 0 does not involve the descriptor: an LK-only run detects with a plain one
    detector = descriptor if descriptor is not None else SELCDescriptor()
    kwargs = dict(tracker_kwargs or {})

    t_total = num_frames
    err_sum = {m: np.zeros(t_total) for m in methods}
    err_count = {m: np.zeros(t_total) for m in methods}
    within = {m: np.zeros(t_total) for m in methods}
    alive_sum = {m: np.zeros(t_total) for m in methods}
    visible_sum = {m: np.zeros(t_total) for m in methods}
    total = dict.fromkeys(methods, 0)
    seconds = dict.fromkeys(methods, 0.0)
    frames_timed = dict.fromkeys(methods, 0)
    sequences = []
    for photo in names:
        for seed in seeds:
            seq = SyntheticSequence(
                photo,
                num_frames=num_frames,
                image_size=image_size,
                seed=int(seed),
                motion=motion,
                degrade=degrade,
            )
            frames = seq.frames
            sequences.append(f"{seq.name}/seed{seed}")
            first_points: Optional[torch.Tensor] = None
            runs: dict[str, dict[str, torch.Tensor]] = {}
            for m in [*selc, *[m for m in methods if not m.startswith("selc")]]:
                if m == "lk":
                    if first_points is None:
                        # the same FAST points the tracker starts from (its first frame, no tracking)
                        first_points = track_selc(frames[:1], detector, max_points, **kwargs)["points0"]
                    runs[m] = track_lk(frames, first_points, fb_threshold=lk_fb_threshold)
                else:
                    anchor, settings = _SETTINGS[m]
                    runs[m] = track_selc(
                        frames, descriptor, max_points, anchor, **{**kwargs, **settings}  # type: ignore[arg-type]
                    )
                    first_points = runs[m]["points0"] if first_points is None else first_points
                run = runs[m]
                truth, visible = seq.ground_truth(run["points0"])
                err = (run["positions"] - truth).norm(dim=-1)  # (T,N), NaN where lost
                scored = run["alive"] & visible
                err_sum[m] += torch.where(scored, err, torch.zeros_like(err)).sum(dim=1).numpy()
                err_count[m] += scored.sum(dim=1).numpy()
                within[m] += (scored & (err <= 1.0)).sum(dim=1).numpy()
                alive_sum[m] += run["alive"].sum(dim=1).numpy()
                visible_sum[m] += visible.sum(dim=1).numpy()
                total[m] += int(run["points0"].shape[0])
                seconds[m] += float(run["seconds"][1:].sum())
                frames_timed[m] += t_total - 1
                if progress is not None:
                    mean = err_sum[m][-1] / max(err_count[m][-1], 1)
                    progress(
                        f"{seq.name}/seed{seed} {m}: {int(run['points0'].shape[0])} points, "
                        f"{int(run['alive'][-1].sum())} alive at frame {t_total - 1}, "
                        f"last-frame error {mean:.2f} px"
                    )

    def _ratio(a: np.ndarray, b: Union[np.ndarray, float]) -> list[float]:
        b = np.broadcast_to(np.asarray(b, dtype=np.float64), a.shape)
        return [float(x / y) if y > 0 else math.nan for x, y in zip(a, b)]

    frames_kept = [f for f in summary_frames if 0 <= f < t_total]
    kind = type(descriptor).__name__ if descriptor is not None else "SELCDescriptor"
    suffix = "" if kind == "SELCDescriptor" else f" + {kind}"
    out_methods: dict[str, Any] = {}
    for m in methods:
        per_frame = {
            "mean_error": _ratio(err_sum[m], err_count[m]),
            "within_1px": _ratio(within[m], err_count[m]),
            "survival": _ratio(alive_sum[m], float(total[m])),
            "visible": _ratio(visible_sum[m], float(total[m])),
        }
        out_methods[m] = {
            "label": _LABELS[m] if m == "lk" else _LABELS[m].replace("SELC tracker", f"SELC tracker{suffix}"),
            "ms_per_frame": 1000.0 * seconds[m] / max(frames_timed[m], 1),
            "num_tracks": total[m],
            "per_frame": per_frame,
            "summary": {str(f): {k: v[f] for k, v in per_frame.items()} for f in frames_kept},
        }
    return {
        "benchmark": "drift",
        "settings": {
            "num_frames": num_frames,
            "image_size": list(image_size),
            "max_points": max_points,
            "motion": motion,
            "degrade": degrade,
            "seeds": [int(s) for s in seeds],
            "lk_fb_threshold": lk_fb_threshold,
            "tracker_kwargs": {k: repr(v) for k, v in kwargs.items()},
        },
        "descriptor": describe_descriptor(descriptor, descriptor_source) if selc else "none (LK only)",
        "sequences": sequences,
        "summary_frames": frames_kept,
        "methods": out_methods,
    }
