"""Tracking benchmarks: survival and precision of the tracks started on the first frame, with or without truth.

Any tracker with the :class:`~kornia_selc.SELCTracker` interface (``update(frame) -> TrackerOutput``) is
measured by one code path, :func:`run_tracker`; :class:`LKTracker` is an OpenCV pyramidal Lucas-Kanade
front end with that interface (21x21 window, 3 levels, forward-backward check 1 px, no RANSAC), the
reference every table compares against, started from the same points on the same frames.

- **With truth** (:func:`truth_metrics`, :func:`evaluate_tracking`; footage with exact truth such as
  :class:`~kornia_selc.data.RealisticSequence`): per frame, the share of the started tracks that is alive
  (survival), the share whose point was visible in every frame so far (the most any tracker can keep, as a
  lost track never comes back), recall@t (alive,
  point visible and within ``t`` px of the truth, over all started tracks), precision@t (the same over the
  alive tracks: a track alive on a hidden point counts as wrong), the median and mean error of the alive
  tracks on visible points; why tracks ended (the tracker's ``reason`` codes when its output has them) and
  whether the point was still visible then.
- **Without truth** (:func:`round_trip_metrics`, :func:`evaluate_round_trip`; any clip played ``0 .. K ..
  0`` with fresh noise per visit, :func:`~kornia_selc.data.round_trip_clip`): alive at the end, round-trip
  recall@t (alive and back within ``t`` px of the start, over all started tracks) and the survivors'
  median round-trip error.
- In both, a track counts as alive in a frame where it is reported ``TRACKED`` (``MISSING`` rows, tracks being
  searched for, are not alive), and the tracks seen in every frame so far (``alive_every_frame``) are counted
  apart from those that went missing and came back under their id (``came_back``).
- :func:`track_rows`: every row a tracker reported, with its true error, confidence and any other per-row
  score the output carries, to draw curves of true against false tracks and calibrate acceptance.

Survival and precision are always reported together: a tracker that keeps few perfect tracks and one that
keeps many drifting ones look different.
"""

from __future__ import annotations

import enum
import functools
import math
import sys
import time
from dataclasses import dataclass, fields
from typing import Any, Callable, Iterable, Mapping, Optional, Protocol, Sequence, Union

import numpy as np
import torch

from ..errors import ShapeError, ValueRangeError
from ..tracker import TrackerOutput, TrackStatus
from .lk_frontend import LKLossReason, LKTracker, LKTrackerOutput

__all__ = [
    "LKLossReason",
    "LKTracker",
    "LKTrackerOutput",
    "THRESHOLDS",
    "Tracker",
    "TrackerFactory",
    "TrackRun",
    "default_trackers",
    "evaluate_round_trip",
    "evaluate_tracking",
    "reason_names",
    "round_trip_metrics",
    "run_tracker",
    "track_rows",
    "truth_metrics",
]

#: Thresholds (pixels) of recall and precision.
THRESHOLDS: tuple[float, ...] = (1.0, 3.0)


class Tracker(Protocol):
    """What the benchmarks need of a tracker: ``update(frame) -> TrackerOutput`` (rows: live, then lost)."""

    def update(self, frame: Any) -> TrackerOutput: ...


#: Builds a fresh tracker for one clip; receives the start points of the clip's first frame (``(N,2)``,
#: those of the first tracker run on the clip) or ``None``, and may use or ignore them.
TrackerFactory = Callable[[Optional[torch.Tensor]], Tracker]


# ----------------------------------------------------------------------------------------------- running

_BASE_FIELDS = {"ids", "positions", "status", "confidence", "age", "frame_index"}


