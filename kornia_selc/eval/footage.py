"""Tracking on real footage: round trips of the held-out real clips, and a compressed clip against its twin.

Real video has no truth, so two protocols stand in for it (DESIGN.md, "Tracking protocols"):

- **Round trips** (:func:`footage_round_trips`, scored by :func:`~kornia_selc.eval.tracking.evaluate_round_trip`):
  each held-out clip of :data:`~kornia_selc.data.FOOTAGE` is cut into windows of ``K + 1`` frames played
  ``0 .. K .. 0``, each visit with fresh sensor noise; ``"clean"`` adds faint noise only, ``"low_quality"``
  darkens, defocuses, adds noise and JPEG-compresses (:data:`~kornia_selc.data.round_trip.ROUND_TRIP_CAMERAS`). A track
  that survives must come back where it started.
- **A compressed twin** (:func:`evaluate_pseudo_truth`): ``carphone_distorted`` is ``carphone_pristine``
  heavily compressed. An LK front end on the pristine frames gives pseudo-truth positions; every tracker
  runs on the distorted frames from the same start points and is scored against it, on the tracks the
  reference keeps (:func:`pseudo_truth_metrics`).

Both report survival and precision together, for trackers started from the same points.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np
import torch

from ..data import FOOTAGE, available_footage, read_footage, round_trip_clip
from ..data.round_trip import RoundTrip
from ..errors import ShapeError, ValueRangeError
from .lk_frontend import LKTracker
from .tracking import THRESHOLDS, TrackerFactory, TrackRun, run_tracker

__all__ = ["evaluate_pseudo_truth", "footage_round_trips", "footage_windows", "pseudo_truth_metrics"]


def footage_windows(name: str, length: int, count: Optional[int] = None) -> list[tuple[int, int]]:
    """``(start, stop)`` windows of ``length + 1`` frames laid end to end over clip ``name``.

    Example:
        >>> footage_windows("carphone_pristine", 40)
        [(0, 41), (40, 81)]
    """
    if name not in FOOTAGE:
        raise ValueRangeError(f"name must be one of {sorted(FOOTAGE)}, got {name!r}")
    if isinstance(length, bool) or not isinstance(length, int) or length < 1:
        raise ValueRangeError(f"length must be a whole number >= 1, got {length!r}")
    total = FOOTAGE[name].num_frames
    starts = list(range(0, total - length, length))
    if count is not None:
        starts = starts[:count]
    return [(s, s + length + 1) for s in starts]


def footage_round_trips(
    names: Optional[Sequence[str]] = None,
    length: int = 40,
    camera: str = "clean",
    seed: int = 0,
    count: Optional[int] = None,
) -> list[RoundTrip]:
    """Round trips ``0 .. K .. 0`` over windows of real clips (the held-out clips on this machine by default).

    Args:
        names: clips of :data:`~kornia_selc.data.FOOTAGE`; ``None``: :func:`~kornia_selc.data.available_footage`
            of the ``"heldout"`` split.
        length: ``K``.
        camera: ``"clean"`` or ``"low_quality"`` (:func:`~kornia_selc.data.round_trip_clip`).
        seed: fixes the noise; each window gets its own.
        count: at most this many windows per clip.

    Returns:
        one :class:`~kornia_selc.data.RoundTrip` per window, named ``clip[start:stop]``.
    """
    names = available_footage("heldout") if names is None else list(names)
    trips = []
    for c, name in enumerate(names):
        for w, (start, stop) in enumerate(footage_windows(name, length, count)):
            frames = read_footage(name, frames=(start, stop))
            trips.append(
                round_trip_clip(frames, length, camera, seed=seed + 1000 * c + w, name=f"{name}[{start}:{stop}]")
            )
    return trips


def pseudo_truth_metrics(
    run: TrackRun, truth: torch.Tensor, truth_alive: torch.Tensor, thresholds: Sequence[float] = THRESHOLDS
) -> dict[str, Any]:
    """Scores of a run against pseudo-truth tracks of the same start points.

    Only the tracks whose reference is alive in the last frame count (``num_tracks``); of those: ``alive``
    (share alive at the end), ``recall@t`` (alive and within ``t`` px of the reference at the end),
    ``precision@t`` (the same over the alive ones) and ``median_error`` (of the alive ones, px).

    Args:
        run: the tracker's run (its ``points0`` are the reference's start points).
        truth: ``(T,N,2)`` reference positions, NaN where the reference is not alive.
        truth_alive: ``(T,N)`` bool.
        thresholds: pixel thresholds.

    Example:
        >>> import skimage.data
        >>> image = skimage.data.camera()[:120, :160]
        >>> run = run_tracker(LKTracker(max_points=20), [image, image])
        >>> m = pseudo_truth_metrics(run, run.positions, run.alive)
        >>> m["alive"], m["recall@1"], m["median_error"]
        (1.0, 1.0, 0.0)
    """
    if truth.shape[:2] != run.positions.shape[:2] or truth_alive.shape != run.alive.shape:
        raise ShapeError(
            f"truth must be (T,N,2) and truth_alive (T,N) as the run's {tuple(run.positions.shape[:2])}, "
            f"got {tuple(truth.shape)} and {tuple(truth_alive.shape)}"
        )
    keep = truth_alive[-1]
    n = int(keep.sum())
    final = run.alive[-1] & keep
    err = (run.positions[-1] - truth[-1].to(run.positions.dtype)).norm(dim=-1)
    survivors = err[final]
    alive = int(final.sum())
    out: dict[str, Any] = {
        "num_tracks": n,
        "alive": alive / n if n else math.nan,
        "median_error": float(np.median(survivors.numpy())) if alive else math.nan,
    }
    for t in thresholds:
        good = int((final & (err <= t)).sum())
        out[f"recall@{t:g}"] = good / n if n else math.nan
        out[f"precision@{t:g}"] = good / alive if alive else math.nan
    return out


def evaluate_pseudo_truth(
    trackers: Mapping[str, TrackerFactory],
    degraded: torch.Tensor,
    clean: torch.Tensor,
    thresholds: Sequence[float] = THRESHOLDS,
    reference: Optional[Callable[[torch.Tensor], Any]] = None,
) -> dict[str, Any]:
    """Trackers on degraded frames, scored against a reference tracker run on their clean twins.

    The first tracker's start points (of ``degraded[0]``) start every other tracker and the reference
    (an :class:`~kornia_selc.eval.tracking.LKTracker` on ``clean`` by default).

    Args:
        trackers: name -> factory (:data:`~kornia_selc.eval.tracking.TrackerFactory`).
        degraded: ``(T,C,H,W)`` frames the trackers see.
        clean: ``(T,C,H,W)`` the same moments, clean.
        thresholds: pixel thresholds.
        reference: ``start points -> tracker`` for the pseudo-truth (``LKTracker(points=...)`` by default).

    Returns:
        dict with ``reference_alive`` (share of the start points the reference keeps to the end) and
        ``methods``: name -> ``metrics`` (:func:`pseudo_truth_metrics`) and ``ms_per_frame``.
    """
    if degraded.shape != clean.shape or degraded.dim() != 4:
        raise ShapeError(
            f"degraded and clean must be (T,C,H,W) of one shape, got {tuple(degraded.shape)} and {tuple(clean.shape)}"
        )
    make_reference = reference or (lambda start: LKTracker(max_points=max(1, int(start.shape[0])), points=start))
    start: Optional[torch.Tensor] = None
    runs: dict[str, TrackRun] = {}
    for name, make in trackers.items():
        runs[name] = run_tracker(make(start), degraded)
        if start is None:
            start = runs[name].points0.to(torch.float32)
    if start is None:
        raise ValueRangeError("trackers must hold at least one tracker")
    ref = run_tracker(make_reference(start), clean)
    # every run reports its tracks in its own order: lay them out on the first tracker's start points
    points0 = runs[next(iter(runs))].points0
    truth, truth_alive = _aligned(ref, points0)
    out: dict[str, Any] = {
        "reference_alive": float(truth_alive[-1].float().mean()) if truth_alive.numel() else math.nan,
        "methods": {},
    }
    for name, run in runs.items():
        positions, alive = _aligned(run, points0)
        aligned = TrackRun(
            ids0=torch.arange(points0.shape[0]),
            points0=points0,
            positions=positions,
            alive=alive,
            confidence=torch.full(alive.shape, math.nan, dtype=torch.float64),
            end_frame=torch.full((points0.shape[0],), -1, dtype=torch.long),
            end_reason=torch.full((points0.shape[0],), -1, dtype=torch.long),
            reason_names=run.reason_names,
            rows={},
            seconds=run.seconds,
        )
        out["methods"][name] = {
            "metrics": pseudo_truth_metrics(aligned, truth, truth_alive, thresholds),
            "ms_per_frame": run.ms_per_frame(),
        }
    return out


def _aligned(run: TrackRun, points0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``run``'s positions ``(T,N,2)`` and alive flags ``(T,N)`` laid out on ``points0`` (NaN / False where it
    started no track at a point)."""
    cols = _match_points(run.points0, points0)
    found = cols >= 0
    positions = torch.full((run.positions.shape[0], points0.shape[0], 2), math.nan, dtype=run.positions.dtype)
    alive = torch.zeros((run.alive.shape[0], points0.shape[0]), dtype=torch.bool)
    positions[:, found] = run.positions[:, cols[found]]
    alive[:, found] = run.alive[:, cols[found]]
    return positions, alive


def _match_points(points: torch.Tensor, targets: torch.Tensor, tol: float = 1e-3) -> torch.Tensor:
    """For each target, the index of the point at the same place (-1 if none)."""
    if points.numel() == 0 or targets.numel() == 0:
        return torch.full((int(targets.shape[0]),), -1, dtype=torch.long)
    d = torch.cdist(targets.double(), points.double())
    best, idx = d.min(dim=1)
    return torch.where(best <= tol, idx, torch.full_like(idx, -1))