def _per_row_fields(out: Any) -> dict[str, torch.Tensor]:
    """Extra per-row tensors of an output (``reason``, scores): every 1-D tensor field with one value per row."""
    n = int(out.ids.shape[0])
    names = [f.name for f in fields(out)] if hasattr(out, "__dataclass_fields__") else []
    names += [k for k in getattr(out, "__dict__", {}) if k not in names]
    extra: dict[str, torch.Tensor] = {}
    for name in names:
        if name in _BASE_FIELDS:
            continue
        value = getattr(out, name, None)
        if isinstance(value, torch.Tensor) and value.dim() == 1 and int(value.shape[0]) == n:
            extra[name] = value.detach().cpu()
    return extra


def _reason_enums(module_name: str) -> list[type[enum.IntEnum]]:
    module = sys.modules.get(module_name)
    found = []
    for value in vars(module).values() if module is not None else ():
        if isinstance(value, type) and issubclass(value, enum.IntEnum) and "reason" in value.__name__.lower():
            found.append(value)
    return found


def reason_names(*objects: Any) -> dict[int, str]:
    """Names of loss-reason codes: the members of the ``IntEnum`` classes named ``*Reason*`` of the first
    module that defines one, looking in the modules of ``objects`` (a tracker, its output), then in
    :mod:`kornia_selc`.

    Example:
        >>> reason_names(LKTracker())[int(LKLossReason.FORWARD_BACKWARD)]
        'FORWARD_BACKWARD'
    """
    modules = list(dict.fromkeys([type(o).__module__ for o in objects] + ["kornia_selc"]))
    for module_name in modules:
        enums = _reason_enums(module_name)
        if enums:
            return {int(member): member.name for e in enums for member in e}
    return {}


@dataclass
class TrackRun:
    """One tracker run over one clip: the tracks started on its first frame, and every reported row.

    Attributes:
        ids0: ``(N,)`` ids of the tracks alive in the first frame.
        points0: ``(N,2)`` float64 their positions in the first frame.
        positions: ``(T,N,2)`` float64 their positions in every frame, NaN where the track is not alive.
        alive: ``(T,N)`` bool (status ``TRACKED``, or ``NEW`` in the first frame; not ``MISSING``).
        confidence: ``(T,N)`` float64, NaN where not alive.
        end_frame: ``(N,)`` int64, the frame a track was reported lost in (-1: alive to the end).
        end_reason: ``(N,)`` int64 reason code of that loss (-1 without a ``reason`` in the output).
        reason_names: code -> name of the reasons.
        rows: every row of every frame: ``frame``, ``id``, ``status``, ``x``, ``y``, ``confidence``, ``age``
            and the output's other per-row fields (numpy arrays of one length).
        seconds: ``(T,)`` seconds per update.
    """

    ids0: torch.Tensor
    points0: torch.Tensor
    positions: torch.Tensor
    alive: torch.Tensor
    confidence: torch.Tensor
    end_frame: torch.Tensor
    end_reason: torch.Tensor
    reason_names: dict[int, str]
    rows: dict[str, np.ndarray]
    seconds: torch.Tensor

    @property
    def num_tracks(self) -> int:
        """Tracks started in the first frame."""
        return int(self.ids0.numel())

    def ms_per_frame(self) -> float:
        """Mean milliseconds per update after the first."""
        return 1000.0 * float(self.seconds[1:].mean()) if self.seconds.numel() > 1 else math.nan


def run_tracker(tracker: Tracker, frames: Union[torch.Tensor, Iterable[Any]]) -> TrackRun:
    """Feed ``frames`` to ``tracker`` one by one and record the tracks started on the first frame.

    Args:
        tracker: anything with ``update(frame) -> TrackerOutput`` (a fresh one: its first frame is
            ``frames[0]``).
        frames: ``(T,C,H,W)`` tensor or an iterable of frames the tracker takes.

    Example:
        >>> import numpy as np, skimage.data
        >>> image = skimage.data.camera()[:240, :320]
        >>> run = run_tracker(LKTracker(max_points=30), [image, np.roll(image, 1, axis=1)])
        >>> run.positions.shape, bool(run.alive[1].float().mean() > 0.9)
        (torch.Size([2, 30, 2]), True)
    """
    iterator = iter(frames.unbind(0) if isinstance(frames, torch.Tensor) else frames)
    rows: dict[str, list[np.ndarray]] = {}
    seconds: list[float] = []
    steps: list[dict[str, torch.Tensor]] = []
    names: dict[int, str] = {}
    for t, frame in enumerate(iterator):
        start = time.perf_counter()
        out = tracker.update(frame)
        seconds.append(time.perf_counter() - start)
        extra = _per_row_fields(out)
        if t == 0:
            names = reason_names(tracker, out)
        columns = {
            "frame": np.full(len(out.ids), t, np.int64),
            "id": out.ids.detach().cpu().numpy().astype(np.int64),
            "status": out.status.detach().cpu().numpy().astype(np.int64),
            "x": out.positions[:, 0].detach().cpu().double().numpy(),
            "y": out.positions[:, 1].detach().cpu().double().numpy(),
            "confidence": out.confidence.detach().cpu().double().numpy(),
            "age": out.age.detach().cpu().numpy().astype(np.int64),
            **{
                k: v.double().numpy() if v.is_floating_point() else v.numpy().astype(np.int64) for k, v in extra.items()
            },
        }
        for key, value in columns.items():
            rows.setdefault(key, []).append(value)
        steps.append(
            {
                "ids": out.ids.detach().cpu(),
                "positions": out.positions.detach().cpu().double(),
                "status": out.status.detach().cpu().long(),
                "confidence": out.confidence.detach().cpu().double(),
                "reason": extra.get("reason", torch.full_like(out.ids.cpu(), -1)).long(),
            }
        )
    if not steps:
        raise ValueRangeError("frames must hold at least one frame")
    first = steps[0]
    start_rows = (first["status"] == int(TrackStatus.NEW)) | (first["status"] == int(TrackStatus.TRACKED))
    ids0 = first["ids"][start_rows]
    n, t_total = int(ids0.numel()), len(steps)
    run = TrackRun(
        ids0=ids0,
        points0=first["positions"][start_rows],
        positions=torch.full((t_total, n, 2), math.nan, dtype=torch.float64),
        alive=torch.zeros((t_total, n), dtype=torch.bool),
        confidence=torch.full((t_total, n), math.nan, dtype=torch.float64),
        end_frame=torch.full((n,), -1, dtype=torch.long),
        end_reason=torch.full((n,), -1, dtype=torch.long),
        reason_names=names,
        rows={k: np.concatenate(v) for k, v in rows.items()},
        seconds=torch.tensor(seconds, dtype=torch.float64),
    )
    column = {int(i): k for k, i in enumerate(ids0.tolist())}
    for t, step in enumerate(steps):
        cols = torch.tensor([column.get(int(i), -1) for i in step["ids"].tolist()], dtype=torch.long)
        ours = cols >= 0
        live = ours & (step["status"] == int(TrackStatus.TRACKED))  # MISSING rows are not alive
        if t == 0:
            live |= ours & (step["status"] == int(TrackStatus.NEW))
        run.positions[t, cols[live]] = step["positions"][live]
        run.confidence[t, cols[live]] = step["confidence"][live]
        run.alive[t, cols[live]] = True
        ended = ours & (step["status"] == int(TrackStatus.LOST))
        run.end_frame[cols[ended]] = t
        run.end_reason[cols[ended]] = step["reason"][ended]
    return run


# ----------------------------------------------------------------------------------------------- metrics


def _ratio(a: np.ndarray, b: Union[np.ndarray, float]) -> list[float]:
    b = np.broadcast_to(np.asarray(b, dtype=np.float64), np.shape(a))
    return [float(x / y) if y > 0 else math.nan for x, y in zip(np.asarray(a, np.float64), b)]


def _every_frame(mask: torch.Tensor) -> torch.Tensor:
    """``(T,N)`` bool: ``mask`` held in every frame up to and including each frame."""
    return torch.cummin(mask.to(torch.uint8), dim=0).values.bool()


def _masked_stat(values: torch.Tensor, mask: torch.Tensor, how: str) -> list[float]:
    out = []
    for v, m in zip(values, mask):
        picked = v[m]
        if picked.numel() == 0:
            out.append(math.nan)
        else:
            out.append(float(np.median(picked.numpy())) if how == "median" else float(picked.mean()))
    return out


def truth_metrics(
    run: TrackRun,
    positions: torch.Tensor,
    visible: torch.Tensor,
    layer: Optional[torch.Tensor] = None,
    thresholds: Sequence[float] = THRESHOLDS,
) -> dict[str, Any]:
    """Survival, recall, precision and error of the tracks started on the first frame, against the truth.

    Args:
        run: a :class:`TrackRun`.
        positions: ``(T,N,2)`` true positions of the run's start points (``run.points0``).
        visible: ``(T,N)`` bool, where the true point is visible.
        layer: ``(N,)`` layer of each start point (0: background); adds the ``foreground`` figures.
        thresholds: pixel thresholds of recall and precision.

    Returns:
        dict with ``num_tracks``, ``per_frame`` (lists over frames: ``alive``, ``alive_every_frame`` (alive in
        every frame so far), ``came_back`` (alive, but missing in an earlier frame), ``visible``, ``trackable``
        (visible in every frame so far: the most a tracker can keep, as a lost track never comes back),
        ``recall@t``, ``precision@t``, ``median_error``, ``mean_error``, ``alive_hidden`` (share of the
        alive tracks whose point is hidden or out of view)), ``end`` (the same at the last frame),
        ``lost_visible`` / ``lost_hidden`` (started tracks that ended while their point was visible / not),
        ``reasons`` (name -> count of the ended tracks, when the tracker gives reasons), ``foreground``
        (``num_tracks``, ``alive``, ``recall@t`` at the last frame, for start points on a moving object).

    Example:
        >>> import skimage.data
        >>> image = skimage.data.camera()[:120, :160]
        >>> run = run_tracker(LKTracker(max_points=20), [image, image])
        >>> truth = run.points0.expand(2, -1, -1)
        >>> m = truth_metrics(run, truth, torch.ones(2, run.num_tracks, dtype=torch.bool))
        >>> m["end"]["alive"], m["end"]["recall@1"]
        (1.0, 1.0)
    """
    t_total, n = run.alive.shape
    positions = positions.detach().cpu().to(torch.float64)
    visible = visible.detach().cpu().bool()
    if positions.shape != (t_total, n, 2) or visible.shape != (t_total, n):
        raise ShapeError(
            f"positions / visible must have shapes {(t_total, n, 2)} / {(t_total, n)} for this run, "
            f"got {tuple(positions.shape)} / {tuple(visible.shape)}"
        )
    err = (run.positions - positions).norm(dim=-1)  # NaN where not alive
    scored = run.alive & visible
    alive_sum = run.alive.sum(dim=1).numpy()
    every = _every_frame(run.alive)
    per_frame: dict[str, list[float]] = {
        "alive": _ratio(alive_sum, float(n)),
        "alive_every_frame": _ratio(every.sum(dim=1).numpy(), float(n)),
        "came_back": _ratio((run.alive & ~every).sum(dim=1).numpy(), float(n)),
        "visible": _ratio(visible.sum(dim=1).numpy(), float(n)),
        "trackable": _ratio(_every_frame(visible).sum(dim=1).numpy(), float(n)),
    }
    for t in thresholds:
        hits = (scored & (err <= t)).sum(dim=1).numpy()
        per_frame[f"recall@{t:g}"] = _ratio(hits, float(n))
        per_frame[f"precision@{t:g}"] = _ratio(hits, alive_sum)
    per_frame["median_error"] = _masked_stat(err, scored, "median")
    per_frame["mean_error"] = _masked_stat(err, scored, "mean")
    per_frame["alive_hidden"] = _ratio((run.alive & ~visible).sum(dim=1).numpy(), alive_sum)
    ended = run.end_frame >= 0
    at_end = visible[run.end_frame.clamp(min=0), torch.arange(n)] if n else torch.zeros(0, dtype=torch.bool)
    reasons: dict[str, int] = {}
    if bool((run.end_reason[ended] >= 0).any()):
        for code in run.end_reason[ended].tolist():
            name = run.reason_names.get(int(code), f"code {int(code)}")
            reasons[name] = reasons.get(name, 0) + 1
    out: dict[str, Any] = {
        "num_tracks": n,
        "per_frame": per_frame,
        "end": {k: v[-1] for k, v in per_frame.items()},
        "lost_visible": int((ended & at_end).sum()),
        "lost_hidden": int((ended & ~at_end).sum()),
        "reasons": reasons,
    }
    if layer is not None:
        fg = layer.detach().cpu().long() > 0
        m = int(fg.sum())
        last = scored[-1] & fg
        out["foreground"] = {"num_tracks": m, "alive": _ratio(np.array([int((run.alive[-1] & fg).sum())]), float(m))[0]}
        for t in thresholds:
            out["foreground"][f"recall@{t:g}"] = _ratio(np.array([int((last & (err[-1] <= t)).sum())]), float(m))[0]
    return out


def round_trip_metrics(run: TrackRun, thresholds: Sequence[float] = THRESHOLDS) -> dict[str, Any]:
    """Round-trip figures of a run over a clip played ``0 .. K .. 0``: where the tracks came back to.

    Returns:
        dict with ``num_tracks``, ``alive`` (share alive at the end, the tracks that came back included),
        ``alive_every_frame`` (share alive in every frame), ``came_back`` (share alive at the end after missing
        frames: ``alive - alive_every_frame``), ``recall@t`` (alive at the end and within ``t`` px of the start,
        over all started tracks), ``recall@t_every_frame`` (the same for the tracks alive in every frame),
        ``median_error`` (of the survivors), ``survival`` (share alive per clip frame) and ``errors`` (the
        survivors' round-trip errors).

    Example:
        >>> import skimage.data
        >>> image = skimage.data.camera()[:120, :160]
        >>> m = round_trip_metrics(run_tracker(LKTracker(max_points=20), [image, image, image]))
        >>> m["alive"], m["alive_every_frame"], m["came_back"], m["recall@1"], m["median_error"]
        (1.0, 1.0, 0.0, 1.0, 0.0)
    """
    n = run.num_tracks
    final = run.alive[-1]
    every = _every_frame(run.alive)[-1] if run.alive.shape[0] else final
    err = (run.positions[-1] - run.points0).norm(dim=-1)
    survivors = err[final]
    out: dict[str, Any] = {
        "num_tracks": n,
        "alive": _ratio(np.array([int(final.sum())]), float(n))[0],
        "alive_every_frame": _ratio(np.array([int(every.sum())]), float(n))[0],
        "came_back": _ratio(np.array([int((final & ~every).sum())]), float(n))[0],
        "median_error": float(np.median(survivors.numpy())) if survivors.numel() else math.nan,
        "survival": _ratio(run.alive.sum(dim=1).numpy(), float(n)),
        "errors": survivors.tolist(),
    }
    for t in thresholds:
        out[f"recall@{t:g}"] = _ratio(np.array([int((final & (err <= t)).sum())]), float(n))[0]
        out[f"recall@{t:g}_every_frame"] = _ratio(np.array([int((every & (err <= t)).sum())]), float(n))[0]
    return out


def track_rows(
    run: TrackRun, truth: Callable[[torch.Tensor, int], tuple[torch.Tensor, torch.Tensor]]
) -> dict[str, np.ndarray]:
    """Every row the tracker reported, with its true error: the data for curves of true against false tracks.

    Each track's truth is taken from where it started (its ``NEW`` row, or the first frame), so re-detected
    tracks count too. ``LOST`` rows carry the last reliable position the tracker reports for them.

    Args:
        run: a :class:`TrackRun`.
        truth: ``truth(points (M,2), frame) -> (positions (T,M,2), visible (T,M))`` for points of ``frame``
            (e.g. ``lambda p, f: sequence.ground_truth(p, frame=f)`` of a
            :class:`~kornia_selc.data.RealisticSequence`).

    Returns:
        ``run.rows`` (``frame``, ``id``, ``status``, ``x``, ``y``, ``confidence``, ``age`` and the output's
        other per-row fields such as ``reason``) plus ``error`` (pixels, NaN when the track's start is unknown)
        and ``visible`` (the true point is visible in that frame).
    """
    rows = {k: v.copy() for k, v in run.rows.items()}
    count = rows["id"].shape[0]
    error = np.full(count, np.nan)
    seen = np.zeros(count, bool)
    start_of: dict[int, tuple[int, float, float]] = {}
    for k in range(count):
        i = int(rows["id"][k])
        if i not in start_of and (rows["status"][k] == int(TrackStatus.NEW) or rows["frame"][k] == 0):
            start_of[i] = (int(rows["frame"][k]), float(rows["x"][k]), float(rows["y"][k]))
    by_frame: dict[int, list[int]] = {}
    for i, (f, _, _) in start_of.items():
        by_frame.setdefault(f, []).append(i)
    where: dict[int, tuple[int, int]] = {}
    trajectories: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}
    for f, ids in by_frame.items():
        points = torch.tensor([[start_of[i][1], start_of[i][2]] for i in ids], dtype=torch.float64)
        trajectories[f] = truth(points, f)
        for j, i in enumerate(ids):
            where[i] = (f, j)
    for k in range(count):
        loc = where.get(int(rows["id"][k]))
        if loc is None:
            continue
        pos, vis = trajectories[loc[0]]
        t = int(rows["frame"][k])
        true = pos[t, loc[1]]
        error[k] = math.hypot(rows["x"][k] - float(true[0]), rows["y"][k] - float(true[1]))
        seen[k] = bool(vis[t, loc[1]])
    rows["error"] = error
    rows["visible"] = seen
    return rows


# ----------------------------------------------------------------------------------------------- benchmarks


def _clip_truth(clip: Any, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, Optional[torch.Tensor]]:
    """``(positions, visible, layer)`` of points of a clip's first frame (layer ``None`` when unknown)."""
    if hasattr(clip, "truth"):
        truth = clip.truth(points)
        return truth.positions, truth.visible, truth.layer
    positions, visible = clip.ground_truth(points)
    return positions, visible, None


def _concat(runs: Sequence[TrackRun]) -> TrackRun:
    """The tracks of several runs of one length side by side (for pooled figures; no rows)."""
    lengths = {int(r.alive.shape[0]) for r in runs}
    if len(lengths) != 1:
        raise ShapeError(f"pooled clips must have one length, got {sorted(lengths)} frames")
    return TrackRun(
        ids0=torch.cat([r.ids0 for r in runs]),
        points0=torch.cat([r.points0 for r in runs]),
        positions=torch.cat([r.positions for r in runs], dim=1),
        alive=torch.cat([r.alive for r in runs], dim=1),
        confidence=torch.cat([r.confidence for r in runs], dim=1),
        end_frame=torch.cat([r.end_frame for r in runs]),
        end_reason=torch.cat([r.end_reason for r in runs]),
        reason_names={k: v for r in runs for k, v in r.reason_names.items()},
        rows={},
        seconds=torch.cat([r.seconds[1:] for r in runs]),
    )


def default_trackers(
    descriptor: Optional[torch.nn.Module] = None,
    max_points: int = 400,
    tracker_kwargs: Optional[Mapping[str, Any]] = None,
    lk_kwargs: Optional[Mapping[str, Any]] = None,
) -> dict[str, TrackerFactory]:
    """``{"selc": SELCTracker, "lk": LKTracker}`` factories; LK starts from the SELC tracker's first points.

    Args:
        descriptor: the SELC descriptor (the shipped weights when ``None``).
        max_points: ``max_points`` of both.
        tracker_kwargs: further :class:`~kornia_selc.SELCTracker` arguments (its defaults otherwise).
        lk_kwargs: further :class:`LKTracker` arguments.
    """
    from ..tracker import SELCTracker

    if descriptor is None:
        from ..descriptor import SELCDescriptor

        descriptor = SELCDescriptor.from_pretrained()
    selc_kwargs, lk_args = dict(tracker_kwargs or {}), dict(lk_kwargs or {})
    return {
        "selc": lambda start: SELCTracker(descriptor, max_points=max_points, **selc_kwargs),
        "lk": lambda start: LKTracker(max_points=max_points, points=start, **lk_args),
    }


def _frames_of(clip: Any) -> torch.Tensor:
    """A clip's frames, rendered without caching when the clip can (a sequence), else its ``frames``."""
    render = getattr(clip, "render", None)
    return render() if callable(render) else clip.frames


def _run_all(
    trackers: Mapping[str, TrackerFactory], frames: torch.Tensor, progress: Optional[Callable[[str], None]], name: str
) -> dict[str, TrackRun]:
    runs: dict[str, TrackRun] = {}
    start: Optional[torch.Tensor] = None
    for method, make in trackers.items():
        run = run_tracker(make(start), frames)
        if start is None:
            start = run.points0.to(torch.float32)
        runs[method] = run
        if progress is not None:
            progress(
                f"{name} {method}: {run.num_tracks} tracks, {int(run.alive[-1].sum())} alive at the end, "
                f"{run.ms_per_frame():.1f} ms/frame"
            )
    return runs


def evaluate_tracking(
    trackers: Mapping[str, TrackerFactory],
    clips: Iterable[Any],
    thresholds: Sequence[float] = THRESHOLDS,
    rows: bool = False,
    progress: Optional[Callable[[str], None]] = None,
) -> dict[str, Any]:
    """Truth-based tracking figures of several trackers on the same clips and start points.

    Args:
        trackers: name -> factory (:data:`TrackerFactory`); the first one's start points are passed to the
            others (see :func:`default_trackers`).
        clips: footage with truth, of one length: objects with ``render()`` or ``frames`` and ``truth(points)``
            (:class:`~kornia_selc.data.RealisticSequence`) or ``ground_truth(points)``
            (:class:`~kornia_selc.data.SyntheticSequence`).
        thresholds: pixel thresholds of recall and precision.
        rows: also return every reported row with its true error (:func:`track_rows`), per method.
        progress: called with a short message after each clip and method.

    Returns:
        dict with ``clips`` (names) and ``methods``: name -> ``metrics`` (:func:`truth_metrics` of all the
        clips' tracks pooled), ``clips`` (per clip: ``name`` and its ``end`` figures), ``ms_per_frame`` and,
        with ``rows``, ``rows`` (the columns of :func:`track_rows`, plus ``clip``).
    """
    names: list[str] = []
    parts: dict[str, list[tuple[TrackRun, torch.Tensor, torch.Tensor, Optional[torch.Tensor]]]] = {
        m: [] for m in trackers
    }
    per_clip: dict[str, list[dict[str, Any]]] = {m: [] for m in trackers}
    row_parts: dict[str, list[dict[str, np.ndarray]]] = {m: [] for m in trackers}
    for c, clip in enumerate(clips):
        name = str(getattr(clip, "name", f"clip{c}"))
        names.append(name)
        runs = _run_all(trackers, _frames_of(clip), progress, name)
        for method, run in runs.items():
            positions, visible, layer = _clip_truth(clip, run.points0)
            parts[method].append((run, positions, visible, layer))
            m = truth_metrics(run, positions, visible, layer, thresholds)
            per_clip[method].append({"name": name, "num_tracks": m["num_tracks"], "end": m["end"]})
            if rows:
                table = track_rows(run, functools.partial(_truth_from, clip))
                table["clip"] = np.full(table["id"].shape[0], c, np.int64)
                row_parts[method].append(table)
    if not names:
        raise ValueRangeError("clips must hold at least one clip")
    out: dict[str, Any] = {"clips": names, "thresholds": list(thresholds), "methods": {}}
    for method, items in parts.items():
        pooled = _concat([r for r, _, _, _ in items])
        layers = [lay for _, _, _, lay in items]
        layer = (
            torch.cat([lay.cpu() for lay in layers if lay is not None])
            if all(lay is not None for lay in layers)
            else None
        )
        metrics = truth_metrics(
            pooled,
            torch.cat([p.cpu() for _, p, _, _ in items], dim=1),
            torch.cat([v.cpu() for _, _, v, _ in items], dim=1),
            layer,
            thresholds,
        )
        result: dict[str, Any] = {
            "metrics": metrics,
            "clips": per_clip[method],
            "ms_per_frame": 1000.0 * float(pooled.seconds.mean()) if pooled.seconds.numel() else math.nan,
        }
        if rows:
            result["rows"] = {k: np.concatenate([t[k] for t in row_parts[method]]) for k in row_parts[method][0]}
        out["methods"][method] = result
    return out


def _truth_from(clip: Any, points: torch.Tensor, frame: int) -> tuple[torch.Tensor, torch.Tensor]:
    if hasattr(clip, "truth"):
        truth = clip.truth(points, frame=frame)
        return truth.positions, truth.visible
    if frame != 0:
        raise ValueRangeError("this clip's truth is known for points of its first frame only")
    return clip.ground_truth(points)


def evaluate_round_trip(
    trackers: Mapping[str, TrackerFactory],
    clips: Iterable[Any],
    thresholds: Sequence[float] = THRESHOLDS,
    progress: Optional[Callable[[str], None]] = None,
) -> dict[str, Any]:
    """Round-trip figures of several trackers on the same clips (``0 .. K .. 0``) and start points.

    Args:
        trackers: name -> factory, as for :func:`evaluate_tracking`.
        clips: :class:`~kornia_selc.data.RoundTrip` clips of one length (or anything with ``frames``).
        thresholds: pixel thresholds of the round-trip recall.
        progress: called after each clip and method.

    Returns:
        dict with ``clips`` and ``methods``: name -> ``metrics`` (:func:`round_trip_metrics` of all tracks
        pooled, without ``errors``), ``clips`` (per clip: ``name``, ``num_tracks``, ``alive``, recall and
        median error) and ``ms_per_frame``.
    """
    names: list[str] = []
    runs: dict[str, list[TrackRun]] = {m: [] for m in trackers}
    per_clip: dict[str, list[dict[str, Any]]] = {m: [] for m in trackers}
    for c, clip in enumerate(clips):
        name = str(getattr(clip, "name", "") or f"clip{c}")
        names.append(name)
        for method, run in _run_all(trackers, _frames_of(clip), progress, name).items():
            runs[method].append(run)
            m = round_trip_metrics(run, thresholds)
            per_clip[method].append({"name": name, **{k: v for k, v in m.items() if k not in ("errors", "survival")}})
    if not names:
        raise ValueRangeError("clips must hold at least one clip")
    out: dict[str, Any] = {"clips": names, "thresholds": list(thresholds), "methods": {}}
    for method, items in runs.items():
        pooled = _concat(items)
        metrics = round_trip_metrics(pooled, thresholds)
        metrics.pop("errors")
        out["methods"][method] = {
            "metrics": metrics,
            "clips": per_clip[method],
            "ms_per_frame": 1000.0 * float(pooled.seconds.mean()) if pooled.seconds.numel() else math.nan,
        }
    return out
